"""Geo-location on the terrain: exactness, honest covariance, refinement by tracking and ground control."""

import cv2
import numpy as np
import pytest

from aiip_core import landmarks as markers
from aiip_core.geofilter import GeoFilter, GeoFilterParams, telemetry_only
from aiip_core.georef import (GeorefFailure, PoseSample, choose_control, control_from_pose,
                                       homography_from_control, interpolate, locate, locate_on_ground)
from geometry.camera import CameraModel
from aiip_core.stabilisation import Stabiliser
from geometry.camera import CameraPose, intrinsics
from geometry.ground import BEYOND, HIT, NO_DATA, SKY, Elevation, Plane
from uav_agents.scenario import load_scenario
from uav_agents.world import World

COV = np.diag([2.0, 2.0, 4.0, 0.09, 0.09, 1.0])         # m², deg²


def grid(width=640, height=480, n=7):
    xs, ys = np.meshgrid(np.linspace(10, width - 10, n), np.linspace(height / 2, height - 10, n))
    return np.column_stack([xs.ravel(), ys.ravel()])


def test_ground_points_are_exact_against_the_simulator_truth_without_noise():
    world = World(load_scenario("gestosa_g520"))
    for _ in range(20):
        world.step(0.05)
    for uav in ("karma", "heron"):                   # marvin's camera vibrates: not noise-free
        rendered = world.render(uav, "visual", 0, 0)
        s = world.vehicles[uav].state
        camera = CameraModel(world.intrinsics[(uav, "visual")], 640, 480, rendered.frame.pan_deg, rendered.frame.tilt_deg)
        x = control_from_pose(np.array([*s.position_enu_m, s.roll_deg, s.pitch_deg, s.yaw_deg]), camera, world.ground)
        ours = cv2.perspectiveTransform(grid().reshape(-1, 1, 2), homography_from_control(x, camera.control_px))
        truth = cv2.perspectiveTransform(grid().reshape(-1, 1, 2), np.linalg.inv(rendered.H_image_from_ground))
        assert np.abs(ours - truth).max() < 1e-6 * max(1.0, np.abs(truth).max())


def test_the_stated_covariance_is_consistent_with_the_actual_errors():
    camera = CameraModel(intrinsics(640, 480, 60), 640, 480, 0.0, -55.0)
    true_pose = np.array([0.0, -40.0, 60.0, 1.0, -2.0, 20.0])
    pixels = grid(n=5)
    x_true = control_from_pose(true_pose, camera)
    truth = cv2.perspectiveTransform(pixels.reshape(-1, 1, 2),
                                     homography_from_control(x_true, camera.control_px)).reshape(-1, 2)
    rng = np.random.default_rng(3)
    nees = []
    for _ in range(400):
        noisy = true_pose + rng.multivariate_normal(np.zeros(6), COV)
        control_px, x, cov_x = telemetry_only(PoseSample(0, noisy[:3], noisy[3:], COV), camera,
                                              GeoFilterParams(camera_jitter_deg=0))
        ground, cov, valid = locate(x, cov_x, pixels, control_px, pixel_sigma_px=0.0)
        assert valid.all()
        error = ground - truth
        nees.extend(np.einsum("ni,nij,nj->n", error, np.linalg.inv(cov), error))
    nees = np.array(nees)
    # mean NEES of 2-dof errors within the 99 % bounds of its mean, 2 ± 2.58 sqrt(4 / draws) (the points
    # of one draw are correlated: count draws, not points), plus a little for the linearisation
    bound = 2.58 * np.sqrt(4 / 400)
    assert 2 - bound < nees.mean() < 2 + bound + 0.1
    assert 0.85 < np.mean(nees < -2 * np.log(0.1)) < 0.95      # the 90 % quantile of chi-square(2)


def test_a_camera_looking_above_the_horizon_is_a_clear_failure():
    camera = CameraModel(intrinsics(640, 480, 60), 640, 480, 0.0, 30.0)         # looking up: no ground at all
    result = choose_control(np.array([0.0, 0.0, 50.0, 0.0, 0.0, 0.0]), camera)
    assert isinstance(result, GeorefFailure) and "horizon" in result.reason
    result = control_from_pose(np.array([0.0, 0.0, 50.0, 0.0, 0.0, 0.0]), camera)
    assert isinstance(result, GeorefFailure) and "horizon" in result.reason


