"""Geo-location of image points on planar terrain, from the camera pose, with uncertainty.

On a ground plane ``up = ground_up_m`` the image-to-ground relation is a
homography fixed by the camera pose and intrinsics (``H = K [r1 r2 t]`` and
its inverse). It is represented here by the ground positions ``x`` (8,)
(east, north of four **control pixels** at a quarter of the frame around its
centre): a state in metres whose covariance is easy to read and which any
homography can be rebuilt from (:func:`homography_from_control`). The pose's
covariance (position m, attitude deg) is propagated to ``x`` through
numerical Jacobians, and from ``x`` (plus pixel noise) to every located point.

A pixel is on the ground in front of the camera where the third coordinate of
``H_ground_from_image @ (x, y, 1)`` has the sign it has at the image centre;
pixels at or above the horizon get no ground point, and a pose whose control
pixels do not all see the ground is a :class:`GeorefFailure`.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import cv2
import numpy as np

from bbcs.camera import CameraPose


@dataclass(frozen=True)
class PoseSample:
    """A UAV's pose at one instant: position (3,) ENU m, attitude (roll, pitch, yaw) deg, and the
    6×6 covariance over (east, north, up [m], roll, pitch, yaw [deg])."""

    stamp_ns: int
    position_enu_m: np.ndarray
    rpy_deg: np.ndarray
    cov: np.ndarray

    @classmethod
    def from_telemetry(cls, telemetry) -> PoseSample:
        """From a :class:`bbcs.messages.Telemetry`."""
        return cls(telemetry.stamp_ns, np.asarray(telemetry.position_enu_m, np.float64),
                   np.array([telemetry.roll_deg, telemetry.pitch_deg, telemetry.yaw_deg]),
                   np.asarray(telemetry.pose_cov_m_deg, np.float64))

    @property
    def vector(self) -> np.ndarray:
        """(east, north, up, roll, pitch, yaw) (6,)."""
        return np.concatenate([self.position_enu_m, self.rpy_deg])


def interpolate(before: PoseSample, after: PoseSample, stamp_ns: int) -> PoseSample:
    """The pose at ``stamp_ns`` by linear interpolation between two samples (angles the short way
    round); clamped to the nearer sample outside them. The covariance is the nearer sample's."""
    span = after.stamp_ns - before.stamp_ns
    f = 0.0 if span <= 0 else min(1.0, max(0.0, (stamp_ns - before.stamp_ns) / span))
    turn = (after.rpy_deg - before.rpy_deg + 180.0) % 360.0 - 180.0
    return PoseSample(stamp_ns, before.position_enu_m + f * (after.position_enu_m - before.position_enu_m),
                      before.rpy_deg + f * turn, before.cov if f < 0.5 else after.cov)


@dataclass(frozen=True)
class Camera:
    """What the geo-location needs of a camera: intrinsics K (3×3), image size, mount and gimbal angles."""

    K: np.ndarray
    width_px: int
    height_px: int
    pan_deg: float = 0.0
    tilt_deg: float = -90.0
    mount_rpy_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)

    @cached_property
    def control_px(self) -> np.ndarray:
        """The four control pixels (4, 2): a quarter of the frame around its centre."""
        cx, cy = (self.width_px - 1) / 2, (self.height_px - 1) / 2
        dx, dy = self.width_px / 4, self.height_px / 4
        return np.array([[cx - dx, cy - dy], [cx + dx, cy - dy], [cx + dx, cy + dy], [cx - dx, cy + dy]])

    @cached_property
    def control_rays(self) -> np.ndarray:
        """Directions (4, 3) of the control pixels' rays in camera axes."""
        return np.column_stack([self.control_px, np.ones(4)]) @ np.linalg.inv(self.K).T

    @cached_property
    def centre_px(self) -> np.ndarray:
        return np.array([(self.width_px - 1) / 2, (self.height_px - 1) / 2])


@dataclass(frozen=True)
class GeorefFailure:
    """No ground position: falsy, with the reason."""

    reason: str

    def __bool__(self) -> bool:
        return False


