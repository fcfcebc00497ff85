"""The host: the services (or consumers) of one process, on one blackboard, in one execution model.

Every :class:`~service_layer.service.StreamService` it hosts shares the process's subscriptions (one per key
expression, :class:`~service_layer.intake.Intake`: a frame's message and image decoded once for all of them)
and its executor (:class:`~service_layer.executor.Executor`: ``workers`` threads, by the host's core budget,
:mod:`service_layer.budget`), and the process's native pools are sized to it. A service whose instances
share the UAVs keeps its membership (:class:`~service_layer.sharing.Share`); when a UAV moves away, the layer
drops what each service kept of it. Anything else a plug-in offers (a class with ``run`` and ``stop``) runs
on a thread of its own.

Each is isolated: one that cannot be found, built or set up, or whose work as a consumer raises, is reported
under ``errors/<component>`` (kind ``<what>_failed``: ``service_failed``, ``consumer_failed``) and marked
failed; the others go on. A third party's image service writes only under its own ``ext/<name>/``
(:class:`~.confined.ConfinedBoard`). ``comets services run`` hosts services, ``comets station`` consumers,
``StreamService.run`` one service alone. Stopping lets go of the work in hand within a second.
"""

from __future__ import annotations

import logging
import threading
import time
import traceback
from dataclasses import dataclass, field

from bbcs import keys, messages as m
from service_layer import budget
from service_layer.confined import ConfinedBoard
from service_layer.executor import Executor
from service_layer.intake import Intake
from service_layer.pictures import Pictures
from service_layer.plugins import Discovered
from service_layer.service import StreamService
from service_layer.sharing import Share

log = logging.getLogger(__name__)
STOP_S = 1.0
"""How long the work in hand may take to end once the host stops."""


@dataclass
class Hosted:
    """One plug-in in the host: its name, the instance (None when it could not be built), its thread (for one
    that is not a StreamService), its state (``running``, ``failed``, ``stopped``) and what went wrong."""

    name: str
    plugin: object | None = None
    thread: threading.Thread | None = None
    state: str = "running"
    problem: str = ""
    done: threading.Event = field(default_factory=threading.Event)


