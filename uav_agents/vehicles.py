"""Vehicle motion: airship drift, helicopter hover and waypoints, teleoperated
paths, and the pan-tilt gimbal, stepped in simulated time.

Each vehicle owns its ``rng``; stepping the same vehicle with the same steps
and commands gives the same trajectory.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from bbcs.vehicle_kinds import MotionSpec
from geometry.camera import pan_tilt_towards


def outside_envelope(target_enu_m, area_m: tuple[float, float, float, float], height_m: tuple[float, float],
                     what: str = "goto", ground_up_m: float = 0.0) -> str | None:
    """Why a point (east, north, up) m is outside the mission area (east_min, north_min, east_max,
    north_max) or the heights (min, max) above the ground (there at ``ground_up_m``) a vehicle may fly;
    None when it is inside."""
    east, north, up = (float(v) for v in target_enu_m)
    e0, n0, e1, n1 = area_m
    if not (e0 <= east <= e1 and n0 <= north <= n1):
        return (f"{what} target ({east:.4g}, {north:.4g}) m is outside the mission area "
                f"[{e0:g}, {e1:g}] x [{n0:g}, {n1:g}] m (east x north)")
    height = up - ground_up_m
    if not height_m[0] <= height <= height_m[1]:
        return (f"{what} height {height:.4g} m above the ground is outside this vehicle's {height_m[0]:g} to "
                f"{height_m[1]:g} m")
    return None


@dataclass
class Gimbal:
    """A pan-tilt unit moving toward commanded angles within its limits and rate."""

    pan_deg: float
    tilt_deg: float
    pan_limits_deg: tuple[float, float] = (-180.0, 180.0)
    tilt_limits_deg: tuple[float, float] = (-90.0, 0.0)
    max_rate_dps: float = 30.0
    movable: bool = True
    target_pan_deg: float | None = None
    target_tilt_deg: float | None = None

    def command(self, pan_deg: float, tilt_deg: float) -> tuple[float, float]:
        """Aim at (pan, tilt), clipped to the limits; returns the accepted target."""
        if not self.movable:
            return self.pan_deg, self.tilt_deg
        self.target_pan_deg = float(np.clip(pan_deg, *self.pan_limits_deg))
        self.target_tilt_deg = float(np.clip(tilt_deg, *self.tilt_limits_deg))
        return self.target_pan_deg, self.target_tilt_deg

    def step(self, dt_s: float) -> None:
        limit = self.max_rate_dps * dt_s
        if self.target_pan_deg is not None:
            self.pan_deg += float(np.clip(self.target_pan_deg - self.pan_deg, -limit, limit))
        if self.target_tilt_deg is not None:
            self.tilt_deg += float(np.clip(self.target_tilt_deg - self.tilt_deg, -limit, limit))


@dataclass
class Glance:
    """A camera looking elsewhere for ``left_s`` more seconds, and what it goes back to after: a world
    point to keep looking at, else fixed gimbal angles (pan, tilt) deg."""

    left_s: float
    resume_target_enu_m: np.ndarray | None
    resume_pan_tilt_deg: tuple[float, float]


@dataclass
class VehicleState:
    position_enu_m: np.ndarray
    velocity_enu_mps: np.ndarray
    roll_deg: float = 0.0
    pitch_deg: float = 0.0
    yaw_deg: float = 0.0


@dataclass
class Vehicle:
    """A vehicle following waypoints (looping) or holding a point."""

    name: str
    kind: str
    motion: MotionSpec
    state: VehicleState
    rng: np.random.Generator
    waypoints_enu_m: list[np.ndarray] = field(default_factory=list)
    gimbals: dict[str, Gimbal] = field(default_factory=dict)
    hold_enu_m: np.ndarray | None = None
    look_targets_enu_m: dict[str, np.ndarray] = field(default_factory=dict)
    glances: dict[str, Glance] = field(default_factory=dict)
    _gust: np.ndarray = field(default_factory=lambda: np.zeros(3))
    _next_waypoint: int = 0

    def __post_init__(self) -> None:
        if self.hold_enu_m is None:
            self.hold_enu_m = self.state.position_enu_m.copy()

    def follow(self, waypoints_enu_m) -> None:
        """Fly the waypoints (N, 3) in a loop, from the first."""
        self.waypoints_enu_m = [np.asarray(w, dtype=np.float64) for w in waypoints_enu_m]
        self._next_waypoint = 0

    def goto(self, target_enu_m) -> None:
        """Fly to a point and hold there (cancels the waypoint loop)."""
        self.waypoints_enu_m = []
        self.hold_enu_m = np.asarray(target_enu_m, dtype=np.float64)

    @property
    def target_enu_m(self) -> np.ndarray:
        return self.waypoints_enu_m[self._next_waypoint] if self.waypoints_enu_m else self.hold_enu_m

    def step(self, dt_s: float) -> None:
        m, s = self.motion, self.state
        to_target = self.target_enu_m - s.position_enu_m
        if self.waypoints_enu_m and np.linalg.norm(to_target) < m.arrive_radius_m:
            self._next_waypoint = (self._next_waypoint + 1) % len(self.waypoints_enu_m)
            to_target = self.target_enu_m - s.position_enu_m
        desired = to_target / max(m.response_s, dt_s)
        speed = np.linalg.norm(desired)
        if speed > m.max_speed_mps:
            desired *= m.max_speed_mps / speed
        phi = np.exp(-dt_s / m.gust_tau_s)
        self._gust = phi * self._gust + m.gust_sigma_mps * np.sqrt(1 - phi ** 2) * self.rng.normal(0, 1, 3)
        self._gust[2] *= 0.3                                   # vertical gusts are weaker
        blend = min(1.0, dt_s / m.response_s)
        s.velocity_enu_mps = s.velocity_enu_mps + (desired - s.velocity_enu_mps) * blend
        s.position_enu_m = s.position_enu_m + (s.velocity_enu_mps + self._gust) * dt_s
        horizontal = s.velocity_enu_mps[:2]
        if np.linalg.norm(horizontal) > 0.5:                   # head where it goes (yaw from north, clockwise)
            heading = np.degrees(np.arctan2(horizontal[0], horizontal[1])) % 360
            turn = ((heading - s.yaw_deg + 180) % 360) - 180
            s.yaw_deg = (s.yaw_deg + np.clip(turn, -30 * dt_s, 30 * dt_s)) % 360
        wobble = m.attitude_wobble_deg * self.rng.normal(0, 1, 2)
        s.roll_deg = 0.8 * s.roll_deg + 0.2 * wobble[0]
        s.pitch_deg = 0.8 * s.pitch_deg + 0.2 * wobble[1]
        for camera, glance in list(self.glances.items()):
            glance.left_s -= dt_s
            if glance.left_s <= 0:
                self._resume(camera, self.glances.pop(camera))
        for camera, target in self.look_targets_enu_m.items():
            self._aim(camera, target)
        for gimbal in self.gimbals.values():
            gimbal.step(dt_s)

    def point_gimbal(self, camera: str, pan_deg: float, tilt_deg: float) -> tuple[float, float]:
        """Command fixed gimbal angles (ends any look_at or glance of that camera)."""
        self.look_targets_enu_m.pop(camera, None)
        self.glances.pop(camera, None)
        return self.gimbals[camera].command(pan_deg, tilt_deg)

    def look_at(self, camera: str, target_enu_m, dwell_s: float | None = None) -> tuple[float, float]:
        """Keep a camera pointed at a world point while the vehicle moves and turns; with ``dwell_s``, only
        that long: then it goes back to what it did before the first of such glances."""
        target = np.asarray(target_enu_m, dtype=np.float64)
        if dwell_s is None:
            self.glances.pop(camera, None)
        else:
            before = self.glances.get(camera)
            gimbal = self.gimbals[camera]
            self.glances[camera] = Glance(dwell_s, *(
                (before.resume_target_enu_m, before.resume_pan_tilt_deg) if before is not None else
                (self.look_targets_enu_m.get(camera), (
                    gimbal.pan_deg if gimbal.target_pan_deg is None else gimbal.target_pan_deg,
                    gimbal.tilt_deg if gimbal.target_tilt_deg is None else gimbal.target_tilt_deg))))
        self.look_targets_enu_m[camera] = target
        return self._aim(camera, target)

    def _resume(self, camera: str, glance: Glance) -> None:
        if glance.resume_target_enu_m is not None:
            self.look_targets_enu_m[camera] = glance.resume_target_enu_m
        else:
            self.look_targets_enu_m.pop(camera, None)
            self.gimbals[camera].command(*glance.resume_pan_tilt_deg)

    def _aim(self, camera: str, target: np.ndarray) -> tuple[float, float]:
        return self.gimbals[camera].command(*pan_tilt_towards(self.state.position_enu_m, self.state.yaw_deg, target))
