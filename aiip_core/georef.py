"""Geo-location of image points on the ground (a plane or a terrain), from the camera pose, with
uncertainty.

A pixel's ray, from the camera's centre through the pixel, meets the ground (:mod:`geometry.ground`) at its
ground point. The image-to-ground relation of a frame is represented by the ground positions ``x`` (8,)
(east, north) of four **control pixels**: a state in metres whose covariance is easy to read, and which
a homography can be rebuilt from (:func:`homography_from_control`), exact for a plane, a local
approximation over a terrain. The control pixels are a quarter of the frame around its centre when they
all see the ground; an oblique camera that sees the horizon gets the largest such rectangle in the part
of the frame that sees the ground within range (:func:`choose_control`), so that a frame whose lower
half shows the ground is geo-referenced whatever its upper half shows.

The pose's covariance (position m, attitude deg) is carried to ``x`` and to any pixel's ground point by
the Jacobians of the ray-ground intersection, exact to first order whatever the ground: a ray from
``c`` along ``d`` meets a surface of normal ``n`` at ``X`` with ``dX = (I - d nᵀ / (n·d)) (dc + t dd)``.

Homographies ``H_ground_from_image`` are normalised so that ``H[2, 2]`` is ±1 and the third coordinate of
``H @ (x, y, 1)`` is positive for the pixels on the ground side of the horizon (:func:`to_ground`).
Pixels at or above the horizon, beyond the range, or over a hole of the terrain get no ground point and
the reason.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from geometry.camera import CameraModel, CameraPose
from geometry.ground import DEFAULT_RANGE_M, HIT, Ground, Plane, refusal

FLAT = Plane()
"""The default ground: the plane up = 0 of the mission frame."""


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
class GeorefFailure:
    """No ground position: falsy, with the reason."""

    reason: str

    def __bool__(self) -> bool:
        return False


def camera_pose(pose_vector: np.ndarray, camera: CameraModel) -> CameraPose:
    """The camera's pose from the vehicle's pose vector (6,) (east, north, up m, roll, pitch, yaw deg)."""
    return camera.pose(pose_vector[:3], *pose_vector[3:6])


def meet_ground(pose_vector: np.ndarray, camera: CameraModel, pixels: np.ndarray, ground: Ground = FLAT,
                max_range_m: float = DEFAULT_RANGE_M) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Where the rays of pixels (N, 2) meet the ground: points (N, 3) ENU m (NaN where they do not), why
    not (N,) (:data:`geometry.ground.HIT` where they do), the camera's centre (3,) and the rays' world
    directions (N, 3)."""
    pose = camera_pose(pose_vector, camera)
    directions = camera.rays(pixels) @ pose.R_world_from_cam.T
    points, why = ground.intersect(pose.centre_enu_m, directions, max_range_m)
    return points, why, pose.centre_enu_m, directions


def choose_control(pose_vector: np.ndarray, camera: CameraModel, ground: Ground = FLAT,
                   max_range_m: float = DEFAULT_RANGE_M, samples: tuple[int, int] = (9, 9)
                   ) -> np.ndarray | GeorefFailure:
    """Control pixels (4, 2) that see the ground within range from this pose: the default quarter of the
    frame around its centre if they do, else the largest rectangle of a ``samples`` grid of the frame whose
    corners all do (a band across the frame's lower part, for an oblique camera with the horizon in view)."""
    points, why, _, _ = meet_ground(pose_vector, camera, camera.control_px, ground, max_range_m)
    if (why == HIT).all():
        return camera.control_px
    w, h = camera.width_px - 1, camera.height_px - 1
    xs, ys = np.linspace(0.02 * w, 0.98 * w, samples[0]), np.linspace(0.02 * h, 0.98 * h, samples[1])
    gx, gy = np.meshgrid(xs, ys)
    _, seen, _, _ = meet_ground(pose_vector, camera, np.column_stack([gx.ravel(), gy.ravel()]), ground, max_range_m)
    seen = (seen == HIT).reshape(samples[1], samples[0])
    best, best_area = None, 0.0
    for top in range(samples[1]):
        for bottom in range(top + 1, samples[1]):
            for left in range(samples[0]):
                for right in range(left + 1, samples[0]):
                    if not (seen[top, left] and seen[top, right] and seen[bottom, left] and seen[bottom, right]):
                        continue
                    area = (xs[right] - xs[left]) * (ys[bottom] - ys[top])
                    if area > best_area:
                        best_area, best = area, (xs[left], ys[top], xs[right], ys[bottom])
    if best is None or best_area < 0.01 * w * h:
        reasons = {refusal(k, max_range_m) for k in np.unique(why[why != HIT])}
        return GeorefFailure(f"too little ground in view: every part of the frame {', or '.join(sorted(reasons))}")
    x0, y0, x1, y1 = best
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])