def test_an_oblique_camera_that_sees_the_horizon_locates_every_ground_pixel():
    """Level but for 5 deg down, 50 m up: the horizon crosses the frame a little above its centre. Every
    pixel whose ray meets the ground within 5 km is located, matching an independent ray-plane
    intersection to a centimetre; the sky, and the ground beyond the range, are refused with the reason."""
    camera = CameraModel(intrinsics(640, 480, 60), 640, 480, 0.0, -5.0)
    pose = np.array([10.0, -20.0, 50.0, 0.5, -0.3, 30.0])
    control_px, x, cov_x = telemetry_only(PoseSample(0, pose[:3], pose[3:], COV), camera)
    horizon_y = 239.5 - camera.K[1, 1] * np.tan(np.radians(5.0))  # about 191 px (the roll tilts it a little)
    assert camera.control_px[:, 1].min() < horizon_y < control_px[:, 1].min()   # the default ones see the sky
    xs, ys = np.meshgrid(np.arange(0, 640, 8.0), np.arange(0, 480, 8.0))
    pixels = np.column_stack([xs.ravel(), ys.ravel()])
    ground, cov, valid = locate(x, cov_x, pixels, control_px)
    R = CameraPose.from_vehicle(pose[:3], *pose[3:], pan_deg=0.0, tilt_deg=-5.0).R_world_from_cam
    rays = np.column_stack([pixels, np.ones(len(pixels))]) @ np.linalg.inv(camera.K).T @ R.T
    down = rays[:, 2] < 0
    t = -pose[2] / np.where(down, rays[:, 2], -1.0)
    independent = pose[:2] + t[:, None] * rays[:, :2]
    within = down & (np.linalg.norm(independent - pose[:2], axis=1) <= 5000.0)
    assert within.sum() > 1000 and (~down).sum() > 1000
    assert valid[within].all() and not valid[~down].any()
    assert np.abs(ground[within] - independent[within]).max() < 0.01
    assert np.isfinite(cov[within]).all()
    _, _, why = locate_on_ground(pose, COV, camera, pixels, Plane())
    assert (why[within] == HIT).all() and (why[~down] == SKY).all() and (why[down & ~within] == BEYOND).all()


def test_a_terrain_with_a_known_slope_is_met_where_its_plane_is():
    """A DEM built with a known slope: rays meet it where they meet the plane it samples (to 1 mm), and the
    covariance carried through it matches the plane's."""
    res = 2.0
    cells = np.arange(-600.0, 600.0, res) + res / 2
    east, north = np.meshgrid(cells, cells[::-1])
    plane = Plane(12.0, (0.15, -0.08))
    dem = Elevation((12.0 + 0.15 * east - 0.08 * north).astype(np.float32), -600.0, 600.0, res, "slope")
    camera = CameraModel(intrinsics(640, 480, 60), 640, 480, 0.0, -35.0)
    pose = np.array([0.0, -50.0, 120.0, 0.0, 0.0, 20.0])
    pixels = grid(n=6)
    on_plane, cov_plane, why_plane = locate_on_ground(pose, COV, camera, pixels, plane)
    on_dem, cov_dem, why_dem = locate_on_ground(pose, COV, camera, pixels, dem)
    assert (why_plane == HIT).all() and (why_dem == HIT).all()
    assert np.abs(on_dem - on_plane).max() < 1e-3
    assert np.allclose(cov_dem, cov_plane, rtol=1e-3, atol=1e-6)
    hole = dem.up_m.copy()
    hole[:, :] = np.nan
    hole[:10, :10] = 0.0                                            # data only far away: the rays meet holes
    _, _, why = locate_on_ground(pose, COV, camera, pixels, Elevation(hole, -600.0, 600.0, res, "holes"))
    assert (why == NO_DATA).all()


