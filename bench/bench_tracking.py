"""Following the helicopter in the airship's video: our tracker (phase-only filter on derivatives)
against the same tracker identifying with OpenCV's normalised correlation, at 1, 2 and 5 frames/s.

The `tracking` scenario: karma's nadir camera at 150 m (640×480, no gimbal control) and marvin flying
a square below it; the template is a patch of the first frame around marvin. Per method and frame
rate: recall and precision of the fixes against the truth boxes (a fix is right within the box's
width), median centre error, and the median time of detection + identification a frame (the
stabiliser's own time excluded; one core). The ratio is ours / NCC's time in the same run.

Run: ``.venv/bin/python bench/bench_tracking.py [--seconds 60]``
"""

from __future__ import annotations

import argparse
import time

import cv2
import numpy as np

from aiip_core.stabilisation import Stabiliser
from aiip_core.tracker import Tracker, TrackerParams, score
from uav_agents.scenario import load_scenario
from uav_agents.world import World


def frames(frame_hz: float, seconds: float):
    """(stamp_ns, grey frame, stabiliser step, marvin's true box or None)."""
    world = World(load_scenario("tracking"))
    stabiliser, t, next_frame, seq = Stabiliser(), 0.0, 0.0, 0
    while t < seconds:
        world.step(0.05)
        t += 0.05
        if t + 1e-9 < next_frame:
            continue
        next_frame += 1 / frame_hz
        rendered = world.render("karma", "visual", seq, int(t * 1e9))
        seq += 1
        gray = cv2.imdecode(np.frombuffer(rendered.frame.data, np.uint8), cv2.IMREAD_GRAYSCALE)
        yield int(t * 1e9), gray, stabiliser.step(gray), rendered.boxes_px.get("marvin")


def evaluate(sequence, method: str):
    """Recall, precision, median centre error (px) and median ms a frame of one identification method."""
    tracker, previous, fixes, ms = None, None, [], []
    for stamp, gray, step, box in sequence:
        if tracker is None:
            x, y, w, h = box
            cx, cy, half = int(round(x + w / 2)), int(round(y + h / 2)), int(round(w / 2))
            tracker = Tracker(gray[cy - half:cy + half + 1, cx - half:cx + half + 1].copy(), TrackerParams(identify=method))
            previous = gray
            continue
        H = np.linalg.inv(step.H_prev_from_cur) if step.H_prev_from_cur is not None else None
        start = time.perf_counter()
        fixes.append((tracker.step(previous, gray, H, stamp, step.outliers_px), box))
        ms.append((time.perf_counter() - start) * 1e3)
        previous = gray
    return (*score(fixes), float(np.median(ms)))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=60.0)
    args = parser.parse_args()
    cv2.setNumThreads(1)
    print("per method: recall, precision, median centre error, median ms a frame (detection + identification)")
    for frame_hz in (5.0, 2.0, 1.0):
        sequence = list(frames(frame_hz, args.seconds))
        results = {method: evaluate(sequence, method) for method in ("pomf", "ncc")}
        cells = [f"{m} recall {r:.3f} precision {p:.3f} error {e:.2f} px {t:5.1f} ms" for m, (r, p, e, t) in results.items()]
        print(f"{frame_hz:g} frames/s ({len(sequence)} frames) | " + " | ".join(cells)
              + f" | time ours/NCC {results['pomf'][3] / results['ncc'][3]:.2f}", flush=True)


if __name__ == "__main__":
    main()
