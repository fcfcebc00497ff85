"""Infrared fire segmentation on the real FLAME 3 frames: our knee threshold against OpenCV's Otsu.

For each of the five frames of ``../shared/data/flame3_wilamette`` (640×512), the radiometric TIFF
(°C) and the colour-mapped thermal JPG (its grey levels) are segmented by our automatic threshold
(`aiip_services.core.fire_segmentation.infrared_mask`) and by Otsu's (`cv2.threshold` with
THRESH_OTSU, on the image scaled to 8 bits), and compared with the dataset's labels (> 0) by
intersection over union. Time: median of 20 runs a frame, one core; the ratio is ours / Otsu's.

Run: ``.venv/bin/python bench/bench_fire_segmentation.py``
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import cv2
import numpy as np

from aiip_services.core.fire_segmentation import infrared_mask

FLAME3 = Path(__file__).resolve().parents[2] / "shared" / "data" / "flame3_wilamette"


def otsu_mask(image: np.ndarray) -> np.ndarray:
    scaled = cv2.normalize(image, None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8)
    return cv2.threshold(scaled, 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)[1] > 0


def iou(a: np.ndarray, b: np.ndarray) -> float:
    return float((a & b).sum() / max((a | b).sum(), 1))


def timed_ms(fn, image: np.ndarray, runs: int = 20) -> float:
    times = []
    for _ in range(runs):
        start = time.perf_counter()
        fn(image)
        times.append((time.perf_counter() - start) * 1e3)
    return float(np.median(times))


def main() -> int:
    if not FLAME3.exists():
        print(f"skipped: the FLAME 3 sample is not at {FLAME3}", file=sys.stderr)
        return 0
    cv2.setNumThreads(1)
    print("frame | source | ours: IoU, threshold, ms | Otsu: IoU, ms | time ours/Otsu")
    results = {"tiff": [], "thermal": []}
    for label_path in sorted((FLAME3 / "labels").glob("*.png")):
        label = cv2.imread(str(label_path), cv2.IMREAD_GRAYSCALE) > 0
        sources = {"tiff": cv2.imread(str(FLAME3 / "tiff" / f"{label_path.stem}.tiff"), cv2.IMREAD_UNCHANGED),
                   "thermal": cv2.cvtColor(cv2.imread(str(FLAME3 / "thermal" / f"{label_path.stem}.jpg")),
                                           cv2.COLOR_BGR2GRAY)}
        for source, image in sources.items():
            mask, threshold = infrared_mask(image)
            ours_ms, otsu_ms = timed_ms(infrared_mask, image), timed_ms(otsu_mask, image)
            ours_iou, otsu_iou = iou(mask, label), iou(otsu_mask(image), label)
            results[source].append((ours_iou, otsu_iou, ours_ms, otsu_ms))
            print(f"{label_path.stem} | {source:7s} | {ours_iou:.3f}, {threshold.value:7.1f}, {ours_ms:5.1f} ms | "
                  f"{otsu_iou:.3f}, {otsu_ms:5.2f} ms | {ours_ms / otsu_ms:.1f}", flush=True)
    for source, rows in results.items():
        r = np.array(rows)
        print(f"mean {source:7s}: ours IoU {r[:, 0].mean():.3f} (min {r[:, 0].min():.3f}), Otsu {r[:, 1].mean():.3f}; "
              f"ms ours {np.median(r[:, 2]):.1f}, Otsu {np.median(r[:, 3]):.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
