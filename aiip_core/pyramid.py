"""Image pyramid: the coarse level the matcher searches on, and homographies between levels.

Matching runs where a large displacement is a small one and every block covers
a wide patch of the scene (a quarter of the size for 640×480 frames); the
homography found there is carried back to full resolution and refined.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from aiip_core.features import FeatureParams, select


def coarse_levels(shape: tuple[int, ...], coarse_min_side_px: int) -> int:
    """Number of halvings that bring the image's smaller side down to about ``coarse_min_side_px``
    (never below it)."""
    return max(0, int(math.floor(math.log2(min(shape[:2]) / coarse_min_side_px))))


def pyramid(gray: np.ndarray, levels: int) -> list[np.ndarray]:
    """The image (H, W) and its ``levels`` successive halvings by Gaussian reduction, finest first."""
    images = [gray]
    for _ in range(levels):
        images.append(cv2.pyrDown(images[-1]))
    return images


def rescale(H: np.ndarray, factor: float) -> np.ndarray:
    """A homography between images scaled by ``factor`` (3×3 → 3×3): S H S⁻¹ with S = diag(f, f, 1)."""
    S = np.diag([factor, factor, 1.0])
    scaled = S @ np.asarray(H, np.float64) @ np.diag([1 / factor, 1 / factor, 1.0])
    return scaled / scaled[2, 2]


class Pyramid:
    """An image (H, W) uint8 with its pyramid and the stable blocks selected on its levels, each computed
    once: a stream's reference frame is matched against many frames."""

    def __init__(self, gray: np.ndarray, levels: int) -> None:
        self.levels = pyramid(gray, levels)
        self._selected: dict[tuple[int, FeatureParams], np.ndarray] = {}

    @property
    def shape(self) -> tuple[int, int]:
        return self.levels[0].shape

    def __getitem__(self, level: int) -> np.ndarray:
        return self.levels[level]

    def __len__(self) -> int:
        return len(self.levels)

    def selected(self, level: int, params: FeatureParams) -> np.ndarray:
        """The stable blocks (N, 2) of a level, as :func:`~aiip_core.features.select` finds them."""
        key = (level, params)
        if key not in self._selected:
            self._selected[key] = select(self.levels[level], params)
        return self._selected[key]
