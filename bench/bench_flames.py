"""Flames in visual images: the trained classifier against the colour rule and Chen's, in the same run.

1. ``fire_rgb_yang2021``, leaving one image out: a model trained on the other seven, judged on the eighth
   by IoU against its mask, and one trained on them and on fire-free photos (dji_brighton's four, the six
   uav_pairs frames: ``--fire-free``); the colour rule (`visual_mask`) and Chen et al. (2004) on the same
   image.
2. False fire on scenes without fire, as a share of the frame: the real fire-free photos (dji_brighton's
   beach park, the UAV123 clips) and the simulator's decoys before the fire is lit (gestosa_g520_decoys,
   every UAV's visual camera), with the models trained on all eight fire photos (the second also on
   dji_brighton: its row there is not held out).
3. Time a 640×480 frame on one core (a frame without fire, two with), against the colour rule, and
   against the same trees evaluated at every pixel (no coarse to fine); and the fire service's whole
   observation of the simulator's burning gestosa_g520 (heron's visual camera, 640×480, at 60 s) with
   the model and with the colour rule.

Run: ``.venv/bin/python bench/bench_flames.py`` (about 2 minutes). Licence: the fire photos are test data
only (Yang et al., EAAI 2021); no model trained on them is shipped.
"""

from __future__ import annotations

import sys
from pathlib import Path

import cv2
import numpy as np

from aiip_core import flame_classifier
from aiip_core.fire_segmentation import visual_mask
from aiip_services.flame_training import Sample, chen_mask, iou, leave_one_image_out, read_fire_free, read_samples, train
from bench_fire_segmentation import timed_ms

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"


def fire_free_scenes():
    """(set, BGR image) of real photos and simulator frames without fire."""
    for sample in dji_photos():
        yield "dji_brighton", sample.bgr
    for clip in ("person12", "building4"):
        for path in sorted((DATA / "uav123" / clip).glob("*.jpg"))[::10]:
            yield f"uav123 {clip}", cv2.imread(str(path))
    from uav_agents.scenario import load_scenario
    from uav_agents.world import World

    world = World(load_scenario("gestosa_g520_decoys"))             # the fire is lit at 10 s
    for seq, t_s in enumerate((1.0, 5.0, 9.0)):
        while world.t_s < t_s:
            world.step(0.5)
        for vehicle in world.scenario.vehicles:
            if "visual" not in {c.name for c in vehicle.cameras}:
                continue
            rendered = world.render(vehicle.name, "visual", seq, seq)
            yield "simulator decoys", cv2.imdecode(np.frombuffer(rendered.frame.data, np.uint8), cv2.IMREAD_COLOR)


def dji_photos() -> list[Sample]:
    """dji_brighton's photos without fire, at 1000 × 562 px."""
    return [Sample(s.name, cv2.resize(s.bgr, (1000, 562), interpolation=cv2.INTER_AREA), np.zeros((562, 1000), bool))
            for s in read_fire_free(DATA / "dji_brighton" / "images")]


def fire_free_training() -> list[Sample]:
    """The fire-free photos trained on with ``--fire-free``: dji_brighton's (:func:`dji_photos`) and uav_pairs'."""
    return dji_photos() + read_fire_free(DATA / "uav_pairs")


def features_alone(bgr: np.ndarray) -> np.ndarray:
    """The classifier's features of a frame at working scale, without the trees."""
    return flame_classifier.feature_planes(cv2.resize(bgr, flame_classifier.working_size(bgr.shape),
                                                      interpolation=cv2.INTER_AREA))


def evaluate_every_pixel(model):
    """P(fire) at working scale with every pixel through the trees (no coarse to fine)."""
    def probability(bgr: np.ndarray) -> np.ndarray:
        planes = features_alone(bgr).reshape(len(flame_classifier.FEATURES), -1)
        out = np.empty(planes.shape[1])
        flame_classifier._ensemble(planes, np.arange(planes.shape[1]), out, *model._complete, model.baseline)
        return out
    return probability


