"""Fire segmentation: the infrared threshold on real FLAME 3 frames against their labels, and the rules."""

import json
import subprocess
import sys

import cv2
import numpy as np
import pytest

from aiip_core.fire_segmentation import Unit, infrared_mask, infrared_threshold, visual_mask
from service_layer.pictures import Picture
from aiip_services.flame_training import iou
from evaluation.thermal_scenes import (INFERNO, STRETCHES, WHITE_HOT, at_scale, band_radiance, fire_free_background,
                                       fire_free_crops, flame3_frames, from_band_radiance, palette_of, render_palette,
                                       rendered, with_fire_of, with_fire_scaled, with_sky, with_spot_fire)
from tests.conftest import SHARED_DATA

FLAME3 = SHARED_DATA / "flame3_wilamette"
needs_flame3 = pytest.mark.skipif(not FLAME3.exists(), reason=f"real test data not present at {FLAME3}")
FRAMES = ["00001", "00002", "00003", "00004", "00005"]



def flame3(frame: str):
    """(radiometric °C (512, 640) float32, thermal JPG grey levels as the CLI reads them, label > 0)."""
    tiff = cv2.imread(str(FLAME3 / "tiff" / f"{frame}.tiff"), cv2.IMREAD_UNCHANGED)
    thermal = cv2.cvtColor(cv2.imread(str(FLAME3 / "thermal" / f"{frame}.jpg")), cv2.COLOR_BGR2GRAY)
    return tiff, thermal, cv2.imread(str(FLAME3 / "labels" / f"{frame}.png"), cv2.IMREAD_GRAYSCALE) > 0


@needs_flame3
def test_radiometric_frames_are_segmented_like_their_labels():
    scores = [iou(infrared_mask(tiff, unit=Unit.celsius)[0], label) for tiff, _, label in map(flame3, FRAMES)]
    assert np.mean(scores) >= 0.95 and min(scores) >= 0.95


@needs_flame3
def test_thermal_jpgs_are_segmented_like_their_labels():
    scores = [iou(infrared_mask(thermal)[0], label) for _, thermal, label in map(flame3, FRAMES)]
    assert np.mean(scores) >= 0.85 and min(scores) >= 0.83


@needs_flame3
def test_an_oblique_view_with_a_cold_sky_is_segmented_like_without_it():
    rng = np.random.default_rng(1)
    frames = flame3_frames(FLAME3)
    for frame in frames:
        tilted = with_sky(frame, 160, rng)                           # 160 rows of sky from -35 to -5 °C
        assert tilted.celsius[:160].max() < 0 and tilted.label.sum() > 0.5 * frame.label.sum()
        mask, threshold = infrared_mask(tilted.celsius, unit=Unit.celsius)
        assert threshold.fire and threshold.value == 100.0 and iou(mask, tilted.label) >= 0.95
        grey = cv2.cvtColor(tilted.palette_bgr, cv2.COLOR_BGR2GRAY)  # the palette stretched from the sky
        mask, threshold = infrared_mask(grey)
        assert threshold.fire and iou(mask, tilted.label) >= 0.85 and not mask[:160].any()


@needs_flame3
def test_parts_of_the_frames_without_fire_and_the_sky_alone_have_no_fire():
    rng = np.random.default_rng(2)
    frames = flame3_frames(FLAME3)
    palette = palette_of(frames)
    checked = 0
    for frame in frames:
        grey = cv2.cvtColor(frame.palette_bgr, cv2.COLOR_BGR2GRAY)
        for x, y in fire_free_crops(frame)[::3]:
            crop = frame.celsius[y:y + 128, x:x + 128]
            restretched = cv2.cvtColor(render_palette(crop, palette, rng), cv2.COLOR_BGR2GRAY)
            for image, unit in ((crop, Unit.celsius), (grey[y:y + 128, x:x + 128], None), (restretched, None)):
                mask, threshold = infrared_mask(image, unit=unit)
                assert not mask.any() and not threshold.fire and threshold.reason
                checked += 1
        sky = with_sky(frame, 160, rng)
        for image, unit in ((sky.celsius[:150], Unit.celsius), (cv2.cvtColor(sky.palette_bgr, cv2.COLOR_BGR2GRAY)[:150], None)):
            assert not infrared_threshold(image, unit=unit).fire
    assert checked >= 150


