"""Robust homography from raw correspondences, with inliers and outliers.

OpenCV's USAC with MAGSAC++ scoring does the robust fit; too little support,
a degenerate configuration or an implausible result is a failure value with
a reason, not an exception. The outliers are kept: they are where moving
objects (or parallax) show up.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from aiip_core.features import grid_cell
from aiip_core.matching import MatchFailure, MatchParams, match
from aiip_core.pyramid import Pyramid, coarse_levels, rescale
from aiip_core.refinement import Matches, refine


@dataclass(frozen=True)
class HomographyFit:
    """H (3×3, normalised H[2,2] = 1) mapping points of A onto B, with the inlier mask (N,)."""

    H: np.ndarray
    inliers: np.ndarray
    matches: Matches
    residual_px: float

    @property
    def n_inliers(self) -> int:
        return int(self.inliers.sum())

    @property
    def outliers_a(self) -> np.ndarray:
        return self.matches.a[~self.inliers]

    def __bool__(self) -> bool:
        return True


@dataclass(frozen=True)
class HomographyFailure:
    reason: str

    def __bool__(self) -> bool:
        return False


def fit(a: np.ndarray, b: np.ndarray, *, threshold_px: float = 2.0, min_inliers: int = 12,
        matches: Matches | None = None, method: int = cv2.USAC_MAGSAC) -> HomographyFit | HomographyFailure:
    """Robust homography mapping a (N, 2) onto b (N, 2), by OpenCV's robust ``method``."""
    if len(a) < max(4, min_inliers):
        return HomographyFailure(f"too few correspondences ({len(a)} < {max(4, min_inliers)})")
    H, mask = cv2.findHomography(a.astype(np.float64), b.astype(np.float64), method, threshold_px,
                                 maxIters=5000, confidence=0.9999)
    if H is None or mask is None:
        return HomographyFailure("no homography fits the correspondences")
    inliers = mask.ravel().astype(bool)
    if inliers.sum() < min_inliers:
        return HomographyFailure(f"too little support: {int(inliers.sum())} inliers of {len(a)}")
    if abs(H[2, 2]) < 1e-12 or abs(np.linalg.det(H / H[2, 2])) < 1e-8:
        return HomographyFailure("degenerate homography")
    H = H / H[2, 2]
    mapped = cv2.perspectiveTransform(a.reshape(-1, 1, 2).astype(np.float64), H).reshape(-1, 2)
    residual = float(np.sqrt(np.mean(np.sum((mapped[inliers] - b[inliers]) ** 2, axis=1))))
    m = matches or Matches(a, b, np.ones(len(a)))
    return HomographyFit(H, inliers, m, residual)


def precise_fit(matches: Matches, *, threshold_px: float, min_inliers: int,
                tight_px: float = 0.5) -> HomographyFit | HomographyFailure:
    """The homography of coarse-level correspondences that holds them closest: the fit within
    ``threshold_px``, unless a fit within ``tight_px`` keeps at least half its support. A homography has
    freedom enough to bend between the ground and a compact object moving a few pixels on it (a boat, a
    vehicle), holding both within the loose threshold but neither exactly; the ground's own correspondences
    agree to a fraction of a pixel, and the tight fit finds them alone. Where the loose fit's inliers already
    agree that closely (RMS within half of ``tight_px``) it is kept as it is; where the tight fit keeps less
    (blur, relief), the loose one stands."""
    loose = fit(matches.a, matches.b, threshold_px=threshold_px, min_inliers=min_inliers, matches=matches)
    if not loose or loose.residual_px <= tight_px / 2:
        return loose
    half = max(min_inliers, math.ceil(loose.n_inliers / 2))
    tight = fit(matches.a, matches.b, threshold_px=tight_px, min_inliers=half, matches=matches, method=cv2.USAC_ACCURATE)
    return tight or loose


def widest_motion(found: HomographyFit, size: tuple[int, int], *, threshold_px: float, min_inliers: int,
                  grid: tuple[int, int] = (8, 6), motions: int = 3) -> HomographyFit:
    """Of the motions among a fit's correspondences, the one spread widest over A's frame of ``size``
    (width, height) px: the fit, then fits of what each left out (up to ``motions`` in all), judged by the
    cells of a ``grid`` their inliers reach, then by their inliers. The ground fills the view; what moves
    on it (a boat, a vehicle, its shadow) is compact, and textured enough to hold more blocks than the
    water or the plain ground around it."""
    matches = found.matches
    best, best_cells = found, _cells(matches.a[found.inliers], size, grid)
    remaining = ~found.inliers
    for _ in range(motions - 1):
        if remaining.sum() < min_inliers:
            break
        index = np.flatnonzero(remaining)
        other = precise_fit(Matches(matches.a[index], matches.b[index], matches.ncc[index]),
                            threshold_px=threshold_px, min_inliers=min_inliers)
        if not other:
            break
        inliers = np.zeros(len(matches.a), bool)
        inliers[index[other.inliers]] = True
        remaining &= ~inliers
        cells = _cells(matches.a[inliers], size, grid)
        if (cells, int(inliers.sum())) > (best_cells, best.n_inliers):
            best, best_cells = HomographyFit(other.H, inliers, matches, other.residual_px), cells
    return best


