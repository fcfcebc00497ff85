"""Template identification: the phase-only matched filter (POMF), on grey levels or derivatives.

The matched filter of a template T is conj(F[T]); the phase-only filter keeps
only its phase, conj(F[T]) / |F[T]|, which whitens the spectrum: the correlation
peak is far sharper than normalised correlation's, and robust to noise. On the
template's **derivatives** (the complex gradient gx + i gy, from Sobel) the
filter ignores uniform brightness and responds to shape. Normalised
cross-correlation (OpenCV's ``TM_CCOEFF_NORMED``) is given for comparison.

Every search returns the best location (top-left corner of the template in the
window, and its centre), the peak value and the **peak-to-sidelobe ratio**
(peak − mean of the sidelobes) / their standard deviation, the sidelobes being
the valid positions outside a small square around the peak. Pure numpy/OpenCV.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from aiip_core.refinement import parabola_offset

SIDELOBE_EXCLUSION_PX = 5            # half-size of the square around the peak left out of the sidelobes


@dataclass(frozen=True)
class Match:
    """Best position of a template (h, w) in a window: ``top_left`` (x, y) px and ``centre``, the peak of
    the correlation surface and its peak-to-sidelobe ratio."""

    top_left: tuple[float, float]
    centre: tuple[float, float]
    peak: float
    psr: float


def complex_gradient(gray: np.ndarray) -> np.ndarray:
    """gx + i gy (H, W) complex64 by 3×3 Sobel."""
    g = gray.astype(np.float32)
    return (cv2.Sobel(g, cv2.CV_32F, 1, 0, ksize=3) + 1j * cv2.Sobel(g, cv2.CV_32F, 0, 1, ksize=3)).astype(np.complex64)


def pomf(window: np.ndarray, template: np.ndarray, *, derivatives: bool = True) -> Match:
    """Phase-only matched filter search of ``template`` (h, w) in ``window`` (H, W), both grey."""
    H, W = window.shape
    h, w = template.shape
    if h > H or w > W:
        raise ValueError(f"template {w}×{h} is larger than the window {W}×{H}")
    if derivatives:
        f_window, f_template = complex_gradient(window), complex_gradient(template)
    else:
        f_window = window.astype(np.float32) - float(window.mean())
        f_template = template.astype(np.float32) - float(template.mean())
    padded = np.zeros((H, W), np.complex64)
    padded[:h, :w] = f_template
    spectrum = np.fft.fft2(padded)
    phase_only = np.conj(spectrum) / np.maximum(np.abs(spectrum), 1e-6)
    surface = np.fft.ifft2(np.fft.fft2(f_window) * phase_only).real[:H - h + 1, :W - w + 1]
    return _best(surface, h, w)


def ncc(window: np.ndarray, template: np.ndarray) -> Match:
    """Normalised cross-correlation search (zero-mean, OpenCV's TM_CCOEFF_NORMED), for comparison."""
    surface = cv2.matchTemplate(window.astype(np.float32), template.astype(np.float32), cv2.TM_CCOEFF_NORMED)
    return _best(np.nan_to_num(surface, nan=0.0), *template.shape)


def _best(surface: np.ndarray, h: int, w: int) -> Match:
    """The peak of a correlation surface over valid top-left positions, sub-pixel, with its PSR."""
    py, px = np.unravel_index(int(np.argmax(surface)), surface.shape)
    peak = float(surface[py, px])
    dx = _parabola(surface, py, px, axis=1)
    dy = _parabola(surface, py, px, axis=0)
    side = np.ones(surface.shape, bool)
    e = SIDELOBE_EXCLUSION_PX
    side[max(0, py - e):py + e + 1, max(0, px - e):px + e + 1] = False
    lobes = surface[side]
    psr = (peak - float(lobes.mean())) / max(float(lobes.std()), 1e-12) if lobes.size else 0.0
    x, y = px + dx, py + dy
    return Match((float(x), float(y)), (float(x + (w - 1) / 2), float(y + (h - 1) / 2)), peak, float(psr))


def _parabola(surface: np.ndarray, py: int, px: int, axis: int) -> float:
    """Sub-pixel offset of the peak along one axis (0 at a border)."""
    n = surface.shape[axis]
    i = py if axis == 0 else px
    if i == 0 or i == n - 1:
        return 0.0
    if axis == 0:
        return float(parabola_offset(float(surface[py - 1, px]), float(surface[py, px]), float(surface[py + 1, px])))
    return float(parabola_offset(float(surface[py, px - 1]), float(surface[py, px]), float(surface[py, px + 1])))
