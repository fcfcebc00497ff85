"""Geo-reference refined by tracking: a Kalman filter over a camera's frame sequence.

After the homography-based filters of the COMETS authors, with the state in
metres: the ground positions ``x`` (8,) of the four control pixels of
:mod:`.georef` (a homography can be rebuilt from them). The control pixels are
chosen at the first telemetry update where they see the ground (for an oblique
camera, below the horizon) and kept; when a later view no longer sees the ground
through them, the state is carried over to new ones.

- **Predict** with the stabiliser's frame-to-frame homography: the control
  pixels of the new frame map into the previous one (``H_prev_from_cur``),
  whose ground homography places them; the uncertainty of that image motion
  (from its residual and support) is the process noise.
- **Update** with the telemetry's view of the frame. Its errors are of two
  kinds. Attitude noise, the camera's unmodelled vibration and the white part
  of GPS noise change from sample to sample: tracking averages them out, and
  the filter's covariance ``P`` is theirs. The slowly varying GPS error (a
  first-order Gauss-Markov bias ``b`` of time constant ``gps_tau_s``) is common
  to every frame of the filter's memory: no number of frames averages it, so it
  is not filtered but *considered*: every telemetry view is corrected by the
  current bias estimate ``b_hat`` and the stated covariance adds the bias's
  remaining uncertainty ``B`` (:attr:`GeoFilter.cov_x`). How a GPS error moves
  the ground is exact and attitude-free (:func:`bias_effect`).
- **Update** with ground control: landmarks of known position found in the
  frame. They correct ``x`` directly and, being free of the GPS bias, estimate
  it (``b_hat``, ``B``), which then corrects the telemetry while it lasts.

Pure numpy; one :class:`GeoFilter` per camera stream.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from aiip_core.georef import (FLAT, GeorefFailure, PoseSample, choose_control, control_from_pose,
                                       ground_per_pixel, homography_from_control, jacobian, pose_jacobian,
                                       position_effect, to_ground)
from geometry.camera import CameraModel
from geometry.ground import DEFAULT_RANGE_M, Ground


@dataclass(frozen=True)
class GeoFilterParams:
    gps_tau_s: float = 60.0                 # correlation time of the GPS error
    gps_correlated_fraction: float = 0.95   # share of the position variance that is slowly varying
    camera_jitter_deg: float = 0.5          # vibration of the camera about the IMU's attitude, 1 σ per axis
    motion_floor_px: float = 0.2            # least error of a frame-to-frame homography at the control pixels
    prior_m: float = 1e3                    # 1 σ of the state before the first telemetry update


class GeoFilter:
    """``x`` (8,) control ground positions (m) with the covariance ``P`` (8×8) of its averaging errors;
    ``b_hat`` (3,) the GPS bias estimate with covariance ``B`` (3×3)."""

    def __init__(self, camera: CameraModel, params: GeoFilterParams = GeoFilterParams(), ground: Ground = FLAT,
                 max_range_m: float = DEFAULT_RANGE_M) -> None:
        self.camera = camera
        self.params = params
        self.ground = ground
        self.max_range_m = max_range_m
        self.control_px: np.ndarray | None = None     # the control pixels x is the ground of
        self.x: np.ndarray | None = None
        self.P = np.eye(8) * params.prior_m ** 2
        self.b_hat = np.zeros(3)
        self.B: np.ndarray | None = None            # set from the first telemetry's covariance
        self.stamp_ns: int | None = None
        self.camera_enu_m: np.ndarray | None = None  # the latest telemetry position

    @property
    def ready(self) -> bool:
        return self.x is not None

    @property
    def cov_x(self) -> np.ndarray:
        """The stated covariance of x (8×8): averaging errors plus the GPS bias's uncertainty."""
        J = position_effect(self.x.reshape(4, 2), self.camera_enu_m, self.ground)
        return self.P + J @ self.B @ J.T

    @property
    def H_ground_from_image(self) -> np.ndarray:
        return homography_from_control(self.x, self.control_px)

    def predict(self, H_prev_from_cur: np.ndarray, stamp_ns: int, motion_sigma_px: float) -> None:
        """Carry the state to a new frame through the image motion (3×3) from the previous one;
        ``motion_sigma_px`` is that motion's error at the control pixels, 1 σ."""
        if self.x is None:
            return
        previous = homography_from_control(self.x, self.control_px)
        moved = _transform(H_prev_from_cur, self.control_px)              # control pixels, in the previous frame

        def carried(x: np.ndarray) -> np.ndarray:
            return to_ground(homography_from_control(x, self.control_px), moved)[0].reshape(-1)

        new_x = carried(self.x)
        if not np.isfinite(new_x).all():
            return                                  # the motion sends a control pixel past the horizon: keep the state
        F = jacobian(carried, self.x, central=False)
        J_px = ground_per_pixel(previous, moved)                          # (4, 2, 2)
        sigma = max(motion_sigma_px, self.params.motion_floor_px)
        Q = np.zeros((8, 8))
        for i in range(4):
            Q[2 * i:2 * i + 2, 2 * i:2 * i + 2] = sigma ** 2 * J_px[i] @ J_px[i].T
        self.x, self.P = new_x, F @ self.P @ F.T + Q
        self._age_bias(stamp_ns)

    def _age_bias(self, stamp_ns: int) -> None:
        """The bias estimate decays, and its uncertainty returns, as a Gauss-Markov process."""
        if self.stamp_ns is not None and self.B is not None:
            phi = np.exp(-max(0.0, (stamp_ns - self.stamp_ns) / 1e9) / self.params.gps_tau_s)
            self.b_hat = phi * self.b_hat
            self.B = phi ** 2 * self.B + (1 - phi ** 2) * self._bias_prior
        self.stamp_ns = stamp_ns

    def update_telemetry(self, pose: PoseSample) -> GeorefFailure | None:
        """Fuse the telemetry's view of the current frame (a pose interpolated to its exposure)."""
        z = None if self.control_px is None else control_from_pose(pose.vector, self.camera, self.ground,
                                                                   self.control_px, self.max_range_m)
        if not isinstance(z, np.ndarray):          # first view, or the control pixels no longer see the ground
            chosen = choose_control(pose.vector, self.camera, self.ground, self.max_range_m)
            if isinstance(chosen, GeorefFailure):
                return chosen
            self._rebase(chosen)
            z = control_from_pose(pose.vector, self.camera, self.ground, self.control_px, self.max_range_m)
            if isinstance(z, GeorefFailure):
                return z
        J = pose_jacobian(pose.vector, self.camera, self.ground, self.control_px, self.max_range_m)
        f = self.params.gps_correlated_fraction
        position = pose.cov[:3, :3]
        attitude = pose.cov[3:, 3:] + np.eye(3) * self.params.camera_jitter_deg ** 2
        R = J[:, :3] @ ((1 - f) * position) @ J[:, :3].T + J[:, 3:] @ attitude @ J[:, 3:].T + np.eye(8) * 1e-4
        if self.B is None:
            self._bias_prior = f * position
            self.B = self._bias_prior.copy()
        self.camera_enu_m = pose.position_enu_m - self.b_hat
        if self.x is None:
            self.x = z
        self._age_bias(pose.stamp_ns)
        corrected = z - position_effect(z.reshape(4, 2), pose.position_enu_m, self.ground) @ self.b_hat
        S = self.P + R
        K = np.linalg.solve(S, self.P).T
        self.x = self.x + K @ (corrected - self.x)
        self.P = _joseph(self.P, K, np.eye(8), R)
        return None

    def _rebase(self, control_px: np.ndarray) -> None:
        """Carry the state over to other control pixels (4, 2) of the same frame, through its homography."""
        if self.x is None or self.control_px is None:
            self.control_px = control_px
            return

        def moved(x: np.ndarray) -> np.ndarray:
            return to_ground(homography_from_control(x, self.control_px), control_px)[0].reshape(-1)

        new_x = moved(self.x)
        if np.isfinite(new_x).all():
            F = jacobian(moved, self.x, central=False)
            self.x, self.P = new_x, F @ self.P @ F.T
        else:                                       # the new ones are past the old homography's horizon: start again
            self.x, self.P = None, np.eye(8) * self.params.prior_m ** 2
        self.control_px = control_px

    def update_landmarks(self, pixels: np.ndarray, ground_m: np.ndarray, pixel_sigma_px: float = 1.0,
                         survey_sigma_m: float = 0.05, gate: float = 9.21) -> np.ndarray:
        """Fuse landmarks found at ``pixels`` (M, 2) whose ground positions (M, 2) are known; return the
        mask (M,) of those used. A sighting whose squared Mahalanobis distance from its prediction
        exceeds ``gate`` (99 % for 2 degrees of freedom) is taken for a false match and left out.

        The error of x is (averaging error w) + (bias effect) @ (b - b_hat); both are updated jointly
        from the landmarks (iterated: the prediction may be metres off)."""
        pixels = np.asarray(pixels, np.float64).reshape(-1, 2)
        ground_m = np.asarray(ground_m, np.float64).reshape(-1, 2)
        used = np.zeros(len(pixels), bool)
        if self.x is None or len(pixels) == 0:
            return used

        def located(x: np.ndarray) -> np.ndarray:
            return to_ground(homography_from_control(x, self.control_px), pixels)[0].reshape(-1)

        predicted = located(self.x)
        if not np.isfinite(predicted).all():
            return used
        J_b = position_effect(self.x.reshape(4, 2), self.camera_enu_m, self.ground)
        prior = np.zeros((11, 11))
        prior[:8, :8], prior[8:, 8:] = self.P, self.B
        J_px = ground_per_pixel(homography_from_control(self.x, self.control_px), pixels)
        R = np.eye(2 * len(pixels)) * survey_sigma_m ** 2
        for i in range(len(pixels)):
            R[2 * i:2 * i + 2, 2 * i:2 * i + 2] += pixel_sigma_px ** 2 * J_px[i] @ J_px[i].T
        A = jacobian(located, self.x, central=False)                                   # (2M, 8)
        M = np.hstack([A, A @ J_b])                                      # residual as a function of (w, b error)
        residual = ground_m.reshape(-1) - predicted
        S = M @ prior @ M.T + R
        for i in range(len(pixels)):
            block = slice(2 * i, 2 * i + 2)
            used[i] = residual[block] @ np.linalg.solve(S[block, block], residual[block]) <= gate
        if not used.any():
            return used
        rows = np.repeat(used, 2)
        R, target = R[np.ix_(rows, rows)], ground_m.reshape(-1)[rows]
        # iterated update (Gauss-Newton): the prediction may be metres off, where A is not quite right
        delta = np.zeros(11)
        for _ in range(2):
            x = self.x + delta[:8] + J_b @ delta[8:]
            A = jacobian(located, x, central=False)[rows]
            M = np.hstack([A, A @ J_b])
            K = np.linalg.solve(M @ prior @ M.T + R, M @ prior).T
            delta = K @ (target - located(x)[rows] + M @ delta)
        joint = _joseph(prior, K, M, R)
        # x moves by the whole estimated error; the bias estimate takes its part
        self.x = self.x + delta[:8] + J_b @ delta[8:]
        self.b_hat = self.b_hat - delta[8:]
        # the whole error of x stays in P (its correlation with the bias's is not kept): cov_x then counts
        # the bias's share twice, which errs on the safe side
        T = np.hstack([np.eye(8), J_b])
        self.P = T @ joint @ T.T
        self.B = joint[8:, 8:]
        return used


