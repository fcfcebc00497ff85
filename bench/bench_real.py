"""The AIIP on real imagery: every real data set of ../shared/data, each function that applies, with the
baselines in the same run, on one core (``cv2.setNumThreads(1)``).

    .venv/bin/python bench/bench_real.py [--quick]
        [--section matching|vibration|pairs|unrelated|clips|moving|tracking|georef|video|outlines]

1. **matching**: known motions applied to real photographs (``evaluation.known_motions``): 640×480 pairs
   cut from DJI nadir photos, UAV123 frames, fire photos, graf, FLAME 3 (visual, the thermal JPEG, the
   radiometric TIFF equalised) and uav_pairs, shifted by 1-25 % of the width, turned up to 10°, zoomed
   0.8-1.25, in perspective; then at 5-10 % with tone curves, blur, noise and JPEG. Ours (the whole
   estimate) against GFTT + pyramidal LK, ORB and SIFT, each + the same USAC MAGSAC++ estimator.
   Success: mean corner error under 2 px. "Solvable" pairs: those at least one method registers.
   The threshold ``MatchParams.enough_inliers`` (20) was chosen on these pairs: its leave-one-data-set-out
   check is printed.
2. **vibration**: a camera vibrating over each real photograph (MARVIN's 0.4° a frame, a slow pan, the
   truth exact: a rotation about the optical centre): every consecutive pair by ours, LK and ORB, and the
   stabiliser over each sequence, against LK per pair.
3. **pairs**: real pairs as they are: graf (truth), uav_pairs and every consecutive pair of the two
   UAV123 clips, judged by the share of their scene correspondences (SIFT, ratio test, verified by the
   epipolar geometry alone) that the homography holds within 2 px.
4. **unrelated**: every two of ten unrelated real images (45 pairs): homographies claimed (all false).
5. **clips**: the stabiliser on the UAV123 clips at 1280×720, every consecutive pair against SIFT's
   homography (4000 features); time a frame, decoding included, against decoding + LK.
6. **moving**: the stabiliser on each UAV123 clip with a moving object pasted in (10-30 % of the frame, 12-20
   px a frame) and water over half the frame, against SIFT's homographies of the clip's own frames; LK on
   the same frames.
7. **tracking**: the template cut from the first frame's box followed through each clip (stabiliser +
   tracker, as ``comets aiip track``), against the same pipeline with NCC and against NCC alone over
   the whole frame (OpenCV's matchTemplate, the first template, 0.5 threshold).
8. **georef**: geo-location of dji_brighton's overlapping photos (see :mod:`bench_georef_real`).
9. **video**: each UAV123 clip as a drone's live video: encoded as H.264 in MPEG-TS (libx264 ``ultrafast``,
   ``zerolatency``, its default quality), read back by ``uav_agents.video.VideoSource`` onto a real
   blackboard (decoded, re-encoded as the blackboard's JPEG): the frames' PSNR against the clip's own, and
   the stabiliser on them against SIFT's homographies of the clip's own frames, beside the stabiliser on
   the clip's own frames in the same run (the baseline).
10. **outlines**: the fire service's outlines on the ground (``--set fire.outlines=true``) of every real fire
   mask: exact or not, their bytes against the mask's PNG, outlining against decoding the PNG.

A data set that is absent is skipped with the reason.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from collections import defaultdict
from pathlib import Path

import cv2
import numpy as np

from aiip_core.homography import corner_error_px, estimate, fit
from aiip_core.intensity import matchable
from aiip_core.matching import MatchParams
from aiip_core.stabilisation import Stabiliser
from aiip_core.tracker import Tracker, TrackerParams, score
from evaluation.known_motions import Motion, scene_correspondences, vibrating_sequence, warped_pair, \
    with_moving_object
from bench_matching import lk, orb

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
SIFT = cv2.SIFT_create(1000)
BANDS = ((0.01, 0.02), (0.02, 0.05), (0.05, 0.10), (0.10, 0.15), (0.15, 0.20), (0.20, 0.25))
DEGRADATIONS = (("gamma", "gamma", 0, 2.0, 85), ("contrast", "contrast", 0, 2.0, 85), ("S-curve", "curve", 0, 2.0, 85),
                ("thermal palette", "palette", 0, 2.0, 85), ("blur 5 px", "none", 5, 2.0, 85),
                ("blur 9 px", "none", 9, 2.0, 85), ("noise 6", "none", 0, 6.0, 85), ("JPEG 40", "none", 0, 2.0, 40))


def sift(a: np.ndarray, b: np.ndarray):
    ka, da = SIFT.detectAndCompute(a, None)
    kb, db = SIFT.detectAndCompute(b, None)
    if da is None or db is None or len(kb) < 2:
        return None
    pairs = [m for m, n in cv2.BFMatcher(cv2.NORM_L2).knnMatch(da, db, k=2) if m.distance < 0.8 * n.distance]
    result = fit(np.float32([ka[m.queryIdx].pt for m in pairs]), np.float32([kb[m.trainIdx].pt for m in pairs]))
    return result.H if result else None


def ours(a: np.ndarray, b: np.ndarray):
    result = estimate(a, b)
    return result.H if result else None


def ours_live(a: np.ndarray, b: np.ndarray):
    """As the live services match: without the full-resolution search of last resort."""
    result = estimate(a, b, MatchParams(fallback=None))
    return result.H if result else None


METHODS = (("ours", ours), ("LK", lk), ("ORB", orb), ("SIFT", sift))


def load(path: Path, *, min_side: int = 900, max_side: int = 1600) -> np.ndarray:
    """A real image as the matcher's grey, resized so that its smaller side is at least ``min_side``
    (small photos enlarged: a zoomed view) and its larger at most ``max_side``."""
    grey = matchable(cv2.imread(str(path), cv2.IMREAD_UNCHANGED))
    factor = max(min_side / min(grey.shape), 1.0) if min(grey.shape) < min_side else min(1.0, max_side / max(grey.shape))
    if factor != 1.0:
        grey = cv2.resize(grey, None, fx=factor, fy=factor,
                          interpolation=cv2.INTER_AREA if factor < 1 else cv2.INTER_CUBIC)
    return grey


def sources() -> dict[str, list[np.ndarray]]:
    """Real photographs by data set."""
    patterns = {"dji_brighton": "dji_brighton/images/*.JPG", "uav123": "uav123/*/0000[0-4]1.jpg",
                "fire_rgb": "fire_rgb_yang2021/images/*", "graf": "graf/img1.png",
                "flame3 visual": "flame3_wilamette/rgb/*.jpg", "flame3 thermal JPEG": "flame3_wilamette/thermal/*.jpg",
                "flame3 radiometric": "flame3_wilamette/tiff/*.tiff", "uav_pairs": "uav_pairs/?1.jpg"}
    found = {}
    for name, pattern in patterns.items():
        paths = sorted(DATA.glob(pattern))
        if paths:
            found[name] = [load(p) for p in paths]
        else:
            print(f"  skipped {name}: no {pattern} under {DATA}")
    return found


def run(pairs, label: str, rows: list | None = None) -> None:
    """One row per method: median ms, success on all and on the solvable pairs, mean corner error."""
    times, errors = defaultdict(list), defaultdict(list)
    for pair in pairs:
        for name, method in METHODS:
            start = time.perf_counter()
            H = method(pair.a, pair.b)
            times[name].append((time.perf_counter() - start) * 1e3)
            errors[name].append(corner_error_px(H, pair.H_b_from_a, 640, 480) if H is not None else np.inf)
    good = {name: np.array(e) < 2.0 for name, e in errors.items()}
    solvable = np.any(list(good.values()), axis=0)
    cells = []
    for name, _ in METHODS:
        ok = good[name]
        mean = f"{np.mean(np.array(errors[name])[ok]):.2f}" if ok.any() else "-"
        cells.append(f"{name} {statistics.median(times[name]):6.1f} ms {100 * ok.mean():5.1f} % "
                     f"({100 * ok[solvable].mean():5.1f} %) {mean} px")
    lk_ok = good["LK"]
    ratio = (statistics.median(np.array(times["ours"])[lk_ok]) / statistics.median(np.array(times["LK"])[lk_ok])
             if lk_ok.any() else float("nan"))
    print(f"{label:18s} {len(pairs):3d} | " + " | ".join(cells)
          + f" | ours/LK {ratio:.2f} ours/ORB {statistics.median(times['ours']) / statistics.median(times['ORB']):.2f}",
          flush=True)
    if rows is not None:
        rows.extend(zip([p.tone for p in pairs], errors["ours"]))


def pairs_from(photos: dict[str, list[np.ndarray]], n: int, rng: np.random.Generator, **options):
    """``n`` warped pairs drawn in turn from every data set's photos, with the data set's name."""
    names = list(photos)
    out = []
    for k in range(n):
        name = names[k % len(names)]
        images = photos[name]
        pair = warped_pair(images[(k // len(names)) % len(images)], rng, **options)
        if pair is not None:
            out.append((name, pair))
    return out


def section_matching(n: int) -> None:
    photos = sources()
    if not photos:
        return
    rng = np.random.default_rng(18)
    print("known motions on real photographs: per method median ms, success (on the solvable pairs), mean corner "
          "error of the successes")
    support = []                               # (data set, inliers, correct) of ours, for the threshold check
    for band in BANDS:
        named = pairs_from(photos, n, rng, motion=Motion(shift=band))
        run([p for _, p in named], f"shift {int(band[0] * 100)}-{int(band[1] * 100)} %")
        for name, pair in named:
            found = estimate(pair.a, pair.b)
            support.append((name, found.n_inliers if found else 0,
                            bool(found) and corner_error_px(found.H, pair.H_b_from_a, 640, 480) < 2.0))
    for label, tone, blur, noise, quality in DEGRADATIONS:
        named = pairs_from(photos, n, rng, motion=Motion(shift=(0.05, 0.10)), tone_kind=tone, blur_px=blur,
                           noise_sigma=noise, jpeg_quality=quality)
        run([p for _, p in named], label)
    print("ours per data set, all shifts: " + ", ".join(
        f"{name} {100 * np.mean([ok for d, _, ok in support if d == name]):.0f} %" for name in sorted({s[0] for s in support})))
    held_out_check([s for s in support if s[1] > 0])


def section_vibration(frames: int) -> None:
    """A camera vibrating over each real photograph (``evaluation.known_motions.vibrating_sequence``:
    MARVIN's 0.4° a frame about each axis, a slow pan and tilt, 55° at 640×480, noise and JPEG; the
    truth exact, a rotation about the optical centre): every consecutive pair matched by ours (pairwise,
    no guess), LK and ORB; and the stabiliser over the sequence (its guesses), against LK per pair."""
    photos = sources()
    rng = np.random.default_rng(31)
    methods = (("ours", ours), ("LK", lk), ("ORB", orb))
    print(f"a camera vibrating over real photographs, {frames}-frame sequences, up to 4 photos a data set: per method "
          "median ms a pair, share within 2 px (mean corner error of those); ratios on the pairs LK registers")
    every = defaultdict(list)                   # method -> (ms, error) of every pair of every data set
    for name, images in photos.items():
        results = defaultdict(list)
        for image in images[:4]:
            sequence = vibrating_sequence(image, rng, frames=frames)
            if sequence is None:
                print(f"  {name}: a photo too small for the views")
                continue
            pairs = list(zip(sequence.frames, sequence.frames[1:], sequence.H_next_from_prev))
            if not every and not results:        # the guided search's kernels compiled before anything is timed
                warm = Stabiliser()
                warm.step(sequence.frames[0])
                warm.step(sequence.frames[1])
            for a, b, truth in pairs:
                for label, method in methods:
                    start = time.perf_counter()
                    H = method(a, b)
                    results[label].append(((time.perf_counter() - start) * 1e3,
                                           corner_error_px(H, truth, 640, 480) if H is not None else np.inf))
            stabiliser = Stabiliser()
            stabiliser.step(sequence.frames[0])
            for _, b, truth in pairs:
                start = time.perf_counter()
                step = stabiliser.step(b)
                ms = (time.perf_counter() - start) * 1e3
                ok = step.status == "ok" and step.H_prev_from_cur is not None
                results["stabiliser"].append((ms, corner_error_px(np.linalg.inv(step.H_prev_from_cur), truth, 640, 480)
                                              if ok else np.inf))
        if not results:
            continue
        for label, rows in results.items():
            every[label].extend(rows)
        print(f"{name:20s} {len(results['LK']):3d} | " + vibration_row(results), flush=True)
    print(f"{'all':20s} {len(every['LK']):3d} | " + vibration_row(every), flush=True)


def vibration_row(results: dict[str, list[tuple[float, float]]]) -> str:
    """Per method: median ms, % within 2 px, mean error of those; ours and the stabiliser over LK's median ms
    on the pairs LK registers."""
    cells = []
    for label, rows in results.items():
        ms, err = np.array(rows).T
        ok = err < 2.0
        cells.append(f"{label} {np.median(ms):5.1f} ms {100 * ok.mean():5.1f} % "
                     + (f"{err[ok].mean():.2f} px" if ok.any() else "-"))
    lk_ms, lk_err = np.array(results["LK"]).T
    lk_ok = lk_err < 2.0
    ratios = [f"{label}/LK {np.median(np.array(results[label])[lk_ok, 0]) / np.median(lk_ms[lk_ok]):.2f}"
              for label in ("ours", "stabiliser") if lk_ok.any()]
    return " | ".join(cells + ratios)


def held_out_check(support: list[tuple[str, int, bool]]) -> None:
    """``enough_inliers``: the smallest support above which every fit of the other data sets was right,
    and how right that threshold is on the data set left out."""
    names = sorted({s[0] for s in support})
    for name in names:
        others = [(n, ok) for d, n, ok in support if d != name]
        wrong = [n for n, ok in others if not ok]
        threshold = (max(wrong) + 1) if wrong else min(n for n, _ in others)
        mine = [(n, ok) for d, n, ok in support if d == name]
        above = [ok for n, ok in mine if n >= threshold]
        print(f"  left out {name:20s}: threshold from the others {threshold:3d} inliers; on {name}: "
              f"{sum(above)}/{len(above)} fits above it right, {len(mine) - len(above)} below it")


def held(H: np.ndarray | None, pa: np.ndarray, pb: np.ndarray) -> float:
    if H is None:
        return 0.0
    moved = cv2.perspectiveTransform(pa.reshape(-1, 1, 2), H).reshape(-1, 2)
    return float(np.mean(np.linalg.norm(moved - pb, axis=1) < 2.0))


def section_pairs() -> None:
    graf = DATA / "graf"
    if graf.exists():
        a = cv2.imread(str(graf / "img1.png"), cv2.IMREAD_GRAYSCALE)
        for n in range(2, 7):
            b = cv2.imread(str(graf / f"img{n}.png"), cv2.IMREAD_GRAYSCALE)
            truth = np.loadtxt(graf / f"H1to{n}p")
            cells = []
            for name, method in METHODS:
                start = time.perf_counter()
                H = method(a, b)
                ms = (time.perf_counter() - start) * 1e3
                cells.append(f"{name} " + (f"{corner_error_px(H, truth, 800, 640):6.2f} px" if H is not None else
                                           "failed   ") + f" {ms:5.0f} ms")
            print(f"graf 1->{n:<9d} | " + " | ".join(cells), flush=True)
    real = []
    for n in "ABC":
        if (DATA / "uav_pairs" / f"{n}1.jpg").exists():
            real.append((f"uav_pairs {n}", cv2.imread(str(DATA / "uav_pairs" / f"{n}1.jpg"), cv2.IMREAD_GRAYSCALE),
                         cv2.imread(str(DATA / "uav_pairs" / f"{n}2.jpg"), cv2.IMREAD_GRAYSCALE)))
    for a_label, a, b in real:
        pa, pb = scene_correspondences(a, b)
        print(f"{a_label:16s} | {len(pa)} scene correspondences, held within 2 px: "
              + ", ".join(f"{name} {100 * held(method(a, b), pa, pb):.0f} %" for name, method in METHODS), flush=True)
    for clip in ("person12", "building4"):
        folder = DATA / "uav123" / clip
        if not folder.exists():
            continue
        frames = [cv2.imread(str(p), cv2.IMREAD_GRAYSCALE) for p in sorted(folder.glob("*.jpg"))]
        shares, registered = defaultdict(list), defaultdict(int)
        for a, b in zip(frames, frames[1:]):
            pa, pb = scene_correspondences(a, b)
            for name, method in METHODS:
                share = held(method(a, b), pa, pb)
                shares[name].append(share)
                registered[name] += share >= 0.5
        print(f"uav123 {clip:9s} | {len(frames) - 1} consecutive pairs at 1280x720: median share held within 2 px, "
              "pairs with at least half: " + ", ".join(
                  f"{name} {100 * np.median(shares[name]):.0f} % / {registered[name]}" for name, _ in METHODS), flush=True)


def section_unrelated() -> None:
    names = ["graf/img1.png", "uav_pairs/A1.jpg", "uav_pairs/C2.jpg", "uav123/building4/000001.jpg",
             "uav123/person12/000001.jpg", "fire_rgb_yang2021/images/fire1.jpg", "fire_rgb_yang2021/images/fire5.jpg",
             "flame3_wilamette/rgb/00001.jpg", "dji_brighton/images/DJI_0018.JPG", "fire_rgb_yang2021/images/fire7.jpg"]
    # not FLAME 3's radiometric frames beside its visual one: the same burn from the same hovering drone (a
    # search around the identity registers visual frame 1 onto radiometric frame 3, rightly: field edge, trees)
    images = []
    for name in names:
        if (DATA / name).exists():
            grey = matchable(cv2.imread(str(DATA / name), cv2.IMREAD_UNCHANGED))
            images.append((name.split("/")[0], cv2.resize(grey, (640, 480), interpolation=cv2.INTER_AREA)))
    pairs = [(a, b) for i, a in enumerate(images) for b in images[i + 1:]]      # every two: unrelated scenes
    claimed, times = defaultdict(int), defaultdict(list)
    methods = METHODS + (("ours live", ours_live),)
    for (_, a), (_, b) in pairs:
        for name, method in methods:
            start = time.perf_counter()
            claimed[name] += method(a, b) is not None
            times[name].append((time.perf_counter() - start) * 1e3)
    print(f"unrelated real pairs ({len(pairs)}): homographies claimed (all false), median ms: "
          + ", ".join(f"{name} {claimed[name]}, {statistics.median(times[name]):.0f} ms" for name, _ in methods))


def present_clips():
    """(name, folder) of each UAV123 clip that is present; an absent one is said and passed over."""
    for clip in ("person12", "building4"):
        folder = DATA / "uav123" / clip
        if folder.exists():
            yield clip, folder
        else:
            print(f"  skipped {clip}: {folder} is absent")


def section_clips() -> None:
    for clip, folder in present_clips():
        raw = [p.read_bytes() for p in sorted(folder.glob("*.jpg"))]
        decode = lambda data: cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_GRAYSCALE)
        grey = [decode(r) for r in raw]
        stabiliser = Stabiliser()
        stabiliser.step(grey[0])
        ours_ms, lk_ms, ours_err, lk_err = [], [], [], []
        for k in range(1, len(raw)):
            start = time.perf_counter()
            step = stabiliser.step(decode(raw[k]))
            ours_ms.append((time.perf_counter() - start) * 1e3)
            start = time.perf_counter()
            H_lk = lk(decode(raw[k]), grey[k - 1])
            lk_ms.append((time.perf_counter() - start) * 1e3)
            reference = estimate_sift(grey[k], grey[k - 1])
            if reference is None:
                continue
            ours_err.append(corner_error_px(step.H_prev_from_cur, reference, 1280, 720) if step.status == "ok" else np.inf)
            lk_err.append(corner_error_px(H_lk, reference, 1280, 720) if H_lk is not None else np.inf)
        ours_err, lk_err = np.array(ours_err), np.array(lk_err)
        print(f"stabiliser {clip:9s} | {len(raw)} frames 1280x720: ours {statistics.median(ours_ms):.1f} ms a frame "
              f"with decoding, {100 * np.mean(ours_err < 2):.0f} % within 2 px of SIFT (median {np.median(ours_err):.2f} px)"
              f" | decoding + LK {statistics.median(lk_ms):.1f} ms, {100 * np.mean(lk_err < 2):.0f} % | ours / (decoding "
              f"+ LK) {statistics.median(ours_ms) / statistics.median(lk_ms):.2f}", flush=True)


MOVING = ((0.10, 12, 0.0), (0.20, 12, 0.0), (0.30, 20, 0.0), (0.10, 12, 0.5), (0.20, 20, 0.5))


def section_moving() -> None:
    """The stabiliser on each UAV123 clip with what moves on its own pasted in
    (``evaluation.known_motions.with_moving_object``: a crop of a DJI photo, 10-30 % of the frame, crossing at
    12-20 px a frame; and water over half the frame, its texture flattened under changing glints), judged
    against SIFT's homographies of the clip's own frames; LK on the same frames, in the same run."""
    photos = sorted(DATA.glob("dji_brighton/images/*.JPG"))
    if not photos:
        print(f"  skipped: no dji_brighton photo under {DATA} for the moving object")
        return
    thing = load(photos[0])
    for clip, folder in present_clips():
        frames = [cv2.imread(str(p), cv2.IMREAD_GRAYSCALE) for p in sorted(folder.glob("*.jpg"))]
        references = [estimate_sift(frames[k], frames[k - 1]) for k in range(1, len(frames))]
        clean = stabilised_errors(frames, references)
        print(f"{clip:9s} as it is: ours {100 * np.mean(clean < 2):.0f} % within 2 px of SIFT", flush=True)
        for area, speed, water in MOVING:
            moved = with_moving_object(frames, thing, np.random.default_rng(5), area=area, speed_px=speed, water=water)
            start = time.perf_counter()
            ours_err = stabilised_errors(moved, references)
            ours_ms = (time.perf_counter() - start) * 1e3 / (len(moved) - 1)
            start = time.perf_counter()
            lk_err = np.array([corner_error_px(H, reference, 1280, 720) if H is not None else np.inf
                               for H, reference in ((lk(moved[k], moved[k - 1]), references[k - 1])
                                                    for k in range(1, len(moved))) if reference is not None])
            lk_ms = (time.perf_counter() - start) * 1e3 / (len(moved) - 1)
            print(f"{clip:9s} object {100 * area:2.0f} % at {speed} px a frame, water {100 * water:2.0f} % | ours "
                  f"{100 * np.mean(ours_err < 2):3.0f} % within 2 px (median {np.median(ours_err):.2f} px) {ours_ms:.1f} ms"
                  f" | LK {100 * np.mean(lk_err < 2):3.0f} % {lk_ms:.1f} ms | ours / LK {ours_ms / lk_ms:.2f}", flush=True)


def stabilised_errors(frames: list[np.ndarray], references: list[np.ndarray | None]) -> np.ndarray:
    """The stabiliser's corner error (px) on each consecutive pair of grey ``frames`` against ``references``
    (SIFT's H_prev_from_cur of pair k - 1, k; None: none), inf where it failed."""
    stabiliser = Stabiliser()
    stabiliser.step(frames[0])
    errors = []
    for k in range(1, len(frames)):
        step = stabiliser.step(frames[k])
        if references[k - 1] is not None:
            h, w = frames[k].shape
            errors.append(corner_error_px(step.H_prev_from_cur, references[k - 1], w, h) if step.status == "ok"
                          else np.inf)
    return np.array(errors)


def through_video(raw: list[bytes], folder: Path) -> list[np.ndarray]:
    """The clip's JPEGs as a drone's H.264 video read back by VideoSource onto a blackboard: grey frames."""
    import av
    from bbcs import keys, messages as m, testing
    from bbcs.board import Blackboard
    from bbcs.delivery import Fifo
    from uav_agents.video import VideoSource

    path = folder / "clip.ts"
    first = cv2.imdecode(np.frombuffer(raw[0], np.uint8), cv2.IMREAD_COLOR)
    with av.open(str(path), "w", format="mpegts") as container:
        video = container.add_stream("libx264", rate=30, options={"preset": "ultrafast", "tune": "zerolatency"})
        video.width, video.height, video.pix_fmt = first.shape[1], first.shape[0], "yuv420p"
        for data in raw:
            frame = av.VideoFrame.from_ndarray(cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR), "bgr24")
            for packet in video.encode(frame):
                container.mux(packet)
        for packet in video.encode(None):
            container.mux(packet)
    with testing.local_router() as endpoint, Blackboard(testing.client_settings(endpoint), component="bench") as board:
        frames = board.subscribe(keys.frame("demo", "clip", "visual"), m.Frame, Fifo(len(raw) + 8))
        source = VideoSource(board, str(path), "clip", "visual", rate_hz=1000.0).start()
        try:
            got = [frames.recv(timeout=30) for _ in raw]
        finally:
            source.stop()
    return [cv2.imdecode(np.frombuffer(e.message.data, np.uint8), cv2.IMREAD_GRAYSCALE) for e in got if e is not None]


