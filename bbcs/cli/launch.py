"""Starting and stopping the child processes of ``comets up``.

Each role runs as its own process (``python -m bbcs.cli <role> ...``); the
supervisor notices a child that dies, and on stop sends SIGINT, then SIGTERM,
then SIGKILL to whatever is left, so no process outlives ``comets up``.
"""

from __future__ import annotations

import logging
import signal
import subprocess
import sys
import threading
from dataclasses import dataclass, field

log = logging.getLogger(__name__)


@dataclass
class Child:
    name: str
    argv: list[str]
    process: subprocess.Popen
    watcher: threading.Thread = field(repr=False, default=None)


class Supervisor:
    """Owns child processes; ``exited`` is set when any of them ends.

    Pass an existing Event as ``exited`` to wait on it together with other
    reasons to stop (a signal, say).
    """

    def __init__(self, exited: threading.Event | None = None) -> None:
        self.children: list[Child] = []
        self.exited = exited or threading.Event()
        self.stopping = False

    def start(self, name: str, *args: str) -> Child:
        argv = [sys.executable, "-m", "bbcs", *args]
        process = subprocess.Popen(argv, stdin=subprocess.DEVNULL)
        child = Child(name, argv, process)
        child.watcher = threading.Thread(target=self._watch, args=(child,), daemon=True, name=f"watch-{name}")
        child.watcher.start()
        self.children.append(child)
        log.info("started %s (pid %d)", name, process.pid)
        return child

    def _watch(self, child: Child) -> None:
        code = child.process.wait()
        if not self.stopping:
            report = log.info if code == 0 else log.error
            report("%s (pid %d) exited with code %d", child.name, child.process.pid, code)
        self.exited.set()

    def failed(self) -> list[Child]:
        return [c for c in self.children if c.process.poll() is not None]

    def stop(self, grace_s: float = 10.0) -> None:
        """Stop every child: SIGINT, then SIGTERM, then SIGKILL."""
        self.stopping = True
        for sig, wait_s in ((signal.SIGINT, grace_s), (signal.SIGTERM, 5.0), (signal.SIGKILL, 5.0)):
            alive = [c for c in self.children if c.process.poll() is None]
            if not alive:
                return
            for child in alive:
                child.process.send_signal(sig)
            for child in alive:
                try:
                    child.process.wait(wait_s)
                except subprocess.TimeoutExpired:
                    log.warning("%s (pid %d) ignored %s", child.name, child.process.pid, sig.name)

    def __enter__(self) -> Supervisor:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.stop()
