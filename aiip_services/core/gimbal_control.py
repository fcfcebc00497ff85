"""Camera orientation control: pan and tilt that bring a tracked pixel to the image centre.

The pixel's ray is taken into the gimbal's base frame (through the camera's
current pan, tilt and mount, :mod:`bbcs.camera` conventions), and the pan and
tilt that point the optical axis along it are solved for directly (no small-angle
approximation, so it holds at nadir too). The command moves a fraction ``gain``
of the way there, no faster than the unit's rate over the time to the next frame,
within its limits.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bbcs.camera import r_body_from_camera, r_ned_from_body


@dataclass(frozen=True)
class GimbalLimits:
    pan_deg: tuple[float, float] = (-180.0, 180.0)
    tilt_deg: tuple[float, float] = (-90.0, 0.0)
    max_rate_dps: float = 30.0


def angles_towards(K: np.ndarray, pan_deg: float, tilt_deg: float, pixel: tuple[float, float],
                   mount_rpy_deg=(0.0, 0.0, 0.0)) -> tuple[float, float]:
    """(pan, tilt) in degrees that put ``pixel`` (x, y) of the current view on the optical axis."""
    ray_cam = np.linalg.solve(np.asarray(K, np.float64), np.array([pixel[0], pixel[1], 1.0]))
    ray_body = r_body_from_camera(pan_deg, tilt_deg, mount_rpy_deg) @ ray_cam
    ray = r_ned_from_body(*mount_rpy_deg).T @ ray_body          # in the gimbal's base (mount) frame, FRD
    ray /= np.linalg.norm(ray)
    tilt = -np.degrees(np.arcsin(np.clip(ray[2], -1.0, 1.0)))
    pan = np.degrees(np.arctan2(ray[1], ray[0])) if np.hypot(ray[0], ray[1]) > 1e-9 else pan_deg
    return float(pan), float(tilt)


def next_command(current: tuple[float, float], target: tuple[float, float], limits: GimbalLimits,
                 dt_s: float, gain: float = 0.8) -> tuple[float, float]:
    """The (pan, tilt) to command now: toward ``target`` by ``gain``, rate-limited over ``dt_s``, within
    limits; pan takes the short way round when the limits allow it."""
    pan, tilt = current
    turn = (target[0] - pan + 180.0) % 360.0 - 180.0
    if not limits.pan_deg[0] <= pan + turn <= limits.pan_deg[1]:
        turn = target[0] - pan                                   # the long way, inside the limits
    step = limits.max_rate_dps * max(dt_s, 0.0)
    pan += float(np.clip(gain * turn, -step, step))
    tilt += float(np.clip(gain * (target[1] - tilt), -step, step))
    return float(np.clip(pan, *limits.pan_deg)), float(np.clip(tilt, *limits.tilt_deg))
