"""A fire mask's connected regions, each located on the ground: where DACLE's alarms come from."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from geometry.outline import convex_outline
from aiip_core.georef import ground_per_pixel, locate_by_homography, to_ground

CENTROID_SIGMA_PX = 1.0
"""1-σ of a region's centroid in the image (its edge pixels come and go with the threshold)."""


@dataclass(frozen=True)
class Region:
    """One connected region: centroid (x, y) px, area px, ground point (east, north) m with its 2×2
    covariance m², the convex outline (K, 2) of its pixels on the ground (east, north) m and how far it
    reaches from the point, m, and its hottest value (the image's unit; NaN for visual)."""

    centre_px: np.ndarray
    area_px: int
    ground_m: np.ndarray
    cov_m2: np.ndarray
    outline_m: np.ndarray
    radius_m: float
    peak: float


def fire_regions(fire: np.ndarray, H_ground_from_image: np.ndarray, h_cov: np.ndarray,
                 values: np.ndarray | None = None, *, on_ground: np.ndarray | None = None, min_area_px: int = 4,
                 max_regions: int = 64, reach_samples: int = 200, max_outline: int = 32) -> list[Region]:
    """The connected regions (8-neighbour) of a fire mask (H, W) bool of at least ``min_area_px``, the
    largest ``max_regions``, located through the frame's geo-reference (H_ground_from_image 3×3 and the
    9×9 covariance of its entries). ``values`` (H, W), when given, gives each region's peak. ``on_ground``
    (H, W) bool, when given, marks the fire pixels that are the ground itself (not flames standing above
    it, whose pixels the homography would carry beyond the fire): a region with enough of them is placed
    and outlined by those alone. Regions whose centroid lies beyond the horizon are left out."""
    mask = fire.astype(np.uint8)
    x0, y0, w0, h0 = cv2.boundingRect(mask)      # the fire's box: most of a frame holds none
    if w0 == 0 or h0 == 0:
        return []
    x0, y0 = x0 - x0 % 2, y0 - y0 % 2             # on the labelling's 2×2 blocks: the same labels, in the same order
    box = np.s_[y0:y0 + h0 + 2, x0:x0 + w0 + 2]
    count, labels, stats, centroids = cv2.connectedComponentsWithStats(mask[box], connectivity=8)
    stats[:, 0] += x0
    stats[:, 1] += y0
    centroids += (x0, y0)
    labels = _Framed(labels, x0, y0)
    areas = stats[1:, cv2.CC_STAT_AREA]
    order = [i + 1 for i in np.argsort(-areas, kind="stable") if areas[i] >= min_area_px][:max_regions]
    if not order:
        return []
    placed = [_pixels_of(labels, stats, label, on_ground, min_area_px) for label in order]
    centres = np.array([pixels.mean(axis=0) for pixels in placed])
    H = np.asarray(H_ground_from_image, np.float64)
    ground, cov, valid = locate_by_homography(H, h_cov, centres)
    J = ground_per_pixel(H, centres)
    cov = cov + CENTROID_SIGMA_PX ** 2 * J @ J.transpose(0, 2, 1)
    regions = []
    for k, label in enumerate(order):
        if not valid[k] or not np.isfinite(cov[k]).all():
            continue
        x, y, w, h = stats[label, :4]
        inside = labels.window(x, y, w, h) == label
        reach, seen = to_ground(H, placed[k][::max(1, len(placed[k]) // reach_samples)])
        outline = convex_outline(np.vstack([reach[seen], ground[k][None]]), max_outline)
        radius = float(np.linalg.norm(outline - ground[k], axis=1).max())
        peak = float(values[y:y + h, x:x + w][inside].max()) if values is not None else float("nan")
        regions.append(Region(centroids[label], int(stats[label, cv2.CC_STAT_AREA]), ground[k],
                              0.5 * (cov[k] + cov[k].T), outline, radius, peak))
    return regions


class _Framed:
    """Labels of a window of the frame whose top-left pixel is (x0, y0): read in the frame's coordinates."""

    def __init__(self, labels: np.ndarray, x0: int, y0: int) -> None:
        self.labels, self.x0, self.y0 = labels, x0, y0

    def window(self, x: int, y: int, w: int, h: int) -> np.ndarray:
        """(h, w) labels of the frame's pixels x..x+w, y..y+h (inside the window)."""
        return self.labels[y - self.y0:y - self.y0 + h, x - self.x0:x - self.x0 + w]


def _pixels_of(labels: _Framed, stats: np.ndarray, label: int, on_ground: np.ndarray | None,
               min_area_px: int) -> np.ndarray:
    """(N, 2) x, y of the region's pixels on the ground when it has ``min_area_px`` of them, else all."""
    x, y, w, h = stats[label, :4]
    inside = labels.window(x, y, w, h) == label
    if on_ground is not None:
        grounded = inside & on_ground[y:y + h, x:x + w]
        if grounded.sum() >= min_area_px:
            inside = grounded
    rows, cols = np.nonzero(inside)
    return np.column_stack([cols + x, rows + y]).astype(np.float64)

