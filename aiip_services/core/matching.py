"""Feature matching for large displacements, after the COMETS method.

Stages (``docs/matching.md`` describes them and their parameters):

1. **Candidates**: stable blocks are selected in both images
   (:mod:`aiip_services.core.features`), more in the second.
2. **Direct matching of a few**: the strongest, well-spread blocks of the first
   image are correlated (normalised correlation, one matrix product) against
   every candidate of the second; distinctive pairs (a clear best, over a
   correlation threshold) form a small database of matching pairs.
3. **Hypotheses**: random minimal sets of those pairs generate similarity
   transforms; the one most pairs agree with is the hypothesis of where the
   rest of the features went. This is what copes with large displacements: no
   feature's own motion has to be predictable. When too few pairs agree (a
   strong change of viewpoint distorts the blocks), stages 2-3 are repeated on
   simulated views of the first image (affine tilts) and the best supported
   one is kept.
4. **Guided matching**: every block of the first image is correlated only with
   the candidates near its predicted position, so most of the costly search
   is avoided.
5. **Validation**: pairs whose residual correlation error is too large are
   dropped, and so are pairs that break the shape of their cluster (the
   distances to their nearest matched neighbours must keep approximately the
   same ratio in both images).
6. **Refinement**: the first image is warped by the current homography onto
   the second and each pair is re-located there by correlation to sub-pixel
   precision; the homography is re-estimated (see :mod:`.homography`).

Pure functions on grey images (H, W) uint8; points are (x, y) pixels.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from aiip_services.core.features import FeatureParams, Features, features


@dataclass(frozen=True)
class MatchParams:
    features_a: FeatureParams = field(default_factory=lambda: FeatureParams(max_features=200))
    features_b: FeatureParams = field(default_factory=lambda: FeatureParams(max_features=400))
    seeds: int = 100                 # blocks of the first image matched directly (stage 2)
    seed_min_ncc: float = 0.7
    seed_margin: float = 0.03        # best correlation must beat the second best by this
    hypotheses: int = 200            # random minimal sets tried (stage 3)
    hypothesis_tol_px: float = 6.0
    guided_radius_px: float = 12.0   # search radius around the predicted position (stage 4)
    guided_rounds: int = 3           # guided matching, refit, predict again (when the hypothesis is weak)
    enough_support: int = 10         # seed pairs behind a hypothesis that make other views unnecessary
    min_ncc: float = 0.7
    cluster_k: int = 6               # neighbours of the shape check (stage 5)
    cluster_tol: float = 0.25        # relative change of distance ratios tolerated
    refine_window_px: int = 3        # half-size of the sub-pixel search (stage 6)


@dataclass(frozen=True)
class Matches:
    """Matched points: ``a`` (N, 2) in the first image, ``b`` (N, 2) in the second, ``ncc`` (N,)."""

    a: np.ndarray
    b: np.ndarray
    ncc: np.ndarray
    correlations: int = 0            # block correlations computed (the cost that prediction avoids)
    candidates_a: np.ndarray | None = None   # every stable block of A, matched or not (M, 2)

    def __len__(self) -> int:
        return len(self.a)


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
    cell = cells[:, 1] * grid[0] + cells[:, 0]
    rank = np.zeros(len(points), int)
    seen: dict[int, int] = {}
    for i, c in enumerate(cell):
        rank[i] = seen.get(c, 0)
        seen[c] = rank[i] + 1
    order = np.lexsort((np.arange(len(points)), rank))      # first of every cell, then second, ...
    return np.sort(order[:count])


def _seed_pairs(fa: Features, fb: Features, p: MatchParams) -> tuple[np.ndarray, np.ndarray, int]:
    """Indices (ia, ib) of distinctive direct matches of strong blocks of A spread over the image."""
    seeds = spread(fa.points, p.seeds)
    corr = fa.blocks[seeds] @ fb.blocks.T
    order = np.argsort(-corr, axis=1)
    rows = np.arange(len(seeds))
    best = corr[rows, order[:, 0]]
    second = corr[rows, order[:, 1]] if corr.shape[1] > 1 else np.zeros(len(seeds))
    ok = (best >= p.seed_min_ncc) & (best - second >= p.seed_margin)
    return seeds[ok], order[ok, 0], corr.size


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
    support = agree.sum(axis=1)
    k = int(np.argmax(support))
    if support[k] < 3:
        return None
    M, _ = cv2.estimateAffinePartial2D(pa[agree[k]], pb[agree[k]], method=cv2.LMEDS)
    return (M, int(support[k])) if M is not None else None


VIEWS = ((1.0, 0.0, 1.0, 0.0),) \
    + tuple((1.0, 0.0, 1.0, r) for r in (90.0, 180.0, 270.0, 45.0, -45.0, 135.0, -135.0)) \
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


def view_hypothesis(gray_a: np.ndarray, fb: Features, p: MatchParams, rng: np.random.Generator,
                    views=VIEWS, enough: int = 10, fa: Features | None = None) -> tuple[np.ndarray, int, int]:
    """A-to-B homography from the first simulated view of A whose hypothesis has ``enough``
    support (else the best one seen), its support and the correlations it cost."""
    best, best_support, cost = None, 0, 0
    h, w = gray_a.shape
    for view in views:
        W = _view(*view)
        corners = cv2.perspectiveTransform(np.array([[[0, 0]], [[w, 0]], [[w, h]], [[0, h]]], np.float64), W)
        shift = -corners.reshape(-1, 2).min(axis=0)
        W[:2, 2] += shift
        size = np.ceil(corners.reshape(-1, 2).max(axis=0) + shift).astype(int)
        if fa is not None and view == VIEWS[0]:
            fv = fa                                  # the image itself: its features are known
        else:
            fv = features(cv2.warpPerspective(gray_a, W, (int(size[0]), int(size[1])), flags=cv2.INTER_AREA),
                          p.features_a)
        if len(fv) < 8:
            continue
        ia, ib, n = _seed_pairs(fv, fb, p)
        cost += n
        found = hypothesis(fv.points[ia], fb.points[ib], p, rng)
        if found is not None and found[1] > best_support:
            best, best_support = np.vstack([found[0], [0.0, 0.0, 1.0]]) @ W, found[1]
        if best_support >= enough:                 # usually the plain view: no simulation needed
            break
    return best, best_support, cost


def _guided(fa: Features, fb: Features, predicted: np.ndarray, p: MatchParams) -> tuple[np.ndarray, np.ndarray, int]:
    """For every block of A: the best candidate of B within the radius of its prediction."""
    dx = predicted[:, 0, None] - fb.points[None, :, 0]
    dy = predicted[:, 1, None] - fb.points[None, :, 1]
    near = dx * dx + dy * dy <= p.guided_radius_px ** 2
    ia, ib = np.nonzero(near)
    corr = np.einsum("ij,ij->i", fa.blocks[ia], fb.blocks[ib])
    best = np.full(len(fa), -np.inf, np.float32)
    choice = np.full(len(fa), -1)
    order = np.argsort(corr)                     # later (higher) writes win
    best[ia[order]] = corr[order]
    choice[ia[order]] = ib[order]
    ok = best >= p.min_ncc
    return np.flatnonzero(ok), choice[ok], len(ia)


def cluster_consistent(a: np.ndarray, b: np.ndarray, k: int, tol: float) -> np.ndarray:
    """Mask of pairs whose distances to their k nearest neighbours (in A) scale like their cluster's."""
    n = len(a)
    if n <= k:
        return np.ones(n, bool)
    da = np.linalg.norm(a[:, None] - a[None], axis=2)
    db = np.linalg.norm(b[:, None] - b[None], axis=2)
    neighbours = np.argsort(da, axis=1)[:, 1:k + 1]
    rows = np.arange(n)[:, None]
    ratio = db[rows, neighbours] / np.maximum(da[rows, neighbours], 1e-6)
    local = np.median(ratio, axis=1, keepdims=True)
    agree = np.abs(ratio / np.maximum(local, 1e-6) - 1) <= tol
    scale = np.median(ratio)
    return (agree.mean(axis=1) >= 0.5) & (np.abs(local[:, 0] / max(scale, 1e-6) - 1) <= 2 * tol)


