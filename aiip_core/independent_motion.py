"""Independent motion: regions whose motion does not follow the stabilising homography.

Two kinds of evidence, merged into candidate boxes:

- the **warped frame difference**: the previous frame warped onto the current one
  by the frame-to-frame homography, subtracted, blurred, and thresholded at a
  robust multiple of its own spread (median + ``k`` × 1.4826 × MAD, no fixed
  grey-level constant), then opened and closed and split into connected regions;
- **clusters of outliers** of the homography fit: points that did not follow it,
  linked when closer than ``link_px``, at least ``min_points`` together.

Regions with parallax (structures above the ground plane) are candidates too; the
identification stage decides what they are. Pure functions on grey frames (H, W)
uint8; boxes are (x, y, w, h) pixels.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np


@dataclass(frozen=True)
class MotionParams:
    blur_px: int = 5                 # Gaussian blur of both frames before differencing (odd)
    k_mad: float = 6.0               # threshold: median + k × 1.4826 × MAD of the difference
    floor_grey: float = 12.0         # ... and never below this (noise-free frames have MAD 0)
    min_area_px: int = 30            # smallest region kept
    link_px: float = 20.0            # outlier points closer than this belong together
    min_points: int = 3
    margin_px: int = 4               # boxes are grown by this much


@dataclass(frozen=True)
class Candidate:
    """A region that moved on its own: box (x, y, w, h) px, its centre, and the evidence (pixels that
    differ, outlier points inside)."""

    box: tuple[int, int, int, int]
    changed_px: int
    outliers: int

    @property
    def centre(self) -> tuple[float, float]:
        x, y, w, h = self.box
        return x + w / 2, y + h / 2


def difference_mask(previous: np.ndarray, current: np.ndarray, H_cur_from_prev: np.ndarray,
                    params: MotionParams = MotionParams()) -> np.ndarray:
    """Pixels (H, W) bool of the current frame that the warped previous frame does not explain."""
    h, w = current.shape
    k = (params.blur_px, params.blur_px)
    warped = cv2.warpPerspective(cv2.GaussianBlur(previous, k, 0), H_cur_from_prev, (w, h), flags=cv2.INTER_LINEAR)
    corners = cv2.perspectiveTransform(np.float32([[0, 0], [w - 1, 0], [w - 1, h - 1], [0, h - 1]])[None],
                                       np.asarray(H_cur_from_prev, np.float64))[0]
    covered = np.zeros((h, w), np.uint8)
    cv2.fillConvexPoly(covered, np.round(corners).astype(np.int32), 1)
    covered = cv2.erode(covered, np.ones((5, 5), np.uint8)) > 0
    diff = cv2.absdiff(cv2.GaussianBlur(current, k, 0), warped)
    values = diff[::4, ::4][covered[::4, ::4]]            # the threshold's statistics from every 16th pixel
    if values.size == 0:
        return np.zeros((h, w), bool)
    median = float(np.median(values))
    mad = float(np.median(np.abs(values.astype(np.float32) - median)))
    threshold = max(median + params.k_mad * 1.4826 * mad, params.floor_grey)
    mask = ((diff > threshold) & covered).astype(np.uint8)
    mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
    mask = cv2.morphologyEx(mask, cv2.MORPH_CLOSE, np.ones((5, 5), np.uint8))
    return mask > 0


def solid(mask: np.ndarray) -> np.ndarray:
    """A mask (H, W) bool with each of its regions filled to its convex hull: a moving body differs from the
    frame before at its edges and its texture, not where it is plain inside, yet all of it moves."""
    filled = mask.astype(np.uint8)
    contours, _ = cv2.findContours(filled, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    for contour in contours:
        cv2.fillConvexPoly(filled, cv2.convexHull(contour), 1)
    return filled > 0


def outlier_clusters(points: np.ndarray, link_px: float, min_points: int) -> list[np.ndarray]:
    """Groups of points (each (n, 2)) linked by distances under ``link_px`` (single linkage)."""
    points = np.asarray(points, np.float64).reshape(-1, 2)
    n = len(points)
    if n == 0:
        return []
    near = np.linalg.norm(points[:, None] - points[None], axis=2) < link_px
    label = -np.ones(n, int)
    groups = []
    for seed in range(n):
        if label[seed] >= 0:
            continue
        label[seed] = len(groups)
        members, frontier = [seed], [seed]
        while frontier:
            linked = np.flatnonzero(near[frontier].any(axis=0) & (label < 0))
            label[linked] = len(groups)
            members.extend(linked)
            frontier = list(linked)
        groups.append(points[members])
    return [g for g in groups if len(g) >= min_points]


def candidates(previous: np.ndarray, current: np.ndarray, H_cur_from_prev: np.ndarray,
               outliers_px: np.ndarray | None = None, params: MotionParams = MotionParams()) -> list[Candidate]:
    """Candidate regions of independent motion in the current frame, largest evidence first."""
    h, w = current.shape
    mask = difference_mask(previous, current, H_cur_from_prev, params).astype(np.uint8)
    for group in outlier_clusters(outliers_px if outliers_px is not None else np.zeros((0, 2)),
                                  params.link_px, params.min_points):
        x0, y0 = np.floor(group.min(axis=0)).astype(int)
        x1, y1 = np.ceil(group.max(axis=0)).astype(int)
        cv2.rectangle(mask, (max(x0, 0), max(y0, 0)), (min(x1, w - 1), min(y1, h - 1)), 2, -1)
    count, labels, stats, _ = cv2.connectedComponentsWithStats((mask > 0).astype(np.uint8), connectivity=8)
    found = []
    points = np.asarray(outliers_px if outliers_px is not None else np.zeros((0, 2))).reshape(-1, 2)
    for i in range(1, count):
        x, y, bw, bh, area = stats[i]
        changed = int(((labels[y:y + bh, x:x + bw] == i) & (mask[y:y + bh, x:x + bw] == 1)).sum())
        inside = int(((points[:, 0] >= x) & (points[:, 0] < x + bw) & (points[:, 1] >= y) & (points[:, 1] < y + bh)).sum())
        if changed < params.min_area_px and inside < params.min_points:
            continue
        m = params.margin_px
        box = (max(0, x - m), max(0, y - m), min(w, x + bw + m) - max(0, x - m), min(h, y + bh + m) - max(0, y - m))
        found.append(Candidate(tuple(int(v) for v in box), changed, inside))
    return sorted(found, key=lambda c: -(c.changed_px + 20 * c.outliers))
