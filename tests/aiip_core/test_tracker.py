"""Following the helicopter in the airship's video (`tracking` scenario) against the truth boxes."""

import cv2
import numpy as np
import pytest

from aiip_core import gimbal_control
from geometry.camera import GimbalLimits
from aiip_core.stabilisation import Stabiliser
from aiip_core.tracker import Tracker, TrackerParams, score
from uav_agents.scenario import load_scenario
from uav_agents.world import World


def follow(frame_hz: float, seconds: float = 30.0, steer: bool = False):
    """(fixes, truth boxes) of karma's camera following marvin from a patch of the first frame; with
    ``steer``, each found fix steers karma's pan-tilt camera (the loop closed in simulated time)."""
    world = World(load_scenario("tracking"))
    spec = world.camera_spec("karma", "visual")
    limits = GimbalLimits(tuple(spec.pan_limits_deg), tuple(spec.tilt_limits_deg), spec.max_rate_dps)
    stabiliser, tracker, previous = Stabiliser(), None, None
    out, t, next_frame, seq = [], 0.0, 0.0, 0
    while t < seconds:
        world.step(0.05)
        t += 0.05
        if t + 1e-9 < next_frame:
            continue
        next_frame += 1 / frame_hz
        rendered = world.render("karma", "visual", seq, int(t * 1e9))
        seq += 1
        gray = cv2.imdecode(np.frombuffer(rendered.frame.data, np.uint8), cv2.IMREAD_GRAYSCALE)
        step = stabiliser.step(gray)
        box = rendered.boxes_px.get("marvin")
        if tracker is None:                                      # the user's template: a patch around it
            x, y, w, h = box
            cx, cy, half = int(round(x + w / 2)), int(round(y + h / 2)), int(round(w / 2))
            tracker = Tracker(gray[cy - half:cy + half + 1, cx - half:cx + half + 1].copy())
        else:
            H = np.linalg.inv(step.H_prev_from_cur) if step.H_prev_from_cur is not None else None
            out.append((tracker.step(previous, gray, H, int(t * 1e9), step.outliers_px), box))
            if steer and out[-1][0].state in ("found", "coasting"):
                command = gimbal_control.steer(world.intrinsics[("karma", "visual")], gray.shape[::-1],
                                               (rendered.frame.pan_deg, rendered.frame.tilt_deg),
                                               out[-1][0].centre, limits, 1 / frame_hz)
                world.vehicles["karma"].point_gimbal("visual", *command)
        previous = gray
    return out


def test_the_helicopter_is_followed_at_five_frames_a_second():
    recall, precision, error = score(follow(5.0))
    assert recall >= 0.95 and precision >= 0.95 and error <= 2.0


@pytest.mark.parametrize("frame_hz", [2.0, 1.0])
def test_identity_is_kept_at_low_frame_rates(frame_hz):
    recall, precision, error = score(follow(frame_hz))
    assert recall >= 0.9 and precision >= 0.95 and error <= 2.0


def test_a_template_that_is_not_there_is_never_found():
    pairs = follow(5.0, seconds=6.0)
    world = World(load_scenario("tracking"))
    rendered = world.render("karma", "visual", 0, 0)
    gray = cv2.imdecode(np.frombuffer(rendered.frame.data, np.uint8), cv2.IMREAD_GRAYSCALE)
    stranger = Tracker(np.tile(np.array([[0, 255], [255, 0]], np.uint8), (10, 10)))   # a checkerboard
    assert stranger.step(None, gray, None, 0).state == "lost"
    assert len(pairs) >= 25


def test_a_template_too_small_is_refused():
    with pytest.raises(ValueError, match="at least 8"):
        Tracker(np.zeros((4, 4), np.uint8))


def test_gimbal_control_keeps_the_helicopter_in_view():
    pairs = follow(5.0, seconds=60.0, steer=True)
    boxes = [box for _, box in pairs]
    assert all(box is not None for box in boxes)                  # in view in every frame of the minute
    offsets = np.array([np.hypot(x + w / 2 - 320, y + h / 2 - 240) for x, y, w, h in boxes])
    assert offsets[0] > 250                                        # it starts near a corner of the nadir view
    assert np.median(offsets) < 40.0                               # and is brought to the centre and kept there
    recall, precision, error = score(pairs)
    assert recall >= 0.9 and precision >= 0.95 and error <= 2.0


def growing_disc(frames: int = 14, first_radius: float = 9.0, growth: float = 1.04):
    """Grey frames (480, 640) of a dark disc at (320, 240) on textured ground, growing by ``growth`` a frame."""
    rng = np.random.default_rng(3)
    ground = cv2.GaussianBlur(rng.integers(60, 200, (480, 640)).astype(np.uint8), (5, 5), 0)
    out = []
    for k in range(frames):
        frame = ground.copy()
        cv2.circle(frame, (320 * 16, 240 * 16), int(round(first_radius * growth ** k * 16)), 30, -1, cv2.LINE_AA, 4)
        out.append(cv2.add(frame, rng.normal(0, 4, frame.shape).astype(np.int8), dtype=cv2.CV_8U))
    return out


def test_the_template_follows_the_object_as_it_grows():
    frames = growing_disc()
    template = frames[0][240 - 9:240 + 10, 320 - 9:320 + 10].copy()
    errors = {}
    for name, params in (("fixed", TrackerParams(scale_gain=np.inf)), ("adapting", TrackerParams())):
        tracker, errors[name] = Tracker(template, params), []
        for k, frame in enumerate(frames):
            fix = tracker.step(frames[k - 1] if k else None, frame, np.eye(3) if k else None, k * 200_000_000)
            errors[name].append(np.inf if fix.state != "found" else np.hypot(fix.centre[0] - 320, fix.centre[1] - 240))
        if name == "adapting":
            grown = 1.04 ** (len(frames) - 1)                        # 1.66 times the template's size
            assert abs(tracker.scale - grown) / grown < 0.1
    assert np.median(errors["adapting"]) < 1.0 and max(errors["adapting"]) < 4.0
    assert errors["fixed"][-1] > 5.0                                # the fixed-size template has drifted off


def test_an_object_is_followed_to_the_edge_of_the_frame_and_not_found_once_it_has_left():
    rng = np.random.default_rng(5)
    ground = cv2.GaussianBlur(rng.integers(60, 200, (480, 640)).astype(np.uint8), (5, 5), 0)
    frames, xs = [], [560 + 8 * k for k in range(16)]                # 8 px a frame, out past x = 650
    for x in xs:
        frame = ground.copy()
        cv2.circle(frame, (x, 240), 9, 30, -1, cv2.LINE_AA)
        frames.append(cv2.add(frame, rng.normal(0, 4, frame.shape).astype(np.int8), dtype=cv2.CV_8U))
    tracker = Tracker(frames[0][231:250, xs[0] - 9:xs[0] + 10].copy())
    states = [tracker.step(frames[k - 1] if k else None, f, np.eye(3) if k else None, k * 200_000_000)
              for k, f in enumerate(frames)]
    inside = [k for k, x in enumerate(xs) if x + 9 < 640]
    gone = [k for k, x in enumerate(xs) if x - 9 > 640]
    assert all(states[k].state == "found" and abs(states[k].centre[0] - xs[k]) < 2 for k in inside)
    assert gone and all(states[k].state != "found" for k in gone)
