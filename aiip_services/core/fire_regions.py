"""A fire mask's connected regions, each located on the ground: where DACLE's alarms come from."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from bbcs.outline import convex_outline
from aiip_services.core.georef import ground_per_pixel, locate_by_homography, to_ground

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
                 values: np.ndarray | None = None, *, min_area_px: int = 4, max_regions: int = 64,
                 reach_samples: int = 200, max_outline: int = 32) -> list[Region]:
    """The connected regions (8-neighbour) of a fire mask (H, W) bool of at least ``min_area_px``, the
    largest ``max_regions``, located through the frame's geo-reference (H_ground_from_image 3×3 and the
    9×9 covariance of its entries). ``values`` (H, W), when given, gives each region's peak. Regions whose
    centroid lies beyond the horizon are left out."""
    count, labels, stats, centroids = cv2.connectedComponentsWithStats(fire.astype(np.uint8), connectivity=8)
    areas = stats[1:, cv2.CC_STAT_AREA]
    order = [i + 1 for i in np.argsort(-areas, kind="stable") if areas[i] >= min_area_px][:max_regions]
    if not order:
        return []
    H = np.asarray(H_ground_from_image, np.float64)
    ground, cov, valid = locate_by_homography(H, h_cov, centroids[order])
    J = ground_per_pixel(H, centroids[order])
    cov = cov + CENTROID_SIGMA_PX ** 2 * J @ J.transpose(0, 2, 1)
    regions = []
    for k, label in enumerate(order):
        if not valid[k] or not np.isfinite(cov[k]).all():
            continue
        x, y, w, h = stats[label, :4]
        inside = labels[y:y + h, x:x + w] == label
        rows, cols = np.nonzero(inside)
        step = max(1, len(rows) // reach_samples)
        pixels = np.column_stack([cols[::step] + x, rows[::step] + y]).astype(np.float64)
        reach, seen = to_ground(H, pixels)
        outline = convex_outline(np.vstack([reach[seen], ground[k][None]]), max_outline)
        radius = float(np.linalg.norm(outline - ground[k], axis=1).max())
        peak = float(values[y:y + h, x:x + w][inside].max()) if values is not None else float("nan")
        regions.append(Region(centroids[label], int(stats[label, cv2.CC_STAT_AREA]), ground[k],
                              0.5 * (cov[k] + cov[k].T), outline, radius, peak))
    return regions

