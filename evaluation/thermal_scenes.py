"""Thermal scenes derived from real radiometric frames, for tests and benchmarks of the fire segmentation.

What real thermal frames of a fire watched from a UAV hold and the five FLAME 3 frames do not: an oblique
view with a cold sky across the top, parts of the scene without fire (and sky alone), a small spot fire of
a few pixels. Each is made from a real radiometric frame (°C): the sky is stacked above the frame's top
rows (the view tilted up), crops are cut where the labels and a margin around them hold no fire, a spot
fire is pasted into a fire-free crop. Fires of every size: a piece of a frame's fire with its own warm
surroundings, or the whole frame seen from further or nearer (each pixel the mean *radiance* of the ground
it covers, Planck's law over the camera's 8-14 µm band), pasted onto the same frame's ground without its
fire. The thermal JPG of a derived frame is rendered as the camera renders its own: the frame's
temperatures stretched between its minimum and maximum onto the palette, which is read from the real
TIFF/JPG pairs (:func:`palette_of`); or on other palettes (white-hot, inferno) and stretches
(:data:`STRETCHES`).

Pure numpy/OpenCV; every random draw comes from the ``rng`` given.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache
from pathlib import Path

import cv2
import numpy as np

BURNING_C = 100.0
"""FLAME 3's labels: fire is at least this hot (°C)."""


@dataclass(frozen=True)
class ThermalFrame:
    """A radiometric frame ``celsius`` (H, W) float32, its thermal JPG ``palette_bgr`` (H, W, 3) uint8 and
    its fire ``label`` (H, W) bool."""

    name: str
    celsius: np.ndarray
    palette_bgr: np.ndarray
    label: np.ndarray


def flame3_frames(folder: Path) -> list[ThermalFrame]:
    """The FLAME 3 frames of ``folder`` (tiff/, thermal/, labels/): labels > 0 are fire."""
    frames = []
    for label_path in sorted((folder / "labels").glob("*.png")):
        celsius = cv2.imread(str(folder / "tiff" / f"{label_path.stem}.tiff"), cv2.IMREAD_UNCHANGED)
        bgr = cv2.imread(str(folder / "thermal" / f"{label_path.stem}.jpg"))
        frames.append(ThermalFrame(label_path.stem, celsius, bgr,
                                   cv2.imread(str(label_path), cv2.IMREAD_GRAYSCALE) > 0))
    return frames


def palette_of(frames: list[ThermalFrame], levels: int = 256) -> np.ndarray:
    """The camera's palette (levels, 3) BGR uint8: the mean colour of the JPG pixels at each level of
    their frame's temperature stretched from its minimum to its maximum (levels no pixel has are
    interpolated)."""
    sums, counts = np.zeros((levels, 3)), np.zeros(levels)
    for frame in frames:
        level = stretched(frame.celsius, levels).ravel()
        np.add.at(sums, level, frame.palette_bgr.reshape(-1, 3).astype(np.float64))
        np.add.at(counts, level, 1)
    known = counts > 0
    x = np.arange(levels)
    lut = np.column_stack([np.interp(x, x[known], sums[known, c] / counts[known]) for c in range(3)])
    return np.clip(np.rint(lut), 0, 255).astype(np.uint8)


def stretched(celsius: np.ndarray, levels: int = 256, span: tuple[float, float] | None = None) -> np.ndarray:
    """Levels (H, W) int of temperatures stretched linearly from ``span`` (°C; default the frame's minimum
    and maximum) onto 0 to ``levels`` − 1, clipped."""
    lo, hi = span if span is not None else (float(celsius.min()), float(celsius.max()))
    return np.clip(((celsius - lo) / max(hi - lo, 1e-6) * (levels - 1)).round(), 0, levels - 1).astype(int)


