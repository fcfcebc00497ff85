"""Camera orientation control: the angles toward a pixel, and the planned path that keeps it in view."""

import numpy as np
import pytest

from aiip_core.gimbal_control import angles_towards, project, ray_in_base, steer
from geometry.camera import GimbalLimits
from geometry.camera import intrinsics, r_body_from_camera
from uav_agents.vehicles import Gimbal

K = intrinsics(640, 480, 60)
LIMITS = GimbalLimits((-170.0, 170.0), (-90.0, -20.0), 20.0)


def test_the_angles_towards_a_pixel_put_it_on_the_optical_axis():
    for pan, tilt, pixel in ((0.0, -90.0, (500.0, 100.0)), (30.0, -45.0, (100.0, 400.0)), (-120.0, -20.0, (320.0, 10.0))):
        ray = r_body_from_camera(pan, tilt) @ np.linalg.solve(K, np.array([*pixel, 1.0]))
        new_pan, new_tilt = angles_towards(K, pan, tilt, pixel)
        axis = r_body_from_camera(new_pan, new_tilt) @ np.array([0.0, 0.0, 1.0])
        assert np.allclose(axis, ray / np.linalg.norm(ray), atol=1e-9)


def test_projection_puts_the_ray_back_on_its_pixel():
    ray = ray_in_base(K, 40.0, -20.0, (123.0, 321.0))
    xy = project(K, ray, np.array([40.0, 40.0 + 180.0]), np.array([-20.0]))
    assert np.allclose(xy[0, 0], (123.0, 321.0), atol=1e-9)
    assert np.isnan(xy[1, 0]).all()                                  # turned away: behind the camera


def steered(pan: float, tilt: float, pixel, frames: int = 80, dt_s: float = 0.2, limits: GimbalLimits = LIMITS):
    """Pixels (frames, 2) of a fixed object while the gimbal (moving at its rate) follows the commands."""
    ray = ray_in_base(K, pan, tilt, pixel)
    gimbal = Gimbal(pan, tilt, limits.pan_deg, limits.tilt_deg, limits.max_rate_dps)
    seen, commands = [], []
    for _ in range(frames):
        xy = project(K, ray, np.array([gimbal.pan_deg]), np.array([gimbal.tilt_deg]))[0, 0]
        seen.append(xy)
        commands.append(steer(K, (640, 480), (gimbal.pan_deg, gimbal.tilt_deg), tuple(xy), limits, dt_s))
        gimbal.command(*commands[-1])
        for _ in range(4):
            gimbal.step(dt_s / 4)
    return np.array(seen), np.array(commands)


@pytest.mark.parametrize("pixel", [(260.0, 430.0), (560.0, 400.0), (600.0, 240.0), (40.0, 40.0)])
def test_from_nadir_the_object_is_centred_without_leaving_the_frame(pixel):
    # behind (below the centre) or beside the camera at nadir, tilting alone cannot centre it: the pan must
    # turn up to 180 degrees first, which turns the view about its centre
    seen, commands = steered(0.0, -90.0, pixel)
    assert np.isfinite(seen).all()
    assert (seen[:, 0] >= 0).all() and (seen[:, 0] < 640).all() and (seen[:, 1] >= 0).all() and (seen[:, 1] < 480).all()
    offsets = np.hypot(seen[:, 0] - 320, seen[:, 1] - 240)
    assert offsets[-1] < 2.0
    assert (commands[:, 0] >= -170).all() and (commands[:, 0] <= 170).all()
    assert (commands[:, 1] >= -90).all() and (commands[:, 1] <= -20).all()


def test_against_a_pan_limit_the_object_comes_as_near_the_centre_as_the_limit_allows():
    seen, commands = steered(0.0, -90.0, (320.0, 430.0))             # straight behind: pan 180 is past 170
    assert commands[-1][0] == 170.0
    assert 10.0 < np.hypot(*(seen[-1] - (320, 240))) < 40.0


def test_a_straight_tilt_is_taken_when_the_object_is_ahead():
    seen, commands = steered(0.0, -90.0, (320.0, 60.0), frames=20)
    assert np.hypot(*(seen[-1] - (320, 240))) < 5.0
    assert np.abs(commands[:, 0]).max() < 3.0                        # no pan swing: tilting is enough


def test_commands_ask_no_more_than_the_rate_allows_by_the_next_frame():
    pan, tilt = 10.0, -50.0
    for pixel in ((600.0, 50.0), (20.0, 470.0), (320.0, 250.0)):
        command = steer(K, (640, 480), (pan, tilt), pixel, LIMITS, dt_s=0.2)
        assert max(abs(command[0] - pan), abs(command[1] - tilt)) <= 20.0 * 0.2 + 2.0   # one grid cell of slack


def test_near_the_centre_at_nadir_the_gimbal_holds_instead_of_swinging():
    # 5 px right of the centre at nadir: centring it exactly would need a 90 degree pan
    assert steer(K, (640, 480), (0.0, -90.0), (325.0, 240.0), LIMITS, dt_s=0.2) == (0.0, -90.0)


def test_a_pan_without_limits_goes_the_short_way_round():
    limits = GimbalLimits((-180.0, 180.0), (-90.0, 0.0), 30.0)
    assert angles_towards(K, 170.0, -45.0, (630.0, 240.0))[0] < -140.0   # to the right, across +-180
    command = steer(K, (640, 480), (170.0, -45.0), (630.0, 240.0), limits, dt_s=0.2)
    assert command[0] > 170.0 or command[0] < -170.0
