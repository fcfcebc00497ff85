"""Outlines: of regions of a raster, cut into the runs that matter (a fire's front, say), and convex
outlines of point sets with the gap between two.

Pure numpy/OpenCV: masks in, pixel polylines out.
"""

from __future__ import annotations

import cv2
import numpy as np


def outline_runs(mask: np.ndarray, keep: np.ndarray, min_points: int = 2) -> list[np.ndarray]:
    """Polylines (N, 2) of (column, row) along the outer outline of each region of ``mask`` (H, W)
    bool, cut where the outline leaves the pixels of ``keep`` (H, W) bool; an outline kept all round
    comes back closed (its first point repeated at the end). Runs shorter than ``min_points`` are left
    out."""
    contours, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    lines = []
    for contour in contours:
        uv = contour[:, 0, :]
        kept = keep[uv[:, 1], uv[:, 0]]
        if kept.all():
            lines.append(np.vstack([uv, uv[:1]]).astype(np.float64))
            continue
        start = int(np.argmin(kept))                   # begin at a point left out, so no run wraps round
        uv, kept = np.roll(uv, -start, axis=0), np.roll(kept, -start)
        edges = np.flatnonzero(np.diff(np.r_[0, kept.astype(np.int8), 0]))
        lines.extend(uv[a:b].astype(np.float64) for a, b in zip(edges[::2], edges[1::2]) if b - a >= min_points)
    return lines


def smooth_polyline(points: np.ndarray, window: int, spacing: float) -> np.ndarray:
    """A polyline (N, 2) smoothed by a moving average over ``window`` points (its ends held) and
    resampled every ``spacing`` along its length (same unit as the points); (M, 2)."""
    if len(points) < 2:
        return np.asarray(points, np.float64)
    half = max(0, min(window, len(points)) // 2)
    padded = np.vstack([np.repeat(points[:1], half, axis=0), points, np.repeat(points[-1:], half, axis=0)])
    kernel = np.ones(2 * half + 1) / (2 * half + 1)
    smooth = np.column_stack([np.convolve(padded[:, i], kernel, mode="valid") for i in range(2)])
    along = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(smooth, axis=0), axis=1))]
    if along[-1] <= 0:
        return smooth[:1]
    stations = np.linspace(0.0, along[-1], max(2, int(np.ceil(along[-1] / spacing)) + 1))
    return np.column_stack([np.interp(stations, along, smooth[:, i]) for i in range(2)])


def convex_outline(points_m: np.ndarray, max_vertices: int = 32) -> np.ndarray:
    """The convex hull (K, 2), K ≤ ``max_vertices``, of ground points (N, 2) (every n-th vertex when longer)."""
    hull = cv2.convexHull(np.asarray(points_m, np.float32)).reshape(-1, 2).astype(np.float64)
    step = -(-len(hull) // max_vertices)
    return hull[::step]


def outline_distance(a_m: np.ndarray, b_m: np.ndarray) -> float:
    """The gap between two convex outlines (K, 2) and (L, 2), m: 0 when a vertex of one lies inside the
    other, else the least distance from a vertex of one to the other's outline."""
    gaps = []
    for points, polygon in ((a_m, b_m), (b_m, a_m)):
        if len(polygon) < 3:
            gaps.extend(float(np.linalg.norm(points - q, axis=1).min()) for q in polygon)
            continue
        contour = np.asarray(polygon, np.float32).reshape(-1, 1, 2)
        for q in points:
            signed = cv2.pointPolygonTest(contour, (float(q[0]), float(q[1])), True)
            if signed >= 0:
                return 0.0
            gaps.append(-signed)
    return min(gaps)
