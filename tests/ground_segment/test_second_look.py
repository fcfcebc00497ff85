"""Who takes the second look: the camera that can turn to the place and would place it best."""

import numpy as np
import pytest

from geometry.camera import CameraModel, GimbalLimits
from ground_segment.core.second_look import CameraState, aim_deg, best_camera, can_turn_to, in_view, metres_per_pixel

K = np.array([[500.0, 0, 320], [0, 500.0, 240], [0, 0, 1]])


def camera(uav, position, yaw=0.0, channel="visual", pan_tilt=True, pan_limits=(-170.0, 170.0), view=None):
    gimbal = GimbalLimits(pan_limits, (-90.0, 0.0)) if pan_tilt else None
    return CameraState(CameraModel(K, 640, 480, gimbal=gimbal, uav=uav, camera=channel, channel=channel),
                       np.asarray(position, float), yaw, view)


def test_aim_is_pan_from_the_heading_and_tilt_below_the_horizon():
    assert aim_deg(camera("a", (0, 0, 100)), (100, 0, 0)) == pytest.approx((90.0, -45.0))
    assert aim_deg(camera("a", (0, 0, 100), yaw=180), (100, 0, 0)) == pytest.approx((-90.0, -45.0))
    assert aim_deg(camera("a", (0, 0, 50), yaw=350), (0, 100, 0))[0] == pytest.approx(10.0)


def test_a_camera_turns_only_within_its_unit_s_limits():
    assert can_turn_to(camera("a", (0, 0, 100)), (100, 0, 0))
    assert not can_turn_to(camera("a", (0, 0, 100), pan_tilt=False), (100, 0, 0))
    assert not can_turn_to(camera("a", (0, 0, 100), pan_limits=(-45, 45)), (100, 0, 0))
    assert not can_turn_to(camera("a", (0, 0, 10)), (100, 0, 50))          # above the camera: tilt up


def test_the_nearer_steeper_view_places_best():
    target = (50.0, 50.0, 0.0)
    near_steep = camera("marvin", (50, 20, 45))
    far_high = camera("karma", (50, -110, 160))
    low_side = camera("heron", (140, 50, 40))
    assert metres_per_pixel(near_steep, target) < metres_per_pixel(low_side, target) < metres_per_pixel(far_high, target)
    sin_e = 45 / np.hypot(30, 45)
    assert metres_per_pixel(near_steep, target) == pytest.approx(np.hypot(30, 45) / (500 * np.sqrt(sin_e)))
    assert best_camera([far_high, low_side, near_steep], target).uav == "marvin"
    assert best_camera([far_high, low_side, near_steep], target, uavs_excluded=frozenset({"marvin"})).uav == "heron"
    assert best_camera([far_high, low_side], target, channel="ir") is None


def test_in_view_needs_the_place_inside_the_frame_on_the_ground_side():
    H = np.array([[0.25, 0, 0], [0, -0.25, 120], [0, 0, 1]])                  # 160 m x 120 m, north up
    assert in_view(H, (640, 480), (80.0, 60.0))
    assert not in_view(H, (640, 480), (2.0, 60.0))                              # within the 5 % margin
    assert not in_view(H, (640, 480), (200.0, 60.0))
    oblique = np.array([[0.1, 0, 0], [0, 0.1, 0], [0, 0.01, 1]]) @ np.array([[1, 0, 0], [0, 1, -150], [0, 0, 1]])
    ground = oblique @ np.array([320, 400, 1.0])
    assert in_view(oblique, (640, 480), ground[:2] / ground[2])
    sky = oblique @ np.array([320, 20, 1.0])                                     # beyond the horizon: a mirror image
    assert not in_view(oblique, (640, 480), sky[:2] / sky[2])