def test_rays_pass_over_a_hole_higher_than_the_terrain_and_meet_the_ground_beyond():
    """A lake without points under the camera (photogrammetry's water): rays that fly over it high meet the
    shore as on the full model; rays that come down into it have no ground point."""
    res = 1.0
    cells = np.arange(-200.0, 200.0, res) + res / 2
    east, north = np.meshgrid(cells, cells[::-1])
    full = (5.0 + 0.05 * east).astype(np.float32)
    lake = full.copy()
    lake[np.hypot(east, north - 20.0) < 30.0] = np.nan             # 30 m round, under the camera's near view
    camera = CameraModel(intrinsics(640, 480, 60), 640, 480, 0.0, -30.0)
    pose = np.array([0.0, 0.0, 40.0, 0.0, 0.0, 0.0])               # looking north, over the lake
    pixels = grid(n=8)
    on_full, _, why_full = locate_on_ground(pose, COV, camera, pixels, Elevation(full, -200.0, 200.0, res, "full"))
    on_lake, _, why_lake = locate_on_ground(pose, COV, camera, pixels, Elevation(lake, -200.0, 200.0, res, "lake"))
    assert (why_full == HIT).all()
    from_centre = np.hypot(on_full[:, 0], on_full[:, 1] - 20.0)
    in_lake, shore = from_centre < 30.0 - res, from_centre > 30.0 + 2 * res    # (the water's edge: either)
    assert in_lake.sum() >= 10 and shore.sum() >= 10
    assert (why_lake[in_lake] == NO_DATA).all()
    assert (why_lake[shore] == HIT).all() and np.abs(on_lake[shore] - on_full[shore]).max() < 1e-3


def test_pose_interpolation_takes_the_short_way_round():
    a = PoseSample(0, np.array([0.0, 0.0, 10.0]), np.array([0.0, 0.0, 350.0]), COV)
    b = PoseSample(100, np.array([10.0, 0.0, 10.0]), np.array([0.0, 0.0, 10.0]), COV)
    mid = interpolate(a, b, 25)
    assert mid.position_enu_m[0] == pytest.approx(2.5) and mid.rpy_deg[2] % 360 == pytest.approx(355.0)


def test_four_landmarks_fix_a_biased_telemetry_estimate():
    camera = CameraModel(intrinsics(640, 480, 60), 640, 480, 0.0, -60.0)
    true_pose = np.array([10.0, -30.0, 50.0, 0.0, 0.0, 0.0])
    x_true = control_from_pose(true_pose, camera)
    biased = true_pose + np.array([3.0, -2.0, 4.0, 0.5, -0.5, 1.5])        # a bad GPS and IMU moment
    filt = GeoFilter(camera)
    filt.update_telemetry(PoseSample(0, biased[:3], biased[3:], COV))
    before = np.abs(filt.x - x_true).max()
    landmarks = np.array([[-5.0, 10.0], [25.0, 10.0], [25.0, 30.0], [-5.0, 30.0]])
    seen = cv2.perspectiveTransform(landmarks.reshape(-1, 1, 2),
                                    np.linalg.inv(homography_from_control(x_true, camera.control_px)))
    used = filt.update_landmarks(seen.reshape(-1, 2), landmarks)
    assert used.all() and before > 3.0
    assert np.abs(filt.x - x_true).max() < 0.3 < before / 10
    assert np.sqrt(np.diag(filt.cov_x)).max() < 1.0


def test_a_false_sighting_far_from_its_prediction_is_left_out():
    camera = CameraModel(intrinsics(640, 480, 60), 640, 480, 0.0, -60.0)
    pose = np.array([10.0, -30.0, 50.0, 0.0, 0.0, 0.0])
    filt = GeoFilter(camera)
    filt.update_telemetry(PoseSample(0, pose[:3], pose[3:], np.diag([0.01, 0.01, 0.01, 1e-4, 1e-4, 1e-4])))
    landmark = np.array([[10.0, 20.0]])
    at = cv2.perspectiveTransform(landmark.reshape(-1, 1, 2), np.linalg.inv(filt.H_ground_from_image)).reshape(-1, 2)
    used = filt.update_landmarks(at + [60.0, 0.0], landmark)          # 60 px off a 2-cm prediction
    assert not used.any()