@needs_flame3
@pytest.mark.parametrize("pixels", [4, 9, 20])
def test_a_spot_fire_of_a_few_pixels_is_found_in_a_fire_free_crop(pixels):
    rng = np.random.default_rng(pixels)
    frames = flame3_frames(FLAME3)
    palette = palette_of(frames)
    for frame in frames:
        x, y = fire_free_crops(frame)[0]
        spot, truth = with_spot_fire(frame.celsius[y:y + 128, x:x + 128], pixels, rng)
        mask, threshold = infrared_mask(spot, unit=Unit.celsius)
        assert threshold.fire and np.array_equal(mask, truth)
        mask, threshold = infrared_mask(cv2.cvtColor(render_palette(spot, palette, rng), cv2.COLOR_BGR2GRAY))
        assert threshold.fire and (mask & truth).sum() >= pixels // 2 and (mask & ~truth).sum() <= pixels


@needs_flame3
def test_warm_sunlit_ground_moves_neither_threshold_into_it():
    tiff, _, label = flame3("00003")
    hot = tiff.copy()
    hot[250:] += np.linspace(25.0, 45.0, hot.shape[1], dtype=np.float32)[None, :]   # sun-heated ground, 60-80 °C
    mask, threshold = infrared_mask(hot, unit=Unit.celsius)
    assert threshold.fire and threshold.value == 100.0 and iou(mask, label) >= 0.95
    for offset in (0.0, 40.0):                                       # counts of an unknown scale
        mask, threshold = infrared_mask(hot + offset)
        assert threshold.fire and threshold.value > np.percentile(hot[250:], 99.9) + offset
        assert iou(mask, label) >= 0.9


def test_synthetic_fire_is_found_in_any_unit_and_a_flat_or_noisy_scene_has_none():
    rng = np.random.default_rng(0)
    ground = rng.normal(295.0, 1.5, (240, 320)).astype(np.float32)   # kelvin
    for unit in (Unit.kelvin, None):
        assert not infrared_threshold(ground, unit=unit).fire
    assert "28.9 °C" in infrared_threshold(ground, unit=Unit.kelvin).reason     # the hottest pixel, named
    assert not infrared_threshold(np.full((50, 50), 300.0, np.float32)).fire
    burning = ground.copy()
    burning[100:110, 200:230] = rng.uniform(600.0, 1100.0, (10, 30))
    mask, threshold = infrared_mask(burning, unit=Unit.kelvin)
    assert threshold.value == pytest.approx(373.15) and threshold.celsius == 100.0 and mask.sum() == 300
    assert np.array_equal(infrared_mask(burning - 273.15, unit=Unit.celsius)[0], mask)
    for scale, offset in ((1.0, 0.0), (10.0, 0.0), (1.0, -273.15)):   # no unit: K, deci-kelvin counts, °C
        mask, threshold = infrared_mask(burning * scale + offset)
        assert threshold.fire and mask[100:110, 200:230].mean() > 0.95 and mask.sum() < 1.1 * 300
    counts = np.clip(burning * 10, 0, 65535).astype(np.uint16)     # 16-bit radiometric counts
    assert infrared_mask(counts)[0][100:110, 200:230].mean() > 0.95
    with_nan = burning.copy()
    with_nan[0, :10] = np.nan
    with_nan[1, :10] = np.inf
    for unit in (Unit.kelvin, None):
        assert infrared_mask(with_nan, unit=unit)[0].sum() == infrared_mask(burning, unit=unit)[0].sum()


