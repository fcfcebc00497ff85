"""An example third-party consumer of the COMETS-Z blackboard: infrared hot spots as alarms.

Every infrared fire region at least ``MIN_K`` hot becomes a ``detected`` alarm under
``dacle/alarm/hotspot-<east>_<north>`` (one per 10 m cell of the mission frame), put again each time it
is seen. It is a simpler alarm source than DACLE, to run instead of it: no second look, no fusion.

Two more entry points show what the station does with consumers that go wrong: ``crashy`` raises on
its third message, ``broken`` points at a module that does not exist.

Install it beside COMETS-Z (``pip install examples/hotspot-alarms``), then
``comets consumers list`` and ``comets station --consumer hotspot-alarms``.
"""

from __future__ import annotations

import numpy as np

from bbcs import keys, messages as m
from ground_segment.consumer import Consumer

MIN_K = 600.0
CELL_M = 10.0


class HotspotAlarms(Consumer):
    api_version = 1
    name = "hotspot-alarms"
    reads = ("aiip/*/*/fire",)
    writes = ("dacle/alarm/*",)
    needs_mission_frame = True                # self.mission.frame: the mission's ENU frame, once known

    def setup(self) -> None:
        self.first_seen: dict[str, int] = {}

    def handle(self, key: str, observation: m.FireObservation) -> None:
        origin = self.mission.frame
        if origin is None or observation.channel != m.Channel.IR:
            return
        for region in observation.regions:
            if region.peak_k is None or region.peak_k < MIN_K:
                continue
            east, north = (int(np.floor(v / CELL_M)) for v in region.enu_m[:2])
            alarm_id = f"hotspot-{east}_{north}"
            first = self.first_seen.setdefault(alarm_id, observation.stamp_ns)
            lat, lon, _ = origin.to_geodetic(region.enu_m)
            self.board.put(keys.alarm(self.board.mission, alarm_id), m.Alarm(
                stamp_ns=observation.stamp_ns, alarm_id=alarm_id, state=m.AlarmState.DETECTED,
                position_enu_m=region.enu_m, lat_deg=lat, lon_deg=lon, cov_m2=region.cov_m2,
                uavs=[observation.uav], frames=[f"{observation.uav}/{observation.camera}/{observation.seq}"],
                first_detected_ns=first, reason=f"hot spot of {region.peak_k:.0f} K (hotspot-alarms)"))


class Crashy(Consumer):
    api_version = 1
    name = "crashy"
    reads = ("aiip/*/*/fire",)

    def setup(self) -> None:
        self.seen = 0

    def handle(self, key: str, message) -> None:
        self.seen += 1
        if self.seen == 3:
            raise RuntimeError("crashy gives up on its third message")
