"""Feature matching for large displacements, after the COMETS method.

Stages (``docs/matching.md`` describes them and their parameters):

1. **Candidates**: stable blocks are selected in both images
   (:mod:`aiip_core.features`), more in the second; for the direct
   matching each is sampled turned to its own orientation (the angle of its
   intensity centroid), so that a turn of the camera does not change it.
2. **Direct matching of a few**: the strongest, well-spread blocks of the first
   image are correlated (normalised correlation, one matrix product) against
   every candidate of the second; distinctive pairs (a clear best, over a
   correlation threshold) form a small database of matching pairs.
3. **Hypotheses**: random minimal sets of those pairs generate similarity
   transforms; the one most pairs agree with is the hypothesis of where the
   rest of the features went. This is what copes with large displacements: no
   feature's own motion has to be predictable. When too few pairs agree (a
   strong change of viewpoint distorts the blocks), stages 2-3 are repeated on
   simulated views of the first image (zooms and affine tilts) and the best
   supported one is kept.
4. **Guided matching**: every block of the first image is sampled through the
   hypothesis (so that the turn, the zoom and the tilt it holds do not spoil
   the correlation) and searched only near its predicted position
   (:func:`~aiip_core.refinement.refine`), so most of the costly
   search is avoided; each round's pairs refit the prediction of the next.
5. **Validation**: pairs whose correlation is too low are dropped, and so are
   pairs that break the shape of their cluster (the distances to their nearest
   matched neighbours must keep approximately the same ratio in both images).

These stages run on the coarse level of an image pyramid
(:mod:`.pyramid`), where a large displacement is a small one; the
homography is then carried to full resolution and refined to sub-pixel
precision (:mod:`.refinement`, orchestrated by :func:`.homography.estimate`).
Distances in the parameters are pixels of the level matched on.

Pure functions on grey images (H, W) uint8; points are (x, y) pixels.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numba
import numpy as np

from aiip_core.features import (FeatureParams, Features, describe, describe_oriented, features,
                                         rank_in_cell, select)
from aiip_core.refinement import Matches, refine


REFINE_QUALITY = 0.0
"""The refinement's blocks are not held to a share of the frame's most stable block: a textured object in view
(a vehicle, a boat) would set that bar and leave the plainer ground around it no block, and the fit to the
object. Each cell of the grid gives its own most stable blocks; the correlation's tests (stability, contrast,
the peak's height) judge each one."""


@dataclass(frozen=True)
class MatchParams:
    coarse_min_side_px: int = 120    # the pyramid level matched on: smaller side halved down to this
    features_a: FeatureParams = field(default_factory=lambda: FeatureParams(max_features=100, min_distance_px=4))
    features_b: FeatureParams = field(default_factory=lambda: FeatureParams(max_features=200, min_distance_px=4))
    seeds: int = 100                 # blocks of the first image matched directly (stage 2)
    seed_min_ncc: float = 0.7
    seed_margin: float = 0.03        # best correlation must beat the second best by this
    oriented: bool = True            # seed blocks turned to their own orientation (stage 1)
    hypotheses: int = 200            # random minimal sets tried (stage 3)
    hypothesis_tol_px: float = 3.0
    guided_radius_px: int = 4        # search half-window around the predicted position (stage 4)
    guided_rounds: int = 3           # at most: guided matching, refit, predict again while the pairs grow
    enough_support: int = 10         # seed pairs behind a hypothesis that make other views unnecessary
    min_ncc: float = 0.7
    cluster_k: int = 6               # neighbours of the shape check (stage 5)
    cluster_tol: float = 0.25        # relative change of distance ratios tolerated
    refine_features: FeatureParams = field(    # blocks re-located at full resolution, chosen at half (REFINE_QUALITY)
        default_factory=lambda: FeatureParams(max_features=100, min_distance_px=4, block_px=7, quality=REFINE_QUALITY))
    refine_block_px: int = 11
    well_supported: int = 30         # coarse inliers for which a ±2 px first refinement search is enough
    enough_inliers: int = 20         # a refined fit this well supported ends the search (homography.estimate)
    guess_window_px: int = 4         # search around a guess's prediction, on the coarse level
    full_resolution_passes: int = 4  # at most, when matched at full or half resolution
    fallback: MatchParams | None = field(default_factory=lambda: FULL_RESOLUTION)
    """Matching at full resolution when the coarse level finds nothing well supported (None: no second try)."""


FULL_RESOLUTION = MatchParams(features_a=FeatureParams(max_features=200), features_b=FeatureParams(max_features=400),
                              hypothesis_tol_px=6.0, guided_radius_px=8, fallback=None,
                              refine_features=FeatureParams(max_features=200, min_distance_px=4, block_px=7,
                                                            quality=REFINE_QUALITY))