def control_from_pose(pose_vector: np.ndarray, camera: CameraModel, ground: Ground = FLAT,
                      control_px: np.ndarray | None = None, max_range_m: float = DEFAULT_RANGE_M
                      ) -> np.ndarray | GeorefFailure:
    """Ground positions x (8,) (east, north per control pixel, the camera's default ones if not given)
    seen from a pose vector (6,): where the control pixels' rays meet the ground."""
    control_px = camera.control_px if control_px is None else control_px
    below = ground.height_at(np.asarray(pose_vector[:2], np.float64)[None])[0]
    if np.isfinite(below) and pose_vector[2] <= below:
        return GeorefFailure("the camera is not above the ground")
    points, why, _, _ = meet_ground(pose_vector, camera, control_px, ground, max_range_m)
    if (why != HIT).any():
        return GeorefFailure(f"a control pixel {refusal(int(why[why != HIT][0]), max_range_m)}")
    return points[:, :2].reshape(-1)


def hit_jacobians(points_enu_m: np.ndarray, centre_enu_m: np.ndarray, ground: Ground) -> np.ndarray:
    """∂X/∂c (N, 3, 3) of ground points X (N, 3) seen from a camera centre c (3,): to first order, a ray
    moved by dc meets the ground (normal n) at X + (I - d nᵀ / (n·d)) dc, d = X - c. The same matrix
    times the ray's length in units of d carries a change of the ray's direction."""
    points = np.asarray(points_enu_m, np.float64).reshape(-1, 3)
    d = points - centre_enu_m
    n = ground.normal_at(points[:, :2])
    nd = np.einsum("ij,ij->i", n, d)
    return np.eye(3)[None] - d[:, :, None] * n[:, None, :] / nd[:, None, None]


def position_effect(ground_xy: np.ndarray, camera_enu_m: np.ndarray, ground: Ground = FLAT) -> np.ndarray:
    """∂ground/∂(camera position) (2N×3) for ground points (N, 2) seen from ``camera_enu_m``: a shift of the
    camera slides each point along its ray's plane with the ground (on a level plane, an east or north
    shift translates the footprint, and a height change scales it about the point below the camera)."""
    xy = np.asarray(ground_xy, np.float64).reshape(-1, 2)
    points = np.column_stack([xy, ground.height_at(xy)])
    return hit_jacobians(points, np.asarray(camera_enu_m, np.float64), ground)[:, :2, :].reshape(-1, 3)


def pose_jacobian(pose_vector: np.ndarray, camera: CameraModel, ground: Ground = FLAT,
                  control_px: np.ndarray | None = None, max_range_m: float = DEFAULT_RANGE_M) -> np.ndarray:
    """∂x/∂pose (8×6): for position, :func:`position_effect`; for attitude, the rays' directions turned by
    0.01° (central differences of the rotation only) carried by the same first-order relation."""
    control_px = camera.control_px if control_px is None else control_px
    points, why, centre, directions = meet_ground(pose_vector, camera, control_px, ground, max_range_m)
    if (why != HIT).any():
        raise ValueError("a control pixel does not see the ground: no Jacobian")
    J_hit = hit_jacobians(points, centre, ground)                         # (4, 3, 3)
    t = np.linalg.norm(points - centre, axis=1) / np.linalg.norm(directions, axis=1)   # lengths in units of d
    J = np.zeros((8, 6))
    J[:, :3] = J_hit[:, :2, :].reshape(-1, 3)
    rays = camera.rays(control_px)
    for k in range(3, 6):
        delta = np.zeros(6)
        delta[k] = 0.01
        turned = (rays @ camera_pose(pose_vector + delta, camera).R_world_from_cam.T
                  - rays @ camera_pose(pose_vector - delta, camera).R_world_from_cam.T) / 0.02
        J[:, k] = (np.einsum("nij,nj->ni", J_hit, t[:, None] * turned))[:, :2].reshape(-1)
    return J


def homography_from_control(x: np.ndarray, control_px: np.ndarray) -> np.ndarray:
    """H_ground_from_image (3×3) through control pixels (4, 2) and their ground positions x (8,),
    normalised so that H[2, 2] = ±1 and the control pixels (which see the ground) have a positive third
    coordinate."""
    H = cv2.getPerspectiveTransform(np.asarray(control_px, np.float32), x.reshape(4, 2).astype(np.float32))
    return ground_side(H, np.asarray(control_px, np.float64).mean(axis=0))


def ground_side(H: np.ndarray, ground_px) -> np.ndarray:
    """H normalised (H[2, 2] = ±1) so that the pixel ``ground_px`` (x, y), which sees the ground, has a
    positive third coordinate."""
    H = np.asarray(H, np.float64)
    H = H / abs(H[2, 2]) if abs(H[2, 2]) > 1e-12 else H / np.abs(H[2]).max()
    w = H[2, :2] @ np.asarray(ground_px, np.float64) + H[2, 2]
    return H if w > 0 else -H


