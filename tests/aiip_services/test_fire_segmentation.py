"""Fire segmentation: the infrared threshold on real FLAME 3 frames against their labels, and the rules."""

import json
import subprocess
import sys

import cv2
import numpy as np
import pytest

from aiip_services.core.fire_segmentation import infrared_mask, infrared_threshold, visual_mask
from tests.conftest import SHARED_DATA

FLAME3 = SHARED_DATA / "flame3_wilamette"
needs_flame3 = pytest.mark.skipif(not FLAME3.exists(), reason=f"real test data not present at {FLAME3}")
FRAMES = ["00001", "00002", "00003", "00004", "00005"]


def iou(a: np.ndarray, b: np.ndarray) -> float:
    return float((a & b).sum() / max((a | b).sum(), 1))


def flame3(frame: str):
    """(radiometric °C (512, 640) float32, thermal JPG grey levels as the CLI reads them, label > 0)."""
    tiff = cv2.imread(str(FLAME3 / "tiff" / f"{frame}.tiff"), cv2.IMREAD_UNCHANGED)
    thermal = cv2.cvtColor(cv2.imread(str(FLAME3 / "thermal" / f"{frame}.jpg")), cv2.COLOR_BGR2GRAY)
    return tiff, thermal, cv2.imread(str(FLAME3 / "labels" / f"{frame}.png"), cv2.IMREAD_GRAYSCALE) > 0


@needs_flame3
def test_radiometric_frames_are_segmented_like_their_labels():
    scores = [iou(infrared_mask(tiff)[0], label) for tiff, _, label in map(flame3, FRAMES)]
    assert np.mean(scores) >= 0.9 and min(scores) >= 0.88


@needs_flame3
def test_thermal_jpgs_are_segmented_like_their_labels():
    scores = [iou(infrared_mask(thermal)[0], label) for _, thermal, label in map(flame3, FRAMES)]
    assert np.mean(scores) >= 0.85 and min(scores) >= 0.83


@needs_flame3
def test_parts_of_the_frames_without_fire_give_empty_masks():
    for tiff, thermal, label in map(flame3, FRAMES):
        assert not label[200:].any()                                 # the burn is in the upper band
        for image in (tiff[200:], thermal[200:]):
            mask, threshold = infrared_mask(image)
            assert not mask.any() and not threshold.fire and threshold.contrast < 10


@needs_flame3
def test_a_hot_background_does_not_move_the_threshold_into_it():
    tiff, _, label = flame3("00003")
    hot = tiff.copy()
    hot[250:] += np.linspace(25.0, 45.0, hot.shape[1], dtype=np.float32)[None, :]   # sun-heated ground, 60-80 °C
    mask, threshold = infrared_mask(hot)
    assert threshold.fire and threshold.value > np.percentile(hot[250:], 99.9)   # above the warm ground...
    assert iou(mask, label) >= 0.9                                   # ...and the fire as without it
    assert iou(infrared_mask(hot + 40.0)[0], label) >= 0.9           # whatever the unit's offset


def test_synthetic_fire_is_found_at_any_unit_and_a_flat_or_noisy_scene_has_none():
    rng = np.random.default_rng(0)
    ground = rng.normal(295.0, 1.5, (240, 320)).astype(np.float32)   # kelvin
    assert not infrared_threshold(ground).fire
    assert not infrared_threshold(np.full((50, 50), 300.0, np.float32)).fire
    burning = ground.copy()
    burning[100:110, 200:230] = rng.uniform(600.0, 1100.0, (10, 30))
    for scale, offset in ((1.0, 0.0), (10.0, 0.0), (1.0, -273.15)):   # K, deci-kelvin counts, °C
        image = burning * scale + offset
        mask, threshold = infrared_mask(image)
        assert threshold.fire and mask[100:110, 200:230].mean() > 0.95 and mask.sum() < 1.1 * 300
    counts = np.clip(burning * 10, 0, 65535).astype(np.uint16)     # 16-bit radiometric counts
    assert infrared_mask(counts)[0][100:110, 200:230].mean() > 0.95
    with_nan = burning.copy()
    with_nan[0, :10] = np.nan
    assert infrared_mask(with_nan)[0].sum() == infrared_mask(burning)[0].sum()


