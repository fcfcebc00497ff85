"""The example plug-in packages of examples/, installed for a test module into a folder of its own."""

import os
import subprocess
import sys
from pathlib import Path

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def installed(name: str, tmp_path_factory) -> dict[str, str]:
    """The environment under which examples/<name> is installed (on PYTHONPATH, not in the venv)."""
    target = tmp_path_factory.mktemp("site")
    done = subprocess.run([sys.executable, "-m", "pip", "install", "--quiet", "--no-deps",
                           "--target", str(target), str(EXAMPLES / name)], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    return {**os.environ, "PYTHONPATH": os.pathsep.join([str(target), os.environ.get("PYTHONPATH", "")])}


def listed(kind: str, env: dict[str, str]) -> list[str]:
    """The lines of ``comets <kind> list`` (services, consumers) run under ``env``."""
    done = subprocess.run([sys.executable, "-m", "bbcs", kind, "list"], capture_output=True, text=True,
                          timeout=60, env=env)
    assert done.returncode == 0, done.stderr
    return done.stdout.splitlines()


def names(lines: list[str]) -> list[str]:
    """The plug-ins' names in a listing (the lines that do not start with a space)."""
    return [line.split()[0] for line in lines if line and not line.startswith(" ")]
