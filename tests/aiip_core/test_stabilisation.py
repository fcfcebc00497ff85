"""Stabilisation of the simulator's vibrating helicopter camera against the truth."""

import cv2
import numpy as np
import pytest

from aiip_core.homography import corner_error_px
from aiip_core import homography, stabilisation
from aiip_core.stabilisation import Stabiliser, StabiliserParams, overlap
from uav_agents.scenario import load_scenario
from tests.conftest import SHARED_DATA
from uav_agents.world import World


@pytest.fixture(scope="module")
def marvin_sequence():
    """(grey frames, true image-from-ground homographies) of marvin's visual camera at 5 frames/s."""
    world = World(load_scenario("gestosa_g520"))
    frames, truths = [], []
    for seq in range(24):
        for _ in range(4):                   # 20 Hz ticks, 5 frames/s
            world.step(0.05)
        rendered = world.render("marvin", "visual", seq, 0)
        frames.append(cv2.imdecode(np.frombuffer(rendered.frame.data, np.uint8), cv2.IMREAD_GRAYSCALE))
        truths.append(rendered.H_image_from_ground)
    return frames, truths


def test_stabilised_frames_agree_with_the_truth_homographies(marvin_sequence):
    frames, truths = marvin_sequence
    stabiliser = Stabiliser()
    steps = [stabiliser.step(f) for f in frames]
    assert all(s.status == "ok" for s in steps), [s.status for s in steps if s.status != "ok"]
    errors = []
    for s in steps[1:]:
        H_true_first = truths[0] @ np.linalg.inv(truths[s.index])        # current pixels -> first frame
        H_true_ref = truths[s.ref_index] @ np.linalg.inv(truths[s.index])
        errors.append(corner_error_px(s.H_first_from_cur, H_true_first, 640, 480))
        assert corner_error_px(s.H_ref_from_cur, H_true_ref, 640, 480) < 2.0
    assert np.mean(errors) < 1.5 and max(errors) < 4.0


def test_the_reference_is_renewed_when_overlap_falls():
    rng = np.random.default_rng(5)
    big = cv2.resize((rng.random((60, 200)) * 255).astype(np.uint8), (2000, 600), interpolation=cv2.INTER_CUBIC)
    big = cv2.add(big, (rng.random((600, 2000)) * 60).astype(np.uint8))
    stabiliser = Stabiliser()
    steps = [stabiliser.step(np.ascontiguousarray(big[60:540, x:x + 640])) for x in range(0, 1300, 100)]
    assert all(s.status == "ok" for s in steps)
    assert len({s.ref_index for s in steps}) > 2                 # the reference moved on
    last = steps[-1]
    assert last.H_first_from_cur[0, 2] == pytest.approx(1200, abs=1.5)   # still related to the first frame
    assert overlap(np.eye(3), 640, 480) == 1.0


def test_a_blank_frame_is_a_failure_step_and_the_next_recovers(marvin_sequence):
    frames, _ = marvin_sequence
    stabiliser = Stabiliser()
    stabiliser.step(frames[0])
    blank = stabiliser.step(np.zeros_like(frames[0]))
    assert blank.status != "ok" and blank.H_ref_from_cur is None and blank.prev_index is None
    recovered = stabiliser.step(frames[2])
    assert recovered.status == "ok"
    assert recovered.prev_index == 0                # its frame-to-frame motion is to frame 0, not the blank one


def test_a_vibrating_camera_is_found_around_its_predicted_motion(monkeypatch):
    """A camera drifting 30 px a frame with ±12 px of jitter: the last motion alone predicts it up to 72 px
    wrong, beyond the ±16 px searched around a guess; the mean of the last motions, searched as widely as
    it typically missed, finds most frames in one search of one reference, several times as many as the
    last motion alone within the fixed window (the same frames, both right to a pixel)."""
    rng = np.random.default_rng(11)
    big = cv2.resize((rng.random((90, 300)) * 255).astype(np.uint8), (3000, 900), interpolation=cv2.INTER_CUBIC)
    big = cv2.add(big, (rng.random((900, 3000)) * 60).astype(np.uint8))
    jitter = rng.uniform(-12, 12, (40, 2)).round().astype(int)
    offsets = [(30 * i + jx, 200 + jy) for i, (jx, jy) in enumerate(jitter)]
    searches, unguided = [], []
    real_estimate, real_match = stabilisation.estimate, homography.match
    monkeypatch.setattr(stabilisation, "estimate", lambda *a, **k: searches.append(1) or real_estimate(*a, **k))
    monkeypatch.setattr(homography, "match", lambda *a, **k: unguided.append(1) or real_match(*a, **k))
    one_search = {}
    for label, params in (("mean, widened", StabiliserParams()),
                          ("last motion, fixed window", StabiliserParams(motion_memory=1, miss_margin=0.0))):
        stabiliser, found = Stabiliser(params), []
        for x, y in offsets:
            searches.clear()
            unguided.clear()
            step = stabiliser.step(np.ascontiguousarray(big[y:y + 480, x:x + 640]))
            assert step.status == "ok"
            if step.H_prev_from_cur is not None:
                found.append(len(searches) == 1 and not unguided)
            assert step.H_first_from_cur[:2, 2] == pytest.approx([x - offsets[0][0], y - offsets[0][1]], abs=1.0)
        one_search[label] = np.mean(found)
    assert one_search["mean, widened"] >= max(0.5, 3 * one_search["last motion, fixed window"]), one_search


