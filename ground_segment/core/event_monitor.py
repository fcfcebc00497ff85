"""The Event Monitoring Service's estimate of the fire: every UAV's fire observations fused on a
ground raster (:class:`.fire_map.FireMap`) into the front, the burnt area, the rate of spread and the
fire base width, and the flames' height and length from the frames that could size them.

DACLE's verdicts come in too: the ground of an alarm it rejected or has not confirmed yet is held out of
the fire (:meth:`EventMonitor.rule`) until DACLE confirms it or an infrared camera sees it fire-hot, and
the front lists it, with every other fire-like region the evidence does not carry, as withheld, with
the reason.

Pure: observations and alarms in, a :class:`~bbcs.messages.FireFront` out (the mission's origin turns
metres into WGS84 and back).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import cv2
import numpy as np

from bbcs import messages as m
from geometry.geodesy import LocalFrame
from ground_segment.core.fire_map import FireMap, GroundGrid


@dataclass(frozen=True)
class MonitorParams:
    period_s: float = 20.0           # a front every period (of the observations' exposure times)
    active_s: float = 10.0           # the front is the ground reached within this, next to ground seen clear
    ros_window_s: float = 40.0       # the rate of spread is the front's advance over this long
    visual_quorum: int = 2           # fire to the eye alone needs this many UAVs agreeing ...
    veto_s: float = 30.0             # ... and no infrared camera seeing it cold this soon after (0: no veto)
    grow_from_evidence: bool = True  # fewer eyes suffice where the claim touches fire the evidence carries


def _outlined(observation: m.FireObservation) -> bool:
    """Whether an observation carries its view and fire outlined on the ground (the fire service's ``outlines``)."""
    return observation.view_enu_m is not None and observation.fire_outlines_enu_m is not None


class EventMonitor:
    """The fire as seen so far, on ``grid``; times are seconds after ``t0_ns``."""

    def __init__(self, grid: GroundGrid, params: MonitorParams = MonitorParams()) -> None:
        self.grid = grid
        self.params = params
        self.map = FireMap(grid, params.active_s, veto_s=params.veto_s, visual_quorum=params.visual_quorum,
                           grow_from_evidence=params.grow_from_evidence)
        self.t0_ns: int | None = None
        self.flames: deque[tuple[float, float, float]] = deque()    # (t_s, height_m, length_m) per frame
        self.uavs: dict[str, float] = {}                             # uav: last t_s it saw fire

    def seconds(self, stamp_ns: int) -> float:
        if self.t0_ns is None:
            self.t0_ns = stamp_ns
        return (stamp_ns - self.t0_ns) / 1e9

    @staticmethod
    def check(observation: m.FireObservation) -> None:
        """Raise ValueError when the observation cannot be placed on the map."""
        if observation.H_ground_from_image is None or (observation.mask_png is None and not _outlined(observation)):
            raise ValueError("a fire observation needs its geo-reference, and its mask or its outlines on the "
                             "ground, to be placed")

    def add(self, observation: m.FireObservation) -> int:
        """Put one observation on the map: its view and fire outlines on the ground when it carries them
        (nothing decoded), else its mask warped by its geo-reference; how many cells it showed on fire."""
        self.check(observation)
        t_s = self.seconds(observation.stamp_ns)
        source = observation.uav      # a UAV's cameras share its viewpoint, and so their errors: one vote
        kind = {"flaming": observation.channel == m.Channel.VISUAL, "infrared": observation.channel == m.Channel.IR}
        if _outlined(observation):
            cells = self.map.add_outlines(observation.view_enu_m, observation.fire_outlines_enu_m,
                                          observation.H_ground_from_image, t_s, source, **kind)
        else:
            labels = cv2.imdecode(np.frombuffer(observation.mask_png, np.uint8), cv2.IMREAD_UNCHANGED)
            if labels is None or labels.ndim != 2:
                raise ValueError("the fire mask is not a one-channel PNG")
            cells = self.map.add(labels == m.MASK_GROUND_FIRE, observation.H_ground_from_image, t_s, source, **kind)
        if observation.flame_height_m is not None and observation.flame_length_m is not None:
            self.flames.append((t_s, observation.flame_height_m.value, observation.flame_length_m.value))
        if len(observation.base_enu_m):
            cells += self.map.add_points(np.asarray(observation.base_enu_m)[:, :2], t_s, source)
        if cells:
            self.uavs[observation.uav] = t_s
        return cells

    def rule(self, alarm: m.Alarm, origin: LocalFrame) -> None:
        """Take DACLE's latest verdict on an alarm: rejected, or still to be confirmed (detected,
        confirming), its ground is held out of the fire (its outline, or its place and reach when it has
        none); confirmed, it is let in."""
        if alarm.state is m.AlarmState.CONFIRMED:
            self.map.rule_in(alarm.alarm_id)
            return
        if len(alarm.outline_lonlat_deg) >= 3:
            outline = origin.ground_enu_m(alarm.outline_lonlat_deg)
        else:
            angles = np.linspace(0.0, 2 * np.pi, 16, endpoint=False)
            reach_m = max(alarm.radius_m, self.grid.resolution_m)
            outline = np.asarray(alarm.position_enu_m[:2]) + reach_m * np.column_stack([np.cos(angles), np.sin(angles)])
        self.map.rule_out(alarm.alarm_id, outline, self.seconds(alarm.stamp_ns), alarm.reason,
                          pending=alarm.state is not m.AlarmState.REJECTED)

    def front(self, stamp_ns: int, origin: LocalFrame) -> m.FireFront | None:
        """The fused front at ``stamp_ns`` (None while neither a front nor a withheld region is seen)."""
        t_s = self.seconds(stamp_ns)
        lines = self.map.front_lines(t_s)
        withheld = self.map.withheld(t_s)
        if not lines and not withheld:
            return None
        period = self.params.period_s
        r = self.grid.resolution_m
        window = self.params.ros_window_s
        ros = m.Estimate.median_of(self.map.rate_of_spread(t_s, window, lines), floor=r / window)
        while self.flames and self.flames[0][0] < t_s - period:
            self.flames.popleft()
        recent = np.array([f for f in self.flames if f[0] <= t_s]).reshape(-1, 3)
        height, length = m.Estimate.median_of(recent[:, 1]), m.Estimate.median_of(recent[:, 2])
        width = self.map.base_width(t_s, lines=lines)
        burnt = self.map.burnt_rings(t_s)
        return m.FireFront(
            stamp_ns=stamp_ns,
            front_lonlat_deg=[origin.ground_lonlat_deg(line) for line in lines],
            burnt_lonlat_deg=origin.ground_lonlat_deg(burnt[0] if burnt else np.zeros((0, 2))),
            other_burnt_lonlat_deg=[origin.ground_lonlat_deg(ring) for ring in burnt[1:]],
            rate_of_spread_mps=ros, flame_height_m=height, flame_length_m=length,
            base_width_m=None if width is None else m.Estimate(value=width, sigma=r),
            uavs=sorted(u for u, seen in self.uavs.items() if seen >= t_s - period),
            withheld=[m.WithheldRegion(status=m.WithheldStatus(region.status), reason=region.reason[:512],
                                       outline_lonlat_deg=origin.ground_lonlat_deg(region.ring_enu_m),
                                       area_m2=region.area_m2, alarm_id=region.alarm_id) for region in withheld])