"""Matching at full resolution: more blocks, further apart, wider tolerances."""


@dataclass(frozen=True)
class MatchFailure:
    """Matching found too little: falsy, with the reason."""

    reason: str

    def __bool__(self) -> bool:
        return False


def spread(points: np.ndarray, count: int, grid: tuple[int, int] = (8, 6)) -> np.ndarray:
    """Indices of up to ``count`` points (strongest first) taken cell by cell over a grid, so that
    one textured object cannot supply every seed."""
    if len(points) <= count:
        return np.arange(len(points))
    span = points.max(axis=0) - points.min(axis=0) + 1e-6
    cells = ((points - points.min(axis=0)) / span * (np.array(grid) - 1e-6)).astype(int)
    rank = rank_in_cell(cells[:, 1] * grid[0] + cells[:, 0])
    order = np.lexsort((np.arange(len(points)), rank))      # first of every cell, then second, ...
    return np.sort(order[:count])


def _seed_pairs(fa: Features, fb: Features, p: MatchParams) -> tuple[np.ndarray, np.ndarray, int]:
    """Indices (ia, ib) of distinctive direct matches of strong blocks of A spread over the image."""
    seeds = spread(fa.points, p.seeds)
    corr = fa.blocks[seeds] @ fb.blocks.T
    choice = corr.argmax(axis=1)
    top_two = np.partition(corr, -2, axis=1)[:, -2:] if corr.shape[1] > 1 else np.column_stack([corr[:, 0] * 0, corr[:, 0]])
    best, second = top_two[:, 1], top_two[:, 0]
    ok = (best >= p.seed_min_ncc) & (best - second >= p.seed_margin)
    return seeds[ok], choice[ok], corr.size


def hypothesis(pa: np.ndarray, pb: np.ndarray, p: MatchParams, rng: np.random.Generator) -> tuple[np.ndarray, int] | None:
    """The similarity (2×3) most seed pairs agree with, refitted on them, and its support."""
    n = len(pa)
    if n < 3:
        return None
    i = rng.integers(0, n, p.hypotheses)
    j = (i + rng.integers(1, n, p.hypotheses)) % n          # a different second pair
    s, d = pa[j] - pa[i], pb[j] - pb[i]
    denom = np.maximum((s ** 2).sum(axis=1), 1e-9)
    a = (s[:, 0] * d[:, 0] + s[:, 1] * d[:, 1]) / denom
    b = (s[:, 0] * d[:, 1] - s[:, 1] * d[:, 0]) / denom
    tx = pb[i, 0] - (a * pa[i, 0] - b * pa[i, 1])
    ty = pb[i, 1] - (b * pa[i, 0] + a * pa[i, 1])
    mx = a[:, None] * pa[None, :, 0] - b[:, None] * pa[None, :, 1] + tx[:, None]
    my = b[:, None] * pa[None, :, 0] + a[:, None] * pa[None, :, 1] + ty[:, None]
    agree = np.hypot(mx - pb[None, :, 0], my - pb[None, :, 1]) < p.hypothesis_tol_px
    scale_sq = a ** 2 + b ** 2
    agree &= ((scale_sq > 1 / 16) & (scale_sq < 16))[:, None]     # zooms beyond 4x between frames: not a motion
    support = agree.sum(axis=1)
    k = int(np.argmax(support))
    if support[k] < 3:
        return None
    refitted = similarity(pa[agree[k]], pb[agree[k]])
    if not 1 / 16 < abs(np.linalg.det(refitted[:, :2])) < 16:
        return None
    return refitted, int(support[k])


def similarity(pa: np.ndarray, pb: np.ndarray) -> np.ndarray:
    """Least-squares similarity (2×3: rotation, uniform scale, translation) mapping pa (N, 2) onto pb."""
    ca, cb = pa.mean(axis=0), pb.mean(axis=0)
    s, d = pa - ca, pb - cb
    denom = max(float((s ** 2).sum()), 1e-9)
    a = float((s * d).sum()) / denom
    b = float((s[:, 0] * d[:, 1] - s[:, 1] * d[:, 0]).sum()) / denom
    R = np.array([[a, -b], [b, a]])
    return np.column_stack([R, cb - R @ ca])


TURNS = tuple((1.0, 0.0, 1.0, r) for r in (90.0, 180.0, 270.0, 45.0, -45.0, 135.0, -135.0))
"""Turned views: needed only when blocks are not oriented (``MatchParams.oriented`` False)."""
VIEWS = ((1.0, 0.0, 1.0, 0.0),) \
    + tuple((1.0, 0.0, s, 0.0) for s in (0.75, 1.33)) \
    + tuple((t, phi, 1.0, 0.0) for t in (0.7, 0.5) for phi in (0.0, 45.0, 90.0, 135.0))