def match(gray_a: np.ndarray, gray_b: np.ndarray, params: MatchParams = MatchParams(), *,
          rng: np.random.Generator | None = None, guess: np.ndarray | None = None) -> Matches | MatchFailure:
    """Match features of ``gray_a`` into ``gray_b`` (stages 1 to 5 of the module's docstring).

    ``guess`` (3×3, A to B), e.g. the previous frame's motion, replaces the
    hypothesis stage when given.
    """
    rng = rng or np.random.default_rng(0)
    fa, fb = features(gray_a, params.features_a), features(gray_b, params.features_b)
    if len(fa) < 8 or len(fb) < 8:
        return MatchFailure(f"too few stable blocks ({len(fa)} and {len(fb)}): blank, dark or blurred image")
    correlations = 0
    if guess is None:
        H, support, correlations = view_hypothesis(gray_a, fb, params, rng, enough=params.enough_support, fa=fa)
        if H is None:
            return MatchFailure("no motion hypothesis: no set of distinctive seed pairs agrees, in any simulated view")
    else:
        H = np.asarray(guess, np.float64)
    points_a = fa.points.reshape(-1, 1, 2).astype(np.float64)
    rounds = params.guided_rounds if guess is None and support < 3 * params.enough_support else 1
    previous = 0
    for _ in range(rounds):                      # each round's pairs sharpen the next round's prediction
        predicted = cv2.perspectiveTransform(points_a, H).reshape(-1, 2)
        ia, ib, n_guided = _guided(fa, fb, predicted, params)
        correlations += n_guided
        if len(ia) <= 1.1 * previous:            # no longer improving: the prediction is as good as it gets
            break
        previous = len(ia)
        if len(ia) >= 8:
            better, _ = cv2.findHomography(fa.points[ia], fb.points[ib], cv2.USAC_MAGSAC, 4.0)
            if better is None:
                break
            H = better
        elif len(ia) >= 3:
            M, _ = cv2.estimateAffine2D(fa.points[ia], fb.points[ib], method=cv2.LMEDS)
            if M is None:
                break
            H = np.vstack([M, [0.0, 0.0, 1.0]])
    predicted = cv2.perspectiveTransform(points_a, H).reshape(-1, 2)
    ia, ib, n_guided = _guided(fa, fb, predicted, params)
    correlations += n_guided
    a, b = fa.points[ia], fb.points[ib]
    ncc = np.einsum("ij,ij->i", fa.blocks[ia], fb.blocks[ib])
    # shape check once the hypothesis' global motion is taken out: clusters keep their shape
    keep = cluster_consistent(predicted[ia], b, params.cluster_k, params.cluster_tol)
    if keep.sum() < 4:
        return MatchFailure(f"only {int(keep.sum())} pairs survived validation")
    return Matches(a[keep], b[keep], ncc[keep], correlations, fa.points)