class Host:
    """Runs ``names`` of the ``discovered`` plug-ins (each a ``what``: service, consumer) on ``board`` until
    :meth:`stop`, with ``params`` (name -> the service's declared parameters, a dict); it declares itself
    present as ``presence`` (role, name; None: not at all)."""

    def __init__(self, board, discovered: list[Discovered], names: list[str], *, what: str = "service",
                 presence: tuple[str, str] | None = ("aiip", "services"), params: dict[str, dict] | None = None,
                 workers: int | None = None, streams: dict[str, str] | None = None) -> None:
        self.board = board
        self.what, self.presence = what, presence
        self.available = {d.name: d for d in discovered}
        self.names = names
        self.params = params or {}
        self.streams = streams or {}
        """``uav`` and ``camera``: the streams the services serve, when not all."""
        self.hosted: dict[str, Hosted] = {}
        self.failures = 0
        role = "aiip" if what == "service" else "ground"
        self.executor = Executor(workers or budget.workers(role), name=f"{what}s")
        self.pictures = Pictures()
        """The process's decoded frames: one decode per frame for all its services."""
        self.intake: Intake | None = None
        self._stop = threading.Event()
        self._started = False

    @classmethod
    def alone(cls, service: StreamService) -> Host:
        """A host of one service already built (``StreamService.run``)."""
        host = cls(service.board, [], [], what="consumer" if service.ordered else "service", presence=None)
        host.hosted[service.name] = Hosted(service.name, service)
        return host

    # -- failures --------------------------------------------------------------------

    def _fail(self, hosted: Hosted, problem: str) -> None:
        """Mark a plug-in failed and say so under ``errors/<component>``: each one (a rare event, not a flood
        of bad input: not rate-limited as refused input is)."""
        if hosted.state == "failed":
            return
        hosted.state, hosted.problem = "failed", problem
        self.failures += 1
        log.error("%s %s failed: %s", self.what, hosted.name, problem)
        if isinstance(hosted.plugin, StreamService):
            hosted.plugin._stop.set()                     # its input goes no further
        report = m.ErrorReport(stamp_ns=time.time_ns(), component=self.board.component, key=f"{self.what}/{hosted.name}",
                               kind=f"{self.what}_failed", reason=f"{hosted.name}: {problem}"[:1024], count=self.failures)
        try:
            self.board.put(keys.errors(self.board.mission, self.board.component), report)
        except Exception:                                # reporting must not take the host down
            log.exception("could not report the failure of %s %s", self.what, hosted.name)

    @staticmethod
    def _where(exc: BaseException) -> str:
        where = traceback.extract_tb(exc.__traceback__)[-1] if exc.__traceback__ else None
        return f"{type(exc).__name__}: {exc}" + (f" (at {where.filename}:{where.lineno})" if where else "")

    # -- building ---------------------------------------------------------------------

    def _build(self, name: str) -> Hosted:
        hosted = self.hosted[name] = Hosted(name)
        found = self.available.get(name)
        if found is None:
            self._fail(hosted, f"no such {self.what} (there are: {', '.join(sorted(self.available)) or 'none'})")
            return hosted
        if found.plugin is None:
            self._fail(hosted, found.problem or "cannot be used")
            return hosted
        confined = self.what == "service" and not found.own    # a third party's image service
        board = ConfinedBoard(self.board, name) if confined else self.board
        try:
            if issubclass(found.plugin, StreamService):
                params = found.plugin.Params(**self.params.get(name, {}))
                hosted.plugin = found.plugin.from_params(board, params, **self.streams)
            else:
                hosted.plugin = found.plugin(board)
        except Exception as exc:
            self._fail(hosted, f"could not be built: {type(exc).__name__}: {exc}")
        return hosted

    def start(self) -> dict[str, Hosted]:
        """Build each plug-in and start them all; those that cannot be are reported and marked failed."""
        self._started = True
        threads = budget.size_native_pools(1)
        for name in self.names:
            self._build(name)
        services = [h for h in self.hosted.values() if isinstance(h.plugin, StreamService)]
        for hosted in services:
            service = hosted.plugin
            service.executor, service.pictures, service._host = self.executor, self.pictures, self
            service.failed = lambda exc, hosted=hosted: self._fail(hosted, self._where(exc))
        self.intake = Intake(self.board, [h.plugin for h in services])
        self.intake.start()
        for hosted in services:
            service = hosted.plugin
            if service.shared:
                service.share = Share(self.board, service.role, service.name,
                                      lambda members, service=service: self._members_changed(service, members))
                service.share.start()
        self.executor.start()
        for hosted in services:
            self._set_up(hosted)
        for hosted in [h for h in self.hosted.values() if h.plugin is not None and h not in services]:
            hosted.thread = threading.Thread(target=self._host_thread, args=(hosted,), name=f"{self.what}-{hosted.name}",
                                             daemon=True)
            hosted.thread.start()
        log.info("%s host: %s on %d worker(s), native pools %s", self.what,
                 ", ".join(f"{h.name} ({h.state})" for h in self.hosted.values()), self.executor.workers, threads)
        return self.hosted

    def _set_up(self, hosted: Hosted) -> None:
        service = hosted.plugin
        try:
            service.setup()
            if service.needs_mission_frame:
                service.mission.start(follow_telemetry=not service.reads_telemetry)
            service.board.declare_presence(service.role, service.name)
            log.info("%s %s started (reads %s)", self.what, hosted.name, ", ".join(service.reads))
        except Exception as exc:
            self._fail(hosted, self._where(exc))

    def _host_thread(self, hosted: Hosted) -> None:
        """A plug-in that is not a StreamService: its own run, isolated."""
        try:
            hosted.plugin.run()
        except Exception as exc:                       # isolated: one plug-in's error is not the host's
            self._fail(hosted, self._where(exc))
        else:
            if hosted.state == "running":
                hosted.state = "stopped"
        finally:
            hosted.done.set()

    def _members_changed(self, service: StreamService, members: frozenset[str]) -> None:
        for uav in [uav for uav in list(service.served) if not service.share.owns(uav)]:
            service.hand_over(uav)
            log.info("%s: %s handed over (%d instances)", service.name, uav, len(members))
        if self.intake is not None:
            self.intake.shares_changed()

    # -- running -------------------------------------------------------------------------

    def run(self) -> None:
        if not self._started:
            self.start()
        if self.presence is not None:
            self.board.declare_presence(*self.presence)
        self._stop.wait()
        self.shut_down()

    def shut_down(self) -> None:
        """Stop the input, let go of the work in hand within STOP_S, end each plug-in, wait for their records."""
        services = [h for h in self.hosted.values() if isinstance(h.plugin, StreamService)]
        for hosted in services:
            hosted.plugin._stop.set()
            if hosted.plugin.share is not None:
                hosted.plugin.share.stop()
        if self.intake is not None:
            self.intake.close()
        if not self.executor.stop(STOP_S):
            log.warning("%s host: work still in hand %.0f s after the stop", self.what, STOP_S)
        for hosted in self.hosted.values():
            if hosted.plugin is not None and hosted.thread is not None and not hosted.done.is_set():
                hosted.plugin.stop()
        for hosted in services:
            service = hosted.plugin
            try:
                service.teardown()
                service.finish_records()
            except Exception as exc:
                self._fail(hosted, self._where(exc))
            if hosted.state == "running":
                hosted.state = "stopped"
            hosted.done.set()
            log.info("%s: %s, skipped: %s", service.name, service.summary(), dict(service.skipped))
        for hosted in self.hosted.values():
            if hosted.thread is not None:
                hosted.thread.join(10)
                if hosted.thread.is_alive():
                    log.error("%s %s did not stop within 10 s", self.what, hosted.name)
        log.info("%s host: %s; work %s", self.what, ", ".join(f"{h.name} {h.state}" for h in self.hosted.values()),
                 dict(self.executor.counts))

    def stop(self) -> None:
        self._stop.set()
