"""Starting and stopping the child processes of ``comets up``.

Each role runs as its own process (``python -m bbcs <role> ...``), in a session of its own, so that a
signal to ``comets up``'s process group (``timeout``, a container's stop, Ctrl-C) reaches ``comets up``
alone, which then stops its children in order: the producers first (world and agents), then the image
services, then the ground segment, the store last, so that every record put on the way is confirmed on
its disk. Each stage gets SIGINT, then SIGTERM, then SIGKILL. A child whose parent dies (``comets up``
killed outright) gets SIGTERM from the kernel (:func:`stop_with_parent`), so no process outlives it.
A child that fails is started again (:meth:`Supervisor.restart`), ``RESTARTS`` times within
``RESTART_WINDOW_S`` at most: an image service's other instances take its UAVs meanwhile, the store comes
back from its disk.
"""

from __future__ import annotations

import ctypes
import logging
import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field

log = logging.getLogger(__name__)
PARENT_ENV = "COMETS_STOP_WITH_PARENT"
PR_SET_PDEATHSIG = 1
CORES_ENV = "COMETS_CORES"
"""The cores the host gives the mission (``comets up --cores``; :mod:`service_layer.budget` reads it)."""
NATIVE_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
              "NUMBA_NUM_THREADS": "1", "OPENCV_FOR_THREADS_NUM": "1"}
"""Every child's native pools at one thread from its first import (its workers are the parallelism,
:mod:`service_layer.budget`)."""
RESTARTS = 3
RESTART_WINDOW_S = 600.0
"""A child is started again at most RESTARTS times within this many seconds; then it stays down."""


def stop_with_parent() -> None:
    """In a child of ``comets up`` (``COMETS_STOP_WITH_PARENT`` names it): ask the kernel for SIGTERM when
    the parent dies (Linux), and stop now if it already has."""
    parent = os.environ.get(PARENT_ENV)
    if not parent or not parent.isdigit():
        return
    try:
        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGTERM)
    except (OSError, AttributeError):                # not Linux: the supervisor's own stop must do
        return
    if os.getppid() != int(parent):
        os.kill(os.getpid(), signal.SIGTERM)


def process_cpu_s(pid: int) -> float | None:
    """User + system CPU seconds process ``pid`` has used (``/proc/<pid>/stat``); None where it has none."""
    try:
        with open(f"/proc/{pid}/stat") as stat:
            fields = stat.read().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, IndexError, ValueError):
        return None


@dataclass
class Child:
    name: str
    argv: list[str]
    process: subprocess.Popen
    watcher: threading.Thread = field(repr=False, default=None)
    stage: int = 0
    restarts: list[float] = field(default_factory=list)
    """When it was started again (monotonic)."""

    def cpu_s(self) -> float:
        """The CPU time it has used (s; from /proc, 0 where there is none)."""
        return process_cpu_s(self.process.pid) or 0.0


class Supervisor:
    """Owns child processes; ``exited`` is set when any of them ends.

    Pass an existing Event as ``exited`` to wait on it together with other
    reasons to stop (a signal, say).
    """

    def __init__(self, exited: threading.Event | None = None) -> None:
        self.children: list[Child] = []
        self.exited = exited or threading.Event()
        self.stopping = False

    @staticmethod
    def _spawn(argv: list[str]) -> subprocess.Popen:
        return subprocess.Popen(argv, stdin=subprocess.DEVNULL, start_new_session=True,
                                env={**os.environ, **NATIVE_ENV, PARENT_ENV: str(os.getpid())})

    def start(self, name: str, *args: str, stage: int = 0) -> Child:
        """Start ``comets <args>``; ``stage``: when it stops (lower first)."""
        argv = [sys.executable, "-m", "bbcs", *args]
        child = Child(name, argv, self._spawn(argv), stage=stage)
        self._follow(child)
        self.children.append(child)
        log.info("started %s (pid %d)", name, child.process.pid)
        return child

    def _follow(self, child: Child) -> None:
        child.watcher = threading.Thread(target=self._watch, args=(child,), daemon=True, name=f"watch-{child.name}")
        child.watcher.start()

    def may_restart(self, child: Child) -> bool:
        """Whether a failed child may be started again (fewer than RESTARTS restarts in RESTART_WINDOW_S)."""
        now = time.monotonic()
        return not self.stopping and sum(now - t < RESTART_WINDOW_S for t in child.restarts) < RESTARTS

    def restart(self, child: Child) -> None:
        """Start a child that ended again, as it was started."""
        child.restarts.append(time.monotonic())
        child.process = self._spawn(child.argv)
        self._follow(child)
        log.warning("started %s again (pid %d; restart %d)", child.name, child.process.pid, len(child.restarts))

    def run_once(self, *args: str, interrupted: threading.Event) -> int | None:
        """Run ``comets <args>`` to its end; its exit code (None if ``interrupted`` first: it is stopped)."""
        process = self._spawn([sys.executable, "-m", "bbcs", *args])
        while process.poll() is None:
            if interrupted.wait(0.25):                  # awake for Ctrl-C
                process.terminate()
                process.wait(10)
                return None
        return process.returncode

    def _watch(self, child: Child) -> None:
        code = child.process.wait()
        if not self.stopping:
            report = log.info if code == 0 else log.error
            report("%s (pid %d) exited with code %d", child.name, child.process.pid, code)
        self.exited.set()

    def failed(self) -> list[Child]:
        return [c for c in self.children if c.process.poll() is not None]

    def stop(self, grace_s: float = 10.0) -> None:
        """Stop every child, stage by stage (lower first): SIGINT, then SIGTERM, then SIGKILL."""
        self.stopping = True
        for stage in sorted({c.stage for c in self.children}):
            started = time.monotonic()
            group = [c for c in self.children if c.stage == stage]
            self._stop_all(group, grace_s)
            log.info("stopped %s in %.1f s", ", ".join(c.name for c in group), time.monotonic() - started)

    @staticmethod
    def _stop_all(children: list[Child], grace_s: float) -> None:
        for sig, wait_s in ((signal.SIGINT, grace_s), (signal.SIGTERM, 5.0), (signal.SIGKILL, 5.0)):
            alive = [c for c in children if c.process.poll() is None]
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
