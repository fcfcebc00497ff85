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
        self._moving: np.ndarray | None = None

    def exclude_moving(self, moving: np.ndarray) -> None:
        """Pixels (h, w) bool, of any level, that move on their own: no block is selected within a block of
        them from now on (a reference's blocks on a boat or a vehicle would pull the next frames' fits)."""
        self._moving = moving
        self._selected.clear()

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
            self._selected[key] = select(self.levels[level], params, self._excluded(level, params.block_px))
        return self._selected[key]

    def _excluded(self, level: int, block_px: int) -> np.ndarray | None:
        """The moving pixels on ``level``, grown by half a block (no block may straddle them)."""
        if self._moving is None:
            return None
        h, w = self.levels[level].shape
        moving = self._moving.astype(np.uint8) * 255
        if moving.shape != (h, w):                     # any moving pixel marks what it falls in
            moving = cv2.resize(moving, (w, h), interpolation=cv2.INTER_AREA if moving.shape[0] > h else cv2.INTER_NEAREST)
        reach = 2 * (block_px // 2) + 1
        return cv2.dilate((moving > 0).astype(np.uint8), np.ones((reach, reach), np.uint8)) > 0
