"""Front geometry in one visual frame: the fire base on the terrain, the flame tips, and the flames'
height and length (the 3-D fire model of the COMETS authors).

The camera is recovered from the frame's geo-reference: ``H_image_from_ground`` = K [r1 r2 t] on the
ground plane, so K and H give the whole projection P (:func:`projection_from_homography`).

The flame mask is cut into slices ``slice_px`` wide along the image direction of the world's vertical
at the fire (toward its vanishing point); a slice holds one run of flame pixels per flame it crosses.
A run's lowest pixel stands on the fire base, its highest is on the flame's outline. A flame's tip is
the run highest above its base within ``tip_window_m`` of front either side (the flame's apex; the
other runs cross its sloping sides). The base is on the ground, so the ground homography places it;
the flame stands on it and leans along the front's normal n (downwind or upslope), so its tip is
``base + a n + h up``: the tip pixel's ray fixes the lean ``a`` and the height ``h`` (two equations,
linear). The sign of n changes neither h nor the length sqrt(a² + h²). The frame's flame height and
length are the medians over its tips.

Pure numpy/OpenCV: masks, homographies and K in; pixels, ground points and metres out.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from aiip_core.georef import to_ground
from geometry.ground import Plane


@dataclass(frozen=True)
class FrontParams:
    slice_px: float = 2.0            # width of the slices across the vertical
    gap_px: float = 2.0              # a run of flame pixels ends at a gap wider than this along the slice
    min_run_px: float = 3.0          # a run must span this many pixels (along the vertical) to count
    min_px_per_m: float = 3.0        # below this many pixels per metre of height the frame gives no size
    tip_window_m: float = 0.5        # a tip is the highest run within this much front either side


@dataclass(frozen=True)
class FrontGeometry:
    """One frame's flame tips: ``base_px``/``top_px`` (N, 2) pixels, ``base_enu_m`` (N, 2) on the ground,
    ``height_m``/``length_m`` (N,) (NaN where the view is too steep or far to size the flames)."""

    base_px: np.ndarray
    top_px: np.ndarray
    base_enu_m: np.ndarray
    height_m: np.ndarray
    length_m: np.ndarray
    px_per_m: float

    @staticmethod
    def empty(px_per_m: float = 0.0) -> FrontGeometry:
        none = np.zeros((0, 2))
        return FrontGeometry(none, none, none, np.zeros(0), np.zeros(0), px_per_m)


def projection_from_homography(H_image_from_ground: np.ndarray, K: np.ndarray, ground: Plane = Plane(),
                               visible_px: tuple[float, float] = (0.0, 0.0)) -> np.ndarray:
    """The 3×4 projection P of world (east, north, up) metres to homogeneous pixels, from the homography
    of the ground plane ``up = up_m + slope · (east, north)`` into the image and the intrinsics K;
    ``visible_px`` is a pixel that sees the ground (it fixes the sign).

    The homography is K [R a, R b, R c + t] up to scale, with a = (1, 0, slope_e) and b = (0, 1, slope_n)
    the plane's steps east and north, c = (0, 0, up_m) its point above the origin: R is the rotation that
    best takes a, b and a × b to the homography's scaled columns (Kabsch), t what remains."""
    B = np.linalg.solve(np.asarray(K, np.float64), np.asarray(H_image_from_ground, np.float64))
    a = np.array([1.0, 0.0, ground.slope[0]])
    b = np.array([0.0, 1.0, ground.slope[1]])
    scale = 0.5 * (np.linalg.norm(B[:, 0]) / np.linalg.norm(a) + np.linalg.norm(B[:, 1]) / np.linalg.norm(b))
    seen = np.linalg.solve(H_image_from_ground, np.array([visible_px[0], visible_px[1], 1.0]))
    if (B @ (seen / seen[2]))[2] * scale < 0:
        scale = -scale                                   # the ground must be in front of the camera
    u, v = B[:, 0] / scale, B[:, 1] / scale
    U, _, Vt = np.linalg.svd(np.column_stack([u, v, np.cross(u, v)]) @ np.column_stack([a, b, np.cross(a, b)]).T)
    R = U @ np.diag([1.0, 1.0, np.linalg.det(U @ Vt)]) @ Vt
    t = B[:, 2] / scale - R @ np.array([0.0, 0.0, ground.up_m])
    return np.asarray(K, np.float64) @ np.column_stack([R, t])