def control_from_pose(pose_vector: np.ndarray, camera: Camera, ground_up_m: float = 0.0) -> np.ndarray | GeorefFailure:
    """Ground positions x (8,) (east, north per control pixel) seen from a pose vector (6,): where the
    control pixels' rays meet the ground plane."""
    pose = CameraPose.from_vehicle(pose_vector[:3], *pose_vector[3:6], pan_deg=camera.pan_deg,
                                   tilt_deg=camera.tilt_deg, mount_rpy_deg=camera.mount_rpy_deg)
    height = pose.centre_enu_m[2] - ground_up_m
    if height <= 0:
        return GeorefFailure("the camera is not above the ground plane")
    rays = camera.control_rays @ pose.R_world_from_cam.T                 # (4, 3) world directions
    if np.any(rays[:, 2] > -1e-3 * np.linalg.norm(rays, axis=1)):       # at or above the horizon, or grazing it
        return GeorefFailure("the camera looks at or above the horizon: too little ground in view")
    return (pose.centre_enu_m[:2] + rays[:, :2] * (height / -rays[:, 2:])).reshape(-1)


def homography_from_control(x: np.ndarray, camera: Camera) -> np.ndarray:
    """H_ground_from_image (3×3, H[2, 2] = 1) through the control pixels' ground positions x (8,)."""
    H = cv2.getPerspectiveTransform(camera.control_px.astype(np.float32), x.reshape(4, 2).astype(np.float32))
    return H / H[2, 2]


def pose_jacobian(pose_vector: np.ndarray, camera: Camera, ground_up_m: float = 0.0) -> np.ndarray:
    """∂x/∂pose (8×6): exact for position (a shift translates the footprint; a height change scales it
    about the point below the camera), central differences (0.01°) for attitude."""
    x = control_from_pose(pose_vector, camera, ground_up_m)
    J = np.zeros((8, 6))
    J[:, :3] = position_effect(x.reshape(4, 2), pose_vector[:3], ground_up_m)
    for k in range(3, 6):
        delta = np.zeros(6)
        delta[k] = 0.01
        plus = control_from_pose(pose_vector + delta, camera, ground_up_m)
        minus = control_from_pose(pose_vector - delta, camera, ground_up_m)
        if not isinstance(plus, np.ndarray) or not isinstance(minus, np.ndarray):
            raise ValueError("pose too close to the horizon to differentiate")
        J[:, k] = (plus - minus) / 0.02
    return J


def position_effect(ground_xy: np.ndarray, camera_enu_m: np.ndarray, ground_up_m: float = 0.0) -> np.ndarray:
    """∂ground/∂(camera position) (2N×3) for ground points (N, 2) seen from ``camera_enu_m``.

    Exact whatever the attitude: an east or north shift translates the footprint, and a height
    change scales it about the point below the camera by (height + change) / height.
    """
    height = max(float(camera_enu_m[2]) - ground_up_m, 1.0)
    J = np.zeros((2 * len(ground_xy), 3))
    J[0::2, 0] = 1.0
    J[1::2, 1] = 1.0
    J[:, 2] = ((np.asarray(ground_xy) - camera_enu_m[:2]) / height).reshape(-1)
    return J


