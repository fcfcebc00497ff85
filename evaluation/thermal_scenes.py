"""Thermal scenes derived from real radiometric frames, for tests and benchmarks of the fire segmentation.

What real thermal frames of a fire watched from a UAV hold and the five FLAME 3 frames do not: an oblique
view with a cold sky across the top, parts of the scene without fire (and sky alone), a small spot fire of
a few pixels. Each is made from a real radiometric frame (°C): the sky is stacked above the frame's top
rows (the view tilted up), crops are cut where the labels and a margin around them hold no fire, a spot
fire is pasted into a fire-free crop. The thermal JPG of a derived frame is rendered as the camera renders
its own: the frame's temperatures stretched between its minimum and maximum onto the palette, which is
read from the real TIFF/JPG pairs (:func:`palette_of`).

Pure numpy/OpenCV; every random draw comes from the ``rng`` given.
"""

from __future__ import annotations

from dataclasses import dataclass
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


def stretched(celsius: np.ndarray, levels: int = 256) -> np.ndarray:
    """Levels (H, W) int of temperatures stretched from their minimum to their maximum."""
    lo, hi = float(celsius.min()), float(celsius.max())
    return np.clip(((celsius - lo) / max(hi - lo, 1e-6) * (levels - 1)).round(), 0, levels - 1).astype(int)


def render_palette(celsius: np.ndarray, palette: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """The thermal JPG (H, W, 3) BGR uint8 a camera makes of ``celsius`` (H, W): stretched onto the
    palette, JPEG-compressed at quality 90. The TIFF's temperatures are quantised (FLAME 3: 0.7 K steps),
    the camera's own are not: each is spread uniformly over its step first, or a crop's narrow range
    stretched over the palette would show a comb of a dozen levels that no camera makes."""
    values = np.unique(celsius)
    step = float(np.diff(values).min()) if len(values) > 1 else 0.0
    bgr = palette[stretched(celsius + rng.uniform(-step / 2, step / 2, celsius.shape).astype(np.float32),
                            len(palette))]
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