"""Simulated views of the first image, (tilt t along direction phi°, scale, rotation°), tried in turn
until one gives a well-supported hypothesis; the first is the image itself."""


def _view(t: float, phi_deg: float, scale: float, rotation_deg: float) -> np.ndarray:
    c, s = np.cos(np.radians(phi_deg)), np.sin(np.radians(phi_deg))
    R = np.array([[c, -s], [s, c]])
    cr, sr = np.cos(np.radians(rotation_deg)), np.sin(np.radians(rotation_deg))
    A = scale * np.array([[cr, -sr], [sr, cr]]) @ R @ np.diag([t, 1.0]) @ R.T
    return np.vstack([np.column_stack([A, [0.0, 0.0]]), [0.0, 0.0, 1.0]])


def view_hypothesis(gray_a: np.ndarray, gray_b: np.ndarray, p: MatchParams, rng: np.random.Generator,
                    enough: int = 10, points_a: np.ndarray | None = None,
                    points_b: np.ndarray | None = None) -> tuple[np.ndarray | None, int, int]:
    """A-to-B homography from the first view of A whose hypothesis has ``enough`` support (else the best
    one seen), its support and the correlations it cost. The views, in turn: A itself with plain blocks
    (no turn: the common case, and the cheapest); A itself with blocks turned to their own orientation
    (``p.oriented``: any turn); then simulated zooms and tilts (with turned blocks, or without them the
    turns too). ``points_a``, ``points_b``: the images' stable blocks, when already selected."""
    best, best_support, cost = None, 0, 0
    h, w = gray_a.shape
    plain_a = points_a if points_a is not None else select(gray_a, p.features_a)
    plain_b = points_b if points_b is not None else select(gray_b, p.features_b)
    described: dict[bool, Features] = {}
    views = [(VIEWS[0], False)] + ([(VIEWS[0], True)] if p.oriented else []) \
        + [(view, p.oriented) for view in VIEWS[1:] + (() if p.oriented else TURNS)]
    for view, oriented in views:
        if oriented not in described:
            blocks, mask = (describe_oriented if oriented else describe)(gray_b, plain_b, p.features_b.block_px)
            described[oriented] = Features(plain_b[mask], blocks)
        fb = described[oriented]
        if len(fb) < 8:
            continue
        W = _view(*view)
        if view == VIEWS[0]:
            blocks, mask = (describe_oriented if oriented else describe)(gray_a, plain_a, p.features_a.block_px)
            fv = Features(plain_a[mask], blocks)
        else:
            corners = cv2.perspectiveTransform(np.array([[[0, 0]], [[w, 0]], [[w, h]], [[0, h]]], np.float64), W)
            shift = -corners.reshape(-1, 2).min(axis=0)
            W[:2, 2] += shift
            size = np.ceil(corners.reshape(-1, 2).max(axis=0) + shift).astype(int)
            seen = cv2.warpPerspective(gray_a, W, (int(size[0]), int(size[1])), flags=cv2.INTER_AREA)
            fv = features(seen, p.features_a, oriented=oriented)
        if len(fv) < 8:
            continue
        ia, ib, n = _seed_pairs(fv, fb, p)
        cost += n
        found = hypothesis(fv.points[ia], fb.points[ib], p, rng)
        if found is not None and found[1] > best_support:
            best, best_support = np.vstack([found[0], [0.0, 0.0, 1.0]]) @ W, found[1]
        if best_support >= enough:                 # usually the first view: no simulation needed
            break
    return best, best_support, cost


