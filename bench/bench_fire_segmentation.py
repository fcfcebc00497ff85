"""Infrared fire segmentation on the real FLAME 3 frames and the scenes derived from them: ours against
OpenCV's Otsu and a fixed 100 °C threshold, in the same run.

For each of the five frames of ``../shared/data/flame3_wilamette`` (640×512): the radiometric TIFF (°C),
the thermal JPG as the camera made it (its grey levels), and the derived scenes of
:mod:`evaluation.thermal_scenes`: the view tilted up with 160 rows of cold sky (−35 to −5 °C; its JPG
rendered on the camera's palette stretched from the sky to the fire), every 128×128 crop with no fire
within 24 px (the TIFF, the real JPG's crop, and the crop re-stretched as a camera looking at it alone
would), the sky alone, and spot fires of 4, 9 and 20 pixels pasted into fire-free crops. Scored by
intersection over union against the labels (fire ≥ 100 °C), frames with fire found (recall), fire-free
crops called fire (false). ``min_extent`` (13) is checked by leaving each frame out: the fire-free crops'
largest extent and the extent of a pixel at 100 °C over the ground of the other frames bracket it.

Fires of every size (issue 31, item 1), per band of the fire's share of the frame (below 0.5 %, 0.5-2 %,
above 2 %): pieces of each frame's fire with their own surroundings (150 to 4000 pixels) and the whole frame
seen from 0.25 to 1.6 times as near, pasted onto the frame's ground without its fire, each rendered on the
camera's palette read from the *other* four frames (held out by frame) at three stretches (the frame's
extremes, its hottest 0.01 % clipped, a sensor saturated at 150 °C) and on the white-hot and inferno
palettes; the frame's ground without fire on each, which must have none.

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
from evaluation.thermal_scenes import (INFERNO, STRETCHES, WHITE_HOT, ThermalFrame, fire_free_background,
                                       fire_free_crops, flame3_frames, palette_of, render_palette, rendered,
                                       with_fire_of, with_fire_scaled, with_sky, with_spot_fire)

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


def just_burning_extent(frame: ThermalFrame) -> float:
    """How many spreads of ``frame``'s ground (its fire-free pixels' median less their 16th percentile, K)
    a pixel at 100 °C stands above their median: the least extent a fire can have on that ground."""
    ground = frame.celsius[~frame.label]
    median = float(np.median(ground))
    return (100.0 - median) / (median - float(np.percentile(ground, 16)))


def leave_one_frame_out(frames: list[ThermalFrame], rng: np.random.Generator) -> None:
    """``min_extent`` from the other frames: between the largest extent of their fire-free crops (grey
    levels, as recorded and re-stretched) and the least a fire can have on their ground (a pixel at
    100 °C, :func:`just_burning_extent`), at their geometric mean; each held-out frame's own on its side."""
    palette = palette_of(frames)
    extents = {}
    for frame in frames:
        free = [infrared_mask(image, InfraredParams(min_extent=np.inf))[1].contrast
                for x, y in fire_free_crops(frame, CROP)
                for image in (grey(frame.palette_bgr)[y:y + CROP, x:x + CROP],
                              grey(render_palette(frame.celsius[y:y + CROP, x:x + CROP], palette, rng)))]
        extents[frame.name] = (just_burning_extent(frame), max(free))
    for name in extents:
        others = [v for k, v in extents.items() if k != name]
        free, burning = max(v[1] for v in others), min(v[0] for v in others)
        chosen = float(np.sqrt(free * burning))
        own_burning, own_free = extents[name]
        verdict = "both on their side" if own_free < chosen <= own_burning else "NOT separated"
        print(f"  left out {name}: on the others fire-free crops reach {free:.1f} spreads, a 100 °C pixel "
              f"{burning:.1f}: min_extent {chosen:.1f} (shipped {InfraredParams().min_extent:g}); on {name}: "
              f"fire-free at most {own_free:.1f}, a 100 °C pixel {own_burning:.1f}, {verdict}")


PIECES_PX = (150, 400, 900, 1600, 2500, 4000)
SCALES = (0.25, 0.35, 0.5, 0.7, 1.3, 1.6)
BANDS = ("below 0.5 %", "0.5-2 %", "above 2 %")


