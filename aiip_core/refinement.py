"""Sub-pixel refinement of a homography: blocks of the first image re-located in the second.

Each block is taken at a pixel of the second image, sampled from the first
through the current homography (so it looks as it should in the second image,
whatever the perspective), searched by normalised correlation within a small
window around that pixel, and the peak interpolated by parabolas. Blocks that
are badly conditioned for location (flat, or a lone edge: the aperture problem)
are left out by the Shi-Tomasi criterion. The per-block work is one compiled
loop (numba): it is the inner loop of every AIIP service.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numba
import numpy as np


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


def refine(gray_a: np.ndarray, gray_b: np.ndarray, points_a: np.ndarray, H_b_from_a: np.ndarray, *,
           block_px: int = 11, window_px: int = 3, min_ncc: float = 0.8, drop_least_stable: float = 0.3,
           correlations: int = 0) -> Matches:
    """Pairs (a in A, b in B) (N, 2) located to sub-pixel precision around H's prediction of ``points_a``.

    ``window_px`` is the half-size of the search (the error H may still have);
    the least stable fraction ``drop_least_stable`` of the blocks is not used.
    """
    h, w = gray_b.shape
    H_a_from_b = np.linalg.inv(H_b_from_a)
    predicted = cv2.perspectiveTransform(points_a.reshape(-1, 1, 2).astype(np.float64), H_b_from_a).reshape(-1, 2)
    search = block_px // 2 + window_px
    centres = np.round(predicted[np.isfinite(predicted).all(axis=1)]).astype(np.int64)
    centres = centres[((centres >= search) & (centres < np.array([w, h]) - search)).all(axis=1)]
    n, side = len(centres), 2 * window_px + 1
    if n == 0:
        return Matches(np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0), correlations, points_a)
    offset, peak, stability, contrast = _locate(np.ascontiguousarray(gray_a), np.ascontiguousarray(gray_b),
                                                centres, H_a_from_b, block_px // 2, window_px)
    k = int(drop_least_stable * (n - 1))
    stable = stability >= np.partition(stability, k)[k]
    good = stable & np.isfinite(offset[:, 0]) & (peak >= min_ncc) & (contrast > block_px)
    found = centres[good] + offset[good]
    a = cv2.perspectiveTransform(centres[good].astype(np.float64).reshape(-1, 1, 2), H_a_from_b).reshape(-1, 2)
    return Matches(a, found, peak[good], correlations + n * side * side, points_a)


@numba.njit(cache=True, nogil=True, fastmath=True)
def _locate(gray_a, gray_b, centres, H_a_from_b, half, window):  # pragma: no cover (compiled)
    """For each centre (N, 2) int of B: the block of A seen through H (bilinear), its Shi-Tomasi
    stability and contrast (norm of its zero-mean pixels), and the sub-pixel offset (N, 2) (NaN when the
    peak is on the window's border or the block leaves A) and value of the best normalised correlation
    with the blocks of B within ±window px."""
    n = centres.shape[0]
    size, side = 2 * half + 1, 2 * window + 1
    count = size * size
    h_a, w_a = gray_a.shape
    offset = np.full((n, 2), np.nan)
    peak = np.full(n, -1.0)
    stability = np.zeros(n)
    contrast = np.zeros(n)
    template = np.empty((size, size))
    score = np.empty((side, side))
    span = size + 2 * window
    ii = np.zeros((span + 1, span + 1))
    ii2 = np.zeros((span + 1, span + 1))
    region = np.empty((span, span))
    for i in range(n):
        cx, cy = centres[i, 0], centres[i, 1]
        inside = True
        total = 0.0
        for p in range(size):
            for q in range(size):
                x, y = cx + q - half, cy + p - half
                d = H_a_from_b[2, 0] * x + H_a_from_b[2, 1] * y + H_a_from_b[2, 2]
                ax = (H_a_from_b[0, 0] * x + H_a_from_b[0, 1] * y + H_a_from_b[0, 2]) / d
                ay = (H_a_from_b[1, 0] * x + H_a_from_b[1, 1] * y + H_a_from_b[1, 2]) / d
                if not (0.0 <= ax < w_a - 1 and 0.0 <= ay < h_a - 1):
                    inside = False
                    break
                x0, y0 = int(ax), int(ay)
                fx, fy = ax - x0, ay - y0
                value = ((1 - fx) * (1 - fy) * gray_a[y0, x0] + fx * (1 - fy) * gray_a[y0, x0 + 1]
                         + (1 - fx) * fy * gray_a[y0 + 1, x0] + fx * fy * gray_a[y0 + 1, x0 + 1])
                template[p, q] = value
                total += value
            if not inside:
                break
        if not inside:
            continue
        mean = total / count
        norm = 0.0
        for p in range(size):
            for q in range(size):
                template[p, q] -= mean
                norm += template[p, q] * template[p, q]
        contrast[i] = np.sqrt(norm)
        sxx = syy = sxy = 0.0
        for p in range(1, size - 1):
            for q in range(1, size - 1):
                gx = template[p, q + 1] - template[p, q - 1]
                gy = template[p + 1, q] - template[p - 1, q]
                sxx += gx * gx
                syy += gy * gy
                sxy += gx * gy
        stability[i] = 0.5 * (sxx + syy - np.sqrt((sxx - syy) ** 2 + 4 * sxy * sxy))
        # sums and sums of squares of every block of B in the window, from the region's integral images
        top, left = cy - half - window, cx - half - window
        for p in range(span):
            for q in range(span):
                v = float(gray_b[top + p, left + q])
                region[p, q] = v
                ii[p + 1, q + 1] = v + ii[p, q + 1] + ii[p + 1, q] - ii[p, q]
                ii2[p + 1, q + 1] = v * v + ii2[p, q + 1] + ii2[p + 1, q] - ii2[p, q]
        best, by, bx = -2.0, 0, 0
        for dy in range(side):
            for dx in range(side):
                cross = 0.0
                for p in range(size):
                    for q in range(size):
                        cross += region[dy + p, dx + q] * template[p, q]
                s = ii[dy + size, dx + size] - ii[dy, dx + size] - ii[dy + size, dx] + ii[dy, dx]
                ss = ii2[dy + size, dx + size] - ii2[dy, dx + size] - ii2[dy + size, dx] + ii2[dy, dx]
                spread = ss - s * s / count
                value = cross / max(np.sqrt(max(spread, 0.0)) * contrast[i], 1e-6)
                score[dy, dx] = value
                if value > best:
                    best, by, bx = value, dy, dx
        peak[i] = best
        if 0 < bx < side - 1 and 0 < by < side - 1:
            offset[i, 0] = bx - window + parabola_offset(score[by, bx - 1], best, score[by, bx + 1])
            offset[i, 1] = by - window + parabola_offset(score[by - 1, bx], best, score[by + 1, bx])
    return offset, peak, stability, contrast


@numba.njit(cache=True, nogil=True)
def parabola_offset(left, centre, right):  # pragma: no cover (compiled)
    """Sub-pixel offset (-0.5..0.5) of the peak of a parabola through three samples (0 when they are
    flat). Compiled, and callable from Python too: every correlation peak of the AIIP is located by it."""
    denom = left - 2 * centre + right
    if abs(denom) < 1e-9:
        return 0.0
    return min(0.5, max(-0.5, 0.5 * (left - right) / denom))
