"""A frame's view and its fire carried onto the ground under the frame's homography, as polygons in the
mission frame: what a consumer of fire observations (EMS) puts on its own raster without decoding the
mask or warping it.

- :func:`view_on_ground`: the ground the image shows, the image rectangle's part below the horizon
  mapped to the ground.
- :func:`outlines_on_ground`: the outlines of a mask's regions on the ground, holes included (even-odd:
  a ring inside another is a hole).

Pixel (x, y) covers [x - 0.5, x + 0.5] × [y - 0.5, y + 0.5]. The outlines run along the pixels' edges: they
are traced on the lattice of the mask's pixel centres, edges and corners (each edge and corner of a fire
pixel set), whose outermost points are the edges; so a ground cell is inside them exactly when its centre
falls in a fire pixel, as when the mask is warped to the cell with nearest-neighbour sampling. (Only a
mask whose outlines would pass the vertex bound is simplified, a quarter of a pixel at a time.) Pure
numpy/OpenCV.
"""

from __future__ import annotations

import cv2
import numpy as np

MAX_SIMPLIFY = 8.0
"""Outlines are simplified at most within this many lattice steps (4 pixels) to fit their vertex bound; past
it the smallest are left out."""
HORIZON_MARGIN = 1e-3
"""The view is cut where a point's homogeneous weight falls to this fraction of the largest of the image's
corners (about a thousand times as far as the nearest corner): beyond it lies the horizon."""


def view_on_ground(H_ground_from_image: np.ndarray, size_px: tuple[int, int]) -> np.ndarray:
    """The ground (east, north) m an image of ``size_px`` (width, height) shows under H: (K, 2), the
    image's rectangle cut at the horizon, mapped; (0, 2) when it shows only sky."""
    w, h = size_px
    corners = np.array([[-0.5, -0.5], [w - 0.5, -0.5], [w - 0.5, h - 0.5], [-0.5, h - 0.5]], np.float64)
    H = np.asarray(H_ground_from_image, np.float64)
    weights = np.column_stack([corners, np.ones(4)]) @ H[2]
    if weights.max() <= 0:
        return np.zeros((0, 2))
    kept = _cut(corners, weights, HORIZON_MARGIN * weights.max())
    if len(kept) < 3:
        return np.zeros((0, 2))
    ground = np.column_stack([kept, np.ones(len(kept))]) @ H.T
    return ground[:, :2] / ground[:, 2:]


def _cut(polygon: np.ndarray, weights: np.ndarray, floor: float) -> np.ndarray:
    """The part of a convex polygon (K, 2) whose vertices' weights (affine in the point) are ≥ ``floor``
    (one pass of Sutherland–Hodgman against that line)."""
    out = []
    for i in range(len(polygon)):
        a, b = polygon[i], polygon[(i + 1) % len(polygon)]
        wa, wb = weights[i], weights[(i + 1) % len(polygon)]
        if wa >= floor:
            out.append(a)
        if (wa >= floor) != (wb >= floor):
            out.append(a + (floor - wa) / (wb - wa) * (b - a))
    return np.array(out, np.float64).reshape(-1, 2)


def outlines_on_ground(mask: np.ndarray, H_ground_from_image: np.ndarray, max_points: int = 20_000) -> list[np.ndarray]:
    """The outlines (each (K, 2) east, north m) of the regions of ``mask`` (H, W) bool on the ground under
    H, their holes among them (even-odd), with at most ``max_points`` vertices in all (a mask of speckles is
    simplified until they fit, and past ``MAX_SIMPLIFY`` its smallest outlines left out). Outlines beyond the
    horizon are left out. [] for an empty mask."""
    rows, cols = np.nonzero(mask.any(axis=1))[0], np.nonzero(mask.any(axis=0))[0]
    if not len(rows):
        return []
    y0, y1, x0, x1 = rows[0], rows[-1] + 1, cols[0], cols[-1] + 1
    crop = np.pad(mask[y0:y1, x0:x1], 1).astype(np.uint8)
    lattice = np.zeros((2 * crop.shape[0] + 1, 2 * crop.shape[1] + 1), np.uint8)
    lattice[1::2, 1::2] = crop                        # pixel centres; then their edges and corners
    lattice = cv2.dilate(lattice, np.ones((3, 3), np.uint8))
    contours, _ = cv2.findContours(lattice, cv2.RETR_CCOMP, cv2.CHAIN_APPROX_SIMPLE)
    rings = [c.reshape(-1, 2) for c in contours]
    tolerance = 0.5                                   # lattice steps: a quarter of a pixel, doubled until they fit
    while sum(len(r) for r in rings) > max_points and tolerance <= MAX_SIMPLIFY:
        rings = [cv2.approxPolyDP(c, tolerance, True).reshape(-1, 2) for c in contours]
        tolerance *= 2
    if sum(len(r) for r in rings) > max_points:       # speckles beyond simplifying: the largest rings kept
        rings.sort(key=lambda r: -abs(cv2.contourArea(r.astype(np.float32))))
        counts = np.cumsum([len(r) for r in rings])
        rings = rings[:int(np.searchsorted(counts, max_points, side="right"))]
    H = np.asarray(H_ground_from_image, np.float64)
    outlines = []
    for ring in rings:
        if len(ring) < 3:
            continue
        pixels = ring / 2 - 0.5 + (x0 - 1, y0 - 1)      # lattice point g is g / 2 - 0.5 of the padded crop
        ground = np.column_stack([pixels, np.ones(len(pixels))]) @ H.T
        if (ground[:, 2] <= 0).any():
            continue
        outlines.append(ground[:, :2] / ground[:, 2:])
    return outlines