def refine(gray_a: np.ndarray, gray_b: np.ndarray, points_a: np.ndarray, H_b_from_a: np.ndarray,
           block_px: int = 11, window_px: int = 4, min_ncc: float = 0.8, correlations: int = 0) -> Matches:
    """Locate blocks of A in B to sub-pixel precision under a homography (stage 6).

    The first image is warped by H onto the second; the block of the warped
    image at each point's predicted position (rounded to a pixel) is searched
    within ``window_px`` in the second image, and the peak is interpolated. A
    pair is (that block's centre mapped back into A, the peak in B). Warping
    first is what keeps correlation valid under strong perspective.
    """
    h, w = gray_b.shape
    warped = cv2.warpPerspective(gray_a, H_b_from_a, (w, h), flags=cv2.INTER_LINEAR)
    predicted = cv2.perspectiveTransform(points_a.reshape(-1, 1, 2).astype(np.float64), H_b_from_a).reshape(-1, 2)
    half, search = block_px // 2, block_px // 2 + window_px
    centres = np.round(predicted).astype(int)
    fits = ((centres >= search) & (centres < np.array([w, h]) - search)).all(axis=1)
    centres = centres[fits]
    if len(centres) == 0:
        return Matches(np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0), correlations, points_a)
    # every template (N, B, B) against every offset of its search region: (N, S, S) correlations at once
    t_off = np.arange(-half, half + 1)
    r_off = np.arange(-search, search + 1)
    templates = warped[centres[:, 1, None, None] + t_off[None, :, None],
                       centres[:, 0, None, None] + t_off[None, None, :]].astype(np.float32)
    regions = gray_b[centres[:, 1, None, None] + r_off[None, :, None],
                     centres[:, 0, None, None] + r_off[None, None, :]].astype(np.float32)
    templates -= templates.mean(axis=(1, 2), keepdims=True)
    t_norm = np.sqrt((templates ** 2).sum(axis=(1, 2)))
    windows = np.lib.stride_tricks.sliding_window_view(regions, (block_px, block_px), axis=(1, 2))
    w_sum = _box_sums(regions, block_px)
    w_sq = _box_sums(regions * regions, block_px) - w_sum ** 2 / (block_px * block_px)
    cross = np.einsum("nijab,nab->nij", windows, templates)    # templates are zero-mean: no mean term
    score = cross / np.maximum(np.sqrt(np.maximum(w_sq, 0)) * t_norm[:, None, None], 1e-6)
    flat = score.reshape(len(centres), -1).argmax(axis=1)
    py, px = np.divmod(flat, score.shape[2])
    rows = np.arange(len(centres))
    peak = score[rows, py, px]
    inner = (px > 0) & (px < score.shape[2] - 1) & (py > 0) & (py < score.shape[1] - 1)
    dx, dy = np.zeros(len(centres)), np.zeros(len(centres))
    i = rows[inner]
    dx[inner] = _parabola(score[i, py[i], px[i] - 1], score[i, py[i], px[i]], score[i, py[i], px[i] + 1])
    dy[inner] = _parabola(score[i, py[i] - 1, px[i]], score[i, py[i], px[i]], score[i, py[i] + 1, px[i]])
    good = (peak >= min_ncc) & (t_norm > 1.0 * block_px)
    found = np.column_stack([centres[:, 0] - window_px + px + dx, centres[:, 1] - window_px + py + dy])[good]
    a = cv2.perspectiveTransform(centres[good].astype(np.float64).reshape(-1, 1, 2), np.linalg.inv(H_b_from_a))
    return Matches(a.reshape(-1, 2), found, peak[good],
                   correlations + len(centres) * (2 * window_px + 1) ** 2, points_a)


def _box_sums(stack: np.ndarray, size: int) -> np.ndarray:
    """Sums of every size×size window of each image of a stack (N, H, W), via integral images."""
    integral = np.zeros((stack.shape[0], stack.shape[1] + 1, stack.shape[2] + 1), np.float64)
    integral[:, 1:, 1:] = stack.cumsum(axis=1).cumsum(axis=2)
    return (integral[:, size:, size:] - integral[:, :-size, size:] - integral[:, size:, :-size]
            + integral[:, :-size, :-size])


def _parabola(left: np.ndarray, centre: np.ndarray, right: np.ndarray) -> np.ndarray:
    """Sub-pixel offset (-0.5..0.5) of the peak of a parabola through three samples."""
    denom = left - 2 * centre + right
    with np.errstate(divide="ignore", invalid="ignore"):
        offset = np.where(np.abs(denom) > 1e-9, 0.5 * (left - right) / denom, 0.0)
    return np.clip(offset, -0.5, 0.5)