def locate(x: np.ndarray, cov_x: np.ndarray, pixels: np.ndarray, camera: Camera,
           pixel_sigma_px: float = 1.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Ground points (N, 2) ENU m of pixels (N, 2), their covariances (N, 2, 2) m², and a mask (N,)
    of the pixels that see the ground (the others get NaN).

    The covariance is that of the control positions, ``cov_x`` (8×8), carried through the pixel's
    ground point as a function of x, plus isotropic pixel noise of ``pixel_sigma_px``.
    """
    pixels = np.asarray(pixels, np.float64).reshape(-1, 2)
    H = homography_from_control(x, camera)
    ground, valid = to_ground(H, pixels, camera.centre_px)
    n = len(pixels)
    cov = np.full((n, 2, 2), np.nan)
    if not valid.any():
        return ground, cov, valid
    J_x = jacobian(lambda xs: to_ground(homography_from_control(xs, camera), pixels, camera.centre_px)[0].reshape(-1),
                   x).reshape(n, 2, 8)                    # ∂ground/∂x
    J_px = ground_per_pixel(H, pixels)
    cov = J_x @ cov_x @ J_x.transpose(0, 2, 1) + pixel_sigma_px ** 2 * J_px @ J_px.transpose(0, 2, 1)
    cov[~valid] = np.nan
    return ground, cov, valid


def to_ground(H: np.ndarray, pixels: np.ndarray, centre_px) -> tuple[np.ndarray, np.ndarray]:
    """Ground points (N, 2) under H_ground_from_image of pixels (N, 2), and the mask (N,) of those on the
    ground side of the horizon: the side of the image centre ``centre_px`` (x, y) (the others NaN)."""
    homogeneous = np.column_stack([pixels, np.ones(len(pixels))]) @ H.T
    centre_w = H[2, :2] @ np.asarray(centre_px, np.float64) + H[2, 2]
    valid = homogeneous[:, 2] * centre_w > 1e-9 * abs(centre_w)
    with np.errstate(divide="ignore", invalid="ignore"):
        ground = homogeneous[:, :2] / homogeneous[:, 2:]
    ground[~valid] = np.nan
    return ground, valid


def ground_per_pixel(H: np.ndarray, pixels: np.ndarray) -> np.ndarray:
    """∂ground/∂pixel (N, 2, 2) of g = (H₁·p, H₂·p) / H₃·p under H_ground_from_image."""
    p = np.column_stack([pixels, np.ones(len(pixels))])
    num = p @ H[:2].T                     # (N, 2)
    w = p @ H[2]                          # (N,)
    return (H[None, :2, :2] * w[:, None, None] - num[:, :, None] * H[None, 2, :2][:, None, :]) / (w ** 2)[:, None, None]


def homography_covariance(x: np.ndarray, cov_x: np.ndarray, camera: Camera) -> np.ndarray:
    """Covariance (9×9) of the row-major entries of H_ground_from_image (H[2, 2] = 1) from that of x."""
    J = jacobian(lambda xs: homography_from_control(xs, camera).ravel(), x)
    cov = J @ cov_x @ J.T
    return 0.5 * (cov + cov.T)


def locate_by_homography(H_ground_from_image: np.ndarray, h_cov: np.ndarray, pixels: np.ndarray,
                         centre_px) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Ground points (N, 2) and covariances (N, 2, 2) of pixels (N, 2) under a GeoReference's homography
    and the covariance (9×9) of its entries, and the mask (N,) of those on the ground side of the
    horizon (the others NaN)."""
    H = np.asarray(H_ground_from_image, np.float64)
    pixels = np.asarray(pixels, np.float64).reshape(-1, 2)
    ground, valid = to_ground(H, pixels, centre_px)
    p = np.column_stack([pixels, np.ones(len(pixels))])
    pw = p / (p @ H[2])[:, None]
    J = np.zeros((len(pixels), 2, 9))               # ∂ground/∂(row-major entries of H)
    J[:, 0, 0:3] = pw
    J[:, 1, 3:6] = pw
    J[:, 0, 6:9] = -ground[:, :1] * pw
    J[:, 1, 6:9] = -ground[:, 1:] * pw
    cov = J @ np.asarray(h_cov, np.float64) @ J.transpose(0, 2, 1)
    return ground, cov, valid


def jacobian(function, x: np.ndarray, step: float = 0.01, central: bool = True) -> np.ndarray:
    """Finite-difference Jacobian (M×N) of a vector function (N,) -> (M,) at x: central differences, or
    forward ones (half the evaluations) where the function is nearly linear over ``step``."""
    at_x = None if central else function(x)
    columns = []
    for k in range(len(x)):
        delta = np.zeros(len(x))
        delta[k] = step
        if central:
            columns.append((function(x + delta) - function(x - delta)) / (2 * step))
        else:
            columns.append((function(x + delta) - at_x) / step)
    return np.column_stack(columns)