def test_a_saturated_palette_frame_has_no_fire_with_the_reason():
    saturated = np.full((64, 64), 255, np.uint8)
    threshold = infrared_threshold(saturated)
    assert not threshold.fire and "uniform" in threshold.reason
    half = saturated.copy()
    half[:, :32] = 0                                                 # two flat populations: nothing stands out
    assert not infrared_threshold(half).fire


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
    assert report["channel"] == "ir" and report["fire"] and report["unit"] == "C" and "inferred" in report["unit_known"]
    assert report["threshold"] == report["threshold_c"] == 100.0 and report["reason"] is None
    crop = tmp_path / "cold.tiff"                                    # a fire-free part, in kelvin
    cv2.imwrite(str(crop), cv2.imread(str(FLAME3 / "tiff" / "00002.tiff"), cv2.IMREAD_UNCHANGED)[300:] + np.float32(273.15))
    done = subprocess.run([sys.executable, "-m", "bbcs", "aiip", "fire-mask", str(crop), "--out", str(out), "--json"],
                          capture_output=True, text=True, timeout=120)
    report = json.loads(done.stdout)
    assert report["unit"] == "K" and not report["fire"] and report["fire_area_px"] == 0
    assert "hottest is" in report["reason"] and report["threshold"] == pytest.approx(373.15)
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
    counts = tmp_path / "counts.tiff"                                # floats of no plausible unit
    cv2.imwrite(str(counts), np.full((16, 16), 7000.0, np.float32))
    done = subprocess.run([sys.executable, "-m", "bbcs", "aiip", "fire-mask", str(counts), "--out", str(tmp_path / "m.png")],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 2 and "neither a scene in °C nor in K" in done.stderr and "Traceback" not in done.stderr
    done = subprocess.run([sys.executable, "-m", "bbcs", "aiip", "fire-mask", str(counts), "--unit", "counts",
                           "--out", str(tmp_path / "m.png"), "--json"], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0 and "uniform" in json.loads(done.stdout)["reason"]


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
            mask = infrared_mask(Picture(rendered.frame, image).kelvin, unit=Unit.kelvin)[0] if camera == "ir" else visual_mask(image)
            seen[(t_s, camera)] = (mask, burning)
    for camera in ("ir", "visual"):
        mask, burning = seen[(40.0, camera)]
        assert not burning.any() and not mask.any()                  # the fire is not in view yet
    ir, burning = seen[(160.0, "ir")]
    assert burning.sum() > 10_000 and (ir & burning).sum() / burning.sum() > 0.95   # the infrared sees it all
    for t_s in (160.0, 200.0):                                       # and flame colour where it burns
        mask, burning = seen[(t_s, "visual")]
        assert iou(mask, burning) > 0.8


def test_a_farther_view_sums_the_radiance_its_pixels_see():
    celsius = np.full((64, 64), 30.0, np.float32)
    celsius[::2, ::2] = 500.0                                        # a quarter of the ground burning
    far = at_scale(celsius, 0.5)
    assert far.shape == (32, 32)
    mixed = float(from_band_radiance(0.25 * band_radiance(np.float32(500.0)) + 0.75 * band_radiance(np.float32(30.0))))
    assert np.allclose(far, mixed, atol=0.5) and mixed > 0.25 * 500 + 0.75 * 30 + 50   # far above the mean temperature
    assert abs(float(band_radiance(far).mean()) / float(band_radiance(celsius).mean()) - 1) < 1e-3


@needs_flame3
def test_fires_of_every_size_are_made_of_the_frames_own_fire():
    rng = np.random.default_rng(3)
    frames = flame3_frames(FLAME3)
    frame = frames[1]
    for pixels in (150, 1600):
        piece = with_fire_of(frame, pixels, rng, palette_of(frames))
        assert pixels // 2 <= piece.label.sum() <= 3 * pixels
        assert np.array_equal(piece.label, piece.celsius >= 100.0) and piece.palette_bgr.shape == (512, 640, 3)
        assert piece.celsius.max() <= frame.celsius.max() and piece.celsius.min() >= frame.celsius.min() - 1e-3
    ground = fire_free_background(frame, rng)
    assert ground.max() < 100.0 and np.percentile(ground, 50) == pytest.approx(np.percentile(frame.celsius, 50), abs=3.0)
    for factor in (0.5, 1.5):
        scaled = with_fire_scaled(frame, factor, rng, palette_of(frames))
        assert scaled.celsius.shape == frame.celsius.shape
        assert 0.5 * factor ** 2 <= scaled.label.mean() / frame.label.mean() <= 1.5 * factor ** 2


@needs_flame3
def test_palette_jpgs_hold_fires_of_every_size_held_out_by_frame():
    rng = np.random.default_rng(5)
    frames = flame3_frames(FLAME3)
    scores = {"below 0.5 %": [], "0.5 % and above": []}
    for frame in frames:
        palette = palette_of([other for other in frames if other is not frame])   # the camera's, from the others
        scenes = ([with_fire_of(frame, pixels, rng, palette) for pixels in (400, 2500)]
                  + [with_fire_scaled(frame, factor, rng, palette) for factor in (0.35, 0.7)])
        for scene in scenes:
            assert iou(infrared_mask(scene.celsius, unit=Unit.celsius)[0], scene.label) >= 0.98
            score = iou(infrared_mask(cv2.cvtColor(scene.palette_bgr, cv2.COLOR_BGR2GRAY))[0], scene.label)
            scores["below 0.5 %" if scene.label.mean() < 0.005 else "0.5 % and above"].append(score)
        ground = fire_free_background(frame, rng)
        for stretch in STRETCHES:
            for colours in (palette, WHITE_HOT, INFERNO):
                assert not infrared_mask(cv2.cvtColor(rendered(ground, colours, stretch, rng), cv2.COLOR_BGR2GRAY))[0].any()
    assert len(scores["below 0.5 %"]) >= 6 and len(scores["0.5 % and above"]) >= 6
    assert np.mean(scores["below 0.5 %"]) >= 0.65 and np.mean(scores["0.5 % and above"]) >= 0.85
