"""Who should take the second look at an alarm: of the cameras that can turn to it, the one that would
place it best on the ground.

A camera's ground error at a point grows with its range and with the slant of its view: a pixel covers
``range / fx`` metres across the line of sight and ``range / (fx sin e)`` along it on the ground (``e``
the elevation of the view above the ground), so the score is their geometric mean,
``range / (fx √sin e)``, metres per pixel. Angles are in degrees; pan is from the UAV's heading
(clockwise), tilt negative down, as the agents take them (the camera's mount is taken as level).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from geometry.camera import CameraModel, pan_tilt_towards


@dataclass(frozen=True)
class CameraState:
    """What the ground knows of one camera: the camera (:class:`~geometry.camera.CameraModel`: intrinsics,
    size, pan-tilt unit), its UAV's latest position (3,) ENU m and heading (deg), and its latest view
    (H_ground_from_image, 3×3, or None)."""

    model: CameraModel
    position_enu_m: np.ndarray
    yaw_deg: float
    view: np.ndarray | None = None

    @classmethod
    def of(cls, info, telemetry, view: np.ndarray | None = None) -> CameraState:
        """From a CameraInfo, its UAV's latest Telemetry and the camera's latest view."""
        return cls(CameraModel.of(info), np.asarray(telemetry.position_enu_m, np.float64), telemetry.yaw_deg,
                   None if view is None else np.asarray(view, np.float64))

    uav = property(lambda self: self.model.uav)
    camera = property(lambda self: self.model.camera)
    channel = property(lambda self: self.model.channel)
    K = property(lambda self: self.model.K)
    size_px = property(lambda self: self.model.size_px)

    @property
    def name(self) -> str:
        return f"{self.uav}/{self.camera}"


def in_view(H_ground_from_image: np.ndarray, size_px: tuple[int, int], point_enu_m, margin: float = 0.05) -> bool:
    """Whether a ground point (east, north) lies in a view: inside the frame by ``margin`` of its size,
    on the ground side of the horizon."""
    width, height = size_px
    H = np.asarray(H_ground_from_image, np.float64)
    pixel = np.linalg.solve(H, np.array([point_enu_m[0], point_enu_m[1], 1.0]))
    centre_w = H[2] @ np.array([width / 2, height / 2, 1.0])
    if abs(pixel[2]) < 1e-12:
        return False
    x, y = pixel[:2] / pixel[2]
    ground_side = (H[2] @ np.array([x, y, 1.0])) * centre_w > 0
    return bool(ground_side and margin * width <= x <= (1 - margin) * width
                and margin * height <= y <= (1 - margin) * height)


def aim_deg(camera: CameraState, target_enu_m) -> tuple[float, float]:
    """(pan, tilt) that point the camera at a world point (3,) from its UAV's position and heading."""
    return pan_tilt_towards(camera.position_enu_m, camera.yaw_deg, target_enu_m)


def can_turn_to(camera: CameraState, target_enu_m, tolerance_deg: float = 1.0) -> bool:
    """Whether the camera's pan-tilt unit reaches the angles that look at the point."""
    gimbal = camera.model.gimbal
    if gimbal is None:
        return False
    pan, tilt = aim_deg(camera, target_enu_m)
    (pan_lo, pan_hi), (tilt_lo, tilt_hi) = gimbal.pan_deg, gimbal.tilt_deg
    return (pan_lo - tolerance_deg <= pan <= pan_hi + tolerance_deg
            and tilt_lo - tolerance_deg <= tilt <= tilt_hi + tolerance_deg)


def metres_per_pixel(camera: CameraState, target_enu_m) -> float:
    """``range / (fx √sin e)``: the ground the camera's pixel would cover at the point, m."""
    d = np.asarray(target_enu_m, np.float64) - camera.position_enu_m
    distance = float(np.linalg.norm(d))
    sin_elevation = max(-d[2] / max(distance, 1e-9), 1e-3)
    return distance / (float(camera.K[0, 0]) * np.sqrt(sin_elevation))


def best_camera(cameras: list[CameraState], target_enu_m, *, channel: str | None = None,
                uavs_excluded: frozenset[str] = frozenset()) -> CameraState | None:
    """The camera (of ``channel`` if given, of a UAV not excluded) that can turn to the point and would
    place it best; None when none can."""
    able = [c for c in cameras if (channel is None or c.channel == channel) and c.uav not in uavs_excluded
            and can_turn_to(c, target_enu_m)]
    return min(able, key=lambda c: metres_per_pixel(c, target_enu_m), default=None)


def could_look(cameras: list[CameraState], place_m) -> bool:
    """Whether any of the cameras can be brought to look at a ground place (2,): it has a pan-tilt unit
    (its limits may forbid the angles now, not once its UAV has turned), or its latest view holds it."""
    return any(c.model.gimbal is not None or (c.view is not None and in_view(c.view, c.size_px, place_m)) for c in cameras)
