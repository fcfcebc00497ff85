"""Images as a browser shows them: infrared counts into a colour JPEG, the terrain map into a transparent PNG.

Pure: encoded bytes in, encoded bytes out.
"""

from __future__ import annotations

import cv2
import numpy as np

from ground_segment.errors import UndisplayableImage

IR_STRETCH_PERCENTILES = (1.0, 99.9)
"""The infrared frame's temperatures at these percentiles go to the colour scale's ends: the ground's
contrast shows, and anything hotter (a fire) is at the bright end."""


def _decode(data: bytes, flags: int) -> np.ndarray:
    image = cv2.imdecode(np.frombuffer(data, np.uint8), flags)
    if image is None:
        raise UndisplayableImage("the image data does not decode")
    return image


def infrared_jpeg(png: bytes, quality: int = 80) -> bytes:
    """A 16-bit infrared PNG as an INFERNO-coloured JPEG, stretched over IR_STRETCH_PERCENTILES."""
    counts = _decode(png, cv2.IMREAD_UNCHANGED).astype(np.float32)
    low, high = np.percentile(counts, IR_STRETCH_PERCENTILES)
    level = np.clip((counts - low) / max(high - low, 1.0) * 255.0, 0, 255).astype(np.uint8)
    return cv2.imencode(".jpg", cv2.applyColorMap(level, cv2.COLORMAP_INFERNO), [cv2.IMWRITE_JPEG_QUALITY, quality])[1].tobytes()


def map_png(jpeg: bytes, coverage_png: bytes | None, max_side_px: int = 1024) -> bytes:
    """The terrain map (JPEG) with its coverage as alpha (unseen cells transparent), at most ``max_side_px`` a side."""
    image = _decode(jpeg, cv2.IMREAD_COLOR)
    alpha = (np.full(image.shape[:2], 255, np.uint8) if coverage_png is None
             else _decode(coverage_png, cv2.IMREAD_GRAYSCALE))
    if alpha.shape != image.shape[:2]:
        raise UndisplayableImage(f"coverage {alpha.shape} does not match the map {image.shape[:2]}")
    rgba = np.dstack([image, alpha])
    shrink = max(image.shape[:2]) / max_side_px
    if shrink > 1:
        size = (round(image.shape[1] / shrink), round(image.shape[0] / shrink))
        rgba = cv2.resize(rgba, size, interpolation=cv2.INTER_AREA)
    return cv2.imencode(".png", rgba, [cv2.IMWRITE_PNG_COMPRESSION, 1])[1].tobytes()
