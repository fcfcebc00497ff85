"""The service layer, API version 1: what every image service and ground consumer declares, and what the layer
does for it. One execution model for all of them: a process's services are run by a
:class:`~service_layer.host.Host` (one subscription per key expression, one decode per frame, one pool of
workers picking work fairly across the streams with a deadline, :mod:`service_layer.executor`).

A service is a :class:`StreamService` subclass with

- ``name`` (a key segment), ``role`` (its presence role: ``aiip`` for image services, ``ground`` or
  ``consumer`` for the ground segment's), ``reads`` and ``writes``: key expressions under
  ``comets/<mission>/``, where ``{uav}`` and ``{camera}`` stand for the streams it was asked to serve
  (``uav/{uav}/camera/{camera}/frame``). ``reads`` is what it subscribes to: nothing else arrives;
- ``schemas``: for a plug-in, the :class:`~bbcs.extensions.ExtensionMessage` classes it publishes under
  ``ext/<name>/...`` (offer them under ``comets.schemas`` too, so that stores and tools decode them);
- ``Params``: its declared parameters (a pydantic model; ``comets services params NAME`` lists them,
  ``comets services run NAME --set NAME.FIELD=VALUE`` sets them, :meth:`from_params` builds the service);
- what its work is, one of:

  - :meth:`process_frame` (a frame-driven service, the stabiliser): the newest frame of each stream, in
    order, one at a time per stream (a frame that arrives while another waits replaces it, counted);
  - ``pairs``: ``"motion"``, ``"georef"`` or a tuple of them, the results of the same (uav, camera, seq)
    each frame waits for (:class:`~service_layer.pairing.FramePairing`); :meth:`process` then gets every
    (result, frame) of a stream in order (the results a tuple when several; at most ``backlog`` waiting,
    the oldest dropped and counted);
  - ``ordered`` (a consumer, :class:`ground_segment.consumer.Consumer`): every message of ``reads`` to
    :meth:`handle`, in arrival order, none dropped (the readers wait for room);

- hooks it may override: :meth:`on_frame` (a frame as it arrives, before any work), :meth:`on_message`
  (everything else it reads, as it arrives), :meth:`on_telemetry`, :meth:`release`, :meth:`setup`,
  :meth:`teardown`. The ``on_`` hooks run on the subscription's thread: they keep or hand over, quickly.

Frame-driven and paired work has a **deadline**: a frame may wait ``deadline_s`` (default
:data:`DEADLINE_S`, half a second, the same for every stream so that under overload each loses the same
share; ``COMETS_DEADLINE_S`` sets it for a process) from its exposure (a frame whose stamp is already
older than that when it arrives, a replay's, from its arrival), and a paired frame that long from the
moment its results came (the earlier stages' work is not thrown away because they were slow); work is
taken by the age of its frame. Work
whose deadline has passed when its turn comes is dropped before it starts, and counted (``skipped``).

Instances share the UAVs (:mod:`service_layer.sharing`): any number of instances of a service whose
``reads`` name ``{uav}`` (started with ``uav="*"``), on any hosts, divide the UAVs present among
themselves, and each takes only its own UAVs' frames and per-frame results. The UAVs' telemetry, camera
info and commands reach every instance, so that one taking a UAV over starts with them; when it gives one
up, the layer drops what it kept of it (its pairings, its work waiting, its :attr:`streams` state) and
:meth:`release` is called for the rest.

The base keeps the latest ``CameraInfo`` of each stream and ``Telemetry`` of each UAV it reads, per-stream
state in :attr:`streams`, the mission frame (:class:`~service_layer.mission_frame.MissionFrame`, when
``needs_mission_frame``), decodes a frame once (:meth:`picture`), counts skipped input by reason
(``skipped``, reported at the end and, for corrupt frames, under ``errors/<component>``), declares its
presence, runs until :meth:`stop`.
"""

from __future__ import annotations

import logging
import os
import threading
import time
from collections import Counter
from collections.abc import Callable
from typing import ClassVar

from pydantic import BaseModel, ConfigDict

from bbcs import keys, messages as m
from bbcs.board import Entry
from bbcs.durable import Outbox
from service_layer.errors import FrameRefused
from service_layer.executor import Executor, Work
from service_layer.mission_frame import MissionFrame
from service_layer.pairing import FramePairing, refuse_frame
from service_layer.pictures import Picture, Pictures
from service_layer.sharing import Share

log = logging.getLogger(__name__)
API_VERSION = 1
DEADLINE_ENV = "COMETS_DEADLINE_S"
DEADLINE_S = 0.5
"""How long after a frame's exposure its work may still start, by default."""