def test_infrared_needs_one_channel():
    with pytest.raises(ValueError, match="one channel"):
        infrared_threshold(np.zeros((4, 4, 3), np.float32))
    with pytest.raises(ValueError, match="no finite"):
        infrared_threshold(np.full((4, 4), np.nan, np.float32))


def test_flames_are_told_from_dry_grass_and_smoke_by_colour():
    scene = np.zeros((100, 300, 3), np.uint8)
    scene[:, :100] = (140, 180, 200)                                 # dry grass (BGR)
    scene[:, 100:200] = (215, 215, 220)                              # smoke
    scene[:, 200:] = (140, 180, 200)
    for k, bgr in enumerate(((20, 140, 255), (40, 190, 255), (128, 192, 255))):   # flames, the last a real one
        scene[20 + 25 * k:40 + 25 * k, 220:280] = bgr
    mask = visual_mask(scene)
    assert mask[20:90, 220:280].mean() > 0.7 and mask[:, :200].sum() == 0


@needs_flame3
def test_the_fire_mask_command_writes_a_mask_and_reports_the_threshold(tmp_path):
    out = tmp_path / "mask.png"
    done = subprocess.run([sys.executable, "-m", "bbcs", "aiip", "fire-mask", str(FLAME3 / "tiff" / "00002.tiff"),
                           "--out", str(out), "--json"], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    report = json.loads(done.stdout)
    mask = cv2.imread(str(out), cv2.IMREAD_GRAYSCALE)
    assert mask.shape == (512, 640) and report["fire_area_px"] == int((mask > 0).sum())
    assert report["channel"] == "ir" and report["fire"] and 90.0 < report["threshold"] < 130.0
    thermal = subprocess.run([sys.executable, "-m", "bbcs", "aiip", "fire-mask", str(FLAME3 / "thermal" / "00002.jpg"),
                              "--channel", "ir", "--out", str(out)], capture_output=True, text=True, timeout=120)
    assert thermal.returncode == 0 and "fire pixels" in thermal.stdout


def test_the_fire_mask_command_refuses_what_it_cannot_read(tmp_path):
    bad = tmp_path / "bad.png"
    bad.write_bytes(b"not an image")
    done = subprocess.run([sys.executable, "-m", "bbcs", "aiip", "fire-mask", str(bad), "--out", str(tmp_path / "m.png")],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 2 and "cannot read the image" in done.stderr
    grey = tmp_path / "grey.png"
    cv2.imwrite(str(grey), np.zeros((8, 8), np.uint8))
    done = subprocess.run([sys.executable, "-m", "bbcs", "aiip", "fire-mask", str(grey), "--channel", "visual",
                           "--out", str(tmp_path / "m.png")], capture_output=True, text=True, timeout=120)
    assert done.returncode == 2 and "colour image" in done.stderr


def test_simulated_frames_give_fire_where_the_front_burns_and_none_before():
    from uav_agents import render
    from uav_agents.fire import RESIDENCE_S
    from uav_agents.scenario import load_scenario
    from uav_agents.world import World

    world = World(load_scenario("gestosa_g520"))
    seen = {}
    for t_s in (40.0, 160.0, 200.0):
        while world.t_s < t_s:
            world.step(0.5)
        for camera in ("ir", "visual"):
            rendered = world.render("marvin", camera, 0, 0)
            image = cv2.imdecode(np.frombuffer(rendered.frame.data, np.uint8), cv2.IMREAD_UNCHANGED)
            spec = world.camera_spec("marvin", camera)
            arrival = render.warp_grid(world.intrinsics[("marvin", camera)], rendered.pose, world.fire.G_ground_from_grid,
                                       world.fire.arrival_s, (spec.width_px, spec.height_px), np.inf)
            burning = (arrival <= world.t_s) & (arrival > world.t_s - RESIDENCE_S)
            mask = infrared_mask(image)[0] if camera == "ir" else visual_mask(image)
            seen[(t_s, camera)] = (mask, burning)
    for camera in ("ir", "visual"):
        mask, burning = seen[(40.0, camera)]
        assert not burning.any() and not mask.any()                  # the fire is not in view yet
    ir, burning = seen[(160.0, "ir")]
    assert burning.sum() > 10_000 and (ir & burning).sum() / burning.sum() > 0.95   # the infrared sees it all
    for t_s in (160.0, 200.0):                                       # and flame colour where it burns
        mask, burning = seen[(t_s, "visual")]
        assert iou(mask, burning) > 0.8