def _cells(points: np.ndarray, size: tuple[int, int], grid: tuple[int, int]) -> int:
    """How many cells of a ``grid`` (across, down) over a frame of ``size`` (width, height) hold a point."""
    return len(np.unique(grid_cell(points, size, grid)))


def prepare(gray: np.ndarray, params: MatchParams | None = None) -> Pyramid:
    """An image (H, W) uint8 ready to be matched many times (its pyramid and selections kept)."""
    params = params or MatchParams()
    return Pyramid(gray, coarse_levels(gray.shape, params.coarse_min_side_px))


def estimate(gray_a: np.ndarray | Pyramid, gray_b: np.ndarray | Pyramid, params: MatchParams | None = None, *,
             guess: np.ndarray | None = None, rng: np.random.Generator | None = None) -> HomographyFit | HomographyFailure:
    """The homography H_b_from_a (3×3) of two grey images (H, W) uint8 of the same size (or their
    :func:`prepare`-d pyramids, made with the same params).

    Tried in turn until one has ``params.enough_inliers``, keeping the best supported: (1) with a
    ``guess`` (full-resolution A to B, e.g. the motion predicted from the previous frames), the coarse
    blocks of A are searched around its prediction by warped correlation; (2) the matcher's own
    hypotheses on the coarse level; (3) the same on the next finer level (texture that blurs away on
    the coarse one); (4) at full resolution with ``params.fallback`` (strong changes of viewpoint; it
    costs ten times more, and live services go without it). Each is refined level by level down to full
    resolution (see :func:`_refine_down`); a fit whose finer levels find nothing more to hold (relief,
    blur) is that of the finest level that held, carried to full resolution.
    """
    params = params or MatchParams()
    if gray_a.shape != gray_b.shape:
        return HomographyFailure(f"the images differ in size: {gray_a.shape[::-1]} and {gray_b.shape[::-1]}")
    levels = coarse_levels(gray_a.shape, params.coarse_min_side_px)
    pyramid_a, pyramid_b = (image if isinstance(image, Pyramid) else Pyramid(image, levels) for image in (gray_a, gray_b))
    if len(pyramid_a) != levels + 1 or len(pyramid_b) != levels + 1:
        raise ValueError("prepared images must be prepared with the matching's params")
    attempts = ([(levels, params, guess)] if guess is not None else []) + [(levels, params, None)]
    if levels >= 2 or (levels == 1 and not params.fallback):
        attempts.append((levels - 1, params, None))
    if levels > 0 and params.fallback:
        attempts.append((0, params.fallback, None))
    best: HomographyFit | HomographyFailure = HomographyFailure("no attempt")
    for level, level_params, level_guess in attempts:
        if level_guess is None:
            found = match(pyramid_a[level], pyramid_b[level], level_params, rng=rng,
                          points_a=pyramid_a.selected(level, level_params.features_a))
        else:
            found = _search_around(pyramid_a, pyramid_b, level, rescale(level_guess, 2.0 ** -level), level_params)
        if not found:
            result = HomographyFailure(found.reason)
        elif level == levels and level > 0:      # the coarse level: ground and what moves on it told apart
            h, w = pyramid_a[level].shape
            result = precise_fit(found, threshold_px=1.5, min_inliers=8)
            if result and result.n_inliers >= params.enough_inliers:     # two motions held well enough to weigh
                result = widest_motion(result, (w, h), threshold_px=1.5, min_inliers=8)
        else:                                    # finer levels, strong changes of view: matches less exact
            result = fit(found.a, found.b, threshold_px=1.5, min_inliers=8, matches=found)
        if result:
            result = _refine_down(pyramid_a, pyramid_b, level, result, level_params)
        if result and (not best or result.n_inliers > best.n_inliers):
            best = result
        elif not best:
            best = result
        if best and best.n_inliers >= params.enough_inliers:
            break
    return best


def _search_around(pyramid_a: Pyramid, pyramid_b: Pyramid, level: int, guess: np.ndarray,
                   params: MatchParams) -> Matches | MatchFailure:
    """The stable blocks of A's ``level`` located in B within ±``guess_window_px`` of the guess's
    prediction, each sampled through the guess so that rotation and perspective do not spoil the
    correlation."""
    gray_a, gray_b = pyramid_a[level], pyramid_b[level]
    points = pyramid_a.selected(level, params.features_a)
    if len(points) < 8:
        return MatchFailure(f"too few stable blocks ({len(points)}): blank, dark or blurred image")
    found = refine(gray_a, gray_b, points, guess, block_px=params.features_a.block_px,
                   window_px=params.guess_window_px, min_ncc=params.min_ncc, drop_least_stable=0.0)
    return found if len(found) >= 8 else MatchFailure(f"only {len(found)} blocks found around the guess")