def guided(gray_a: np.ndarray, gray_b: np.ndarray, points_a: np.ndarray, H: np.ndarray, p: MatchParams,
           correlations: int = 0) -> tuple[Matches, np.ndarray]:
    """Stage 4: the blocks of A at ``points_a`` (N, 2), sampled through the prediction H (3×3, A to B),
    searched within ``p.guided_radius_px`` of where it puts them; when that finds fewer than half the
    blocks (the hypothesis is a similarity: perspective or relief move the far blocks away from it), then
    within 2 px of where each round's refitted homography puts them, while that finds more. The pairs
    found and the homography that predicted them (3×3)."""
    found = refine(gray_a, gray_b, points_a, H, block_px=p.features_a.block_px, window_px=p.guided_radius_px,
                   min_ncc=p.min_ncc, drop_least_stable=0.0, correlations=correlations)
    used = H
    for _ in range(p.guided_rounds - 1 if len(found) < len(points_a) // 2 else 0):
        if len(found) < 8:
            break
        better, _ = cv2.findHomography(found.a, found.b, cv2.USAC_MAGSAC, 3.0)
        if better is None or not 1 / 16 < abs(np.linalg.det(better[:2, :2] / better[2, 2])) < 16:
            break
        again = refine(gray_a, gray_b, points_a, better, block_px=p.features_a.block_px, window_px=2,
                       min_ncc=p.min_ncc, drop_least_stable=0.0, correlations=found.correlations)
        if len(again) < len(found):
            break
        grew = len(again) > 1.1 * len(found)
        found, used = again, better
        if not grew:                               # no longer improving: the prediction is as good as it gets
            break
    return found, used


def cluster_consistent(a: np.ndarray, b: np.ndarray, k: int, tol: float) -> np.ndarray:
    """Mask (N,) of pairs (a, b) (N, 2) whose distances to their k nearest neighbours (in A) keep the
    ratio (within ``tol``) that their cluster has, and whose cluster scales like the whole."""
    if len(a) <= k:
        return np.ones(len(a), bool)
    local, agree = _neighbour_ratios(a.astype(np.float64), b.astype(np.float64), k, tol)
    scale = max(float(np.median(local)), 1e-6)
    return agree & (np.abs(local / scale - 1) <= 2 * tol)


@numba.njit(cache=True, nogil=True)
def _neighbour_ratios(a, b, k, tol):  # pragma: no cover (compiled)
    """Per pair: the median ratio (B distance / A distance) to its k nearest neighbours in A, and whether
    at least half of those ratios are within ``tol`` of that median."""
    n = a.shape[0]
    local = np.empty(n)
    agree = np.zeros(n, np.bool_)
    nearest = np.empty(k, np.int64)
    nearest_sq = np.empty(k)
    ratio = np.empty(k)
    for i in range(n):
        nearest_sq[:] = np.inf
        for j in range(n):                       # insertion into the k nearest so far
            if j == i:
                continue
            sq = (a[j, 0] - a[i, 0]) ** 2 + (a[j, 1] - a[i, 1]) ** 2
            r = k - 1
            if sq >= nearest_sq[r]:
                continue
            while r > 0 and nearest_sq[r - 1] > sq:
                nearest_sq[r], nearest[r] = nearest_sq[r - 1], nearest[r - 1]
                r -= 1
            nearest_sq[r], nearest[r] = sq, j
        for r in range(k):
            j = nearest[r]
            ratio[r] = np.sqrt((b[j, 0] - b[i, 0]) ** 2 + (b[j, 1] - b[i, 1]) ** 2) / max(np.sqrt(nearest_sq[r]), 1e-6)
        local[i] = np.median(ratio)
        within = 0
        for r in range(k):
            if abs(ratio[r] / max(local[i], 1e-6) - 1) <= tol:
                within += 1
        agree[i] = 2 * within >= k
    return local, agree


def match(gray_a: np.ndarray, gray_b: np.ndarray, params: MatchParams = MatchParams(), *,
          rng: np.random.Generator | None = None, points_a: np.ndarray | None = None) -> Matches | MatchFailure:
    """Match features of ``gray_a`` into ``gray_b`` (stages 1 to 5 of the module's docstring);
    ``points_a``: A's stable blocks, when already selected."""
    rng = rng or np.random.default_rng(0)
    points_a = select(gray_a, params.features_a) if points_a is None else points_a
    points_b = select(gray_b, params.features_b)
    if len(points_a) < 8 or len(points_b) < 8:
        return MatchFailure(f"too few stable blocks ({len(points_a)} and {len(points_b)}): blank, dark or blurred image")
    H, support, correlations = view_hypothesis(gray_a, gray_b, params, rng, enough=params.enough_support,
                                               points_a=points_a, points_b=points_b)
    if H is None:
        return MatchFailure("no motion hypothesis: no set of distinctive seed pairs agrees, in any simulated view")
    found, used = guided(gray_a, gray_b, points_a, H, params, correlations)
    if len(found) < 4:
        return MatchFailure(f"guided matching found only {len(found)} pairs around the motion hypothesis")
    # shape check once the prediction's global motion is taken out: clusters keep their shape
    predicted = cv2.perspectiveTransform(found.a.reshape(-1, 1, 2), used).reshape(-1, 2)
    keep = cluster_consistent(predicted, found.b, params.cluster_k, params.cluster_tol)
    if keep.sum() < 4:
        return MatchFailure(f"only {int(keep.sum())} pairs survived validation")
    return Matches(found.a[keep], found.b[keep], found.ncc[keep], found.correlations, points_a)