class NoParams(BaseModel):
    """A service that declares no parameters."""

    model_config = ConfigDict(extra="forbid")


class StreamStates(dict):
    """Per-stream state of a service, by (uav, camera): made on first use by ``make(uav, camera)``, dropped by
    the layer when another instance takes the UAV over (an entry's ``close()`` is called if it has one)."""

    def __init__(self, make: Callable[[str, str], object] | None = None) -> None:
        super().__init__()
        self.make = make
        self._lock = threading.Lock()

    def of(self, uav: str, camera: str):
        with self._lock:
            state = self.get((uav, camera))
            if state is None:
                state = self[(uav, camera)] = self.make(uav, camera)
            return state

    def release(self, uav: str) -> None:
        with self._lock:
            gone = [self.pop(stream) for stream in [s for s in self if s[0] == uav]]
        for state in gone:
            if hasattr(state, "close"):
                state.close()


class StreamService:
    """Base of a service on the blackboard's streams; see the module's docstring."""

    api_version: ClassVar[int] = API_VERSION
    name: ClassVar[str] = ""
    role: ClassVar[str] = "aiip"
    reads: ClassVar[tuple[str, ...]] = ()
    writes: ClassVar[tuple[str, ...]] = ()
    pairs: ClassVar[str | tuple[str, ...] | None] = None
    optional: ClassVar[tuple[str, ...]] = ()
    """Of ``pairs``, those a frame waits for only until its stream's next frame has the others."""
    ordered: ClassVar[bool] = False
    backlog: ClassVar[int] = 64
    deadline_s: ClassVar[float | None] = None
    """How long after a frame's exposure its work may still start (None: :data:`DEADLINE_S`)."""
    needs_mission_frame: ClassVar[bool] = False
    schemas: ClassVar[tuple[type, ...]] = ()
    """The :class:`~bbcs.extensions.ExtensionMessage` schemas it publishes under ``ext/<name>/``."""
    Params: ClassVar[type[BaseModel]] = NoParams

    def __init__(self, board, *, uav: str = "*", camera: str = "*") -> None:
        self.board = board
        self.uav, self.camera = uav, camera
        self.skipped: Counter[str] = Counter()
        self.camera_info: dict[tuple[str, str], m.CameraInfo] = {}
        self.telemetry: dict[str, m.Telemetry] = {}
        self.streams = StreamStates()
        """Per-stream state (set ``self.streams.make``), released by the layer with its UAV."""
        self.processed = 0
        self.mission = MissionFrame(board, self.on_mission_frame) if board is not None else None
        kinds = (self.pairs,) if isinstance(self.pairs, str) else tuple(self.pairs or ())
        self.pairing = (FramePairing(self.skipped, kinds, on_pair=self._paired, optional=self.optional,
                                     admit=board and board.admit_stream) if kinds else None)
        self.share: Share | None = None
        self.served: set[str] = set()
        """The UAVs whose frames this instance takes now, when its instances share them."""
        self.executor: Executor | None = None
        """Where its work runs (the host's, attached before :meth:`setup`)."""
        self.pictures = Pictures()
        """Its frames decoded (the host's, shared by the services of the process)."""
        self.failed: Callable[[BaseException], None] | None = None
        """Told when an ordered service's work raises (the host marks it failed)."""
        self._deadline_ns = int(float(os.environ[DEADLINE_ENV]) * 1e9) if os.environ.get(DEADLINE_ENV) else None
        self._stop = threading.Event()
        self._outbox: Outbox | None = None

    @classmethod
    def from_params(cls, board, params: BaseModel, **streams: str) -> StreamService:
        """The service built from its declared parameters (the default: each field a keyword of the
        constructor) and, when given, the streams it serves (``uav``, ``camera``)."""
        return cls(board, **streams, **params.model_dump())

    # -- what it reads ----------------------------------------------------------

    def selector(self, read: str, uav: str | None = None) -> str:
        """The key expression of one of ``reads`` for this instance's streams (or for ``uav``'s)."""
        root = keys.mission_root(self.board.mission)[:-2]
        return keys.validate_selector(root + read.format(uav=uav or self.uav, camera=self.camera))

    def selectors(self) -> list[str]:
        """The key expressions of ``reads`` for this instance's streams."""
        return [self.selector(read) for read in self.reads]

    @property
    def shared(self) -> bool:
        """Whether its instances share the UAVs (its reads are per UAV, and it was not given one)."""
        return self.uav == "*" and any("{uav}" in read for read in self.reads)

    @staticmethod
    def per_frame(read: str) -> bool:
        """Whether a read carries a UAV's frames or per-frame results (taken by the UAV's instance only)."""
        return "{uav}" in read and (read.endswith("/frame") or read.startswith(("aiip/", "ext/")))

    @property
    def reads_telemetry(self) -> bool:
        """Whether it reads the UAVs' telemetry itself (then the mission frame needs no subscription of its own)."""
        return any(read.startswith("uav/") and read.endswith("/telemetry") for read in self.reads)

    @property
    def frame_driven(self) -> bool:
        return type(self).process_frame is not StreamService.process_frame

    def keep(self, message) -> bool:
        """Keep a CameraInfo or Telemetry as its stream's latest (and hand the telemetry on to
        :meth:`on_telemetry`); whether it was one."""
        if isinstance(message, m.CameraInfo):
            self.camera_info[(message.uav, message.camera)] = message
            return True
        if isinstance(message, m.Telemetry):
            self.telemetry[message.uav] = message
            if self.needs_mission_frame and self.mission.frame is None:
                self.mission.offer(message)
            self.on_telemetry(message)
            return True
        return False

    def route(self, entry: Entry) -> None:
        """One message of ``reads``, as it arrives (the host calls it on the subscription's thread)."""
        message = entry.message
        if self.ordered:
            self.keep(message)
            self._submit(("_", "_"), Work(lambda: self._handle(entry), droppable=False), "ordered", self.backlog)
            return
        if self.keep(message):
            return
        if isinstance(message, m.Frame):
            self._frame(message)
        elif self.pairing is not None and self.pairing.kind_of(message) is not None \
                and self.wants(message.uav, message.camera, None):
            self.pairing.result(message)
        else:
            self.on_message(entry.key, message)

    def _frame(self, frame: m.Frame) -> None:
        stream = (frame.uav, frame.camera)
        if self.share is not None and frame.uav not in self.served:
            self.served.add(frame.uav)
            log.info("%s: serving %s", self.name, frame.uav)
        if self.pairing is not None:
            if self.wants(frame.uav, frame.camera, frame):
                self.pairing.frame(frame)
        elif self.frame_driven:
            if not self.board.admit_stream(frame.uav, frame.camera):
                self.skipped["refused: too many camera streams for its UAV"] += 1
            elif self.wants(frame.uav, frame.camera, frame):
                self._submit(stream, Work(lambda: self._run(self.process_frame, frame), self.deadline(frame),
                                          since_ns=self.since(frame)))
        else:
            self.on_frame(frame)

    def allowance_ns(self, frame: m.Frame | None = None) -> int:
        """How long after its exposure a frame's work may start: ``deadline_s``, else :data:`DEADLINE_S`, the
        same for every stream of the process (so that under overload every stream loses the same share:
        two of a slow camera's intervals would keep its frames longer than a fast one's, which would then
        lose more)."""
        if self._deadline_ns is not None:
            return self._deadline_ns
        return int((self.deadline_s if self.deadline_s is not None else DEADLINE_S) * 1e9)

    def since(self, frame: m.Frame, arrival_ns: int | None = None) -> int:
        """Where a frame's age counts from (UTC ns): its exposure, or, for a frame whose stamp is older than its
        allowance on arrival (a replay's, a skewed clock's), half an allowance before its arrival."""
        arrival = time.time_ns() if arrival_ns is None else arrival_ns
        return max(frame.stamp_ns, arrival - self.allowance_ns(frame) // 2)

    def deadline(self, frame: m.Frame, arrival_ns: int | None = None) -> int:
        """When the work of a frame is too late to start (UTC ns): its age's origin (:meth:`since`: its
        exposure) plus the allowance."""
        return self.since(frame, arrival_ns) + self.allowance_ns(frame)

    def _paired(self, results, frame: m.Frame | None) -> None:
        """A frame with its results, to be processed: taken in its turn by its frame's age, and dropped when it
        has waited here longer than the allowance (its results came: an earlier stage's work is not thrown
        away because that stage was slow)."""
        first = next(r for r in results if r is not None) if isinstance(results, tuple) else results
        allowance = self.allowance_ns()
        since = self.since(frame) if frame is not None else first.stamp_ns
        self._submit((first.uav, first.camera), Work(lambda: self._run(self.process, results, frame),
                                                     time.time_ns() + allowance, since_ns=since), "fifo", self.backlog)

    def _submit(self, stream: tuple[str, str], work: Work, mode: str = "latest", capacity: int = 1) -> None:
        if self.executor is None:                       # offline (tests, evaluation): at once
            work.run()
            return
        work.on_drop = self._dropped
        self.executor.submit((self.name, *stream), work, mode=mode, capacity=capacity)

    def _dropped(self, reason: str) -> None:
        self.skipped[{"stale": "dropped: too late to start (its deadline passed)",
                      "superseded": "dropped: a newer frame of its stream came first",
                      "overflow": "dropped: frames arrive faster than they are processed",
                      "released": "dropped: another instance serves its UAV now",
                      "stopped": "dropped: the service stopped"}.get(reason, reason)] += 1

    def _run(self, work: Callable, *args) -> None:
        """One piece of work; an exception on one frame is logged and counted, never fatal."""
        try:
            work(*args)
        except Exception:
            log.exception("%s: %s failed", self.name, work.__name__)
            self.skipped["internal error (see the log)"] += 1

    def _handle(self, entry: Entry) -> None:
        """One message of an ordered service; an exception is the service's failure (the host is told)."""
        if self.stopping:
            return
        try:
            self.handle(entry.key, entry.message)
        except Exception as exc:
            if self.failed is None:
                raise
            self.failed(exc)

    # -- hooks ------------------------------------------------------------------

    def setup(self) -> None:
        """Called once after the subscriptions are declared, before the mission frame is looked up and the
        presence declared (read what is stored, warm up)."""

    def wants(self, uav: str, camera: str, frame: m.Frame | None) -> bool:
        """Whether a stream's frame (``frame``) or result (``frame`` None) is taken (default: all)."""
        return True

    def process_frame(self, frame: m.Frame) -> object:
        """The newest frame of a stream, for a frame-driven service (override to be one)."""

    def process(self, result, frame: m.Frame | None) -> object:
        """One (result, frame) of a paired service (``result`` a tuple when it pairs several; ``frame`` None:
        it never came)."""
        raise NotImplementedError(f"{type(self).__name__} pairs frames with {self.pairs} but does not process them")

    def handle(self, key: str, message) -> None:
        """One message of an ordered service (a consumer), with its full key."""
        raise NotImplementedError(f"{type(self).__name__} reads {self.reads} but does not handle them")

    def on_frame(self, frame: m.Frame) -> None:
        """A frame, as it arrives, for a service that neither pairs frames nor is frame-driven."""

    def on_telemetry(self, telemetry: m.Telemetry) -> None:
        """A telemetry sample (already kept as the UAV's latest in ``telemetry``)."""

    def on_message(self, key: str, message) -> None:
        """Anything else it reads, with its full key."""

    def release(self, uav: str) -> None:
        """Another instance serves ``uav`` now: drop what else was kept of it (called on Zenoh's thread: quick)."""

    def on_mission_frame(self, frame) -> None:
        """The mission frame is known (``self.mission.frame``), or changed."""

    def teardown(self) -> None:
        """Called once after the last input."""

    def summary(self) -> str:
        """One line of what it did, for the log at the end."""
        return f"{self.processed} processed"

    # -- helpers ----------------------------------------------------------------

    def picture(self, frame: m.Frame, *, grey_only: bool = False) -> Picture | None:
        """The frame decoded (once in this process; ``grey_only``: its grey levels are all that is needed); None
        when it cannot be (counted and reported)."""
        try:
            return self.pictures.of(frame, grey_only=grey_only)
        except FrameRefused as exc:
            refuse_frame(self.board, self.skipped, frame, str(exc))
            return None

    def put_record(self, key: str, message) -> None:
        """Write a record that must not be lost (an alarm, a front): sent at once, then confirmed on a store's
        disk in the background, re-sent until it is (:class:`bbcs.durable.Outbox`)."""
        if self._outbox is None:
            self._outbox = Outbox(self.board)
        self._outbox.put(key, message)

    def finish_records(self, timeout: float = 5.0) -> bool:
        """Wait up to ``timeout`` s for the records put to be on disk (at the end of ``run``); whether they are."""
        return self._outbox is None or self._outbox.close(timeout)

    @property
    def origin(self):
        """The mission frame (a :class:`~geometry.geodesy.LocalFrame`; None until it is known, or offline)."""
        return self.mission.frame if self.mission is not None else None

    @property
    def stopping(self) -> bool:
        return self._stop.is_set()

    # -- lifecycle --------------------------------------------------------------

    def hand_over(self, uav: str) -> None:
        """``uav`` is another instance's now: what the layer kept of it goes, then :meth:`release`."""
        self.served.discard(uav)
        if self.pairing is not None:
            self.pairing.release(uav)
        if self.executor is not None:
            self.executor.drop(lambda key: key[0] == self.name and key[1] == uav)
        self.streams.release(uav)
        self.release(uav)

    def run(self) -> None:
        """Run this service alone in a host of its own until :meth:`stop`."""
        from service_layer.host import Host

        Host.alone(self).run()

    def stop(self) -> None:
        self._stop.set()
        host = getattr(self, "_host", None)
        if host is not None:
            host.stop()

