"""TMS's mosaic: frames land where their geo-references put them, the finest view wins, nothing comes
from beyond the horizon; the alignment measure against the true terrain texture."""

import cv2
import numpy as np
import pytest

from evaluation.fire_chain import true_georef
from ground_segment.core.mosaic import Mosaic, local_shifts_m
from uav_agents.scenario import load_scenario
from uav_agents.world import World


def true_texture(world: World, mosaic: Mosaic) -> np.ndarray:
    """The terrain texture resampled on the mosaic's grid."""
    H = mosaic.G_grid_from_ground @ world.terrain.G_ground_from_texture
    return cv2.warpPerspective(world.terrain.image_bgr, H, (mosaic.width, mosaic.height), flags=cv2.INTER_AREA)


@pytest.fixture(scope="module")
def plot_mosaic():
    """6 s of gestosa_g520's three visual cameras at their rates (before ignition), true geo-references."""
    world = World(load_scenario("gestosa_g520"))
    mosaic = Mosaic((-20, -20, 120, 120), 0.25)
    cameras = [("karma", "visual"), ("marvin", "visual"), ("heron", "visual")]
    for stamp, frames in world.frames_at_rates(cameras, 6.0, epoch_ns=10**12):
        for uav, camera, rendered in frames:
            image = cv2.imdecode(np.frombuffer(rendered.frame.data, np.uint8), cv2.IMREAD_COLOR)
            mosaic.add(image, np.asarray(true_georef(rendered, uav, camera, stamp, world.ground).H_ground_from_image))
    return world, mosaic


def test_frames_through_true_geo_references_register_with_the_terrain_within_a_decimetre(plot_mosaic):
    world, mosaic = plot_mosaic
    assert mosaic.frames >= 60 and mosaic.seen.mean() > 0.99
    shifts = np.linalg.norm(local_shifts_m(mosaic.image, true_texture(world, mosaic), mosaic.seen, 0.25), axis=1)
    assert len(shifts) >= 50
    assert np.median(shifts) < 0.1 and np.percentile(shifts, 95) < 0.25


def test_the_alignment_measure_finds_a_known_shift(plot_mosaic):
    world, mosaic = plot_mosaic
    moved = np.roll(mosaic.image, 8, axis=1)                        # 8 cells east: 2 m
    shifts = local_shifts_m(moved, true_texture(world, mosaic), mosaic.seen, 0.25)
    assert np.median(shifts, axis=0) == pytest.approx([2.0, 0.0], abs=0.1)


def nadir(east_min: float, north_max: float, m_per_px: float) -> np.ndarray:
    return np.array([[m_per_px, 0, east_min], [0, -m_per_px, north_max], [0, 0, 1]])


def test_the_surest_view_wins_and_the_latest_of_equals():
    mosaic = Mosaic((0, 0, 40, 40), 0.25)
    grey = np.full((100, 100, 3), 100, np.uint8)
    covered = 159 * 159                  # pixel centres from 0 to 39.6 m: cells centred up to 39.8 m east
    assert mosaic.add(grey, nadir(0, 40, 0.4)) == covered
    red = np.zeros((100, 100, 3), np.uint8)
    red[..., 2] = 255
    mosaic.add(red, nadir(10, 30, 0.1))                                  # 10 m square, finer
    assert (mosaic.image[40:80, 40:80] == (0, 0, 255)).all() and (mosaic.image[:30, :30] == 100).all()
    assert mosaic.add(grey, nadir(0, 40, 0.4)) == covered - 40 * 40      # coarser: the fine square stays
    assert (mosaic.image[40:80, 40:80] == (0, 0, 255)).all()
    blue = np.zeros((100, 100, 3), np.uint8)
    blue[..., 0] = 255
    mosaic.add(blue, nadir(10, 30, 0.11))                                # about as fine, newer: it replaces
    assert (mosaic.image[42:82, 42:82] == (255, 0, 0)).all()
    assert mosaic.error_m[60, 60] == pytest.approx(0.11, rel=1e-5)
    green = np.zeros((100, 100, 3), np.uint8)
    green[..., 1] = 255
    mosaic.add(green, nadir(10, 30, 0.05), placement_sigma_m=2.0)        # finer, but placed less surely
    assert (mosaic.image[42:82, 42:82] == (255, 0, 0)).all()
    assert mosaic.add(green, nadir(10, 30, 0.05), placement_sigma_m=0.05) == 20 * 20    # surely placed: it wins
    assert (mosaic.image[40:60, 40:60] == (0, 255, 0)).all()
    assert mosaic.error_m[50, 50] == pytest.approx(np.hypot(0.05, 0.05), rel=1e-5)


def test_nothing_comes_from_beyond_the_horizon():
    from geometry.camera import CameraPose, homography_image_from_ground
    mosaic = Mosaic((-100, -50, 100, 400), 0.5)
    K = np.array([[300.0, 0, 160], [0, 300.0, 120], [0, 0, 1]])
    pose = CameraPose.from_vehicle(np.array([0.0, 0.0, 20.0]), 0, 0, 0, 0.0, -10.0)   # the top rows see the sky
    H_image_from_ground = homography_image_from_ground(K, pose)
    H = np.linalg.inv(H_image_from_ground)
    assert mosaic.add(np.full((240, 320, 3), 200, np.uint8), H / abs(H[2, 2])) > 1000
    rows, cols = np.nonzero(mosaic.seen)
    ground = mosaic.cell_centres_m(cols.astype(float), rows.astype(float))
    image = np.column_stack([ground, np.ones(len(ground))]) @ H_image_from_ground.T
    depth = (np.column_stack([ground, np.zeros(len(ground))]) - pose.centre_enu_m) @ pose.R_world_from_cam[:, 2]
    assert (depth > 0).all()                                             # every cell in front of the camera ...
    x, y = image[:, 0] / image[:, 2], image[:, 1] / image[:, 2]
    assert (x > -1).all() and (x < 320).all() and (y > -1).all() and (y < 240).all()    # ... and in its frame
    assert ground[:, 1].min() > 0                                        # nothing behind it
