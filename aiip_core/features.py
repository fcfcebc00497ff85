"""Feature selection: fixed-size blocks of pixels chosen for stability, spread over the image.

The stability criterion is Shi and Tomasi's: the smaller eigenvalue of the
block's gradient structure tensor (a block that is well conditioned for
tracking); blocks are taken at its local maxima, at least ``min_distance_px``
apart. Selection is per cell of a grid so that features cover the image
instead of piling up on its most textured part.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np


@dataclass(frozen=True)
class FeatureParams:
    block_px: int = 11           # side of the square block (odd)
    max_features: int = 400
    grid: tuple[int, int] = (8, 6)   # cells across, down
    quality: float = 0.01        # relative to the strongest response in the image
    min_distance_px: float = 8.0


@dataclass(frozen=True)
class Features:
    """Selected blocks: centres (N, 2) as (x, y), strongest first, and their normalised
    pixels (N, B*B) float32."""

    points: np.ndarray
    blocks: np.ndarray

    def __len__(self) -> int:
        return len(self.points)


def select(gray: np.ndarray, params: FeatureParams = FeatureParams(), exclude: np.ndarray | None = None) -> np.ndarray:
    """Centres (N, 2) of up to ``max_features`` stable blocks, spread over the grid; (x, y) pixels. Pixels of
    ``exclude`` (H, W) bool hold no block and do not set the quality bar (what moves on its own)."""
    h, w = gray.shape
    response = cv2.cornerMinEigenVal(gray, params.block_px)           # the criterion at every pixel
    if exclude is not None:
        response[exclude] = -1.0
    reach = 2 * int(params.min_distance_px) + 1
    peak = (response == cv2.dilate(response, np.ones((reach, reach), np.uint8))) \
        & (response > params.quality * float(response.max()))        # strongest within min_distance
    ys, xs = np.nonzero(peak)
    if len(xs) == 0:
        return np.zeros((0, 2), np.float32)
    order = np.argsort(-response[ys, xs], kind="stable")              # strongest first
    points = np.column_stack([xs[order], ys[order]]).astype(np.float32)
    per_cell = max(1, params.max_features // (params.grid[0] * params.grid[1]))
    keep = rank_in_cell(grid_cell(points, (w, h), params.grid)) < per_cell
    spare = params.max_features - int(keep.sum())      # cells short of features leave room for others
    if spare > 0:
        keep |= (~keep) & (np.cumsum(~keep) <= spare)
    return points[keep].astype(np.float32)


def grid_cell(points: np.ndarray, size: tuple[int, int], grid: tuple[int, int]) -> np.ndarray:
    """The cell (N,) int, numbered row by row, of each point (N, 2) (x, y) px of a frame of ``size`` (width,
    height) cut into a ``grid`` (across, down); points on or past an edge count in the cell beside it."""
    cols = np.clip((points[:, 0] * grid[0] / size[0]).astype(int), 0, grid[0] - 1)
    rows = np.clip((points[:, 1] * grid[1] / size[1]).astype(int), 0, grid[1] - 1)
    return rows * grid[0] + cols


def rank_in_cell(cell: np.ndarray) -> np.ndarray:
    """For points listed strongest first with their grid cell (N,) int: each one's rank (N,) among
    the points of its own cell (0 for the strongest of the cell)."""
    order = np.argsort(cell, kind="stable")
    sorted_cells = cell[order]
    first = np.searchsorted(sorted_cells, sorted_cells, side="left")
    rank = np.empty(len(cell), int)
    rank[order] = np.arange(len(cell)) - first
    return rank


def describe(gray: np.ndarray, points: np.ndarray, block_px: int) -> tuple[np.ndarray, np.ndarray]:
    """Zero-mean, unit-norm blocks (N, B*B) around points, and a mask of those that fit the image.

    The dot product of two such blocks is their normalised correlation.
    """
    h, w = gray.shape
    half = block_px // 2
    if len(points) == 0:
        return np.zeros((0, block_px * block_px), np.float32), np.zeros(0, bool)
    centres = np.round(points).astype(int)
    inside = (centres[:, 0] >= half) & (centres[:, 0] < w - half) & (centres[:, 1] >= half) & (centres[:, 1] < h - half)
    offsets = np.arange(-half, half + 1)
    rows = centres[inside, 1][:, None, None] + offsets[None, :, None]
    cols = centres[inside, 0][:, None, None] + offsets[None, None, :]
    blocks = gray[rows, cols].reshape(int(inside.sum()), block_px * block_px).astype(np.float32)
    blocks -= blocks.mean(axis=1, keepdims=True)
    norms = np.linalg.norm(blocks, axis=1, keepdims=True)
    textured = norms[:, 0] > 1e-3
    blocks = blocks / np.maximum(norms, 1e-6)
    mask = np.zeros(len(points), bool)
    mask[np.flatnonzero(inside)[textured]] = True
    return blocks[textured], mask


def orientation(gray: np.ndarray, points: np.ndarray, radius: int) -> np.ndarray:
    """The angle (N,) rad of each point's intensity centroid within a disc of ``radius`` px: where the
    block is brighter, seen from its centre (Rosin's measure, as ORB). It turns with the image and does
    not change when the brightness gains or loses a constant."""
    h, w = gray.shape
    offsets = np.arange(-radius, radius + 1)
    du, dv = np.meshgrid(offsets, offsets)
    disc = (du ** 2 + dv ** 2) <= radius ** 2
    centres = np.clip(np.round(points).astype(int), [radius, radius], [w - 1 - radius, h - 1 - radius])
    patches = gray[centres[:, 1, None, None] + dv[None], centres[:, 0, None, None] + du[None]].astype(np.float32)
    m10 = (patches * (du * disc)[None]).sum(axis=(1, 2))
    m01 = (patches * (dv * disc)[None]).sum(axis=(1, 2))
    return np.arctan2(m01, m10)


def describe_oriented(gray: np.ndarray, points: np.ndarray, block_px: int) -> tuple[np.ndarray, np.ndarray]:
    """As :func:`describe`, each block sampled (bilinear) in the frame of its own orientation: blocks
    (N, B*B) that a turn of the image leaves as they are, and the mask of the points used."""
    h, w = gray.shape
    half = block_px // 2
    reach = int(np.ceil(half * np.sqrt(2))) + 1
    if len(points) == 0:
        return np.zeros((0, block_px * block_px), np.float32), np.zeros(0, bool)
    inside = (points[:, 0] >= reach) & (points[:, 0] < w - reach) & (points[:, 1] >= reach) & (points[:, 1] < h - reach)
    chosen = points[inside].astype(np.float32)
    angle = orientation(gray, chosen, reach)
    c, s = np.cos(angle).astype(np.float32)[:, None, None], np.sin(angle).astype(np.float32)[:, None, None]
    u, v = np.meshgrid(np.arange(-half, half + 1, dtype=np.float32), np.arange(-half, half + 1, dtype=np.float32))
    map_x = (chosen[:, 0, None, None] + c * u - s * v).reshape(-1, block_px)
    map_y = (chosen[:, 1, None, None] + s * u + c * v).reshape(-1, block_px)
    sampled = cv2.remap(gray, map_x, map_y, cv2.INTER_LINEAR) if len(chosen) else np.zeros((0, block_px), np.uint8)
    blocks = sampled.reshape(len(chosen), block_px * block_px).astype(np.float32)
    blocks -= blocks.mean(axis=1, keepdims=True)
    norms = np.linalg.norm(blocks, axis=1, keepdims=True)
    textured = norms[:, 0] > 1e-3
    mask = np.zeros(len(points), bool)
    mask[np.flatnonzero(inside)[textured]] = True
    return (blocks / np.maximum(norms, 1e-6))[textured], mask


def features(gray: np.ndarray, params: FeatureParams = FeatureParams(), *, oriented: bool = False) -> Features:
    """Select and describe the stable blocks of a grey image (H, W) uint8 (``oriented``: each block in the
    frame of its own orientation, :func:`describe_oriented`)."""
    points = select(gray, params)
    blocks, mask = (describe_oriented if oriented else describe)(gray, points, params.block_px)
    return Features(points[mask], blocks)
