"""The service layer, API version 1: what every image service and ground consumer does, in one place.

A service is a :class:`StreamService` subclass with

- ``name`` (a key segment), ``role`` (its presence role: ``aiip`` for image services), ``reads`` and
  ``writes``: key expressions under ``comets/<mission>/``, where ``{uav}`` and ``{camera}`` stand for
  the streams it was asked to serve (``uav/{uav}/camera/{camera}/frame``). ``reads`` is what it
  subscribes to: nothing else arrives;
- ``schemas``: for a plug-in, the :class:`~bbcs.extensions.ExtensionMessage` classes it publishes under
  ``ext/<name>/...`` (offer them under ``comets.schemas`` too, so that stores and tools decode them);
- ``pairs``: ``"motion"`` or ``"georef"`` when each frame must wait for that result of the same
  (uav, camera, seq) (:class:`~service_layer.pairing.FramePairing`); :meth:`process` then gets every
  (result, frame) on one worker thread, in order (at most ``backlog`` waiting, the oldest dropped and
  counted);
- hooks it overrides: :meth:`process`, :meth:`on_frame` (unpaired frames), :meth:`on_message`
  (everything else it reads), :meth:`on_telemetry`, :meth:`release`, :meth:`setup`, :meth:`teardown`. The ``on_`` hooks
  run on each subscription's receiving thread (camera info is kept before the frames it describes
  arrive): they keep, queue or hand over, and leave the work to :meth:`process` or threads of their own.

Instances share the UAVs (:mod:`service_layer.sharing`): any number of instances of a service whose
``reads`` name ``{uav}`` (started with ``uav="*"``), on any hosts, divide the UAVs present among
themselves, and each subscribes to its own UAVs' frames and per-frame results only (``.../frame``,
``aiip/...``, ``ext/...``): the others' never reach it. An instance alone takes every UAV's (a UAV that
declares no presence too). The UAVs' telemetry, camera info and commands (small) reach every instance,
so that one taking a UAV over starts with them; when it gives one up, :meth:`release` drops what it kept
of it.

The base keeps the latest ``CameraInfo`` of each stream and ``Telemetry`` of each UAV it reads, the
mission frame (:class:`~service_layer.mission_frame.MissionFrame`, when ``needs_mission_frame``), decodes
a frame once (:meth:`picture`), counts skipped input by reason (``skipped``, reported at the end and,
for corrupt frames, under ``errors/<component>``), declares its presence, runs until :meth:`stop`.
"""

from __future__ import annotations

import logging
import threading
from collections import Counter
from typing import ClassVar

from bbcs import keys, messages as m
from bbcs.board import Entry
from bbcs.delivery import Callback
from bbcs.durable import Outbox
from service_layer.mission_frame import MissionFrame
from service_layer.pairing import FramePairing, Result, process_each, refuse_frame
from service_layer.errors import FrameRefused
from service_layer.pictures import Picture, picture_of
from service_layer.sharing import Share

log = logging.getLogger(__name__)
API_VERSION = 1
PAIRED = {"motion": m.FrameMotion, "georef": m.GeoReference}


