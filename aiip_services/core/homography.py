"""Robust homography from raw correspondences, with inliers and outliers.

OpenCV's USAC with MAGSAC++ scoring does the robust fit; too little support,
a degenerate configuration or an implausible result is a failure value with
a reason, not an exception. The outliers are kept: they are where moving
objects (or parallax) show up.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from aiip_services.core.matching import Matches, MatchParams, match, refine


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
        matches: Matches | None = None) -> HomographyFit | HomographyFailure:
    """Robust homography mapping a (N, 2) onto b (N, 2)."""
    if len(a) < max(4, min_inliers):
        return HomographyFailure(f"too few correspondences ({len(a)} < {max(4, min_inliers)})")
    H, mask = cv2.findHomography(a.astype(np.float64), b.astype(np.float64), cv2.USAC_MAGSAC, threshold_px,
                                 maxIters=5000, confidence=0.9999)
    if H is None or mask is None:
        return HomographyFailure("no homography fits the correspondences")
    inliers = mask.ravel().astype(bool)
    if inliers.sum() < min_inliers:
        return HomographyFailure(f"too little support: {int(inliers.sum())} inliers of {len(a)}")
    if abs(H[2, 2]) < 1e-12 or np.linalg.cond(H) > 1e8:
        return HomographyFailure("degenerate homography")
    H = H / H[2, 2]
    mapped = cv2.perspectiveTransform(a.reshape(-1, 1, 2).astype(np.float64), H).reshape(-1, 2)
    residual = float(np.sqrt(np.mean(np.sum((mapped[inliers] - b[inliers]) ** 2, axis=1))))
    m = matches or Matches(a, b, np.ones(len(a)))
    return HomographyFit(H, inliers, m, residual)


def estimate(gray_a: np.ndarray, gray_b: np.ndarray, params: MatchParams | None = None, *,
             guess: np.ndarray | None = None, rng: np.random.Generator | None = None,
             refinements: int = 2) -> HomographyFit | HomographyFailure:
    """Match A into B and fit the homography H_b_from_a, refined by re-matching on the warped image."""
    params = params or MatchParams()
    found = match(gray_a, gray_b, params, rng=rng, guess=guess)
    if not found:
        return HomographyFailure(found.reason)
    result = fit(found.a, found.b, threshold_px=3.0, matches=found)
    if not result:
        return result
    for round_ in range(refinements):   # the second round starts from a sharper H: a smaller window
        window = params.refine_window_px if round_ == 0 else 1
        refined = refine(gray_a, gray_b, found.candidates_a, result.H, params.features_a.block_px,
                         window, correlations=result.matches.correlations)
        better = fit(refined.a, refined.b, threshold_px=1.5, matches=refined)
        if not better:
            break
        result = better
    return result


def corner_error_px(H_est: np.ndarray, H_true: np.ndarray, width: int, height: int) -> float:
    """Mean distance (px) between the image corners mapped by two homographies."""
    corners = np.array([[0, 0], [width - 1, 0], [width - 1, height - 1], [0, height - 1]], np.float64)
    a = cv2.perspectiveTransform(corners.reshape(-1, 1, 2), H_est).reshape(-1, 2)
    b = cv2.perspectiveTransform(corners.reshape(-1, 1, 2), H_true).reshape(-1, 2)
    return float(np.linalg.norm(a - b, axis=1).mean())
