"""The flame classifier: trained on real fire photos, judged on the one left out, against the colour rules;
its model file refused when it is not one."""

import json
import subprocess
import sys

import cv2
import numpy as np
import pytest

from aiip_core.fire_segmentation import visual_mask
from aiip_core import flame_classifier
from aiip_core.flame_classifier import FEATURES, FlameModel, feature_planes, features, working_size
from aiip_services.flame_training import chen_mask, iou, read_fire_free, read_samples, train
from tests.conftest import SHARED_DATA

YANG = SHARED_DATA / "fire_rgb_yang2021"
needs_yang = pytest.mark.skipif(not YANG.exists(), reason=f"real test data not present at {YANG}")


@pytest.fixture(scope="module")
def samples():
    return read_samples(YANG)


@needs_yang
@pytest.mark.parametrize("left_out", ["fire2", "fire8"])       # a distant ridge fire; flames under a bright sky
def test_a_model_trained_on_the_other_photos_beats_the_colour_rules_on_the_one_left_out(samples, left_out):
    held = next(s for s in samples if s.name == left_out)
    model = train([s for s in samples if s.name != left_out])
    ours, chen, rule = (iou(mask, held.fire) for mask in (model.mask(held.bgr), chen_mask(held.bgr), visual_mask(held.bgr)))
    assert ours >= 0.35 and ours >= chen + 0.2 and ours >= rule + 0.05, (ours, chen, rule)


@needs_yang
@pytest.mark.skipif(not (SHARED_DATA / "uav123").exists(), reason="the UAV123 clips are not present")
def test_a_model_of_the_fire_photos_sees_almost_no_fire_in_real_photos_without_any(samples):
    model = train(samples)
    scenes = [cv2.imread(str(path)) for path in sorted((SHARED_DATA / "uav123" / "building4").glob("*.jpg"))[::12]]
    scenes += [cv2.resize(cv2.imread(str(path)), (1000, 562), interpolation=cv2.INTER_AREA)
               for path in sorted((SHARED_DATA / "dji_brighton" / "images").glob("*.JPG"))[:2]]
    for image in scenes:                         # an oblique town with a red-roofed sunset glow; a beach park
        assert model.mask(image).mean() < 0.005


@needs_yang
def test_the_model_file_keeps_the_model_exactly(samples, tmp_path):
    model = train(samples[:2], trees=5, depth=3)
    path = tmp_path / "flames.npz"
    model.save(path)
    again = FlameModel.load(path)
    image = samples[3].bgr
    np.testing.assert_array_equal(again.probability(image), model.probability(image))
    assert features(image[:40, :50]).shape == (40 * 50, len(FEATURES))


def test_files_that_are_not_a_flame_model_are_refused_by_name(tmp_path):
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"PK\x03\x04 not a zip")
    with pytest.raises(ValueError, match="junk.npz is not a flame model"):
        FlameModel.load(junk)
    looping = tmp_path / "loop.npz"                           # a node pointing back up its tree
    np.savez(looping, feature=np.array([0, -1]), threshold=np.zeros(2), left=np.array([0, 0]), right=np.array([1, 0]),
             value=np.zeros(2), roots=np.array([0]), baseline=np.float64(0), cut=np.float64(0.5), features=np.array(FEATURES))
    with pytest.raises(ValueError, match="back up its tree"):
        FlameModel.load(looping)
    other = tmp_path / "other.npz"
    np.savez(other, feature=np.array([-1]), threshold=np.zeros(1), left=np.zeros(1, int), right=np.zeros(1, int),
             value=np.zeros(1), roots=np.array([0]), baseline=np.float64(0), cut=np.float64(0.5), features=np.array(["R"]))
    with pytest.raises(ValueError, match="other features"):
        FlameModel.load(other)


def test_all_white_and_all_black_frames_have_no_flames():
    model = FlameModel(np.array([5, -1, -1]), np.array([200.0, 0, 0]), np.array([1, 0, 0]), np.array([2, 0, 0]),
                       np.array([0.0, -5.0, 5.0]), np.array([0]), 0.0)     # fire where V > 200
    for level in (0, 255):
        image = np.full((48, 64, 3), level, np.uint8)
        assert not visual_mask(image).any()
    assert model.mask(np.full((48, 64, 3), 255, np.uint8)).all()          # the model says what it learnt
    with pytest.raises(ValueError, match="BGR uint8"):
        model.probability(np.zeros((8, 8), np.uint8))


