"""Finding ground-control markers in a frame, around where the current geo-reference puts them.

For each landmark the marker's expected look is rendered from its pattern
(:func:`geometry.landmarks.marker_pattern`) through the predicted image-to-ground
homography, at the image pixels around its predicted position (4×4 samples a
pixel), and searched for by normalised correlation (only the marker's own
pixels count) within a window that covers the prediction's uncertainty. The
peak is located to sub-pixel precision by parabolas.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from aiip_core.geofilter import GeoFilter
from aiip_core.georef import ground_per_pixel, locate
from aiip_core.matching import similarity
from aiip_core.refinement import parabola_offset


@dataclass(frozen=True)
class Sighting:
    """A landmark found: its index in the list, its pixel (x, y), where it was predicted, and the
    correlation peak."""

    index: int
    pixel: np.ndarray
    predicted: np.ndarray
    score: float
    radius: float = 0.0          # how far from the prediction it was searched for, px
    size_px: float = 0.0         # the marker's smaller extent in the frame


def search_radii(filt: GeoFilter, centres_m: np.ndarray, floor_px: float = 3.0, ceiling_px: float = 40.0) -> np.ndarray:
    """How far (px) to search for each marker (M, 2) ENU m: 3 σ of its predicted pixel under the
    filter's state and covariance, within [floor, ceiling]; 0 where it cannot be in view."""
    H = filt.H_ground_from_image
    with np.errstate(divide="ignore", invalid="ignore"):
        predicted = cv2.perspectiveTransform(np.asarray(centres_m, np.float64).reshape(-1, 1, 2),
                                             np.linalg.inv(H)).reshape(-1, 2)
    _, cov, valid = locate(filt.x, filt.cov_x, predicted, filt.control_px, 0.0)
    per_pixel = ground_per_pixel(H, predicted)
    radius = np.zeros(len(predicted))
    for i in np.flatnonzero(valid & np.isfinite(predicted).all(axis=1)):
        inverse = np.linalg.inv(per_pixel[i])
        spread = max(float(np.linalg.eigvalsh(inverse @ cov[i] @ inverse.T).max()), 0.0)
        radius[i] = float(np.clip(3.0 * np.sqrt(spread), floor_px, ceiling_px))
    return radius


def consistent(sightings: list[Sighting], tolerance_px: float = 2.0, lone_radius_px: float = 12.0,
               distinct_px: float = 12.0) -> list[Sighting]:
    """The sightings that one correction of the prediction explains (a false match is one it does not).

    Three or more: the largest set that a similarity (from two of them) maps from predicted to found
    pixels within ``tolerance_px``, if it holds three; two: kept when their offsets agree within
    ``tolerance_px`` plus 2 % of their distance; one: kept only when it was searched for within
    ``lone_radius_px`` (the prediction was already good) or its marker is at least ``distinct_px``
    across (nothing else in the scene looks like it).
    """
    if len(sightings) == 1:
        lone = sightings[0]
        return sightings if lone.radius <= lone_radius_px or lone.size_px >= distinct_px else []
    predicted = np.array([s.predicted for s in sightings])
    found = np.array([s.pixel for s in sightings])
    if len(sightings) == 2:
        spread = np.linalg.norm((found[0] - predicted[0]) - (found[1] - predicted[1]))
        return sightings if spread <= tolerance_px + 0.02 * np.linalg.norm(predicted[0] - predicted[1]) else []
    best = np.zeros(len(sightings), bool)
    for i in range(len(sightings)):
        for j in range(i + 1, len(sightings)):
            M = similarity(predicted[[i, j]], found[[i, j]])
            agree = np.linalg.norm(predicted @ M[:, :2].T + M[:, 2] - found, axis=1) <= tolerance_px
            if agree.sum() > best.sum():
                best = agree
    return [s for s, keep in zip(sightings, best) if keep] if best.sum() >= 3 else []