def render_palette(celsius: np.ndarray, palette: np.ndarray, rng: np.random.Generator,
                   span: tuple[float, float] | None = None) -> np.ndarray:
    """The thermal JPG (H, W, 3) BGR uint8 a camera makes of ``celsius`` (H, W): stretched from ``span``
    (:func:`stretched`) onto the palette, JPEG-compressed at quality 90. The TIFF's temperatures are
    quantised (FLAME 3: 0.7 K steps), the camera's own are not: each is spread uniformly over its step
    first, or a crop's narrow range stretched over the palette would show a comb of a dozen levels that no
    camera makes."""
    values = np.unique(celsius)
    step = float(np.diff(values).min()) if len(values) > 1 else 0.0
    bgr = palette[stretched(celsius + rng.uniform(-step / 2, step / 2, celsius.shape).astype(np.float32),
                            len(palette), span)]
    return cv2.imdecode(cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, 90])[1], cv2.IMREAD_COLOR)


def with_sky(frame: ThermalFrame, sky_rows: int, rng: np.random.Generator,
             sky_top_c: float = -35.0, sky_horizon_c: float = -5.0) -> ThermalFrame:
    """The view tilted up: ``sky_rows`` of cold sky (``sky_top_c`` at the top, warming to
    ``sky_horizon_c`` at the horizon, 0.3 K noise) above the frame's top rows; its size kept."""
    height, width = frame.celsius.shape
    sky = np.linspace(sky_top_c, sky_horizon_c, sky_rows, dtype=np.float32)[:, None].repeat(width, 1)
    sky += rng.normal(0.0, 0.3, sky.shape).astype(np.float32)
    celsius = np.vstack([sky, frame.celsius[:height - sky_rows]])
    label = np.vstack([np.zeros((sky_rows, width), bool), frame.label[:height - sky_rows]])
    palette = palette_of([frame])
    return ThermalFrame(f"{frame.name}+sky", celsius, render_palette(celsius, palette, rng), label)


