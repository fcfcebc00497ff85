"""The Event Monitoring Service's estimate of the fire: every UAV's fire observations fused on a
ground raster (:class:`.fire_map.FireMap`) into the front, the burnt area, the rate of spread and the
fire base width, and the flames' height and length from the frames that could size them.

Pure: observations in, a :class:`~bbcs.messages.FireFront` out (the mission's origin turns metres
into WGS84).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import cv2
import numpy as np
import pymap3d

from bbcs import messages as m
from bbcs.geodesy import LocalFrame
from ground_segment.core.fire_map import FireMap, GroundGrid


@dataclass(frozen=True)
class MonitorParams:
    period_s: float = 20.0           # a front every period (of the observations' exposure times)
    active_s: float = 10.0           # the front is the ground reached within this, next to ground seen clear
    ros_window_s: float = 40.0       # the rate of spread is the front's advance over this long
    visual_quorum: int = 2           # fire to the eye alone needs this many UAVs agreeing ...
    veto_s: float = 30.0             # ... and no infrared camera seeing it cold this soon after (0: no veto)


class EventMonitor:
    """The fire as seen so far, on ``grid``; times are seconds after ``t0_ns``."""

    def __init__(self, grid: GroundGrid, params: MonitorParams = MonitorParams()) -> None:
        self.grid = grid
        self.params = params
        self.map = FireMap(grid, params.active_s, veto_s=params.veto_s, visual_quorum=params.visual_quorum)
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
        if observation.H_ground_from_image is None or observation.mask_png is None:
            raise ValueError("a fire observation needs its mask and geo-reference to be placed")

    def add(self, observation: m.FireObservation) -> int:
        """Put one observation on the map (its mask and geo-reference); how many cells it showed on fire."""
        self.check(observation)
        labels = cv2.imdecode(np.frombuffer(observation.mask_png, np.uint8), cv2.IMREAD_UNCHANGED)
        if labels is None or labels.ndim != 2:
            raise ValueError("the fire mask is not a one-channel PNG")
        t_s = self.seconds(observation.stamp_ns)
        if observation.flame_height_m is not None and observation.flame_length_m is not None:
            self.flames.append((t_s, observation.flame_height_m.value, observation.flame_length_m.value))
        source = observation.uav      # a UAV's cameras share its viewpoint, and so their errors: one vote
        cells = self.map.add(labels == m.MASK_GROUND_FIRE, observation.H_ground_from_image, t_s, source,
                             flaming=observation.channel == m.Channel.VISUAL,
                             infrared=observation.channel == m.Channel.IR)
        if len(observation.base_enu_m):
            cells += self.map.add_points(np.asarray(observation.base_enu_m)[:, :2], t_s, source)
        if cells:
            self.uavs[observation.uav] = t_s
        return cells

    def front(self, stamp_ns: int, origin: LocalFrame) -> m.FireFront | None:
        """The fused front at ``stamp_ns`` (None while no front is seen)."""
        t_s = self.seconds(stamp_ns)
        lines = self.map.front_lines(t_s)
        if not lines:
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
        return m.FireFront(
            stamp_ns=stamp_ns,
            front_lonlat_deg=[lonlat(line, origin) for line in lines],
            burnt_lonlat_deg=lonlat(self.map.burnt_polygon(t_s), origin),
            rate_of_spread_mps=ros, flame_height_m=height, flame_length_m=length,
            base_width_m=None if width is None else m.Estimate(value=width, sigma=r),
            uavs=sorted(u for u, seen in self.uavs.items() if seen >= t_s - period))


def lonlat(points_enu_m: np.ndarray, origin: LocalFrame) -> np.ndarray:
    """(N, 2) (lon, lat) degrees of ground points (N, 2) east, north at the origin's height."""
    if len(points_enu_m) == 0:
        return np.zeros((0, 2))
    lat, lon, _ = pymap3d.enu2geodetic(points_enu_m[:, 0], points_enu_m[:, 1], np.zeros(len(points_enu_m)),
                                       origin.lat_deg, origin.lon_deg, origin.alt_m)
    return np.column_stack([lon, lat])
