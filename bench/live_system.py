"""`comets up` for a live benchmark: a scenario's whole system in real time on a fresh port and data
folder, stopped (SIGINT, as Ctrl-C) when the benchmark is done with it."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import tempfile
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

from bbcs import testing


@dataclass(frozen=True)
class LiveSystem:
    endpoint: str
    dashboard_url: str
    log_path: Path
    pid: int
    """The `comets up` process (its children are the roles)."""

    def log_tail(self, chars: int = 4000) -> str:
        return self.log_path.read_text()[-chars:]


@contextmanager
def comets_up(scenario: str = "gestosa_g520", *, workers: int = 1, extra: list[str] = ()) -> Iterator[LiveSystem]:
    """Start `comets up --scenario scenario --workers workers [extra]` (its dashboard on a fresh port, log at
    INFO in its data folder) and wait until it says everything is up; yield it; stop it."""
    endpoint = f"tcp/127.0.0.1:{testing.free_port()}"
    dashboard_port = testing.free_port()
    with tempfile.TemporaryDirectory() as data:
        log_path = Path(data) / "up.log"
        with open(log_path, "w") as log:
            up = subprocess.Popen([sys.executable, "-m", "bbcs", "up", "--scenario", scenario, "-l", endpoint,
                                   "--data", str(Path(data) / "store"), "--dashboard-port", str(dashboard_port),
                                   "--workers", str(workers), "--ready-timeout", "180", *extra],
                                  stdout=subprocess.PIPE, stderr=log, text=True,
                                  env={**os.environ, "COMETS_LOG": "INFO"})
            try:
                for line in up.stdout:
                    if "Ctrl-C stops everything" in line:
                        break
                threading.Thread(target=up.stdout.read, daemon=True).start()   # never let its output block it
                yield LiveSystem(endpoint, f"http://127.0.0.1:{dashboard_port}", log_path, up.pid)
            finally:
                up.send_signal(signal.SIGINT)
                up.wait(60)