def band_of(label: np.ndarray) -> str:
    share = 100.0 * float(label.mean())
    return BANDS[0] if share < 0.5 else BANDS[1] if share <= 2.0 else BANDS[2]


def renderings(frames: list[ThermalFrame], held_out: ThermalFrame):
    """(palette name, palette, stretch) of the sized scenes: the camera's palette read from the frames but
    ``held_out`` at every stretch, and the white-hot and inferno palettes at the frame's extremes."""
    camera = palette_of([frame for frame in frames if frame is not held_out])
    first = next(iter(STRETCHES))
    return ([("camera", camera, stretch) for stretch in STRETCHES]
            + [("white-hot", WHITE_HOT, first), ("inferno", INFERNO, first)])


def fires_of_every_size(frames: list[ThermalFrame], rng: np.random.Generator) -> None:
    """The sized scenes of every frame, held out by frame: IoU per band and rendering, false fire on the
    ground without fire."""
    scores: dict[tuple, list] = defaultdict(list)
    false: dict[tuple, list] = defaultdict(list)
    for frame in frames:
        ways = renderings(frames, frame)
        camera = ways[0][1]
        scenes = ([("piece", with_fire_of(frame, px, rng, camera)) for px in PIECES_PX]
                  + [("scaled", with_fire_scaled(frame, k, rng, camera)) for k in SCALES] + [("as recorded", frame)])
        for kind, scene in scenes:
            tiff = iou(infrared_mask(scene.celsius, unit=Unit.celsius)[0], scene.label)
            for name, palette, stretch in ways:
                recorded = kind == "as recorded" and name == "camera" and stretch == next(iter(STRETCHES))
                image = grey(scene.palette_bgr if recorded else rendered(scene.celsius, palette, stretch, rng))
                key = (band_of(scene.label), name, stretch)
                scores[key].append((iou(infrared_mask(image)[0], scene.label), iou(otsu_mask(image), scene.label),
                                    tiff, kind))
        ground = fire_free_background(frame, rng)
        for name, palette, stretch in ways:
            image = grey(rendered(ground, palette, stretch, rng))
            false[(name, stretch)].append((infrared_mask(image)[0].mean(), otsu_mask(image).mean(),
                                          infrared_mask(ground, unit=Unit.celsius)[0].mean()))
    print("fires of every size (held out by frame) | band | palette, stretch | n | ours: mean IoU (min), "
          "pieces / scaled | Otsu | radiometric TIFF")
    for band in BANDS:
        for key in [k for k in scores if k[0] == band]:
            values = scores[key]
            ours, otsu, tiff = (np.array([v[i] for v in values]) for i in range(3))
            by_kind = {kind: np.mean([v[0] for v in values if v[3] == kind]) for kind in ("piece", "scaled")
                       if any(v[3] == kind for v in values)}
            print(f"{band:12s} | {key[1]}, {key[2]:28s} | {len(values):3d} | {ours.mean():.3f} ({ours.min():.3f}), "
                  + " / ".join(f"{kind} {mean:.3f}" for kind, mean in by_kind.items())
                  + f" | {otsu.mean():.3f} | {tiff.mean():.3f} ({tiff.min():.3f})")
        every = [v for k, vs in scores.items() if k[0] == band for v in vs]
        print(f"{band:12s} | every rendering{'':17s} | {len(every):3d} | {np.mean([v[0] for v in every]):.3f} "
              f"({min(v[0] for v in every):.3f}) | {np.mean([v[1] for v in every]):.3f} | "
              f"{np.mean([v[2] for v in every]):.3f}")
    print("the ground without fire (5 frames) | palette, stretch | ours: frames with fire, largest share | Otsu | TIFF")
    for (name, stretch), values in false.items():
        values = np.array(values)
        print(f"  {name}, {stretch:28s} | {int((values[:, 0] > 0).sum())} of {len(values)}, "
              f"{100 * values[:, 0].max():.2f} % | {int((values[:, 1] > 0).sum())} of {len(values)} | "
              f"{int((values[:, 2] > 0).sum())} of {len(values)}")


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
    fires_of_every_size(frames, rng)
    return 0


if __name__ == "__main__":
    sys.exit(main())