def find(gray: np.ndarray, H_ground_from_image: np.ndarray, centres_m: np.ndarray, sides_m: np.ndarray,
         search_px: np.ndarray, *, min_score: float = 0.7, min_size_px: float = 4.0) -> list[Sighting]:
    """Sightings of the markers centred at ``centres_m`` (M, 2) ENU m, ``sides_m`` (M,) across, each
    searched within ``search_px`` (M,) of its predicted pixel in the grey frame (H, W); only the
    sightings that agree with one another are returned (:func:`consistent`)."""
    h, w = gray.shape
    H_image_from_ground = np.linalg.inv(H_ground_from_image)
    found = []
    for i, (centre, side, radius) in enumerate(zip(np.asarray(centres_m, float), sides_m, search_px)):
        if not np.isfinite(radius) or radius <= 0:
            continue
        corners = centre + side / 2 * np.array([[-1, -1], [1, -1], [1, 1], [-1, 1.0], [0, 0]])
        projected = np.column_stack([corners, np.ones(5)]) @ H_image_from_ground.T
        if np.any(projected[:, 2] * projected[4, 2] <= 0):
            continue                                        # behind the camera or across the horizon
        pixels = projected[:, :2] / projected[:, 2:]
        predicted = pixels[4]
        extent = np.abs(pixels[:4] - predicted).max(axis=0)
        if min(extent) * 2 < min_size_px:
            continue                                        # too small to be located
        half = np.ceil(extent).astype(int) + 1
        radius = int(np.ceil(radius))
        x0, y0 = np.round(predicted).astype(int)
        if x0 - half[0] - radius < 1 or y0 - half[1] - radius < 1 or x0 + half[0] + radius >= w - 1 \
                or y0 + half[1] + radius >= h - 1:
            continue                                        # (partly) outside the frame
        template, mask = _render(H_ground_from_image, centre, side, x0, y0, half)
        if mask.sum() < 9:
            continue
        region = gray[y0 - half[1] - radius:y0 + half[1] + radius + 1,
                      x0 - half[0] - radius:x0 + half[0] + radius + 1].astype(np.float32)
        score = cv2.matchTemplate(region, template, cv2.TM_CCOEFF_NORMED, mask=mask)
        score = np.nan_to_num(score, nan=-1.0, posinf=-1.0, neginf=-1.0)
        py, px = np.unravel_index(int(np.argmax(score)), score.shape)
        peak = float(score[py, px])
        if peak < min_score or not (0 < px < score.shape[1] - 1 and 0 < py < score.shape[0] - 1):
            continue
        dx = float(parabola_offset(float(score[py, px - 1]), peak, float(score[py, px + 1])))
        dy = float(parabola_offset(float(score[py - 1, px]), peak, float(score[py + 1, px])))
        found.append(Sighting(i, np.array([x0 - radius + px + dx, y0 - radius + py + dy]), predicted, peak, radius,
                              2 * float(min(extent))))
    return consistent(found)


def _render(H_ground_from_image: np.ndarray, centre: np.ndarray, side: float, x0: int, y0: int,
            half: np.ndarray, samples: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """The marker as it should look at pixels x0 ± half[0], y0 ± half[1]: (template, mask) float32."""
    offsets = (np.arange(samples) + 0.5) / samples - 0.5
    xs = np.arange(x0 - half[0], x0 + half[0] + 1)[None, :, None, None] + offsets[None, None, None, :]
    ys = np.arange(y0 - half[1], y0 + half[1] + 1)[:, None, None, None] + offsets[None, None, :, None]
    xs, ys = np.broadcast_arrays(xs, ys)
    p = np.stack([xs, ys, np.ones_like(xs)], axis=-1) @ H_ground_from_image.T
    local = np.abs(p[..., :2] / p[..., 2:] - centre)                  # ground offset from the centre, m
    reach = local.max(axis=-1)
    on_marker = reach < side / 2
    value = np.where(reach < side / 4, 0.05, 0.95)
    coverage = on_marker.mean(axis=(2, 3))
    template = np.where(on_marker, value, 0.0).sum(axis=(2, 3)) / np.maximum(on_marker.sum(axis=(2, 3)), 1)
    return template.astype(np.float32), (coverage > 0.99).astype(np.float32)
