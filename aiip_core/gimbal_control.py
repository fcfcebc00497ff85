"""Camera orientation control: pan and tilt that bring a tracked pixel to the image centre, on a path
that keeps it in view.

The pixel's ray is taken into the gimbal's base frame (through the camera's current pan, tilt and
mount, :mod:`geometry.camera` conventions); the pan and tilt that point the optical axis along it are
solved for directly (no small-angle approximation). Going there in a straight line is not always
possible: near nadir a two-axis unit must pan far (up to 180°) before tilting toward an object
behind or beside it, and the pan turns the view about its centre, which takes an object far from
the centre out of the frame. So the path is planned: on a grid of (pan, tilt) within the unit's
limits, the cells where the ray projects inside the frame (with a margin) are the free space, and a
breadth-first wavefront from the current angles gives the fewest steps to each (both axes move at
the unit's rate at once, so a diagonal step costs one). The cell headed for is the one that best
trades the swing to get there against the object's remaining distance from the image centre
(``swing_deg_per_px``); of the equally short ways there, the one keeping the object nearer the
centre; the command is as far along it as the rate allows until the next frame. Once there, the
command is the exact angles (a fraction ``gain`` of the way), or no move when they are a long swing
away (near nadir, where a few pixels can take a half turn of the pan).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from geometry.camera import GimbalLimits, r_body_from_camera, r_ned_from_body, rot_y, rot_z, R_BODY_FROM_CAM0


@dataclass(frozen=True)
class SteeringParams:
    grid_deg: float = 2.0              # planning grid of (pan, tilt)
    margin_frac: float = 0.1           # the object kept this far inside the frame (fraction of its smaller side)
    gain: float = 0.8                  # fraction of the way to the exact angles, once the path is done
    swing_deg_per_px: float = 3.0      # degrees of swing worth one pixel nearer the image centre


def ray_in_base(K: np.ndarray, pan_deg: float, tilt_deg: float, pixel: tuple[float, float],
                mount_rpy_deg=(0.0, 0.0, 0.0)) -> np.ndarray:
    """Unit ray (3,) of ``pixel`` (x, y) in the gimbal's base (mount) frame, FRD."""
    ray_cam = np.linalg.solve(np.asarray(K, np.float64), np.array([pixel[0], pixel[1], 1.0]))
    ray = r_ned_from_body(*mount_rpy_deg).T @ r_body_from_camera(pan_deg, tilt_deg, mount_rpy_deg) @ ray_cam
    return ray / np.linalg.norm(ray)


def angles_towards(K: np.ndarray, pan_deg: float, tilt_deg: float, pixel: tuple[float, float],
                   mount_rpy_deg=(0.0, 0.0, 0.0)) -> tuple[float, float]:
    """(pan, tilt) in degrees that put ``pixel`` (x, y) of the current view on the optical axis."""
    ray = ray_in_base(K, pan_deg, tilt_deg, pixel, mount_rpy_deg)
    tilt = -np.degrees(np.arcsin(np.clip(ray[2], -1.0, 1.0)))
    pan = np.degrees(np.arctan2(ray[1], ray[0])) if np.hypot(ray[0], ray[1]) > 1e-9 else pan_deg
    return float(pan), float(tilt)


def project(K: np.ndarray, ray_base: np.ndarray, pans_deg: np.ndarray, tilts_deg: np.ndarray) -> np.ndarray:
    """Pixels (P, T, 2) where ``ray_base`` shows for every pan (P,) and tilt (T,); NaN behind the camera."""
    in_pan = np.stack([rot_z(p).T @ ray_base for p in pans_deg])                  # (P, 3)
    untilt = np.stack([(rot_y(t) @ R_BODY_FROM_CAM0).T for t in tilts_deg])      # (T, 3, 3)
    cam = np.einsum("tij,pj->pti", untilt, in_pan)                                # (P, T, 3)
    pixels = np.einsum("ij,ptj->pti", np.asarray(K, np.float64), cam)
    with np.errstate(divide="ignore", invalid="ignore"):
        xy = pixels[..., :2] / pixels[..., 2:]
    xy[cam[..., 2] <= 1e-6] = np.nan
    return xy


def _neighbours(reached: np.ndarray, wrap_pan: bool) -> np.ndarray:
    """Cells (P, T) at most one step (8-connected) from a reached cell; pan wraps round when ``wrap_pan``."""
    cells = reached.astype(np.uint8)
    ends = (cells[-1:], cells[:1]) if wrap_pan else (np.zeros_like(cells[:1]),) * 2
    grown = cv2.dilate(np.concatenate([ends[0], cells, ends[1]]), np.ones((3, 3), np.uint8),
                       borderType=cv2.BORDER_CONSTANT, borderValue=0)
    return grown[1:-1].astype(bool)


