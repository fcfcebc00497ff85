"""Navigation sensor noise: GPS position and IMU attitude errors.

GPS error per axis is a first-order Gauss-Markov process (slowly varying, as
real GPS errors are: multipath, ionosphere) plus white noise::

    b[k+1] = exp(-dt/tau) b[k] + sigma_gm sqrt(1 - exp(-2 dt/tau)) w[k]
    error  = b + sigma_white v

so its stationary standard deviation is ``sqrt(sigma_gm² + sigma_white²)``
and its autocorrelation at lag ``tau`` is ``exp(-1)`` of the correlated part.
Attitude errors are white. The covariance reported with each telemetry
sample is the stationary one.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class NoiseSpec:
    """1-σ noise levels of a vehicle's navigation sensors."""

    gps_sigma_gm_m: tuple[float, float, float] = (1.5, 1.5, 3.0)
    gps_tau_s: float = 60.0
    gps_sigma_white_m: tuple[float, float, float] = (0.3, 0.3, 0.6)
    attitude_sigma_deg: tuple[float, float, float] = (0.3, 0.3, 1.0)
    velocity_sigma_mps: float = 0.1

    @property
    def position_sigma_m(self) -> np.ndarray:
        return np.hypot(self.gps_sigma_gm_m, self.gps_sigma_white_m)

    def pose_covariance(self) -> np.ndarray:
        """6×6 over (east, north, up [m], roll, pitch, yaw [deg])."""
        return np.diag(np.concatenate([self.position_sigma_m ** 2, np.square(self.attitude_sigma_deg)]))

    def velocity_covariance(self) -> np.ndarray:
        return np.eye(3) * self.velocity_sigma_mps ** 2


class NavigationNoise:
    """The error sequence of one vehicle's GPS and IMU, reproducible from ``rng``."""

    def __init__(self, spec: NoiseSpec, rng: np.random.Generator) -> None:
        self.spec = spec
        self.rng = rng
        self._bias = rng.normal(0.0, 1.0, 3) * np.asarray(spec.gps_sigma_gm_m)

    def step(self, dt_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Advance by ``dt_s``; return (position error (3,) m, attitude error (3,) deg,
        velocity error (3,) m/s) for this sample."""
        spec = self.spec
        phi = np.exp(-dt_s / spec.gps_tau_s)
        self._bias = phi * self._bias + np.sqrt(1 - phi ** 2) * np.asarray(spec.gps_sigma_gm_m) \
            * self.rng.normal(0.0, 1.0, 3)
        position = self._bias + np.asarray(spec.gps_sigma_white_m) * self.rng.normal(0.0, 1.0, 3)
        attitude = np.asarray(spec.attitude_sigma_deg) * self.rng.normal(0.0, 1.0, 3)
        velocity = spec.velocity_sigma_mps * self.rng.normal(0.0, 1.0, 3)
        return position, attitude, velocity