def fire_free_crops(frame: ThermalFrame, size: int = 128, margin_px: int = 24) -> list[tuple[int, int]]:
    """Top-left corners (x, y) of the ``size`` × ``size`` crops of a frame (on a grid of half steps) with
    no fire pixel within ``margin_px`` of them."""
    near = cv2.dilate(frame.label.astype(np.uint8), np.ones((2 * margin_px + 1,) * 2, np.uint8)) > 0
    height, width = near.shape
    return [(x, y) for y in range(0, height - size + 1, size // 2) for x in range(0, width - size + 1, size // 2)
            if not near[y:y + size, x:x + size].any()]


def with_spot_fire(celsius: np.ndarray, pixels: int, rng: np.random.Generator,
                   hottest_c: tuple[float, float] = (150.0, 450.0)) -> tuple[np.ndarray, np.ndarray]:
    """A copy of fire-free ``celsius`` (H, W) with a spot fire of ``pixels`` pixels (a short, bent line of
    burning ground, as along a front) at ``hottest_c`` temperatures, and its mask (H, W) bool."""
    height, width = celsius.shape
    mask = np.zeros((height, width), bool)
    y, x = int(rng.integers(8, height - 8)), int(rng.integers(8, width - 8))
    while mask.sum() < pixels:
        mask[y, x] = True
        y = int(np.clip(y + rng.integers(-1, 2), 0, height - 1))
        x = int(np.clip(x + rng.integers(0, 2), 0, width - 1))
    spot = celsius.copy()
    spot[mask] = rng.uniform(*hottest_c, int(mask.sum())).astype(np.float32)
    return spot, mask


BAND_UM = (8.0, 14.0)
"""The long-wave band of an uncooled microbolometer (µm), for averaging what a pixel sees in radiance."""

_LUT_C = np.arange(-80.0, 900.0, 0.05)


@cache
def _band_radiance_lut() -> np.ndarray:
    """Planck's spectral radiance integrated over :data:`BAND_UM`, (len(_LUT_C),) W m⁻² sr⁻¹ (rising)."""
    c1, c2 = 1.191042e8, 1.4387770e4                                 # W µm⁴ m⁻² sr⁻¹, µm K
    wavelengths = np.linspace(*BAND_UM, 241)[:, None]
    kelvin = _LUT_C[None, :] + 273.15
    spectral = c1 / wavelengths ** 5 / np.expm1(c2 / (wavelengths * kelvin))
    return np.trapezoid(spectral, wavelengths[:, 0], axis=0)


def band_radiance(celsius: np.ndarray) -> np.ndarray:
    """The in-band radiance (same shape, float32) of temperatures ``celsius``."""
    return np.interp(celsius, _LUT_C, _band_radiance_lut()).astype(np.float32)


def from_band_radiance(radiance: np.ndarray) -> np.ndarray:
    """The temperature (°C, same shape, float32) of an in-band ``radiance``: :func:`band_radiance` inverted."""
    return np.interp(radiance, _band_radiance_lut(), _LUT_C).astype(np.float32)


def at_scale(celsius: np.ndarray, factor: float) -> np.ndarray:
    """``celsius`` (H, W) seen ``1 / factor`` times as far: each pixel the mean radiance of the ground it
    covers (a pixel half over 500 °C flames and half over 30 °C ground reads far above their mean
    temperature), back in °C; (round(H·factor), round(W·factor)) float32."""
    height, width = celsius.shape
    size = (max(1, round(width * factor)), max(1, round(height * factor)))
    interpolation = cv2.INTER_AREA if factor < 1 else cv2.INTER_LINEAR
    return from_band_radiance(cv2.resize(band_radiance(celsius), size, interpolation=interpolation))


def fire_free_background(frame: ThermalFrame, rng: np.random.Generator, tile: int = 128,
                         margin_px: int = 24) -> np.ndarray:
    """``frame``'s temperatures (H, W) float32 with every ``tile`` × ``tile`` cell within ``margin_px`` of
    its fire (and of its warm surroundings) replaced by a fire-free crop of the same frame: the ground of
    the same burn at the same moment, without the fire."""
    near = cv2.dilate(frame.label.astype(np.uint8), np.ones((2 * margin_px + 1,) * 2, np.uint8)) > 0
    crops = fire_free_crops(frame, tile, margin_px)
    background = frame.celsius.copy()
    height, width = background.shape
    for y in range(0, height, tile):
        for x in range(0, width, tile):
            if near[y:y + tile, x:x + tile].any():
                cx, cy = crops[int(rng.integers(len(crops)))]
                h, w = background[y:y + tile, x:x + tile].shape
                background[y:y + h, x:x + w] = frame.celsius[cy:cy + h, cx:cx + w]
    return background


def pasted(background: np.ndarray, patch: np.ndarray, x: int, y: int, feather_px: int = 6) -> np.ndarray:
    """A copy of ``background`` (H, W) with ``patch`` (h, w) at (x, y), blended into it in radiance over
    ``feather_px`` from the patch's border (no seam a palette would draw as an edge)."""
    h, w = patch.shape
    ramp_y = np.minimum(np.arange(h), np.arange(h)[::-1])[:, None]
    ramp_x = np.minimum(np.arange(w), np.arange(w)[::-1])[None, :]
    weight = np.clip((np.minimum(ramp_y, ramp_x) + 1) / (feather_px + 1), 0.0, 1.0).astype(np.float32)
    out = background.copy()
    under = band_radiance(out[y:y + h, x:x + w])
    out[y:y + h, x:x + w] = from_band_radiance(weight * band_radiance(patch) + (1 - weight) * under)
    return out


def with_fire_of(frame: ThermalFrame, pixels: int, rng: np.random.Generator, palette: np.ndarray) -> ThermalFrame:
    """A frame of ``frame``'s size with about ``pixels`` pixels of its fire: a square window of the real
    frame (the fire with its own warm surroundings) around a fire pixel drawn at random, grown until it
    holds ``pixels`` of fire, pasted at a random place of :func:`fire_free_background`; its JPG on
    ``palette`` (levels, 3) stretched between the frame's extremes, its label the 100 °C floor."""
    height, width = frame.celsius.shape
    ys, xs = np.nonzero(frame.label)
    pick = int(rng.integers(len(ys)))
    integral = cv2.integral(frame.label.astype(np.uint8))
    half = 4
    while True:
        y0 = int(np.clip(ys[pick] - half, 0, height - 2 * half))
        x0 = int(np.clip(xs[pick] - half, 0, width - 2 * half))
        y1, x1 = y0 + 2 * half, x0 + 2 * half
        inside = integral[y1, x1] - integral[y0, x1] - integral[y1, x0] + integral[y0, x0]
        if inside >= pixels or 2 * half + 2 > min(height, width):
            break
        half += 2
    window = frame.celsius[y0:y1, x0:x1]
    x, y = int(rng.integers(0, width - window.shape[1] + 1)), int(rng.integers(0, height - window.shape[0] + 1))
    celsius = pasted(fire_free_background(frame, rng), window, x, y)
    return _derived(f"{frame.name}, {pixels} px of its fire", celsius, palette, rng)


def with_fire_scaled(frame: ThermalFrame, factor: float, rng: np.random.Generator, palette: np.ndarray) -> ThermalFrame:
    """``frame`` seen ``1 / factor`` times as far (:func:`at_scale`): below 1, the whole frame shrunk and
    pasted at a random place of :func:`fire_free_background` (a smaller share of the view burns); above
    1, the frame's size cut from the enlarged frame around its fire. Its JPG on ``palette`` stretched
    between the frame's extremes, its label the 100 °C floor."""
    height, width = frame.celsius.shape
    scaled = at_scale(frame.celsius, factor)
    if factor < 1:
        h, w = scaled.shape
        x, y = int(rng.integers(0, width - w + 1)), int(rng.integers(0, height - h + 1))
        celsius = pasted(fire_free_background(frame, rng), scaled, x, y)
    else:
        ys, xs = np.nonzero(scaled >= BURNING_C)
        y0 = int(np.clip(np.median(ys) - height // 2, 0, scaled.shape[0] - height))
        x0 = int(np.clip(np.median(xs) - width // 2, 0, scaled.shape[1] - width))
        celsius = np.ascontiguousarray(scaled[y0:y0 + height, x0:x0 + width])
    return _derived(f"{frame.name} at {factor:g}×", celsius, palette, rng)


def _derived(name: str, celsius: np.ndarray, palette: np.ndarray, rng: np.random.Generator) -> ThermalFrame:
    """A derived frame of temperatures ``celsius`` (H, W): its JPG on ``palette`` between its extremes, its
    label the 100 °C floor."""
    return ThermalFrame(name, celsius, render_palette(celsius, palette, rng), celsius >= BURNING_C)


WHITE_HOT = np.repeat(np.arange(256, dtype=np.uint8)[:, None], 3, axis=1)
"""The white-hot palette (256, 3) BGR: grey levels rising with temperature."""

INFERNO = cv2.applyColorMap(np.arange(256, dtype=np.uint8)[:, None], cv2.COLORMAP_INFERNO)[:, 0]
"""Matplotlib's inferno (256, 3) BGR, as OpenCV draws it: black through purple and orange to pale yellow, its
luminance rising with temperature like the iron palettes of thermal cameras."""

STRETCHES = {
    "the frame's extremes": lambda celsius: None,
    "its hottest 0.01 % clipped": lambda celsius: (float(celsius.min()), float(np.percentile(celsius, 99.99))),
    "a sensor saturated at 150 °C": lambda celsius: (float(celsius.min()), min(150.0, float(celsius.max()))),
}
"""How a camera stretches a frame's temperatures (H, W) °C onto its palette: the span (°C) for
:func:`render_palette` (None: the frame's minimum and maximum, as FLAME 3's camera does). The last is a
camera in its high-gain range: nothing reads above 150 °C, and the palette spans the frame up to that."""


def rendered(celsius: np.ndarray, palette: np.ndarray, stretch: str, rng: np.random.Generator) -> np.ndarray:
    """The thermal JPG (H, W, 3) BGR uint8 of ``celsius`` (H, W) on ``palette``, stretched as ``stretch`` of
    :data:`STRETCHES` says (temperatures above the span's top read as its top)."""
    span = STRETCHES[stretch](celsius)
    return render_palette(celsius if span is None else np.minimum(celsius, span[1]), palette, rng, span)