@pytest.fixture(scope="module")
def marvin_run():
    """Telemetry-only and refined ground errors of marvin's tracked points over 25 s of gestosa_g520."""
    world = World(load_scenario("gestosa_g520"))
    spec = world.camera_spec("marvin", "visual")
    lms = world.scenario.landmarks
    centres, sides = np.array([lm.enu_m for lm in lms]), np.array([lm.side_m for lm in lms])
    stabiliser, filt = Stabiliser(), None
    errors = {"telemetry": [], "refined": []}
    nees, next_frame, seq, t, sightings = [], 0.0, 0, 0.0, 0
    while t < 25.0:
        world.step(0.05)
        t += 0.05
        telemetry = world.telemetry("marvin", 0.05, int(t * 1e9))
        if t + 1e-9 < next_frame:
            continue
        next_frame += 1 / spec.frame_hz
        rendered = world.render("marvin", "visual", seq, int(t * 1e9))
        seq += 1
        gray = cv2.imdecode(np.frombuffer(rendered.frame.data, np.uint8), cv2.IMREAD_GRAYSCALE)
        step = stabiliser.step(gray)
        camera = CameraModel(world.intrinsics[("marvin", "visual")], 640, 480, rendered.frame.pan_deg,
                        rendered.frame.tilt_deg)
        pose = PoseSample.from_telemetry(telemetry)
        if filt is None or step.H_prev_from_cur is None:
            filt = GeoFilter(camera, ground=world.ground)
        else:
            filt.camera = camera
            filt.predict(step.H_prev_from_cur, pose.stamp_ns, 2 * step.residual_px * np.sqrt(8 / max(step.inliers, 8)))
        filt.update_telemetry(pose)
        found = markers.find(gray, filt.H_ground_from_image, centres, sides, markers.search_radii(filt, centres))
        if found:
            sightings += int(filt.update_landmarks(np.array([s.pixel for s in found]),
                                                   centres[[s.index for s in found]]).sum())
        points = step.inliers_px if len(step.inliers_px) else grid()
        truth = cv2.perspectiveTransform(points.reshape(-1, 1, 2).astype(np.float64),
                                         np.linalg.inv(rendered.H_image_from_ground)).reshape(-1, 2)
        for name, (control_px, x, cov_x) in (("telemetry", telemetry_only(pose, camera, ground=world.ground)),
                                             ("refined", (filt.control_px, filt.x, filt.cov_x))):
            ground, cov, valid = locate(x, cov_x, points, control_px, 0.5)
            error = ground[valid] - truth[valid]
            errors[name].extend(np.linalg.norm(error, axis=1))
            if name == "refined":
                nees.append(np.mean(np.einsum("ni,nij,nj->n", error, np.linalg.inv(cov[valid]), error)))
    return {k: np.array(v) for k, v in errors.items()}, np.array(nees), sightings


def test_refined_ground_positions_beat_telemetry_alone(marvin_run):
    errors, _, sightings = marvin_run
    assert sightings > 10                                          # the plot's markers came into view
    assert np.median(errors["refined"]) < 0.5 * np.median(errors["telemetry"])
    assert np.quantile(errors["refined"], 0.95) < np.quantile(errors["telemetry"], 0.95)


def test_the_refined_covariance_stays_honest(marvin_run):
    _, nees, _ = marvin_run                # per frame: mean NEES of its points (2 dof: 2 when honest)
    assert 0.3 < np.median(nees) < 3.0 and np.mean(nees) < 4.0


def test_markers_are_found_to_a_pixel_from_a_rough_prediction():
    world = World(load_scenario("gestosa_g520"))
    lms = world.scenario.landmarks
    centres, sides = np.array([lm.enu_m for lm in lms]), np.array([lm.side_m for lm in lms])
    errors = []
    for seq in range(3):
        for _ in range(20):
            world.step(0.05)
        rendered = world.render("karma", "visual", seq, 0)
        gray = cv2.imdecode(np.frombuffer(rendered.frame.data, np.uint8), cv2.IMREAD_GRAYSCALE)
        shifted = np.linalg.inv(rendered.H_image_from_ground) @ np.array([[1, 0, 5.0], [0, 1, -4.0], [0, 0, 1]])
        truth = cv2.perspectiveTransform(centres.reshape(-1, 1, 2), rendered.H_image_from_ground).reshape(-1, 2)
        errors += [np.linalg.norm(s.pixel - truth[s.index])
                   for s in markers.find(gray, shifted, centres, sides, np.full(len(centres), 12.0))]
    assert len(errors) >= 6 and max(errors) < 1.0 and np.median(errors) < 0.6
