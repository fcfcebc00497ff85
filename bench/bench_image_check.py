"""What refusing decompression bombs costs: reading an image's size from its header (bbcs.images) against
decoding it (OpenCV's imdecode, which every service does next), on every real image of ../shared/data.

    .venv/bin/python bench/bench_image_check.py

Prints, per data set, the median time of the header check and of the decode of the same bytes, and their
ratio. A data set that is absent is skipped with the reason.
"""

from __future__ import annotations

import statistics
import sys
import time
from pathlib import Path

import cv2
import numpy as np

from bbcs.images import DEFAULT_MAX_IMAGE_PIXELS, check_declared

DATA = Path(__file__).resolve().parent.parent.parent / "shared" / "data"
SETS = {
    "dji_brighton (4000x2250 JPEG)": "dji_brighton/images/*.JPG",
    "uav123 (1280x720 JPEG)": "uav123/*/*.jpg",
    "flame3 visual (JPEG)": "flame3_wilamette/rgb/*.jpg",
    "flame3 thermal (640x512 JPEG)": "flame3_wilamette/thermal/*.jpg",
    "fire_rgb_yang2021 (JPEG)": "fire_rgb_yang2021/images/*.jpg",
    "graf (800x640 PNG)": "graf/*.png",
    "uav_pairs (640x480 JPEG)": "uav_pairs/*.jpg",
}


def timed(fn, data: bytes, repeat: int) -> float:
    """Median seconds of ``fn(data)`` over ``repeat`` calls."""
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        fn(data)
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def main() -> None:
    if not DATA.is_dir():
        sys.exit(f"skipped: {DATA} is absent (the real test data)")
    print(f"{'data set':34s} {'images':>6s} {'header check':>13s} {'imdecode':>10s} {'check/decode':>13s}")
    for name, pattern in SETS.items():
        paths = sorted(DATA.glob(pattern))[:20]
        if not paths:
            print(f"{name:34s} skipped: no {pattern}")
            continue
        checks, decodes = [], []
        for path in paths:
            data = path.read_bytes()
            decoded = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
            size = (decoded.shape[1], decoded.shape[0])
            assert check_declared(data, max_pixels=DEFAULT_MAX_IMAGE_PIXELS, expected=size) == size, path
            checks.append(timed(lambda d: check_declared(d, max_pixels=DEFAULT_MAX_IMAGE_PIXELS, expected=size),
                                data, 200))
            decodes.append(timed(lambda d: cv2.imdecode(np.frombuffer(d, np.uint8), cv2.IMREAD_UNCHANGED), data, 5))
        check, decode = statistics.median(checks), statistics.median(decodes)
        print(f"{name:34s} {len(paths):6d} {check * 1e6:10.1f} us {decode * 1e3:7.2f} ms {check / decode:13.5f}")


if __name__ == "__main__":
    main()
