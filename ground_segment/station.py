"""The station's consumer host: the chosen consumers on one blackboard, each on its own thread and
isolated. A consumer that cannot be found, built or run, or that raises, is reported under
``errors/station`` (kind ``consumer_failed``) and marked failed; the others go on.
"""

from __future__ import annotations

import logging
import threading
import time
import traceback
from dataclasses import dataclass, field

from bbcs import keys, messages as m
from ground_segment.consumer import Discovered

log = logging.getLogger(__name__)


@dataclass
class Hosted:
    """One consumer in the station: its name, the instance (None when it could not be built), its
    thread, its state (``running``, ``failed``, ``stopped``) and what went wrong."""

    name: str
    consumer: object | None = None
    thread: threading.Thread | None = None
    state: str = "running"
    problem: str = ""
    done: threading.Event = field(default_factory=threading.Event)


class Station:
    """Runs ``names`` of the ``discovered`` consumers on ``board`` until :meth:`stop`."""

    def __init__(self, board, discovered: list[Discovered], names: list[str]) -> None:
        self.board = board
        self.available = {d.name: d for d in discovered}
        self.names = names
        self.hosted: dict[str, Hosted] = {}
        self.failures = 0
        self._stop = threading.Event()

    def _fail(self, hosted: Hosted, problem: str) -> None:
        """Mark a consumer failed and say so under ``errors/station``: each one (a rare event, not a flood
        of bad input: not rate-limited as refused input is)."""
        hosted.state, hosted.problem = "failed", problem
        self.failures += 1
        log.error("consumer %s failed: %s", hosted.name, problem)
        report = m.ErrorReport(stamp_ns=time.time_ns(), component=self.board.component, key=f"consumer/{hosted.name}",
                               kind="consumer_failed", reason=f"{hosted.name}: {problem}"[:1024], count=self.failures)
        try:
            self.board.put(keys.errors(self.board.mission, self.board.component), report)
        except Exception:                                # reporting must not take the station down
            log.exception("could not report the failure of consumer %s", hosted.name)

    def _host(self, hosted: Hosted) -> None:
        try:
            hosted.consumer.run()
        except Exception as exc:                       # isolated: one consumer's error is not the station's
            where = traceback.extract_tb(exc.__traceback__)[-1]
            self._fail(hosted, f"{type(exc).__name__}: {exc} (at {where.filename}:{where.lineno})")
        else:
            if hosted.state == "running":
                hosted.state = "stopped"
        finally:
            hosted.done.set()

    def start(self) -> dict[str, Hosted]:
        """Build and start each consumer; those that cannot be are reported and marked failed."""
        for name in self.names:
            hosted = self.hosted[name] = Hosted(name)
            found = self.available.get(name)
            if found is None:
                self._fail(hosted, f"no such consumer (there are: {', '.join(sorted(self.available)) or 'none'})")
                continue
            if found.consumer is None:
                self._fail(hosted, found.problem or "cannot be used")
                continue
            try:
                hosted.consumer = found.consumer(self.board)
            except Exception as exc:
                self._fail(hosted, f"could not be built: {type(exc).__name__}: {exc}")
                continue
            hosted.thread = threading.Thread(target=self._host, args=(hosted,), name=f"consumer-{name}", daemon=True)
            hosted.thread.start()
            log.info("consumer %s started (reads %s)", name, ", ".join(found.consumer.reads))
        return self.hosted

    def run(self) -> None:
        self.start()
        self.board.declare_presence("station", "station")
        self._stop.wait()
        for hosted in self.hosted.values():
            if hosted.consumer is not None and not hosted.done.is_set():
                hosted.consumer.stop()
        for hosted in self.hosted.values():
            if hosted.thread is not None:
                hosted.thread.join(10)
                if hosted.thread.is_alive():
                    log.error("consumer %s did not stop within 10 s", hosted.name)
        log.info("station: %s", ", ".join(f"{h.name} {h.state}" for h in self.hosted.values()))

    def stop(self) -> None:
        self._stop.set()