@needs_yang
def test_train_flames_writes_a_model_that_fire_mask_uses(tmp_path):
    model = tmp_path / "flames.npz"
    done = subprocess.run([sys.executable, "-m", "bbcs", "aiip", "train-flames", "--data", str(YANG), "--out", str(model)],
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    assert "flame model of 8 images" in done.stdout
    out = tmp_path / "mask.png"
    done = subprocess.run([sys.executable, "-m", "bbcs", "aiip", "fire-mask", str(YANG / "images" / "fire4.jpg"),
                           "--flame-model", str(model), "--out", str(out), "--json"], capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stderr
    report = json.loads(done.stdout)
    truth = cv2.imread(str(YANG / "masks" / "fire4_mask.png"), cv2.IMREAD_GRAYSCALE) > 127
    assert report["method"] == "flame model" and iou(cv2.imread(str(out), cv2.IMREAD_GRAYSCALE) > 0, truth) > 0.6
    bad = tmp_path / "bad.npz"
    bad.write_text("no")
    done = subprocess.run([sys.executable, "-m", "bbcs", "aiip", "fire-mask", str(YANG / "images" / "fire4.jpg"),
                           "--flame-model", str(bad), "--out", str(out)], capture_output=True, text=True, timeout=120)
    assert done.returncode == 2 and "is not a flame model" in done.stderr and "Traceback" not in done.stderr
    empty = tmp_path / "nothing"
    empty.mkdir()
    done = subprocess.run([sys.executable, "-m", "bbcs", "aiip", "train-flames", "--data", str(YANG), "--out", str(model),
                           "--fire-free", str(empty)], capture_output=True, text=True, timeout=600)
    assert done.returncode == 2 and f"no images in {empty}" in done.stderr and "Traceback" not in done.stderr


@needs_yang
def test_coarse_to_fine_calls_the_pixels_what_evaluating_every_one_calls_them(samples):
    model = train(samples[1:])
    compiled = model._complete
    for sample in samples[:1] + samples[4:5]:                     # a hillside front; the night scene
        size = working_size(sample.bgr.shape)
        planes = feature_planes(cv2.resize(sample.bgr, size, interpolation=cv2.INTER_AREA)).reshape(len(FEATURES), -1)
        every = np.empty(planes.shape[1])
        flame_classifier._ensemble(planes, np.arange(planes.shape[1]), every, *compiled, model.baseline)
        fast = flame_classifier._coarse_to_fine(planes, size[1], size[0], *compiled, model.baseline)
        assert (every > 0).sum() > 1000                                  # fire in view
        assert ((fast > 0) != (every > 0)).sum() <= 0.005 * (every > 0).sum()
    for shape in ((1, 9, 3), (9, 1, 3), (2, 2, 3)):                     # no pixel left out of tiny images
        assert np.isfinite(model.probability(np.full(shape, 200, np.uint8))).all()


def _with_an_orange_roof(bgr: np.ndarray, x: int, y: int) -> np.ndarray:
    """A copy of ``bgr`` with a fire-coloured object (an orange roof with a red vehicle on it) at (x, y)."""
    out = bgr.copy()
    out[y:y + 80, x:x + 140] = (30, 120, 235)
    cv2.rectangle(out, (x + 10, y + 10), (x + 60, y + 40), (40, 40, 200), -1)
    return out


@needs_yang
@pytest.mark.skipif(not (SHARED_DATA / "uav_pairs").exists(), reason="the uav_pairs frames are not present")
def test_photos_without_fire_teach_the_trees_what_is_not_flame(samples, tmp_path):
    frames = {name: cv2.imread(str(SHARED_DATA / "uav_pairs" / f"{name}.jpg")) for name in ("A1", "B1", "C2")}
    for k, name in enumerate(("A1", "B1")):
        cv2.imwrite(str(tmp_path / f"{name}.png"), _with_an_orange_roof(frames[name], 100 + 50 * k, 100))
    fire_free = read_fire_free(tmp_path)
    assert [s.name for s in fire_free] == ["A1", "B1"] and not any(s.fire.any() for s in fire_free)
    unseen = _with_an_orange_roof(frames["C2"], 300, 250)              # another frame, the roof elsewhere
    plain, taught = train(samples), train(samples + fire_free)
    assert plain.mask(unseen)[250:330, 300:440].mean() > 0.5           # fire-coloured: fire to the plain model
    assert taught.mask(unseen)[250:330, 300:440].mean() < 0.1 and taught.mask(unseen).mean() < 0.005


def test_a_folder_of_fire_free_photos_is_refused_when_it_holds_none_or_an_unreadable_one(tmp_path):
    with pytest.raises(ValueError, match="no images"):
        read_fire_free(tmp_path)
    cv2.imwrite(str(tmp_path / "large.png"), np.zeros((300, 400, 3), np.uint8))
    with pytest.raises(ValueError, match="over the 0.1 MP limit"):            # its header read, not decoded
        read_fire_free(tmp_path, max_pixels=100_000)
    (tmp_path / "broken.jpg").write_bytes(b"not a photo")
    with pytest.raises(ValueError, match="broken.jpg"):
        read_fire_free(tmp_path)