def test_the_miss_is_the_largest_displacement_over_the_inner_grid():
    shifted = np.array([[1.0, 0, 7], [0, 1, -24], [0, 0, 1]])
    assert stabilisation.miss_px(np.eye(3), shifted, 640, 480) == pytest.approx(np.hypot(7, 24))
    turned = cv2.getRotationMatrix2D((320, 240), 2.0, 1.0)
    corner = np.hypot(320 * 2 / 3, 240 * 2 / 3) * 2 * np.sin(np.radians(1.0))   # the grid's outer points turn most
    assert stabilisation.miss_px(np.eye(3), np.vstack([turned, [0, 0, 1]]), 640, 480) == pytest.approx(corner, rel=1e-6)


@pytest.mark.skipif(not (SHARED_DATA / "uav123").is_dir(), reason=f"{SHARED_DATA}/uav123 is absent (the real test data)")
def test_a_camera_vibrating_over_a_real_photograph_is_stabilised_around_its_guesses(monkeypatch):
    """MARVIN's vibration over a real drone frame (the truth exact: a rotation about the optical centre):
    every frame-to-frame motion within a fifth of a pixel, found around the stabiliser's guesses (the
    matcher's unguided hypotheses for at most one frame in ten)."""
    from aiip_core.intensity import matchable
    from evaluation.known_motions import vibrating_sequence
    photo = matchable(cv2.imread(str(SHARED_DATA / "uav123/building4/000001.jpg"), cv2.IMREAD_UNCHANGED))
    sequence = vibrating_sequence(photo, np.random.default_rng(7), frames=12)
    assert sequence is not None
    unguided = []
    real_match = homography.match
    monkeypatch.setattr(homography, "match", lambda *a, **k: unguided.append(1) or real_match(*a, **k))
    stabiliser = Stabiliser()
    stabiliser.step(sequence.frames[0])
    errors = []
    for frame, truth in zip(sequence.frames[1:], sequence.H_next_from_prev):
        step = stabiliser.step(frame)
        assert step.status == "ok"
        errors.append(corner_error_px(np.linalg.inv(step.H_prev_from_cur), truth, 640, 480))
    assert max(errors) < 0.2, errors
    assert len(unguided) <= 1


def test_a_reference_holds_no_block_on_what_moves_on_its_own():
    """A textured object a third of the frame crossing it at 16 px a frame over ground moving 3-4 px: every
    frame renewed as the reference (``min_overlap`` out of reach), each holds none of its blocks on the
    object where it was in that frame, and every motion is the ground's."""
    from evaluation.known_motions import with_moving_object
    from tests.aiip_core.test_homography import textured
    world = textured(7, (900, 1200))
    shifts = np.cumsum(np.random.default_rng(2).normal([3, 2], 1.0, (12, 2)), axis=0)
    frames = [cv2.warpAffine(world, np.float32([[1, 0, -100 - dx], [0, 1, -100 - dy]]), (640, 480)) for dx, dy in shifts]
    moved = with_moving_object(frames, textured(99, (600, 800)), np.random.default_rng(1), area=0.3, speed_px=16)
    stabiliser = Stabiliser(StabiliserParams(min_overlap=0.999))
    stabiliser.step(moved[0])
    on_object = []
    for k in range(1, len(moved)):
        step = stabiliser.step(moved[k])
        dx, dy = shifts[k] - shifts[k - 1]
        assert corner_error_px(step.H_prev_from_cur, np.array([[1, 0, dx], [0, 1, dy], [0, 0, 1.0]]), 640, 480) < 0.5
        ref_index, ref, _ = stabiliser._ref
        ys, xs = np.nonzero(moved[ref_index] != frames[ref_index])      # the object where the reference saw it
        for level, params in ((len(ref) - 1, stabiliser.params.match.features_a), (1, stabiliser.params.match.refine_features)):
            points = ref.selected(level, params) * 2 ** level
            on_it = (points[:, 0] >= xs.min()) & (points[:, 0] <= xs.max()) & (points[:, 1] >= ys.min()) & (points[:, 1] <= ys.max())
            if ref_index > 0:
                on_object.append(on_it.mean())
    assert len(on_object) == 2 * 10 and max(on_object) < 0.02    # every renewed reference, both levels