def wavefront(free: np.ndarray, start: tuple[int, int], wrap_pan: bool) -> np.ndarray:
    """Fewest steps (P, T) from ``start`` to every free cell; -1 where unreachable."""
    steps = np.full(free.shape, -1, np.int32)
    reached = np.zeros(free.shape, bool)
    reached[start] = True
    steps[start] = 0
    n = 0
    while True:
        n += 1
        grown = _neighbours(reached, wrap_pan) & free & ~reached
        if not grown.any():
            return steps
        steps[grown] = n
        reached |= grown


def _back_to_start(steps: np.ndarray, goal: tuple[int, int], offset: np.ndarray,
                   wrap_pan: bool) -> list[tuple[int, int]]:
    """The cells from the start to ``goal``, each one step fewer than the next; of the equally short
    ways, the one that keeps the object nearer the image centre (``offset``, px)."""
    path, (p, t) = [goal], goal
    P, T = steps.shape
    while steps[p, t] > 0:
        previous = [((p + dp) % P if wrap_pan else p + dp, t + dt) for dp in (-1, 0, 1) for dt in (-1, 0, 1)]
        previous = [(q, u) for q, u in previous if 0 <= q < P and 0 <= u < T and steps[q, u] == steps[p, t] - 1]
        p, t = min(previous, key=lambda cell: offset[cell])
        path.append((p, t))
    return path[::-1]


def steer(K: np.ndarray, size_px: tuple[int, int], current: tuple[float, float], pixel: tuple[float, float],
          limits: GimbalLimits, dt_s: float, mount_rpy_deg=(0.0, 0.0, 0.0),
          params: SteeringParams = SteeringParams()) -> tuple[float, float]:
    """The (pan, tilt) to command now, for the object at ``pixel`` of a ``size_px`` (width, height) view
    taken at ``current`` angles, with ``dt_s`` to the next frame."""
    width, height = size_px
    ray = ray_in_base(K, *current, pixel, mount_rpy_deg)
    span = limits.pan_deg[1] - limits.pan_deg[0]
    wrap_pan = span >= 360.0 - params.grid_deg
    grid = params.grid_deg
    pans = limits.pan_deg[0] + grid * np.arange(int(360.0 / grid) if wrap_pan else int(span / grid) + 1)
    tilts = limits.tilt_deg[0] + grid * np.arange(int((limits.tilt_deg[1] - limits.tilt_deg[0]) / grid) + 1)
    xy = project(K, ray, pans, tilts)
    margin = np.fmin.reduce([xy[..., 0], width - xy[..., 0], xy[..., 1], height - xy[..., 1]])
    margin = np.nan_to_num(margin, nan=-np.inf)
    offset = np.hypot(xy[..., 0] - width / 2, xy[..., 1] - height / 2)

    pan_offsets = (current[0] - pans + 180.0) % 360.0 - 180.0 if wrap_pan else current[0] - pans
    start = (int(np.argmin(np.abs(pan_offsets))), int(np.argmin(np.abs(tilts - current[1]))))
    wanted = params.margin_frac * min(width, height)
    for required in (min(wanted, margin[start]), 0.5 * min(wanted, margin[start]), 0.0):
        free = margin >= required                       # less margin only when no way keeps it (a corner)
        free[start] = True
        steps = wavefront(free, start, wrap_pan)
        cost = np.where(steps >= 0, steps * grid + params.swing_deg_per_px * offset, np.inf)
        goal = np.unravel_index(np.argmin(cost), cost.shape)
        if steps[goal] > 0 or offset[start] < wanted:
            break
    if steps[goal] > 0:
        per_frame = max(1, int(limits.max_rate_dps * max(dt_s, 0.0) / grid))
        p, t = _back_to_start(steps, (int(goal[0]), int(goal[1])), offset, wrap_pan)[min(per_frame, int(steps[goal]))]
        return float(pans[p]), float(tilts[t])
    target = angles_towards(K, *current, pixel, mount_rpy_deg)
    turn = (target[0] - current[0] + 180.0) % 360.0 - 180.0 if wrap_pan else target[0] - current[0]
    reach = limits.max_rate_dps * max(dt_s, 0.0)
    if max(abs(turn), abs(target[1] - current[1])) > 2 * reach:
        return current                                   # centred enough; the exact angles are a long swing away
    step = np.clip(params.gain * np.array([turn, target[1] - current[1]]), -reach, reach)
    pan = (current[0] + step[0] - limits.pan_deg[0]) % 360.0 + limits.pan_deg[0] if wrap_pan else current[0] + step[0]
    return float(np.clip(pan, *limits.pan_deg)), float(np.clip(current[1] + step[1], *limits.tilt_deg))