def section_video() -> None:
    import tempfile
    for clip, folder in present_clips():
        raw = [p.read_bytes() for p in sorted(folder.glob("*.jpg"))]
        own = [cv2.imdecode(np.frombuffer(r, np.uint8), cv2.IMREAD_GRAYSCALE) for r in raw]
        with tempfile.TemporaryDirectory() as tmp:
            video = through_video(raw, Path(tmp))
        if len(video) != len(own):
            print(f"  {clip}: {len(video)} of {len(own)} frames came through the video path")
            continue
        psnr = [cv2.PSNR(a, b) for a, b in zip(own, video)]
        references = [estimate_sift(own[k], own[k - 1]) for k in range(1, len(own))]
        on_own, on_video = stabilised_errors(own, references), stabilised_errors(video, references)
        print(f"video {clip:9s} | {len(video)} frames {own[0].shape[1]}x{own[0].shape[0]} through H.264 and back: "
              f"PSNR median {statistics.median(psnr):.1f} dB (min {min(psnr):.1f}) | stabiliser within 2 px of SIFT: "
              f"{100 * np.mean(on_video < 2):.0f} % (median {np.median(on_video):.2f} px) on the video's frames, "
              f"{100 * np.mean(on_own < 2):.0f} % (median {np.median(on_own):.2f} px) on the clip's own", flush=True)


