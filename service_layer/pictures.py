"""A frame decoded once: its pixels, and what the services derive from them (grey levels, kelvin).

Every service that needs a frame's image takes it from its host's :class:`Pictures` (``service.picture``):
within a process, a frame read by several services is decoded once (the last few are kept by stream and
sequence number), and ``decodes`` counts how often an image was decoded.
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from functools import cached_property

import cv2
import numpy as np

from bbcs import messages as m
from aiip_core.intensity import matchable
from service_layer.errors import FrameRefused

KEPT = 16
"""Decoded frames kept per process (a frame is used by its stages within a few frames' time: a few per
camera)."""


class Picture:
    """A decoded frame. ``pixels``: (H, W, 3) uint8 BGR for visual, (H, W) uint16 (or uint8) counts for
    infrared; decoded when first asked for if only the grey levels were (FrameRefused then)."""

    def __init__(self, frame: m.Frame, pixels: np.ndarray | None = None) -> None:
        self.frame = frame
        if pixels is not None:
            self.__dict__["pixels"] = pixels

    @cached_property
    def pixels(self) -> np.ndarray:
        return _decoded(self.frame, cv2.IMREAD_UNCHANGED)

    @cached_property
    def grey(self) -> np.ndarray:
        """(H, W) uint8 for matching: visual as luminance, 16-bit infrared smoothed of its detector's noise and
        equalised per frame (:func:`aiip_core.intensity.matchable`: normalised correlation needs only the
        order)."""
        return matchable(self.pixels)

    @cached_property
    def kelvin(self) -> np.ndarray | None:
        """(H, W) float32 temperatures of an infrared frame (its counts through its scale and offset); None
        for a visual frame."""
        if self.frame.channel != m.Channel.IR:
            return None
        counts = self.pixels if self.pixels.ndim == 2 else self.pixels[..., 0]
        return counts * np.float32(self.frame.ir_scale_k_per_count) + np.float32(self.frame.ir_offset_k)


def _decoded(frame: m.Frame, flags: int) -> np.ndarray:
    """The frame's image decoded with OpenCV ``flags``; FrameRefused when it does not decode, is not of the
    frame's size, or (all of it) is not 8-bit BGR for a visual frame."""
    pixels = cv2.imdecode(np.frombuffer(frame.data, np.uint8), flags)
    if pixels is None:
        raise FrameRefused("undecodable image")
    if pixels.shape[:2] != (frame.height_px, frame.width_px):
        raise FrameRefused(f"image of {pixels.shape[1]}x{pixels.shape[0]} px, not the frame's "
                           f"{frame.width_px}x{frame.height_px}")
    whole = flags == cv2.IMREAD_UNCHANGED
    if whole and frame.channel == m.Channel.VISUAL and (pixels.ndim != 3 or pixels.dtype != np.uint8):
        raise FrameRefused(f"a visual frame decodes to 8-bit BGR, not {pixels.dtype} of shape {pixels.shape}")
    return pixels


def decode(frame: m.Frame, *, grey_only: bool = False) -> Picture:
    """The frame's image decoded (no cache): all of it, or for a visual frame only its grey levels
    (``grey_only``: JPEG decodes them without the colour); FrameRefused as :func:`_decoded`."""
    picture = Picture(frame)
    if grey_only and frame.channel == m.Channel.VISUAL:
        picture.__dict__["grey"] = _decoded(frame, cv2.IMREAD_GRAYSCALE)
    else:
        picture.__dict__["pixels"] = _decoded(frame, cv2.IMREAD_UNCHANGED)
    return picture


class Pictures:
    """The decoded frames of a process: the last ``kept`` by (uav, camera, seq, stamp); ``decodes`` counts the
    images decoded (a frame read by several services once)."""

    def __init__(self, kept: int = KEPT) -> None:
        self.kept = kept
        self.decodes = 0
        self._pictures: OrderedDict[tuple, Picture] = OrderedDict()
        self._lock = threading.Lock()

    def of(self, frame: m.Frame, *, grey_only: bool = False) -> Picture:
        """The frame decoded, once for the last ``kept`` frames; FrameRefused as :func:`decode`."""
        identity = (frame.uav, frame.camera, frame.seq, frame.stamp_ns)
        with self._lock:
            kept = self._pictures.get(identity)
            if kept is not None and (kept.frame is frame or kept.frame.data == frame.data) \
                    and (grey_only or "pixels" in kept.__dict__):
                return kept
        picture = decode(frame, grey_only=grey_only)
        with self._lock:
            self.decodes += 1
            self._pictures[identity] = picture
            while len(self._pictures) > self.kept:
                self._pictures.popitem(last=False)
        return picture
