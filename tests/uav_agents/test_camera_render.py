"""Projection and rendering agree: a ground point lands where the renderer drew it."""

import cv2
import numpy as np
import pytest

from geometry.camera import (CameraPose, ground_visible_mask, homography_image_from_ground, intrinsics,
                               project)
from uav_agents.render import Body, draw_bodies, encode_ir_png, render_ground
from uav_agents.terrain import Terrain, procedural

K = intrinsics(640, 480, 60.0)


def dot_terrain(dot_enu, res=0.05):
    """A black 100 m × 100 m texture with one bright Gaussian spot at dot_enu."""
    terrain = Terrain(np.zeros((2000, 2000, 3), np.uint8), -50.0, -50.0, res)
    u, v = terrain.ground_to_texture(np.array([dot_enu[:2]]))[0]
    yy, xx = np.mgrid[0:2000, 0:2000]
    spot = np.exp(-((xx - u) ** 2 + (yy - v) ** 2) / (2 * 6.0 ** 2))
    terrain.image_bgr[...] = (255 * spot)[..., None].astype(np.uint8)
    return terrain


def centroid(image):
    grey = image[..., 0].astype(np.float64)
    grey[grey < 20] = 0
    ys, xs = np.mgrid[0:grey.shape[0], 0:grey.shape[1]]
    return np.array([(xs * grey).sum(), (ys * grey).sum()]) / grey.sum()


@pytest.mark.parametrize("pose_args", [
    dict(position_enu_m=(0, 0, 60), roll_deg=0, pitch_deg=0, yaw_deg=0, tilt_deg=-90),
    dict(position_enu_m=(-10, -20, 45), roll_deg=3, pitch_deg=-2, yaw_deg=35, pan_deg=10, tilt_deg=-60),
    dict(position_enu_m=(15, -80, 90), roll_deg=-1, pitch_deg=4, yaw_deg=350, pan_deg=-5, tilt_deg=-45),
])
def test_a_ground_point_lands_where_the_renderer_put_it(pose_args):
    dot = np.array([4.0, 7.0, 0.0])
    terrain = dot_terrain(dot)
    pose = CameraPose.from_vehicle(**pose_args)
    image = render_ground(K, pose, terrain, (640, 480), border_value=(0, 0, 0), border_mode=cv2.BORDER_CONSTANT)
    expected, depth = project(K, pose, dot[None])
    assert depth[0] > 0 and 20 < expected[0, 0] < 620 and 20 < expected[0, 1] < 460
    assert np.linalg.norm(centroid(image) - expected[0]) < 1.0


def test_ground_homography_equals_the_full_projection_on_the_plane():
    pose = CameraPose.from_vehicle((5, -3, 80), 2, -3, 120, pan_deg=20, tilt_deg=-70)
    ground = np.random.default_rng(0).uniform(-60, 60, (50, 2))
    H = homography_image_from_ground(K, pose)
    mapped = np.column_stack([ground, np.ones(50)]) @ H.T
    mapped = mapped[:, :2] / mapped[:, 2:]
    pixels, _ = project(K, pose, np.column_stack([ground, np.zeros(50)]))
    np.testing.assert_allclose(mapped, pixels, atol=1e-6)


def test_nadir_camera_sees_north_up_when_heading_north():
    pose = CameraPose.from_vehicle((0, 0, 100), 0, 0, 0, tilt_deg=-90)
    (x_north, y_north), (x_east, y_east) = project(K, pose, np.array([[0, 10, 0], [10, 0, 0.0]]))[0]
    assert y_north < K[1, 2] and abs(x_north - K[0, 2]) < 1e-6     # north is up in the image
    assert x_east > K[0, 2] and abs(y_east - K[1, 2]) < 1e-6       # east is right


def test_horizon_is_sky_not_folded_ground():
    pose = CameraPose.from_vehicle((0, 0, 100), 0, 0, 0, tilt_deg=-5)   # looking almost level
    visible = ground_visible_mask(K, pose, 640, 480)
    assert not visible[0].any() and visible[-1].all()
    terrain = procedural((-200, -200, 200, 200), 0.5, np.random.default_rng(1))
    image = render_ground(K, pose, terrain, (640, 480))
    assert (image[0] == (235, 206, 170)).all()


def test_bodies_are_drawn_with_their_boxes():
    pose = CameraPose.from_vehicle((0, 0, 100), 0, 0, 0, tilt_deg=-90)
    view = np.zeros((480, 640, 3), np.uint8)
    boxes = draw_bodies(view, K, pose, [Body("heli", np.array([0.0, 0.0, 50.0]), 2.0, (255, 255, 255)),
                                        Body("behind", np.array([0.0, 0.0, 150.0]), 2.0)])
    assert set(boxes) == {"heli"}
    x, y, w, h = boxes["heli"]
    assert abs(x + w / 2 - K[0, 2]) < 1e-6 and abs(w - 2 * K[0, 0] * 2.0 / 50.0) < 1e-6
    assert view[int(K[1, 2]), int(K[0, 2])].tolist() == [255, 255, 255]


def test_infrared_png_keeps_temperatures_to_a_tenth_of_a_kelvin():
    temps = np.random.default_rng(2).uniform(280, 1100, (48, 64)).astype(np.float32)
    counts = cv2.imdecode(np.frombuffer(encode_ir_png(temps), np.uint8), cv2.IMREAD_UNCHANGED)
    assert counts.dtype == np.uint16
    np.testing.assert_allclose(counts * 0.1, temps, atol=0.05 + 1e-4)
