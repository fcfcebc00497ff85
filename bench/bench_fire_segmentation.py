"""Infrared fire segmentation on the real FLAME 3 frames and the scenes derived from them: ours against
OpenCV's Otsu and a fixed 100 °C threshold, in the same run.

For each of the five frames of ``../shared/data/flame3_wilamette`` (640×512): the radiometric TIFF (°C),
the thermal JPG as the camera made it (its grey levels), and the derived scenes of
:mod:`evaluation.thermal_scenes`: the view tilted up with 160 rows of cold sky (−35 to −5 °C; its JPG
rendered on the camera's palette stretched from the sky to the fire), every 128×128 crop with no fire
within 24 px (the TIFF, the real JPG's crop, and the crop re-stretched as a camera looking at it alone
would), the sky alone, and spot fires of 4, 9 and 20 pixels pasted into fire-free crops. Scored by
intersection over union against the labels (fire ≥ 100 °C), frames with fire found (recall), fire-free
crops called fire (false). ``min_extent`` (40) is checked by leaving each frame out: the fire-free crops'
largest extent and the fire frames' smallest on the other frames bracket it.

Run: ``.venv/bin/python bench/bench_fire_segmentation.py``
"""

from __future__ import annotations

import sys
import time
from collections import defaultdict
from pathlib import Path

import cv2
import numpy as np

from aiip_core.fire_segmentation import InfraredParams, Unit, infrared_mask
from aiip_services.flame_training import iou
from evaluation.thermal_scenes import (ThermalFrame, fire_free_crops, flame3_frames, palette_of,
                                          render_palette, with_sky, with_spot_fire)

FLAME3 = Path(__file__).resolve().parents[2] / "shared" / "data" / "flame3_wilamette"
CROP = 128


def otsu_mask(image: np.ndarray) -> np.ndarray:
    finite = np.nan_to_num(image.astype(np.float32), nan=float(np.nanmin(image)))
    scaled = cv2.normalize(finite, None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8)
    return cv2.threshold(scaled, 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)[1] > 0



def grey(bgr: np.ndarray) -> np.ndarray:
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY)


def methods(radiometric: bool):
    """(name, mask function) of the methods that apply to an image with or without temperatures."""
    if radiometric:
        return (("ours", lambda im: infrared_mask(im, unit=Unit.celsius)[0]), ("Otsu", otsu_mask),
                ("100 °C", lambda im: im >= 100.0))
    return ("ours", lambda im: infrared_mask(im)[0]), ("Otsu", otsu_mask)


def timed_ms(fn, image: np.ndarray, runs: int = 10) -> float:
    times = []
    for _ in range(runs):
        start = time.perf_counter()
        fn(image)
        times.append((time.perf_counter() - start) * 1e3)
    return float(np.median(times))


def scenes(frames: list[ThermalFrame], rng: np.random.Generator):
    """(row, radiometric, image, label or None for "no fire") of every scene of the bench."""
    palette = palette_of(frames)
    for frame in frames:
        tilted = with_sky(frame, 160, rng)
        yield "frame", True, frame.celsius, frame.label
        yield "frame", False, grey(frame.palette_bgr), frame.label
        yield "frame + sky", True, tilted.celsius, tilted.label
        yield "frame + sky", False, grey(tilted.palette_bgr), tilted.label
        yield "sky alone", True, tilted.celsius[:150], None
        yield "sky alone", False, grey(tilted.palette_bgr)[:150], None
        for x, y in fire_free_crops(frame, CROP):
            crop = frame.celsius[y:y + CROP, x:x + CROP]
            yield "fire-free crops", True, crop, None
            yield "fire-free crops", False, grey(frame.palette_bgr)[y:y + CROP, x:x + CROP], None
            yield "fire-free crops, re-stretched", False, grey(render_palette(crop, palette, rng)), None
        for pixels in (4, 9, 20):
            x, y = fire_free_crops(frame, CROP)[pixels % 7]
            spot, truth = with_spot_fire(frame.celsius[y:y + CROP, x:x + CROP], pixels, rng)
            yield f"spot fire {pixels} px", True, spot, truth
            yield f"spot fire {pixels} px", False, grey(render_palette(spot, palette, rng)), truth


def leave_one_frame_out(frames: list[ThermalFrame], rng: np.random.Generator) -> None:
    """The extent of each frame's fire and of its fire-free crops (grey levels), and what the others say."""
    extents = {}
    palette = palette_of(frames)
    for frame in frames:
        fire = infrared_mask(grey(frame.palette_bgr))[1].contrast
        free = [infrared_mask(image, InfraredParams(min_extent=np.inf))[1].contrast
                for x, y in fire_free_crops(frame, CROP)
                for image in (grey(frame.palette_bgr)[y:y + CROP, x:x + CROP],
                              grey(render_palette(frame.celsius[y:y + CROP, x:x + CROP], palette, rng)))]
        extents[frame.name] = (fire, max(free))
    for name in extents:
        others = [v for k, v in extents.items() if k != name]
        lo, hi = max(v[1] for v in others), min(v[0] for v in others)
        fire, free = extents[name]
        print(f"  left out {name}: the others bracket min_extent by {lo:.1f} (fire-free) and {hi:.1f} (fire); "
              f"on {name}: fire {fire:.1f}, fire-free at most {free:.1f}, "
              f"{'both on their side of 40' if free < 40 <= fire else 'NOT separated by 40'}")


def main() -> int:
    if not FLAME3.exists():
        print(f"skipped: the FLAME 3 sample is not at {FLAME3}", file=sys.stderr)
        return 0
    cv2.setNumThreads(1)
    rng = np.random.default_rng(0)
    frames = flame3_frames(FLAME3)
    rows: dict[tuple[str, bool, str], list[tuple[float, float]]] = defaultdict(list)   # (iou or fire?, ms)
    for row, radiometric, image, label in scenes(frames, rng):
        for name, segment in methods(radiometric):
            mask = segment(image)
            score = iou(mask, label) if label is not None else float(mask.any())
            ms = timed_ms(segment, image) if image.shape[0] > CROP else float("nan")
            rows[(row, radiometric, name)].append((score, ms, float(mask.any())))
    print("scene | source | n | per method: mean IoU (min) and frames with fire found, or fire-free scenes called "
          "fire; median ms a 640×512 frame")
    for (row, source) in dict.fromkeys((r, s) for r, s, _ in rows):
        cells = []
        for name, _ in methods(source):
            values = np.array(rows[(row, source, name)])
            if row.startswith(("fire-free", "sky")):
                cell = f"{name}: {int(values[:, 0].sum())} of {len(values)} false"
            else:
                cell = (f"{name}: IoU {values[:, 0].mean():.3f} ({values[:, 0].min():.3f}), found "
                        f"{int(values[:, 2].sum())}/{len(values)}")
            if not np.isnan(values[:, 1]).all():
                cell += f", {np.nanmedian(values[:, 1]):.2f} ms"
            cells.append(cell)
        print(f"{row:30s} | {'TIFF °C' if source else 'JPG grey':8s} | {len(values):3d} | " + " | ".join(cells))
    print("leave one frame out, min_extent (grey levels):")
    leave_one_frame_out(frames, rng)
    return 0


if __name__ == "__main__":
    sys.exit(main())
