"""TMS's core: a geo-referenced mosaic of the ground from the UAVs' geo-referenced frames.

The mosaic is a north-up raster of the mission frame: cell (column, row) covers east
``east_min + [column, column + 1] × resolution`` and north ``north_max − [row + 1, row] × resolution``.
Each frame is warped onto it through ``G_grid_from_ground · H_ground_from_image``. Where frames overlap,
the surest view wins: the one whose cell may be least wrong, ``√(d² + σ²)`` m, with ``d`` the ground a
source pixel covers there (``√|det ∂ground/∂pixel|``) and ``σ`` the frame's placement 1-σ (from its
geo-reference); of views about as sure (within ``tolerance``) the latest, so the map shows the fire
as it is now. Pure numpy/OpenCV.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from aiip_core.georef import ground_per_pixel, to_ground
from ground_segment.core.masked import copy_where


@dataclass(frozen=True)
class MosaicParams:
    max_m_per_px: float = 2.0     # views coarser than this at a cell leave it alone
    tolerance: float = 0.25       # a view up to this much coarser than the cell's still replaces it (newer)
    sample_step_px: int = 16      # the frame's footprint and detail are computed on this grid


class Mosaic:
    """``image`` (H, W, 3) BGR uint8, ``error_m`` (H, W) float32 (how wrong each cell may be, m: its source
    pixel's ground size and its frame's placement 1-σ; inf where nothing was seen) over ``extent_m`` (east_min, north_min, east_max, north_max) at
    ``resolution_m`` per cell."""

    def __init__(self, extent_m: tuple[float, float, float, float], resolution_m: float,
                 params: MosaicParams = MosaicParams()) -> None:
        east_min, north_min, east_max, north_max = extent_m
        if not (east_max > east_min and north_max > north_min and resolution_m > 0):
            raise ValueError(f"the extent {extent_m} must run from its minimum to its maximum, and the "
                             f"resolution ({resolution_m} m) be positive")
        self.resolution_m = float(resolution_m)
        self.width = int(np.ceil((east_max - east_min) / resolution_m))
        self.height = int(np.ceil((north_max - north_min) / resolution_m))
        self.east_min, self.north_max = float(east_min), float(north_min) + self.height * resolution_m
        self.params = params
        self.image = np.zeros((self.height, self.width, 3), np.uint8)
        self.error_m = np.full((self.height, self.width), np.inf, np.float32)
        self.frames = 0

    @property
    def north_min(self) -> float:
        return self.north_max - self.height * self.resolution_m

    @property
    def G_grid_from_ground(self) -> np.ndarray:
        """(east, north, 1) → (column, row, 1) of cell centres."""
        r = self.resolution_m
        return np.array([[1 / r, 0, -self.east_min / r - 0.5], [0, -1 / r, self.north_max / r - 0.5], [0, 0, 1]])

    def cell_centres_m(self, columns: np.ndarray, rows: np.ndarray) -> np.ndarray:
        """Ground (east, north) (N, 2) of cells."""
        r = self.resolution_m
        return np.column_stack([self.east_min + (columns + 0.5) * r, self.north_max - (rows + 0.5) * r])

    @property
    def seen(self) -> np.ndarray:
        return np.isfinite(self.error_m)

    def add(self, bgr: np.ndarray, H_ground_from_image: np.ndarray, placement_sigma_m: float = 0.0) -> int:
        """Warp one frame (h, w, 3) onto the mosaic, placed by its geo-reference within
        ``placement_sigma_m`` (1-σ); the number of cells it updated."""
        p = self.params
        h, w = bgr.shape[:2]
        H = np.asarray(H_ground_from_image, np.float64)
        xs, ys = np.meshgrid(np.arange(0, w + p.sample_step_px, p.sample_step_px, dtype=np.float64).clip(0, w - 1),
                             np.arange(0, h + p.sample_step_px, p.sample_step_px, dtype=np.float64).clip(0, h - 1))
        pixels = np.column_stack([xs.ravel(), ys.ravel()])
        ground, ahead = to_ground(H, pixels)
        detail = np.full(len(pixels), np.inf)
        detail[ahead] = np.sqrt(np.abs(np.linalg.det(ground_per_pixel(H, pixels[ahead]))))
        useful = ahead & (detail <= p.max_m_per_px)
        if not useful.any():
            return 0
        cells = np.column_stack([ground[useful], np.ones(useful.sum())]) @ self.G_grid_from_ground.T
        margin = p.sample_step_px * float(detail[useful].max()) / self.resolution_m
        c0, r0 = np.floor(cells[:, :2].min(axis=0) - margin).astype(int)
        c1, r1 = np.ceil(cells[:, :2].max(axis=0) + margin).astype(int)
        c0, r0, c1, r1 = max(c0, 0), max(r0, 0), min(c1, self.width), min(r1, self.height)
        if c1 <= c0 or r1 <= r0:
            return 0
        H_roi = np.array([[1, 0, -c0], [0, 1, -r0], [0, 0, 1]]) @ self.G_grid_from_ground @ H
        size = (c1 - c0, r1 - r0)
        warped = cv2.warpPerspective(bgr, H_roi, size, flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        error = np.hypot(detail, placement_sigma_m)
        detail_image = cv2.resize(np.where(useful, error, np.inf).reshape(xs.shape).astype(np.float32),
                                  (xs.shape[1] * p.sample_step_px, xs.shape[0] * p.sample_step_px),
                                  interpolation=cv2.INTER_NEAREST)[:h, :w]
        new_detail = cv2.warpPerspective(detail_image, H_roi, size, flags=cv2.INTER_NEAREST,
                                         borderMode=cv2.BORDER_CONSTANT, borderValue=np.inf)
        old = self.error_m[r0:r1, c0:c1]
        better = np.isfinite(new_detail) & (new_detail <= old * (1 + p.tolerance))   # inf: the frame does not reach
        # a cell in front of the camera maps back with w = 1 / (H p)_w, positive (H is normalised so that the
        # ground's pixels have a positive w); w is affine in the cell, so when the box's corners are in front
        # every cell is
        back = np.linalg.inv(self.G_grid_from_ground @ H)[2]
        corners = np.array([[c0, r0, 1], [c1 - 1, r0, 1], [c0, r1 - 1, 1], [c1 - 1, r1 - 1, 1]], np.float64) @ back
        if (corners <= 0).any():
            columns = np.arange(c0, c1, dtype=np.float32)[None, :]
            rows = np.arange(r0, r1, dtype=np.float32)[:, None]
            better &= back[0] * columns + back[1] * rows + back[2] > 0
        copy_where(warped, better, self.image[r0:r1, c0:c1])
        copy_where(new_detail, better, old)
        self.frames += 1
        return int(better.sum())


def local_shifts_m(image: np.ndarray, reference: np.ndarray, seen: np.ndarray, resolution_m: float, *,
                   tile_px: int = 64, min_seen: float = 0.95, min_response: float = 0.1) -> np.ndarray:
    """How far (east, north) m each tile of a mosaic (H, W, 3) lies from a reference of the same grid
    (where the same ground should be): phase correlation over the tiles seen at least ``min_seen``,
    those whose correlation peak stands at least ``min_response``. (N, 2)."""
    grey, ref = (cv2.cvtColor(i, cv2.COLOR_BGR2GRAY).astype(np.float32) for i in (image, reference))
    window = cv2.createHanningWindow((tile_px, tile_px), cv2.CV_32F)
    shifts = []
    for r in range(0, image.shape[0] - tile_px + 1, tile_px):
        for c in range(0, image.shape[1] - tile_px + 1, tile_px):
            if seen[r:r + tile_px, c:c + tile_px].mean() < min_seen:
                continue
            (dx, dy), response = cv2.phaseCorrelate(ref[r:r + tile_px, c:c + tile_px],
                                                     grey[r:r + tile_px, c:c + tile_px], window)
            if response >= min_response:
                shifts.append((dx * resolution_m, -dy * resolution_m))
    return np.array(shifts, np.float64).reshape(-1, 2)
