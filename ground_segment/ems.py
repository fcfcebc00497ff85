"""The Event Monitoring Service (EMS): every UAV's fire observations fused into the fire front.

A ground-segment consumer: it reads ``aiip/*/*/fire`` (FireObservation, FIFO: none dropped), the
mission frame (:class:`~service_layer.mission_frame.MissionFrame`) and DACLE's alarms (``dacle/alarm/*``: the ground of
an alarm DACLE rejected or has not confirmed stays out of the fire until it confirms it, so that the
two agree), puts each observation on its ground raster (:class:`.core.event_monitor.EventMonitor`),
and every ``period_s`` of mission time (the observations' exposure stamps, so a replay at any speed
reports the same fronts) publishes ``ems/front``: the front lines and burnt polygons in WGS84, the
rate of spread, flame height and length and fire base width, each with its 1-σ, and the fire-like
regions it withheld, with why. An observation that cannot be placed is reported under
``errors/ems`` and counted; the service goes on.
"""

from __future__ import annotations

import logging
import threading

from bbcs import keys, messages as m
from bbcs.board import Blackboard
from pydantic import BaseModel, ConfigDict, Field

from ground_segment.consumer import Consumer, Extent
from service_layer.pace import Periods, Thinning
from ground_segment.core.event_monitor import EventMonitor, MonitorParams
from ground_segment.core.fire_map import GroundGrid

log = logging.getLogger(__name__)
DEFAULT_EXTENT_M = (-150.0, -150.0, 250.0, 250.0)
"""The ground the fire may cover by default (m, mission frame): 400 m square around the origin, 1600²
cells of 0.25 m, about 50 MB a UAV."""

MAX_PENDING_VERDICTS = 1024
"""Alarms kept between two observations (more are counted in ``verdicts_dropped``)."""


class Params(BaseModel):
    model_config = ConfigDict(extra="forbid")
    period_s: float = Field(20.0, ge=1.0, description="seconds of mission time between fronts")
    extent_m: Extent = Field(DEFAULT_EXTENT_M, description="the ground the fire may cover: east min, north min, "
                                                           "east max, north max (m, mission frame)")
    resolution_m: float = Field(0.25, ge=0.05, description="the cell size of the fire's ground raster, m")
    min_interval_s: float = Field(0.5, ge=0.0, description="seconds between a camera's observations put on the map")


class EmsConsumer(Consumer):
    """Fuses fire observations into ``ems/front`` every ``params.period_s`` seconds of mission time.

    Of each camera's observations, one every ``min_interval_s`` (of exposure time) goes on the map; those
    in between are counted in ``thinning.thinned``: the fire moves centimetres in that time, and every observation
    costs a warp of the camera's whole footprint."""

    name = "ems"
    role = "ground"
    reads = ("aiip/*/*/fire", "dacle/alarm/*")
    writes = ("ems/front",)
    needs_mission_frame = True

    Params = Params

    @classmethod
    def from_params(cls, board, params: Params, **streams: str) -> EmsConsumer:
        return cls(board, extent_m=params.extent_m, resolution_m=params.resolution_m,
                   params=MonitorParams(period_s=params.period_s), min_interval_s=params.min_interval_s)

    def __init__(self, board: Blackboard, *, extent_m: tuple[float, float, float, float] = DEFAULT_EXTENT_M,
                 resolution_m: float = 0.25, params: MonitorParams = MonitorParams(),
                 min_interval_s: float = 0.5) -> None:
        east_min, north_min, east_max, north_max = extent_m
        if not (east_max > east_min and north_max > north_min and resolution_m > 0):
            raise ValueError(f"the extent {extent_m} must run from its minimum to its maximum, and the "
                             f"resolution ({resolution_m} m) be positive")
        super().__init__(board)
        self.params = params
        self.monitor = EventMonitor(GroundGrid(east_min, north_min, east_max, north_max, resolution_m), params)
        self.periods = Periods(params.period_s)
        self.thinning = Thinning(min_interval_s)
        self.verdicts: dict[str, m.Alarm] = {}      # DACLE's latest alarms not yet taken onto the map
        self._verdicts_lock = threading.Lock()
        self.verdicts_dropped = 0
        self.rulings = 0                            # DACLE's verdicts taken onto the map
        self.observations = 0
        self.refused = 0
        self.published = 0

    def _take_alarm(self, alarm: m.Alarm) -> None:
        with self._verdicts_lock:
            older = self.verdicts.get(alarm.alarm_id)
            if older is None and len(self.verdicts) >= MAX_PENDING_VERDICTS:
                self.verdicts_dropped += 1
                return
            if older is None or older.stamp_ns <= alarm.stamp_ns:
                self.verdicts[alarm.alarm_id] = alarm

    def take_verdicts(self) -> None:
        """Put DACLE's verdicts that came since the last observation on the map (needs the origin)."""
        if self.origin is None:
            return
        with self._verdicts_lock:
            alarms, self.verdicts = list(self.verdicts.values()), {}
        for alarm in alarms:
            self.monitor.rule(alarm, self.origin)
        self.rulings += len(alarms)

    def handle(self, key: str, message: m.FireObservation | m.Alarm) -> None:
        """An alarm of DACLE's waits for the next observation; an observation is weighed (:meth:`observe`)."""
        if isinstance(message, m.Alarm):
            self._take_alarm(message)
        else:
            self.observe(key, message)

    def observe(self, key: str, observation: m.FireObservation) -> None:
        """Take DACLE's latest verdicts, report the fronts due before this observation (those of every
        period ended before it was exposed), then put it on the map."""
        self.take_verdicts()
        for end in self.periods.ended(observation.stamp_ns):
            self.report(end)
        stream = (observation.uav, observation.camera)
        try:
            self.monitor.check(observation)
            if not self.thinning.due(stream, observation.stamp_ns):
                return                             # the same view again, too soon to add anything
            self.monitor.add(observation)
        except ValueError as exc:
            self.refused += 1
            self.board.report_problem(key, "invalid_observation", f"{observation.uav}/{observation.camera} frame "
                                      f"{observation.seq}: {exc}")
            return
        self.thinning.took(stream, observation.stamp_ns)
        self.observations += 1

    def report(self, stamp_ns: int) -> m.FireFront | None:
        if self.origin is None:
            log.warning("ems: no mission frame yet (no mission/origin, no telemetry) for the front at %d", stamp_ns)
            return None
        front = self.monitor.front(stamp_ns, self.origin)
        if front is None:
            return None
        self.put_record(keys.front(self.board.mission), front)
        self.published += 1
        log.info("ems: front at %d from %s", stamp_ns, ", ".join(front.uavs))
        return front

    def setup(self) -> None:
        for entry in self.board.get(keys.alarm(self.board.mission, "*"), m.Alarm, timeout=2.0):   # those of before
            self._take_alarm(entry.message)

    def summary(self) -> str:
        return (f"{self.observations} observations, {self.thinning.thinned} thinned, {self.refused} refused, "
                f"{self.published} fronts, {self.rulings} DACLE verdicts taken ({self.verdicts_dropped} dropped)")