def _boxed(mask: np.ndarray) -> tuple[np.ndarray, int, int]:
    """A mask (H, W) bool cut to the box of its set pixels (a frame's fire covers little of it), and the
    box's corner (x0, y0) in the frame."""
    mask = np.ascontiguousarray(mask, bool)
    x, y, w, h = cv2.boundingRect(mask.view(np.uint8))
    return mask[y:y + h, x:x + w], x, y


def _set_pixels(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(ys, xs) of the set pixels of a mask (H, W) bool, in np.nonzero's order, looked for in their box."""
    box, x0, y0 = _boxed(mask)
    ys, xs = np.nonzero(box)
    return ys + y0, xs + x0


def vertical_in_image(P: np.ndarray, ground_enu_m: np.ndarray, ground: Plane = Plane()) -> tuple[np.ndarray, float]:
    """Unit image direction (2,) in which the world's vertical rises at a ground point (2,) (east, north,
    on ``ground``), and how many pixels a metre of height spans there."""
    up = float(ground.height_at(np.asarray(ground_enu_m, np.float64)[None])[0])
    base = P @ np.array([ground_enu_m[0], ground_enu_m[1], up, 1.0])
    above = P @ np.array([ground_enu_m[0], ground_enu_m[1], up + 1.0, 1.0])
    d = above[:2] / above[2] - base[:2] / base[2]
    length = float(np.linalg.norm(d))
    return d / max(length, 1e-12), length


def vertical_at(mask: np.ndarray, K: np.ndarray, H_ground_from_image: np.ndarray, ground: Plane = Plane()
                ) -> tuple[np.ndarray, np.ndarray, float]:
    """(P, up, px_per_m) at the centre of ``mask`` (H, W) bool, not empty: the camera's projection (3×4),
    the image direction (2,) of the world's vertical there and the pixels a metre of height spans."""
    ys, xs = _set_pixels(mask)
    H = np.asarray(H_ground_from_image, np.float64)
    P = projection_from_homography(np.linalg.inv(H), K, ground, visible_px=(xs.mean(), ys.max()))
    centre = np.array([[xs.mean(), ys.mean()]])
    up, px_per_m = vertical_in_image(P, to_ground(H, centre)[0][0], ground)
    return P, up, px_per_m


def standing_edge(flames: np.ndarray, fire: np.ndarray, up: np.ndarray) -> np.ndarray:
    """The pixels (H, W) bool of ``flames`` with no fire (``fire`` ⊇ flames) just below them along the
    vertical ``up`` (2,): where flames stand on the ground seen beside them (and their sides slope down
    to it); not the gaps inside a wall of flames."""
    dx, dy = int(round(-up[0])), int(round(-up[1]))      # one pixel down the vertical
    h, w = flames.shape
    below = np.zeros_like(flames)
    below[max(0, -dy):h - max(0, dy), max(0, -dx):w - max(0, dx)] = \
        fire[max(0, dy):h - max(0, -dy), max(0, dx):w - max(0, -dx)]
    return flames & ~below


def flame_runs(fire: np.ndarray, flames: np.ndarray, up: np.ndarray, params: FrontParams = FrontParams()
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Runs of fire pixels in the slices of ``fire`` (H, W) bool along the image direction ``up`` (2,)
    that hold flames (``flames`` (H, W) bool): (base_px (N, 2): the run's lowest fire pixel, top_px
    (N, 2): its highest flame pixel, slice index (N,))."""
    ys, xs = _set_pixels(fire)
    if len(xs) == 0:
        return np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0, int)
    points = np.column_stack([xs, ys]).astype(np.float64)
    along = points @ up
    slices = np.floor(points @ np.array([-up[1], up[0]]) / params.slice_px).astype(int)
    order = np.lexsort((along, slices))
    slices, along, points = slices[order], along[order], points[order]
    is_flame = flames[points[:, 1].astype(int), points[:, 0].astype(int)]
    run = np.cumsum(np.r_[True, (slices[1:] != slices[:-1]) | (np.diff(along) > params.gap_px)]) - 1
    starts = np.flatnonzero(np.r_[True, run[1:] != run[:-1]])
    top = np.full(len(starts), -1)
    np.maximum.at(top, run[is_flame], np.flatnonzero(is_flame))     # sorted by along: the last flame pixel
    kept = (top >= 0)
    kept[kept] = along[top[kept]] - along[starts[kept]] + 1 >= params.min_run_px
    return points[starts[kept]], points[top[kept]], slices[starts[kept]]


def tips(rise_px: np.ndarray, slices: np.ndarray, window_slices: int) -> np.ndarray:
    """(N,) bool: the runs that rise highest (``rise_px``) among the runs of the slices within
    ``window_slices`` either side."""
    if len(slices) == 0:
        return np.zeros(0, bool)
    offset = slices.min()
    highest = np.full((1, slices.max() - offset + 1), -1e9, np.float32)
    np.maximum.at(highest[0], slices - offset, rise_px.astype(np.float32))
    around = cv2.dilate(highest, np.ones((1, 2 * window_slices + 1), np.uint8),
                        borderType=cv2.BORDER_CONSTANT, borderValue=-1e9)[0]
    return rise_px.astype(np.float32) >= around[slices - offset]


def flame_bases(flames: np.ndarray, up: np.ndarray, tops_px: np.ndarray, bottom_px: float = 1.5) -> np.ndarray:
    """The base (N, 2) of the flame whose tip is each of ``tops_px`` (N, 2): the centre of the bottom
    edge (within ``bottom_px`` of its lowest pixel along ``up``) of its connected flame region."""
    box, x0, y0 = _boxed(flames)                                      # labelled in the flames' box only
    count, labels = cv2.connectedComponents(box.view(np.uint8), connectivity=8)
    ys, xs = np.nonzero(box)
    label = labels[ys, xs]
    ys, xs = ys + y0, xs + x0
    along = xs * up[0] + ys * up[1]
    lowest = np.full(count, np.inf)
    np.minimum.at(lowest, label, along)
    bottom = along <= lowest[label] + bottom_px
    sums = np.zeros((count, 3))
    np.add.at(sums, label[bottom], np.column_stack([xs[bottom], ys[bottom], np.ones(bottom.sum())]))
    of_tip = labels[tops_px[:, 1].astype(int) - y0, tops_px[:, 0].astype(int) - x0]
    return sums[of_tip, :2] / sums[of_tip, 2:]


def front_normal(base_enu_m: np.ndarray) -> np.ndarray:
    """Unit horizontal normal (2,) of the line the base points (N, 2) follow (their principal axis)."""
    centred = base_enu_m - base_enu_m.mean(axis=0)
    _, _, vt = np.linalg.svd(centred, full_matrices=False)
    return np.array([-vt[0, 1], vt[0, 0]])


def lean_and_heights(P: np.ndarray, base_enu_m: np.ndarray, top_px: np.ndarray, normal: np.ndarray,
                     ground: Plane = Plane(), max_residual_px: float = 3.0) -> tuple[float, np.ndarray]:
    """The lean ``a`` (m, along ``normal`` (2,)) the flames of one front share, and each one's height
    (N,) m, that put flames standing on ``base_enu_m`` (N, 2) with their tips on ``top_px`` (N, 2):
    linear least squares over every tip (2 equations each, N + 1 unknowns), the worst tip left out
    while one fits worse than ``max_residual_px`` (at most half of them). NaN where it is left out."""
    n = len(base_enu_m)
    X = np.column_stack([base_enu_m, ground.height_at(base_enu_m), np.ones(n)]) @ P.T     # (N, 3)
    lean, rise = P @ np.array([normal[0], normal[1], 0.0, 0.0]), P[:, 2]
    # tip × P (X + a n + h up) = 0: rows (0, -1, y) and (1, 0, -x) of the cross product, over the depth
    rows = np.stack([np.column_stack([np.zeros(n), -np.ones(n), top_px[:, 1]]),
                     np.column_stack([np.ones(n), np.zeros(n), -top_px[:, 0]])], axis=1) / X[:, 2, None, None]
    A = np.zeros((2 * n, n + 1))
    A[:, 0] = (rows @ lean).ravel()
    A[np.arange(2 * n), 1 + np.repeat(np.arange(n), 2)] = (rows @ rise).ravel()
    b = -np.einsum("nij,nj->ni", rows, X).ravel()
    used = np.ones(n, bool)
    while True:                                      # drop the worst tip while one fits badly
        columns = np.r_[True, used]
        equations = np.repeat(used, 2)
        if used.sum() < 2:
            return float("nan"), np.full(n, np.nan)
        solution = np.full(n + 1, np.nan)
        solution[columns] = np.linalg.lstsq(A[np.ix_(equations, columns)], b[equations], rcond=None)[0]
        residual = np.abs(A[:, columns] @ solution[columns] - b).reshape(n, 2).max(axis=1)
        worst = int(np.argmax(np.where(used, residual, -1.0)))
        if residual[worst] <= max_residual_px or used.sum() <= n // 2:
            break
        used[worst] = False
    heights = np.where(used, solution[1:], np.nan)
    return float(solution[0]), heights


def front_geometry(fire: np.ndarray, flames: np.ndarray, K: np.ndarray, H_ground_from_image: np.ndarray,
                   ground: Plane = Plane(), params: FrontParams = FrontParams()) -> FrontGeometry:
    """The flame tips of one frame's fire and flame masks (H, W) bool, their bases on the ground and
    their size."""
    if flames.sum() < params.min_run_px:
        return FrontGeometry.empty()
    H = np.asarray(H_ground_from_image, np.float64)
    P, up, px_per_m = vertical_at(flames, K, H, ground)
    if not np.isfinite(px_per_m):                   # NaN with ``up``: the flames' centre is off the ground
        return FrontGeometry.empty()
    base_px, top_px, slices = flame_runs(fire, flames, up, params)
    if len(base_px) == 0:
        return FrontGeometry.empty(px_per_m)
    rise = (top_px - base_px) @ up
    window = max(1, int(round(params.tip_window_m * px_per_m / params.slice_px)))
    tip = tips(rise, slices, window)
    # the tip's own flame must stand on the fire base (not be a tip showing over a nearer flame)
    run_base_px, top_px = base_px[tip], top_px[tip]
    base_px = flame_bases(flames, up, top_px)
    standing = np.abs((base_px - run_base_px) @ up) <= params.gap_px
    base_enu, on_ground = to_ground(H, base_px)
    kept = standing & on_ground
    base_px, top_px, base_enu = base_px[kept], top_px[kept], base_enu[kept]
    if px_per_m < params.min_px_per_m or len(base_enu) < 2:
        nan = np.full(len(base_px), np.nan)
        return FrontGeometry(base_px, top_px, base_enu, nan, nan.copy(), px_per_m)
    lean, heights = lean_and_heights(P, base_enu, top_px, front_normal(base_enu), ground)
    height = np.where(heights > 0, heights, np.nan)
    length = np.hypot(lean, height)
    return FrontGeometry(base_px, top_px, base_enu, height, length, px_per_m)