WIDE_WINDOW_PX = 8
"""The search of a level whose usual window found too little (a scene with relief, blur), in its pixels."""


def _refine_down(pyramid_a: Pyramid, pyramid_b: Pyramid, level: int, result: HomographyFit,
                 params: MatchParams) -> HomographyFit | HomographyFailure:
    """A fit made on ``level`` refined on every finer level. The first search covers the matching
    level's error (±2 px of the next level, ±4 px when the fit rests on fewer than
    ``params.well_supported`` pairs); each later one twice the residual of the last fit, in that level's
    pixels (±1 to ±4 px: wider where the scene is not quite planar). Matched at full resolution or on
    the level above, the full-resolution pass repeats while it still improves the residual (up to
    ``params.full_resolution_passes``). Blocks are chosen at half resolution (full, for images too small
    to halve)."""
    select_level = min(1, len(pyramid_a) - 1)
    points_a = pyramid_a.selected(select_level, params.refine_features).astype(np.float64) * 2 ** select_level
    levels = list(range(level - 1, -1, -1)) or [0]
    if level <= 1:
        levels += [0] * (params.full_resolution_passes - levels.count(0))
    fitted_level = level
    for i, refine_level in enumerate(levels):
        scale = 2.0 ** (fitted_level - refine_level)
        if i == 0:
            window = 2 if result.n_inliers >= params.well_supported else 4
        else:
            window = int(np.clip(np.ceil(2 * result.residual_px * scale), 1, 4))
        refined = refine(pyramid_a[refine_level], pyramid_b[refine_level], points_a / 2 ** refine_level,
                         rescale(result.H, scale), block_px=params.refine_block_px, window_px=window,
                         correlations=result.matches.correlations)
        better = fit(refined.a, refined.b, threshold_px=1.5, matches=refined)
        if not better and window < WIDE_WINDOW_PX:      # parallax, blur: the blocks lie further than it said
            refined = refine(pyramid_a[refine_level], pyramid_b[refine_level], points_a / 2 ** refine_level,
                             rescale(result.H, scale), block_px=params.refine_block_px, window_px=WIDE_WINDOW_PX,
                             min_ncc=params.min_ncc, correlations=refined.correlations)
            better = fit(refined.a, refined.b, threshold_px=2.0, matches=refined)
        if not better:                   # the finer texture does not match (relief, blur): the last level's fit holds
            return _scaled(result, 2.0 ** fitted_level)
        converged = fitted_level == refine_level == 0 and better.residual_px > 0.9 * result.residual_px
        result, fitted_level = better, refine_level
        if converged:
            break
    return result


def reversed_fit(result: HomographyFit) -> HomographyFit:
    """The same fit seen the other way: H_a_from_b, the matches' images swapped (the residual stays the
    one measured in the second image)."""
    m = result.matches
    H = np.linalg.inv(result.H)
    return HomographyFit(H / H[2, 2], result.inliers, Matches(m.b, m.a, m.ncc, m.correlations), result.residual_px)


def _scaled(result: HomographyFit, factor: float) -> HomographyFit:
    """A fit on a level ``factor`` times smaller than full resolution, carried to full resolution."""
    if factor == 1.0:
        return result
    m = result.matches
    matches = Matches(m.a * factor, m.b * factor, m.ncc, m.correlations,
                      None if m.candidates_a is None else m.candidates_a * factor)
    return HomographyFit(rescale(result.H, factor), result.inliers, matches, result.residual_px * factor)


def corner_error_px(H_est: np.ndarray, H_true: np.ndarray, width: int, height: int) -> float:
    """Mean distance (px) between the image corners mapped by two homographies."""
    corners = np.array([[0, 0], [width - 1, 0], [width - 1, height - 1], [0, height - 1]], np.float64)
    a = cv2.perspectiveTransform(corners.reshape(-1, 1, 2), H_est).reshape(-1, 2)
    b = cv2.perspectiveTransform(corners.reshape(-1, 1, 2), H_true).reshape(-1, 2)
    return float(np.linalg.norm(a - b, axis=1).mean())


def warm_up() -> None:
    """Compile (or load from the on-disk cache) the matcher's kernels on a synthetic pair, so that a
    service's first frame is not seconds late."""
    rng = np.random.default_rng(0)
    texture = cv2.resize(rng.integers(0, 255, (60, 80), dtype=np.uint8), (320, 240), interpolation=cv2.INTER_CUBIC)
    shifted = np.roll(texture, (3, 5), axis=(0, 1))
    estimate(texture, shifted)
