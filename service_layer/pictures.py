"""A frame decoded once: its pixels, and what the services derive from them (grey levels, kelvin).

Every service that needs a frame's image takes it from :func:`picture_of`; within a process, a frame
shared by several stages is decoded once (the last few are kept by stream and sequence number).
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from functools import cached_property

import cv2
import numpy as np

from bbcs import messages as m
from aiip_services.core.intensity import equalised
from service_layer.errors import FrameRefused

KEPT = 8
"""Decoded frames kept per process (a frame is used by its stages within a few frames' time)."""


class Picture:
    """A decoded frame. ``pixels``: (H, W, 3) uint8 BGR for visual, (H, W) uint16 (or uint8) counts for infrared."""

    def __init__(self, frame: m.Frame, pixels: np.ndarray) -> None:
        self.frame = frame
        self.pixels = pixels

    @cached_property
    def grey(self) -> np.ndarray:
        """(H, W) uint8 for matching: visual as luminance, 16-bit infrared equalised per frame
        (:func:`aiip_services.core.intensity.equalised`: normalised correlation needs only the order)."""
        image = self.pixels
        if image.ndim == 3:
            return cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
        return image if image.dtype == np.uint8 else equalised(image)

    @cached_property
    def kelvin(self) -> np.ndarray | None:
        """(H, W) float32 temperatures of an infrared frame (its counts through its scale and offset); None
        for a visual frame."""
        if self.frame.channel != m.Channel.IR:
            return None
        counts = self.pixels if self.pixels.ndim == 2 else self.pixels[..., 0]
        return counts * np.float32(self.frame.ir_scale_k_per_count) + np.float32(self.frame.ir_offset_k)


def decode(frame: m.Frame) -> Picture:
    """The frame's image decoded (no cache); FrameRefused when it does not decode or is not of the frame's size."""
    pixels = cv2.imdecode(np.frombuffer(frame.data, np.uint8), cv2.IMREAD_UNCHANGED)
    if pixels is None:
        raise FrameRefused("undecodable image")
    if pixels.shape[:2] != (frame.height_px, frame.width_px):
        raise FrameRefused(f"image of {pixels.shape[1]}x{pixels.shape[0]} px, not the frame's "
                           f"{frame.width_px}x{frame.height_px}")
    if frame.channel == m.Channel.VISUAL and (pixels.ndim != 3 or pixels.dtype != np.uint8):
        raise FrameRefused(f"a visual frame decodes to 8-bit BGR, not {pixels.dtype} of shape {pixels.shape}")
    return Picture(frame, pixels)


_kept: OrderedDict[tuple, Picture] = OrderedDict()
_lock = threading.Lock()


def picture_of(frame: m.Frame) -> Picture:
    """The frame decoded, once in this process for the last :data:`KEPT` frames; FrameRefused as :func:`decode`."""
    identity = (frame.uav, frame.camera, frame.seq, frame.stamp_ns)
    with _lock:
        kept = _kept.get(identity)
        if kept is not None and kept.frame is frame:
            return kept
    picture = decode(frame)
    with _lock:
        _kept[identity] = picture
        while len(_kept) > KEPT:
            _kept.popitem(last=False)
    return picture