def locate(x: np.ndarray, cov_x: np.ndarray, pixels: np.ndarray, control_px: np.ndarray,
           pixel_sigma_px: float = 1.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Ground points (N, 2) ENU m of pixels (N, 2) through the homography of the control pixels (4, 2)
    and their positions x (8,), their covariances (N, 2, 2) m², and a mask (N,) of the pixels on the
    ground side of the horizon (the others get NaN).

    The covariance is that of the control positions, ``cov_x`` (8×8), carried through the pixel's
    ground point as a function of x, plus isotropic pixel noise of ``pixel_sigma_px``.
    """
    pixels = np.asarray(pixels, np.float64).reshape(-1, 2)
    H = homography_from_control(x, control_px)
    ground, valid = to_ground(H, pixels)
    n = len(pixels)
    cov = np.full((n, 2, 2), np.nan)
    if not valid.any():
        return ground, cov, valid
    J_x = jacobian(lambda xs: to_ground(homography_from_control(xs, control_px), pixels)[0].reshape(-1),
                   x).reshape(n, 2, 8)                    # ∂ground/∂x
    J_px = ground_per_pixel(H, pixels)
    cov = J_x @ cov_x @ J_x.transpose(0, 2, 1) + pixel_sigma_px ** 2 * J_px @ J_px.transpose(0, 2, 1)
    cov[~valid] = np.nan
    return ground, cov, valid


def locate_on_ground(pose_vector: np.ndarray, pose_cov: np.ndarray, camera: CameraModel, pixels: np.ndarray,
                     ground: Ground = FLAT, pixel_sigma_px: float = 1.0, max_range_m: float = DEFAULT_RANGE_M
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Ground points (N, 3) ENU m of pixels (N, 2) by intersecting their rays with the ground itself (a
    terrain, not its homography), their covariances (N, 2, 2) over (east, north) from the pose's (6×6:
    m, deg) and the pixel noise, and why not (N,) (:data:`geometry.ground.HIT` where located)."""
    pixels = np.asarray(pixels, np.float64).reshape(-1, 2)
    points, why, centre, directions = meet_ground(pose_vector, camera, pixels, ground, max_range_m)
    n = len(pixels)
    cov = np.full((n, 2, 2), np.nan)
    hit = why == HIT
    if not hit.any():
        return points, cov, why
    J_hit = hit_jacobians(points[hit], centre, ground)
    t = np.linalg.norm(points[hit] - centre, axis=1) / np.linalg.norm(directions[hit], axis=1)
    J = np.zeros((int(hit.sum()), 3, 8))                   # ∂X/∂(pose 6, pixel 2)
    J[:, :, :3] = J_hit
    rays = camera.rays(pixels[hit])
    R = camera_pose(pose_vector, camera).R_world_from_cam
    for k in range(3, 6):
        delta = np.zeros(6)
        delta[k] = 0.01
        turned = (rays @ camera_pose(pose_vector + delta, camera).R_world_from_cam.T
                  - rays @ camera_pose(pose_vector - delta, camera).R_world_from_cam.T) / 0.02
        J[:, :, k] = np.einsum("nij,nj->ni", J_hit, t[:, None] * turned)
    for k in range(2):                                     # a pixel's step turns its ray by K⁻¹'s column
        J[:, :, 6 + k] = np.einsum("nij,j->ni", J_hit, R @ camera.K_inv[:, k]) * t[:, None]
    Sigma = np.zeros((8, 8))
    Sigma[:6, :6] = pose_cov
    Sigma[6:, 6:] = np.eye(2) * pixel_sigma_px ** 2
    J_en = J[:, :2, :]
    cov[hit] = J_en @ Sigma @ J_en.transpose(0, 2, 1)
    return points, cov, why


def to_ground(H: np.ndarray, pixels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Ground points (N, 2) under H_ground_from_image (normalised as :func:`ground_side` says) of pixels
    (N, 2), and the mask (N,) of those on the ground side of the horizon (the others NaN)."""
    homogeneous = np.column_stack([pixels, np.ones(len(pixels))]) @ np.asarray(H, np.float64).T
    valid = homogeneous[:, 2] > 1e-9 * np.abs(np.asarray(H, np.float64)[2]).max()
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


def homography_covariance(x: np.ndarray, cov_x: np.ndarray, control_px: np.ndarray) -> np.ndarray:
    """Covariance (9×9) of the row-major entries of H_ground_from_image (H[2, 2] = ±1) from that of x."""
    J = jacobian(lambda xs: homography_from_control(xs, control_px).ravel(), x)
    cov = J @ cov_x @ J.T
    return 0.5 * (cov + cov.T)


def locate_by_homography(H_ground_from_image: np.ndarray, h_cov: np.ndarray, pixels: np.ndarray
                         ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Ground points (N, 2) and covariances (N, 2, 2) of pixels (N, 2) under a GeoReference's homography
    and the covariance (9×9) of its entries, and the mask (N,) of those on the ground side of the
    horizon (the others NaN)."""
    H = np.asarray(H_ground_from_image, np.float64)
    pixels = np.asarray(pixels, np.float64).reshape(-1, 2)
    ground, valid = to_ground(H, pixels)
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