def estimate_sift(a: np.ndarray, b: np.ndarray) -> np.ndarray | None:
    """SIFT's homography with 4000 features: the reference of a consecutive pair."""
    detector = cv2.SIFT_create(4000)
    ka, da = detector.detectAndCompute(a, None)
    kb, db = detector.detectAndCompute(b, None)
    pairs = [m for m, n in cv2.BFMatcher(cv2.NORM_L2).knnMatch(da, db, k=2) if m.distance < 0.75 * n.distance]
    result = fit(np.float32([ka[m.queryIdx].pt for m in pairs]), np.float32([kb[m.trainIdx].pt for m in pairs]))
    return result.H if result else None


def section_tracking() -> None:
    for clip, folder in present_clips():
        lines = (folder / "groundtruth_rect_frames1-50.txt").read_text().split()
        boxes = [None if "NaN" in line else tuple(float(v) for v in line.split(",")) for line in lines]
        frames = [cv2.imread(str(p), cv2.IMREAD_GRAYSCALE) for p in sorted(folder.glob("*.jpg"))][:len(boxes)]
        x, y, w, h = (int(round(v)) for v in boxes[0])
        template = frames[0][y:y + h, x:x + w].copy()
        cells = []
        for label, params in (("ours (phase-only)", TrackerParams()), ("ours with NCC", TrackerParams(identify="ncc"))):
            tracker, stabiliser, previous, fixes = Tracker(template, params), Stabiliser(), None, []
            start = time.perf_counter()
            for k, frame in enumerate(frames):
                step = stabiliser.step(frame)
                motion = np.linalg.inv(step.H_prev_from_cur) if step.H_prev_from_cur is not None else None
                fixes.append((tracker.step(previous, frame, motion, int(k * 1e9 / 30), step.outliers_px), boxes[k]))
                previous = frame
            ms = (time.perf_counter() - start) / len(frames) * 1e3
            recall, precision, error = score(fixes)
            cells.append(f"{label} recall {recall:.2f} precision {precision:.2f} error {error:.1f} px {ms:.0f} ms")
        fixes = []
        start = time.perf_counter()
        for k, frame in enumerate(frames):
            surface = cv2.matchTemplate(frame, template, cv2.TM_CCOEFF_NORMED)
            _, peak, _, (px, py) = cv2.minMaxLoc(surface)
            centre = (px + (w - 1) / 2, py + (h - 1) / 2)
            fixes.append((_Fix("found" if peak >= 0.5 else "lost", centre), boxes[k]))
        recall, precision, error = score(fixes)
        cells.append(f"NCC alone recall {recall:.2f} precision {precision:.2f} error {error:.1f} px "
                     f"{(time.perf_counter() - start) / len(frames) * 1e3:.0f} ms")
        print(f"tracking {clip:9s} | " + " | ".join(cells), flush=True)


