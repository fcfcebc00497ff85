"""Every benchmark of bench/, one after the other, each in its own process with its default arguments.

Run: ``make bench`` (or ``.venv/bin/python bench/run_all.py [NAME ...]``, e.g. ``tracking``, to run some).
Each benchmark prints its figures as it goes (about 50 minutes in all on two cores; bench_real alone 25).
"""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent


def main() -> int:
    chosen = sys.argv[1:]
    scripts = sorted(p for p in HERE.glob("bench_*.py") if not chosen or p.stem.removeprefix("bench_") in chosen)
    unknown = set(chosen) - {p.stem.removeprefix("bench_") for p in scripts}
    if unknown:
        names = ", ".join(sorted(p.stem.removeprefix("bench_") for p in HERE.glob("bench_*.py")))
        print(f"no such benchmark: {', '.join(sorted(unknown))} (there are: {names})", file=sys.stderr)
        return 2
    failed = []
    for i, script in enumerate(scripts, 1):
        print(f"== [{i}/{len(scripts)}] {script.name}", flush=True)
        start = time.monotonic()
        if subprocess.call([sys.executable, str(script)]) != 0:
            failed.append(script.name)
        print(f"   ({time.monotonic() - start:.0f} s)", flush=True)
    if failed:
        print(f"failed: {', '.join(failed)}", file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
