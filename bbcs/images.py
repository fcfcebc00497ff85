"""Encoded images before they are decoded: the size their header declares, and the limit on it.

A PNG of a few hundred kilobytes can declare 20000 × 20000 pixels and take gigabytes to decode (a
decompression bomb). Every image that reaches a decoder, from the blackboard or from a file, is first
checked here: its header is read (no pixel is decoded) and the size it declares must be the one the
message states and within the limit (``Settings.max_image_pixels``, default :data:`DEFAULT_MAX_IMAGE_PIXELS`).

>>> from bbcs.testing import TINY_PNG
>>> declared_size(TINY_PNG)
(1, 1)
"""

from __future__ import annotations

import struct
import warnings
from pathlib import Path

from bbcs.errors import BlackboardError

DEFAULT_MAX_IMAGE_PIXELS = 25_000_000
"""25 megapixels: a 5472 × 3648 DJI photo (20 MP) decodes, a 389 kB PNG declaring 20000 × 20000 does not."""

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
JPEG_MAGIC = b"\xff\xd8\xff"
_JPEG_SOF = frozenset({0xC0, 0xC1, 0xC2, 0xC3, 0xC5, 0xC6, 0xC7, 0xC9, 0xCA, 0xCB, 0xCD, 0xCE, 0xCF})
_JPEG_NO_LENGTH = frozenset({0x01, *range(0xD0, 0xD9)})
_HEADER_BYTES = 1 << 20                 # a JPEG's frame header comes before its first megabyte


class ImageRefused(BlackboardError, ValueError):
    """An image that is not decoded: no size in its header, another size than stated, or too large."""


def declared_size(data: bytes) -> tuple[int, int] | None:
    """(width, height) in pixels that a PNG or JPEG header declares, without decoding; None if the data
    is neither or its header is cut short."""
    if data[:8] == PNG_MAGIC:
        if len(data) < 24 or data[12:16] != b"IHDR":
            return None
        return struct.unpack(">II", data[16:24])
    if data[:3] == JPEG_MAGIC:
        return _jpeg_size(memoryview(data)[:_HEADER_BYTES])
    return None


def _jpeg_size(data: memoryview) -> tuple[int, int] | None:
    """Walk the JPEG markers up to the frame header (SOFn) or the start of scan."""
    i = 2
    while i + 4 <= len(data):
        if data[i] != 0xFF:
            return None
        marker = data[i + 1]
        if marker == 0xFF:                      # fill byte
            i += 1
            continue
        if marker in _JPEG_NO_LENGTH:
            i += 2
            continue
        length = (data[i + 2] << 8) | data[i + 3]
        if marker in _JPEG_SOF:
            if i + 9 > len(data):
                return None
            height, width = (data[i + 5] << 8) | data[i + 6], (data[i + 7] << 8) | data[i + 8]
            return width, height
        if marker == 0xDA or length < 2:        # start of scan before any frame header
            return None
        i += 2 + length
    return None


def check_declared(data: bytes, *, max_pixels: int, expected: tuple[int, int] | None = None,
                   what: str = "image") -> tuple[int, int]:
    """The (width, height) ``data`` declares, once checked against ``expected`` and ``max_pixels``;
    raises :class:`ImageRefused` with the reason otherwise."""
    size = declared_size(data)
    if size is None:
        raise ImageRefused(f"{what}: no PNG or JPEG header giving its size")
    width, height = size
    if width <= 0 or height <= 0:
        raise ImageRefused(f"{what}: its header declares {width} x {height} pixels")
    if expected is not None and size != tuple(expected):
        raise ImageRefused(f"{what}: its header declares {width} x {height} pixels, not the stated "
                           f"{expected[0]} x {expected[1]}")
    if width * height > max_pixels:
        raise ImageRefused(f"{what}: {width} x {height} pixels ({width * height / 1e6:.1f} MP) is over the "
                           f"{max_pixels / 1e6:g} MP limit (max_image_pixels)")
    return size


def check_file(path: Path, *, max_pixels: int = DEFAULT_MAX_IMAGE_PIXELS) -> tuple[int, int]:
    """The (width, height) of an image file, read from its header (PNG, JPEG, or any format Pillow opens
    lazily: TIFF, BMP) and checked against ``max_pixels`` before anything decodes it; raises
    :class:`ImageRefused` for a file that is not an image or is too large."""
    from PIL import Image, UnidentifiedImageError

    path = Path(path)
    try:
        with path.open("rb") as f:
            head = f.read(_HEADER_BYTES)
    except OSError as exc:
        raise ImageRefused(f"cannot read the image {path}: {exc.strerror or exc}") from None
    if declared_size(head) is not None:
        return check_declared(head, max_pixels=max_pixels, what=str(path))
    try:
        with warnings.catch_warnings():          # the size is checked below, against our own limit
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)
            with Image.open(path) as image:      # reads the header only
                width, height = image.size
    except Image.DecompressionBombError:
        raise ImageRefused(f"{path}: declares more pixels than any image this program decodes") from None
    except (OSError, UnidentifiedImageError, SyntaxError, ValueError):
        raise ImageRefused(f"cannot read the image {path}: not PNG, JPEG, TIFF or another format "
                           "Pillow knows") from None
    if width * height > max_pixels:
        raise ImageRefused(f"{path}: {width} x {height} pixels is over the {max_pixels / 1e6:g} MP limit "
                           "(max_image_pixels)")
    return width, height