class _Fix:
    def __init__(self, state: str, centre) -> None:
        self.state, self.centre = state, centre


def section_outlines() -> None:
    """The fire service's outlines on the ground (``aiip_core.on_ground``) of every real fire mask: exact (the
    cells whose centre lies inside are the mask's pixels), their size as float64 and float32 against the
    mask's own PNG, and the time to outline against the time to decode that PNG (the baseline)."""
    from aiip_core.on_ground import outlines_on_ground
    from ground_segment.core.fire_map import _centres_inside

    for name, folder in (("FLAME 3 labels", DATA / "flame3_wilamette" / "labels"),
                         ("fire_rgb_yang2021 masks", DATA / "fire_rgb_yang2021" / "masks")):
        paths = sorted(folder.glob("*.png"))
        if not paths:
            print(f"outlines {name}: skipped, {folder} is absent")
            continue
        rows = []
        for path in paths:
            png = path.read_bytes()
            mask = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_GRAYSCALE) > 0
            start = time.perf_counter()
            rings = outlines_on_ground(mask, np.eye(3))
            outline_ms = (time.perf_counter() - start) * 1e3
            start = time.perf_counter()
            cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_GRAYSCALE)
            decode_ms = (time.perf_counter() - start) * 1e3
            vertices = sum(len(r) for r in rings)
            own_png = len(cv2.imencode(".png", mask.astype(np.uint8))[1])
            rows.append((bool((_centres_inside(rings, mask.shape) == mask).all()), vertices, 16 * vertices / own_png,
                         8 * vertices / own_png, outline_ms, decode_ms))
        exact, vertices, ratio64, ratio32, outline_ms, decode_ms = zip(*rows)
        print(f"outlines {name:24s} | {len(rows)} masks, exact {sum(exact)}/{len(rows)}, vertices median "
              f"{statistics.median(vertices):.0f} (max {max(vertices)}) | bytes / the mask's PNG: float64 "
              f"{statistics.median(ratio64):.1f} (max {max(ratio64):.1f}), float32 {statistics.median(ratio32):.1f} | "
              f"outlining {statistics.median(outline_ms):.2f} ms against decoding the PNG "
              f"{statistics.median(decode_ms):.2f} ms", flush=True)


SECTIONS = {"matching": None, "vibration": None, "pairs": section_pairs, "unrelated": section_unrelated,
            "clips": section_clips, "moving": section_moving, "tracking": section_tracking, "video": section_video,
            "outlines": section_outlines}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer pairs (a smoke run)")
    parser.add_argument("--section", choices=[*SECTIONS, "georef"], action="append", help="run only these")
    args = parser.parse_args()
    if not DATA.is_dir():
        sys.exit(f"skipped: {DATA} is absent (the real test data)")
    cv2.setNumThreads(1)
    chosen = args.section or list(SECTIONS) + ["georef"]
    estimate(*(np.random.default_rng(0).integers(0, 255, (2, 240, 320), dtype=np.uint8)))   # compile the kernels
    for name in chosen:
        print(f"== {name}", flush=True)
        if name == "matching":
            section_matching(16 if args.quick else 48)
        elif name == "vibration":
            section_vibration(6 if args.quick else 12)
        elif name == "georef":
            from bench_georef_real import main as georef_main
            georef_main()
        else:
            SECTIONS[name]()


if __name__ == "__main__":
    main()
