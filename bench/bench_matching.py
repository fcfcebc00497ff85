"""Our matcher + estimator against pyramidal Lucas-Kanade and ORB, on the same frames, one core.

(a) ``goodFeaturesToTrack`` + pyramidal ``calcOpticalFlowPyrLK`` + the same robust estimator;
(b) ORB + brute-force Hamming matching with cross-check + the same estimator.
The estimator is :func:`aiip_core.homography.fit` (OpenCV USAC MAGSAC++).

Frames: pairs rendered by the simulator (the procedural terrain of ``tracking`` at
640×480 from 100 m, nadir) with the second camera moved so that the image shifts by
1 % to 25 % of the frame width, plus a few degrees of yaw and the helicopter's
vibration; and the real ``graf`` (img1→img2, img1→img3) and ``uav_pairs`` data. A
pair succeeds when the mean corner error against the truth is under 2 px.

Run: ``.venv/bin/python bench/bench_matching.py [--quick]``
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import cv2
import numpy as np

from aiip_core.homography import corner_error_px, estimate, fit
from geometry.camera import CameraPose, homography_image_from_ground, intrinsics
from uav_agents.render import render_ground
from uav_agents.scenario import load_scenario
from uav_agents.terrain import procedural
from uav_agents.world import stream

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
BANDS = ((0.01, 0.02), (0.02, 0.05), (0.05, 0.10), (0.10, 0.15), (0.15, 0.20), (0.20, 0.25))
K = intrinsics(640, 480, 60.0)


def lk(a: np.ndarray, b: np.ndarray):
    pa = cv2.goodFeaturesToTrack(a, 300, 0.01, 8, blockSize=11)
    if pa is None:
        return None
    pb, status, _ = cv2.calcOpticalFlowPyrLK(a, b, pa, None, winSize=(21, 21), maxLevel=3)
    ok = status.ravel() == 1
    result = fit(pa.reshape(-1, 2)[ok], pb.reshape(-1, 2)[ok])
    return result.H if result else None


ORB = cv2.ORB_create(1000)
BF = cv2.BFMatcher(cv2.NORM_HAMMING, crossCheck=True)


def orb(a: np.ndarray, b: np.ndarray):
    ka, da = ORB.detectAndCompute(a, None)
    kb, db = ORB.detectAndCompute(b, None)
    if da is None or db is None:
        return None
    matches = BF.match(da, db)
    pa = np.float32([ka[m.queryIdx].pt for m in matches])
    pb = np.float32([kb[m.trainIdx].pt for m in matches])
    result = fit(pa, pb)
    return result.H if result else None


def ours(a: np.ndarray, b: np.ndarray):
    result = estimate(a, b)
    return result.H if result else None


METHODS = (("ours", ours), ("LK", lk), ("ORB", orb))


def simulated_pairs(n_per_band: int):
    scenario = load_scenario("tracking")
    terrain = procedural(scenario.terrain.extent_m, scenario.terrain.resolution_m_per_px, stream(scenario.seed, "terrain"))
    rng = np.random.default_rng(11)
    ground_per_px = 100.0 / K[0, 0]
    for band in BANDS:
        pairs = []
        for _ in range(n_per_band):
            shift = rng.uniform(*band) * 640 * ground_per_px
            heading = rng.uniform(0, 360)
            start = rng.uniform(-80, 80, 2)
            end = start + shift * np.array([np.sin(np.radians(heading)), np.cos(np.radians(heading))])
            yaw = rng.uniform(0, 360)
            pose_a = CameraPose.from_vehicle((*start, 100.0), *rng.normal(0, 1, 2), yaw, tilt_deg=-90)
            pose_b = CameraPose.from_vehicle((*end, 100.0), *rng.normal(0, 1, 2), yaw + rng.uniform(-5, 5),
                                             tilt_deg=-90)
            a = cv2.cvtColor(render_ground(K, pose_a, terrain, (640, 480)), cv2.COLOR_BGR2GRAY)
            b = cv2.cvtColor(render_ground(K, pose_b, terrain, (640, 480)), cv2.COLOR_BGR2GRAY)
            b = cv2.add(b, rng.normal(0, 2, b.shape).astype(np.int16), dtype=cv2.CV_8U)
            H = homography_image_from_ground(K, pose_b) @ np.linalg.inv(homography_image_from_ground(K, pose_a))
            pairs.append((a, b, H / H[2, 2]))
        yield f"sim {int(band[0] * 100)}-{int(band[1] * 100)} %", pairs


def real_pairs():
    if not DATA.exists():
        return
    graf = DATA / "graf"
    for n in (2, 3):
        a = cv2.imread(str(graf / "img1.png"), cv2.IMREAD_GRAYSCALE)
        b = cv2.imread(str(graf / f"img{n}.png"), cv2.IMREAD_GRAYSCALE)
        yield f"graf 1->{n}", [(a, b, np.loadtxt(graf / f"H1to{n}p"))]


def evaluate(label: str, pairs) -> None:
    row = [f"{label:16s}"]
    medians = {}
    for name, method in METHODS:
        times, errors = [], []
        for a, b, H_true in pairs:
            start = time.perf_counter()
            H = method(a, b)
            times.append((time.perf_counter() - start) * 1e3)
            errors.append(corner_error_px(H, H_true, a.shape[1], a.shape[0]) if H is not None else np.inf)
        ok = [e for e in errors if e < 2.0]
        mean_err = f"{statistics.mean(ok):5.2f}" if ok else "  -  "
        medians[name] = statistics.median(times)
        row.append(f"{name} {medians[name]:6.1f} ms {100 * len(ok) / len(errors):5.1f} % {mean_err} px")
    row.append(f"ours/LK {medians['ours'] / medians['LK']:.2f}")
    print(" | ".join(row), flush=True)


def uav_pairs() -> None:
    folder = DATA / "uav_pairs"
    if not folder.exists():
        return
    for pair in "ABC":
        a = cv2.imread(str(folder / f"{pair}1.jpg"), cv2.IMREAD_GRAYSCALE)
        b = cv2.imread(str(folder / f"{pair}2.jpg"), cv2.IMREAD_GRAYSCALE)
        cells = []
        for name, method in METHODS:
            start = time.perf_counter()
            H = method(a, b)
            cells.append(f"{name} {(time.perf_counter() - start) * 1e3:6.1f} ms {'found' if H is not None else 'failed'}")
        print(f"uav_pairs {pair}        | " + " | ".join(cells), flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    args = parser.parse_args()
    cv2.setNumThreads(1)
    print("per method: median ms per frame, success rate (corner error < 2 px), mean corner error of successes")
    for label, pairs in simulated_pairs(4 if args.quick else 20):
        evaluate(label, pairs)
    for label, pairs in real_pairs():
        evaluate(label, pairs)
    uav_pairs()


if __name__ == "__main__":
    main()
