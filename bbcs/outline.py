"""Outlines of regions of a raster, cut into the runs that matter (a fire's front, say).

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
