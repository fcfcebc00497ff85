"""The mission frame as every service learns it: ``mission/origin`` on the blackboard.

The world (or a station) publishes the origin once and the store keeps it; a service reads the stored
one when it starts and follows any later one. A mission with nobody to publish it (a replay, real
drones with no station yet) still gets its frame: until an origin arrives, the first telemetry sample
gives it (its ENU and WGS84 positions together), and that subscription is dropped once the frame is known.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable

from bbcs import keys, messages as m
from bbcs.delivery import Callback
from geometry.geodesy import LocalFrame, origin_from

log = logging.getLogger(__name__)


class MissionFrame:
    """The mission's :class:`~geometry.geodesy.LocalFrame` (``frame``, None until known) on ``board``;
    ``on_known(frame)`` is called when it is first known or changes."""

    def __init__(self, board, on_known: Callable[[LocalFrame], None] | None = None) -> None:
        self.board = board
        self.frame: LocalFrame | None = None
        self.source = ""
        self.on_known = on_known
        self._lock = threading.Lock()
        self._telemetry = None

    def start(self, *, follow_telemetry: bool = True, timeout_s: float = 2.0) -> MissionFrame:
        """Follow ``mission/origin`` (the stored one first), and the telemetry until an origin is known
        (``follow_telemetry`` False: the service reads the telemetry itself and :meth:`offer` s it)."""
        mission = self.board.mission
        self.board.subscribe(keys.origin(mission), m.MissionOrigin, Callback(lambda e: self._set_origin(e.message)))
        stored = self.board.latest(keys.origin(mission), m.MissionOrigin, timeout=timeout_s)
        if stored is not None:
            self._set_origin(stored.message)
        if self.frame is None and follow_telemetry:
            self._telemetry = self.board.subscribe(keys.telemetry(mission, "*"), m.Telemetry,
                                                   Callback(lambda e: self.offer(e.message)))
        return self

    def _set_origin(self, origin: m.MissionOrigin) -> None:
        self._know(LocalFrame(origin.lat_deg, origin.lon_deg, origin.alt_m), f"mission/origin ({origin.source})")

    def offer(self, sample: m.Telemetry) -> None:
        """A telemetry sample: the mission frame's origin while no ``mission/origin`` is known."""
        if self.frame is None:
            self._know(origin_from(sample), f"the telemetry of {sample.uav} (no mission/origin yet)")

    def _know(self, frame: LocalFrame, source: str) -> None:
        with self._lock:
            if frame == self.frame:
                return
            self.frame, self.source = frame, source
            subscription, self._telemetry = self._telemetry, None
        log.info("%s: the mission frame is %.7f, %.7f, %.1f m, from %s", getattr(self.board, "component", ""), frame.lat_deg,
                 frame.lon_deg, frame.alt_m, source)
        if subscription is not None:         # not from within its own callback: Zenoh undeclares elsewhere
            threading.Thread(target=subscription.close, name="telemetry-no-longer-needed", daemon=True).start()
        if self.on_known is not None:
            self.on_known(frame)
