"""The plug-in host: the chosen services or consumers on one blackboard, each on its own thread and
isolated; a third party's writes only under its own ``ext/<name>/`` (:class:`~.confined.ConfinedBoard`). One that cannot be found, built or run, or that raises, is reported under
``errors/<component>`` (kind ``<what>_failed``: ``service_failed``, ``consumer_failed``) and marked
failed; the others go on. ``comets station`` hosts consumers, ``comets services run`` services.
"""

from __future__ import annotations

import logging
import threading
import time
import traceback
from dataclasses import dataclass, field

from bbcs import keys, messages as m
from service_layer.confined import ConfinedBoard
from service_layer.plugins import Discovered

log = logging.getLogger(__name__)


@dataclass
class Hosted:
    """One plug-in in the host: its name, the instance (None when it could not be built), its
    thread, its state (``running``, ``failed``, ``stopped``) and what went wrong."""

    name: str
    plugin: object | None = None
    thread: threading.Thread | None = None
    state: str = "running"
    problem: str = ""
    done: threading.Event = field(default_factory=threading.Event)


class Host:
    """Runs ``names`` of the ``discovered`` plug-ins (each a ``what``: service, consumer) on ``board`` until
    :meth:`stop`; it declares itself present as ``presence`` (role, name)."""

    def __init__(self, board, discovered: list[Discovered], names: list[str], *, what: str = "service",
                 presence: tuple[str, str] = ("aiip", "services")) -> None:
        self.board = board
        self.what, self.presence = what, presence
        self.available = {d.name: d for d in discovered}
        self.names = names
        self.hosted: dict[str, Hosted] = {}
        self.failures = 0
        self._stop = threading.Event()

    def _fail(self, hosted: Hosted, problem: str) -> None:
        """Mark a plug-in failed and say so under ``errors/<component>``: each one (a rare event, not a flood
        of bad input: not rate-limited as refused input is)."""
        hosted.state, hosted.problem = "failed", problem
        self.failures += 1
        log.error("%s %s failed: %s", self.what, hosted.name, problem)
        report = m.ErrorReport(stamp_ns=time.time_ns(), component=self.board.component, key=f"{self.what}/{hosted.name}",
                               kind=f"{self.what}_failed", reason=f"{hosted.name}: {problem}"[:1024], count=self.failures)
        try:
            self.board.put(keys.errors(self.board.mission, self.board.component), report)
        except Exception:                                # reporting must not take the station down
            log.exception("could not report the failure of %s %s", self.what, hosted.name)

    def _host(self, hosted: Hosted) -> None:
        try:
            hosted.plugin.run()
        except Exception as exc:                       # isolated: one plug-in's error is not the host's
            where = traceback.extract_tb(exc.__traceback__)[-1]
            self._fail(hosted, f"{type(exc).__name__}: {exc} (at {where.filename}:{where.lineno})")
        else:
            if hosted.state == "running":
                hosted.state = "stopped"
        finally:
            hosted.done.set()

    def start(self) -> dict[str, Hosted]:
        """Build and start each plug-in; those that cannot be are reported and marked failed."""
        for name in self.names:
            hosted = self.hosted[name] = Hosted(name)
            found = self.available.get(name)
            if found is None:
                self._fail(hosted, f"no such {self.what} (there are: {', '.join(sorted(self.available)) or 'none'})")
                continue
            if found.plugin is None:
                self._fail(hosted, found.problem or "cannot be used")
                continue
            try:
                confined = self.what == "service" and not found.own    # a third party's image service
                board = ConfinedBoard(self.board, name) if confined else self.board
                hosted.plugin = found.plugin(board)
            except Exception as exc:
                self._fail(hosted, f"could not be built: {type(exc).__name__}: {exc}")
                continue
            hosted.thread = threading.Thread(target=self._host, args=(hosted,), name=f"{self.what}-{name}", daemon=True)
            hosted.thread.start()
            log.info("%s %s started (reads %s)", self.what, name, ", ".join(found.plugin.reads))
        return self.hosted

    def run(self) -> None:
        self.start()
        self.board.declare_presence(*self.presence)
        self._stop.wait()
        for hosted in self.hosted.values():
            if hosted.plugin is not None and not hosted.done.is_set():
                hosted.plugin.stop()
        for hosted in self.hosted.values():
            if hosted.thread is not None:
                hosted.thread.join(10)
                if hosted.thread.is_alive():
                    log.error("%s %s did not stop within 10 s", self.what, hosted.name)
        log.info("%s: %s", self.board.component, ", ".join(f"{h.name} {h.state}" for h in self.hosted.values()))

    def stop(self) -> None:
        self._stop.set()