def service_ms(model) -> tuple[float, float]:
    """The fire service's observation of one simulator visual frame with fire (ms): with the model, with
    the colour rule (decoding excluded)."""
    from aiip_services.fire_service import FireService
    from service_layer.pictures import Picture
    from evaluation.fire_chain import true_georef
    from uav_agents.scenario import load_scenario
    from uav_agents.world import World

    world = World(load_scenario("gestosa_g520"))
    while world.t_s < 60.0:
        world.step(0.5)
    rendered = world.render("heron", "visual", 1, 10**12)
    image = cv2.imdecode(np.frombuffer(rendered.frame.data, np.uint8), cv2.IMREAD_COLOR)
    ref = true_georef(rendered, "heron", "visual", rendered.frame.stamp_ns, world.ground)
    K = world.intrinsics[("heron", "visual")]
    times = []
    for service in (FireService(board=None, flames=model), FireService(board=None)):
        observe = lambda img: service.observe(Picture(rendered.frame, img), K, ref)  # noqa: E731
        observe(image)
        times.append(timed_ms(observe, image))
    return times[0], times[1]


def main() -> int:
    folder = DATA / "fire_rgb_yang2021"
    if not folder.exists():
        print(f"skipped: the fire photos are not at {folder}", file=sys.stderr)
        return 0
    cv2.setNumThreads(1)
    samples = read_samples(folder)
    negatives = fire_free_training()
    print("leave one image out: IoU model | model with fire-free photos | colour rule | Chen")
    rows = []
    plain = leave_one_image_out(samples, progress=lambda text: print(text, file=sys.stderr))
    widened = leave_one_image_out(samples, fire_free=negatives)
    for (name, model), (_, with_free) in zip(plain, widened):
        sample = next(s for s in samples if s.name == name)
        rows.append(tuple(iou(mask, sample.fire) for mask in (model.mask(sample.bgr), with_free.mask(sample.bgr),
                                                               visual_mask(sample.bgr), chen_mask(sample.bgr))))
        print(f"{name:6s} | " + " | ".join(f"{v:.3f}" for v in rows[-1]))
    mean = np.mean(rows, axis=0)
    print(f"mean   | " + " | ".join(f"{v:.3f}" for v in mean) + f"   model - Chen {mean[0] - mean[3]:+.3f}")
    model, with_free = train(samples), train(samples + negatives)
    print("false fire on fire-free scenes (share of the frame): mean, max | model | model with fire-free photos "
          "(dji_brighton trained on) | colour rule | Chen")
    shares: dict[str, list[tuple[float, ...]]] = {}
    for name, image in fire_free_scenes():
        shares.setdefault(name, []).append(tuple(float(mask.mean()) for mask in
                                                 (model.mask(image), with_free.mask(image), visual_mask(image),
                                                  chen_mask(image))))
    for name, values in shares.items():
        v = np.array(values) * 100
        print(f"{name:18s} ({len(v):2d}) | " + " | ".join(f"{v[:, i].mean():.2f} %, {v[:, i].max():.2f} %"
                                                      for i in range(4)))
    frames = {"UAV123 person12 (no fire)": sorted((DATA / "uav123" / "person12").glob("*.jpg"))[0],
              "fire1 (a hillside front)": folder / "images" / "fire1.jpg",
              "fire5 (night, crews)": folder / "images" / "fire5.jpg"}
    print("time a 640x480 frame on one core: model | every pixel evaluated | features alone | colour rule")
    for name, path in frames.items():
        frame = cv2.resize(cv2.imread(str(path)), (640, 480), interpolation=cv2.INTER_AREA)
        model.mask(frame)
        every = evaluate_every_pixel(model)
        every(frame)
        ours, full, alone, rule = (timed_ms(f, frame) for f in (model.mask, every, features_alone, visual_mask))
        print(f"{name:26s} | {ours:.1f} ms | {full:.1f} ms | {alone:.1f} ms | {rule:.2f} ms   "
              f"model / rule {ours / rule:.1f}, model / every pixel {ours / full:.2f}")
    with_model, with_rule = service_ms(model)
    print(f"the fire service's observation of a simulator frame with fire: with the model {with_model:.1f} ms, "
          f"with the colour rule {with_rule:.1f} ms (ratio {with_model / with_rule:.1f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
