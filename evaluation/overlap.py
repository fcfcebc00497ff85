"""Geo-location checked across overlapping real photos: the same ground feature located from each photo's
own metadata (EXIF GPS, DJI gimbal attitude) must land in the same place, within the two stated
uncertainties. Without surveyed points this is the test real data allows; it measures the photos' and
the ground model's errors that differ between the two views (a bias both share cancels).

Features are SIFT correspondences (8000 at a quarter of the size, ratio test), verified by the epipolar
geometry alone, so that no ground model chooses them.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from aiip_services import locating
from evaluation.known_motions import scene_correspondences
from aiip_core.georef import locate_on_ground
from geometry.ground import HIT, Ground

CHI2_2DOF_99 = 9.21


@dataclass(frozen=True)
class Agreement:
    """Of ``features`` matched between two photos, those located from both (``located``): the distance
    between their two locations (N,) m and its squared Mahalanobis distance (N,) under the sum of the
    two covariances."""

    features: int
    located: int
    distance_m: np.ndarray
    mahalanobis2: np.ndarray

    @property
    def within_ellipses(self) -> float:
        """The fraction within the stated uncertainties (chi-square 99 %, 2 degrees of freedom)."""
        return float(np.mean(self.mahalanobis2 <= CHI2_2DOF_99)) if self.located else float("nan")


def correspondences(a: Path, b: Path, scale: float = 0.25) -> tuple[np.ndarray, np.ndarray]:
    """Matched pixels (N, 2) of two photos, at full resolution."""
    grey = [cv2.resize(cv2.imread(str(p), cv2.IMREAD_GRAYSCALE), None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
            for p in (a, b)]
    pa, pb = scene_correspondences(*grey, ratio=0.75)
    return (pa + 0.5) / scale - 0.5, (pb + 0.5) / scale - 0.5


def agreement(first: locating.Viewpoint, second: locating.Viewpoint, pixels_first: np.ndarray,
              pixels_second: np.ndarray, ground: Ground, pixel_sigma_px: float = 1.0) -> Agreement:
    """How the two photos' locations of the same features (pixels (N, 2) in each) agree on ``ground``
    (both viewpoints in one mission frame)."""
    points_a, cov_a, why_a = locate_on_ground(first.pose, first.cov, first.camera, pixels_first, ground,
                                              pixel_sigma_px)
    points_b, cov_b, why_b = locate_on_ground(second.pose, second.cov, second.camera, pixels_second, ground,
                                              pixel_sigma_px)
    both = (why_a == HIT) & (why_b == HIT)
    d = points_a[both, :2] - points_b[both, :2]
    S = cov_a[both, :2, :2] + cov_b[both, :2, :2]
    return Agreement(len(pixels_first), int(both.sum()), np.linalg.norm(d, axis=1),
                     np.einsum("ni,nij,nj->n", d, np.linalg.inv(S), d) if both.any() else np.zeros(0))