def telemetry_only(pose: PoseSample, camera: CameraModel, params: GeoFilterParams = GeoFilterParams(),
                   ground: Ground = FLAT, max_range_m: float = DEFAULT_RANGE_M
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray] | GeorefFailure:
    """One frame's geo-reference from its telemetry alone: the control pixels (4, 2) chosen for the
    pose, their ground positions x (8,) and its covariance (8×8), with the camera's vibration counted
    as attitude noise."""
    control_px = choose_control(pose.vector, camera, ground, max_range_m)
    if isinstance(control_px, GeorefFailure):
        return control_px
    x = control_from_pose(pose.vector, camera, ground, control_px, max_range_m)
    if isinstance(x, GeorefFailure):
        return x
    J = pose_jacobian(pose.vector, camera, ground, control_px, max_range_m)
    cov = pose.cov.copy()
    cov[3:, 3:] += np.eye(3) * params.camera_jitter_deg ** 2
    return control_px, x, J @ cov @ J.T + np.eye(8) * 1e-4


def _joseph(P: np.ndarray, K: np.ndarray, M: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Joseph-form covariance update: valid for any gain, stays symmetric positive."""
    I_KM = np.eye(len(P)) - K @ M
    updated = I_KM @ P @ I_KM.T + K @ R @ K.T
    return 0.5 * (updated + updated.T)


def _transform(H: np.ndarray, points: np.ndarray) -> np.ndarray:
    p = np.column_stack([points, np.ones(len(points))]) @ H.T
    return p[:, :2] / p[:, 2:]
