"""Pinhole cameras on UAVs: attitude conventions, projection and ground homographies.

Frames and conventions (docs/keyspace.md):

- world: ENU metres from the scenario origin (x east, y north, z up);
- body: x forward, y right, z down (FRD); attitude (roll, pitch, yaw) in
  degrees, yaw clockwise from north, applied Z-Y-X (yaw, then pitch, then roll)
  from the local NED frame;
- gimbal: ``pan_deg`` about the body's down axis (positive turns right),
  then ``tilt_deg`` about the resulting right axis (negative looks down);
- camera: OpenCV (x right, y down, z along the optical axis); with pan = tilt
  = 0 the optical axis is the body's forward axis.

The ground is the plane up = 0, and pixels map to it by
``H_image_from_ground = K [r1 r2 t]`` with ``R``, ``t`` the world-to-camera
rotation and translation.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

R_ENU_FROM_NED = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
R_BODY_FROM_CAM0 = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])


def rot_x(deg: float) -> np.ndarray:
    c, s = np.cos(np.radians(deg)), np.sin(np.radians(deg))
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(deg: float) -> np.ndarray:
    c, s = np.cos(np.radians(deg)), np.sin(np.radians(deg))
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(deg: float) -> np.ndarray:
    c, s = np.cos(np.radians(deg)), np.sin(np.radians(deg))
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def r_ned_from_body(roll_deg: float, pitch_deg: float, yaw_deg: float) -> np.ndarray:
    """Rotation of the body frame in local NED (aerospace Z-Y-X)."""
    return rot_z(yaw_deg) @ rot_y(pitch_deg) @ rot_x(roll_deg)


def r_body_from_camera(pan_deg: float, tilt_deg: float, mount_rpy_deg=(0.0, 0.0, 0.0)) -> np.ndarray:
    """Rotation of the camera frame in the body frame, through mount and gimbal."""
    mount = r_ned_from_body(*mount_rpy_deg)
    return mount @ rot_z(pan_deg) @ rot_y(tilt_deg) @ R_BODY_FROM_CAM0


@dataclass(frozen=True)
class CameraPose:
    """Where a camera is and where it looks, in the world frame.

    ``R_world_from_cam`` (3×3) has the camera axes as columns; ``centre_enu_m``
    (3,) is the optical centre.
    """

    R_world_from_cam: np.ndarray
    centre_enu_m: np.ndarray

    @classmethod
    def from_vehicle(cls, position_enu_m, roll_deg: float, pitch_deg: float, yaw_deg: float,
                     pan_deg: float = 0.0, tilt_deg: float = -90.0, mount_rpy_deg=(0.0, 0.0, 0.0),
                     jitter: np.ndarray | None = None) -> CameraPose:
        """The pose of a gimbal camera on a vehicle; ``jitter`` (3×3) rotates the
        camera about its optical centre (vibration), in camera axes."""
        rotation = R_ENU_FROM_NED @ r_ned_from_body(roll_deg, pitch_deg, yaw_deg) \
            @ r_body_from_camera(pan_deg, tilt_deg, mount_rpy_deg)
        if jitter is not None:
            rotation = rotation @ jitter
        return cls(rotation, np.asarray(position_enu_m, dtype=np.float64))

    @property
    def R_cam_from_world(self) -> np.ndarray:
        return self.R_world_from_cam.T

    @property
    def t_cam_from_world(self) -> np.ndarray:
        return -self.R_cam_from_world @ self.centre_enu_m


@dataclass(frozen=True)
class GimbalLimits:
    """What a pan-tilt unit can do: pan and tilt ranges (deg, as the gimbal's angles) and its fastest turn (deg/s)."""

    pan_deg: tuple[float, float] = (-180.0, 180.0)
    tilt_deg: tuple[float, float] = (-90.0, 0.0)
    max_rate_dps: float = 30.0

    @classmethod
    def stated(cls, pan_deg, tilt_deg, max_rate_dps: float) -> GimbalLimits:
        """The limits a CameraInfo states; a range or rate of zero is one it does not state (the widest, 30 deg/s)."""
        default = cls()
        return cls(tuple(pan_deg) if tuple(pan_deg) != (0.0, 0.0) else default.pan_deg,
                   tuple(tilt_deg) if tuple(tilt_deg) != (0.0, 0.0) else default.tilt_deg,
                   max_rate_dps or default.max_rate_dps)


@dataclass(frozen=True)
class CameraModel:
    """One camera, the same for the simulator, the AIIP and DACLE: intrinsics K (3×3, OpenCV), image size (px),
    the gimbal's angles for a frame (deg), the mount on the body (roll, pitch, yaw deg), distortion
    coefficients (OpenCV order, none: an ideal pinhole), its pan-tilt unit's limits (None: it cannot turn),
    and whose it is (uav, camera, channel)."""

    K: np.ndarray
    width_px: int
    height_px: int
    pan_deg: float = 0.0
    tilt_deg: float = -90.0
    mount_rpy_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)
    distortion: tuple[float, ...] = ()
    gimbal: GimbalLimits | None = None
    uav: str = ""
    camera: str = ""
    channel: str = "visual"

    @classmethod
    def of(cls, info, frame=None) -> CameraModel:
        """The camera a CameraInfo describes, pointed as ``frame`` (a Frame) says when it gives its gimbal's
        angles, else as the info says."""
        pan = frame.pan_deg if frame is not None and frame.pan_deg is not None else info.pan_deg
        tilt = frame.tilt_deg if frame is not None and frame.tilt_deg is not None else info.tilt_deg
        gimbal = (GimbalLimits.stated(info.pan_limits_deg, info.tilt_limits_deg, info.max_rate_dps)
                  if info.has_pan_tilt else None)
        return cls(np.asarray(info.camera_matrix_px, np.float64), info.width_px, info.height_px, float(pan),
                   float(tilt), tuple(info.mount_rpy_deg), tuple(info.distortion), gimbal, info.uav, info.camera,
                   str(info.channel))

    @property
    def size_px(self) -> tuple[int, int]:
        return self.width_px, self.height_px

    @cached_property
    def control_px(self) -> np.ndarray:
        """The default control pixels (4, 2): a quarter of the frame around its centre."""
        cx, cy = (self.width_px - 1) / 2, (self.height_px - 1) / 2
        dx, dy = self.width_px / 4, self.height_px / 4
        return np.array([[cx - dx, cy - dy], [cx + dx, cy - dy], [cx + dx, cy + dy], [cx - dx, cy + dy]])

    @cached_property
    def centre_px(self) -> np.ndarray:
        return np.array([(self.width_px - 1) / 2, (self.height_px - 1) / 2])

    @cached_property
    def K_inv(self) -> np.ndarray:
        return np.linalg.inv(self.K)

    def rays(self, pixels: np.ndarray) -> np.ndarray:
        """Directions (N, 3) of pixels' rays (N, 2) in camera axes (z = 1)."""
        pixels = np.asarray(pixels, np.float64).reshape(-1, 2)
        return np.column_stack([pixels, np.ones(len(pixels))]) @ self.K_inv.T

    def pose(self, position_enu_m, roll_deg: float, pitch_deg: float, yaw_deg: float,
             jitter: np.ndarray | None = None) -> CameraPose:
        """Where it is and looks on a vehicle at that position (3,) ENU m and attitude (deg)."""
        return CameraPose.from_vehicle(position_enu_m, roll_deg, pitch_deg, yaw_deg, self.pan_deg, self.tilt_deg,
                                       self.mount_rpy_deg, jitter)


