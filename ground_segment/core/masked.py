"""Masked writes into rasters, in place: ``target[where] = source[where]`` by OpenCV's masked copy.

The ground segment's maps (TMS's mosaic, EMS's fire map) update a window of a large raster at each frame;
numpy's masked assignment gathers and scatters the cells, some twenty times slower on a million cells than
OpenCV's copy under a mask, which writes through a window (a view with the raster's row stride) in place.
"""

from __future__ import annotations

import cv2
import numpy as np


def copy_where(source: np.ndarray, where: np.ndarray, target: np.ndarray) -> None:
    """``target[where] = source[where]`` in place: ``target`` (H, W) or (H, W, C), any numeric dtype, may be a
    window of a larger raster; ``source`` of its shape (cast to its dtype), ``where`` (H, W) bool. ValueError
    when OpenCV could not write into ``target`` itself."""
    written = cv2.copyTo(np.ascontiguousarray(source, dtype=target.dtype), np.ascontiguousarray(where).view(np.uint8),
                         target)
    if not np.shares_memory(written, target):        # OpenCV made a new array: a shape or type that differs
        raise ValueError(f"cannot copy {source.dtype} {source.shape} into {target.dtype} {target.shape} in place")


def set_where(target: np.ndarray, value: float, where: np.ndarray) -> None:
    """``target[where] = value`` in place (as :func:`copy_where`)."""
    copy_where(np.full(target.shape, value, target.dtype), where, target)