class StreamService:
    """Base of a service on the blackboard's streams; see the module's docstring."""

    api_version: ClassVar[int] = API_VERSION
    name: ClassVar[str] = ""
    role: ClassVar[str] = "aiip"
    reads: ClassVar[tuple[str, ...]] = ()
    writes: ClassVar[tuple[str, ...]] = ()
    pairs: ClassVar[str | None] = None
    backlog: ClassVar[int] = 64
    needs_mission_frame: ClassVar[bool] = False
    schemas: ClassVar[tuple[type, ...]] = ()
    """The :class:`~bbcs.extensions.ExtensionMessage` schemas it publishes under ``ext/<name>/``."""

    def __init__(self, board, *, uav: str = "*", camera: str = "*") -> None:
        self.board = board
        self.uav, self.camera = uav, camera
        self.skipped: Counter[str] = Counter()
        self.camera_info: dict[tuple[str, str], m.CameraInfo] = {}
        self.telemetry: dict[str, m.Telemetry] = {}
        self.processed = 0
        self.mission = MissionFrame(board, self.on_mission_frame) if board is not None else None
        self._paired = PAIRED[self.pairs] if self.pairs else None
        self.pairing = (FramePairing(self.skipped, queued=self.backlog, admit=board and board.admit_stream)
                        if self.pairs else None)
        self.share: Share | None = None
        self.served: set[str] = set()
        """The UAVs whose frames this instance takes now, when its instances share them."""
        self._stop = threading.Event()
        self._resubscribe = threading.Event()
        self._outbox: Outbox | None = None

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

    def _route(self, entry: Entry) -> None:
        message = entry.message
        if self.keep(message):
            return
        if isinstance(message, m.Frame):
            if self.share is not None and message.uav not in self.served:
                self.served.add(message.uav)
                log.info("%s: serving %s", self.name, message.uav)
            if self.pairing is None:
                self.on_frame(message)
            elif self.wants(message.uav, message.camera, message):
                self.pairing.frame(message)
        elif self._paired is not None and isinstance(message, self._paired):
            if self.wants(message.uav, message.camera, None):
                self.pairing.result(message)
                return
            self.on_message(entry.key, message)
        else:
            self.on_message(entry.key, message)

    # -- hooks ------------------------------------------------------------------

    def setup(self) -> None:
        """Called once after the subscriptions are declared, before the mission frame is looked up and the
        presence declared (read what is stored, warm up)."""

    def wants(self, uav: str, camera: str, frame: m.Frame | None) -> bool:
        """Whether a stream's frame (``frame``) or result (``frame`` None) goes to the pairing (default: all)."""
        return True

    def process(self, result: Result, frame: m.Frame | None) -> object:
        """One (result, frame) of a paired service (``frame`` None: it never came)."""
        raise NotImplementedError(f"{type(self).__name__} pairs frames with {self.pairs} but does not process them")

    def on_frame(self, frame: m.Frame) -> None:
        """A frame, for a service that does not pair them."""

    def on_telemetry(self, telemetry: m.Telemetry) -> None:
        """A telemetry sample (already kept as the UAV's latest in ``telemetry``)."""

    def on_message(self, key: str, message) -> None:
        """Anything else it reads, with its full key."""

    def release(self, uav: str) -> None:
        """Another instance serves ``uav`` now: drop what was kept of it (called on Zenoh's thread: quick)."""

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
            return picture_of(frame, grey_only=grey_only)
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

    def _members_changed(self, members: frozenset[str]) -> None:
        for uav in [uav for uav in list(self.served) if not self.share.owns(uav)]:
            self.served.discard(uav)
            if self.pairing is not None:
                self.pairing.release(uav)
            self.release(uav)
            log.info("%s: %s handed over (%d instances)", self.name, uav, len(members))
        self._resubscribe.set()

    def _subscribe(self, read: str, uav: str | None = None):
        # camera info (rare) is kept on Zenoh's own thread, before the frames it describes are handed over;
        # the rest is decoded on the subscription's thread, so that Zenoh never waits for the interpreter
        admit = self.share.owns_key if self.share is not None and self.per_frame(read) else None
        return self.board.subscribe(self.selector(read, uav), None,
                                    Callback(self._route, direct=read.endswith("/info")), admit=admit)

    def _follow_share(self) -> None:
        """Keep the per-frame subscriptions to what this instance serves: every UAV's while it is alone (a UAV
        that declares no presence too), else one per UAV present it serves, so that the others' frames never
        reach it (each would cost this process the interpreter's lock)."""
        subscribed: dict[str, list] = {}
        per_frame = [read for read in self.reads if self.per_frame(read)]
        while not self._stop.is_set():
            share = self.share
            wanted = {"*"} if share.members == {share.instance} else {uav for uav in share.uavs if share.owns(uav)}
            for uav in set(subscribed) - wanted:
                for subscription in subscribed.pop(uav):
                    self.board.disown(subscription)
            for uav in wanted - set(subscribed):
                subscribed[uav] = [self._subscribe(read, uav) for read in per_frame]
            self._resubscribe.wait()
            self._resubscribe.clear()

    def run(self) -> None:
        for read in self.reads:
            if self.shared and self.per_frame(read):
                continue                 # subscribed per UAV, as the instances share them (_follow_share)
            self._subscribe(read)
        if self.shared:                  # the others' UAVs are known before the first frame is taken
            self.share = Share(self.board, self.role, self.name, self._members_changed)
            self.share.start()
            threading.Thread(target=self._follow_share, name=f"{self.name}-share", daemon=True).start()
        self.setup()
        if self.needs_mission_frame:
            self.mission.start(follow_telemetry=not self.reads_telemetry)
        self.board.declare_presence(self.role, self.name)
        try:
            if self.pairing is not None:
                process_each(self.pairing.pairs, self.process, self.skipped, self.name)
            else:
                self._stop.wait()
        finally:
            self.teardown()
            self.finish_records()
        log.info("%s: %s, skipped: %s", self.name, self.summary(), dict(self.skipped))

    def stop(self) -> None:
        self._stop.set()
        self._resubscribe.set()
        if self.share is not None:
            self.share.stop()
        if self.pairing is not None:
            self.pairing.close()