def pan_tilt_towards(position_enu_m, yaw_deg: float, target_enu_m) -> tuple[float, float]:
    """(pan, tilt) deg that point a gimbal camera at a world point (3,) from a vehicle at
    ``position_enu_m`` (3,) heading ``yaw_deg``: pan from the heading, clockwise, in (-180, 180]; tilt
    from the horizontal, negative down (the mount taken as level)."""
    d = np.asarray(target_enu_m, np.float64) - np.asarray(position_enu_m, np.float64)
    pan = (np.degrees(np.arctan2(d[0], d[1])) - yaw_deg + 180) % 360 - 180
    return float(pan), float(np.degrees(np.arctan2(d[2], np.hypot(d[0], d[1]))))


def intrinsics(width_px: int, height_px: int, hfov_deg: float) -> np.ndarray:
    """Camera matrix K (3×3) of a centred pinhole with a horizontal field of view."""
    f = (width_px / 2.0) / np.tan(np.radians(hfov_deg) / 2.0)
    return np.array([[f, 0.0, (width_px - 1) / 2.0], [0.0, f, (height_px - 1) / 2.0], [0.0, 0.0, 1.0]])


def project(K: np.ndarray, pose: CameraPose, points_enu_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Project world points (N, 3) to pixels (N, 2); also return depths (N,) in metres.

    Points behind the camera have depth <= 0 and meaningless pixels.
    """
    cam = (np.asarray(points_enu_m, dtype=np.float64) - pose.centre_enu_m) @ pose.R_world_from_cam
    depth = cam[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        pixels = (cam @ K.T)[:, :2] / depth[:, None]
    return pixels, depth


def homography_image_from_ground(K: np.ndarray, pose: CameraPose, up_m: float = 0.0,
                                 slope: tuple[float, float] = (0.0, 0.0)) -> np.ndarray:
    """H (3×3) mapping ground (east, north, 1) to pixels, for the ground plane ``up = up_m + slope ·
    (east, north)``; normalised to H[2, 2] = ±1 by a positive factor, so that a ground point in front of
    the camera maps to a positive third coordinate (and its inverse gives ground pixels a positive one)."""
    R, t = pose.R_cam_from_world, pose.t_cam_from_world
    lift = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [slope[0], slope[1], up_m]])    # (e, n, 1) -> (e, n, up)
    H = K @ np.column_stack([R @ lift[:, 0], R @ lift[:, 1], R @ lift[:, 2] + t])
    return H / abs(H[2, 2]) if abs(H[2, 2]) > 1e-12 else H


def ground_visible_mask(K: np.ndarray, pose: CameraPose, width_px: int, height_px: int, up_m: float = 0.0,
                        slope: tuple[float, float] = (0.0, 0.0)) -> np.ndarray:
    """Boolean (height, width): True where a pixel's ray meets the ground plane ``up = up_m + slope ·
    (east, north)`` ahead of the camera."""
    normal = np.array([-slope[0], -slope[1], 1.0])
    a = normal @ pose.R_world_from_cam @ np.linalg.inv(K)       # the ray's component along the normal: linear
    towards = a[0] * np.arange(width_px)[None, :] + a[1] * np.arange(height_px)[:, None] + a[2]
    above = normal @ pose.centre_enu_m - up_m > 0
    return (towards < -1e-9) & above
