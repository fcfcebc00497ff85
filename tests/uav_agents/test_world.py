"""The simulated world: scenarios, sensor noise, determinism, commands."""

import textwrap

import numpy as np
import pytest

from uav_agents.errors import ScenarioError
from uav_agents.scenario import available, load_scenario
from uav_agents.sensors import NavigationNoise, NoiseSpec
from uav_agents.world import World


@pytest.fixture(scope="module")
def gestosa():
    return load_scenario("gestosa_g520")


def test_shipped_scenarios_load(gestosa):
    assert {"gestosa_g520", "tracking"} <= set(available())
    assert [v.kind for v in gestosa.vehicles] == ["airship", "helicopter", "teleoperated"]
    assert gestosa.fire.plot_m == (0, 0, 100, 100)
    assert {c.channel for c in gestosa.vehicle("marvin").cameras} == {"visual", "ir"}


def test_fleet12_is_twelve_uavs_of_the_three_kinds_with_both_cameras_over_a_larger_burn():
    fleet = load_scenario("fleet12")
    kinds = [v.kind for v in fleet.vehicles]
    assert len(kinds) == 12 and {kind: kinds.count(kind) for kind in set(kinds)} == \
        {"airship": 4, "helicopter": 4, "teleoperated": 4}
    assert all(sorted(c.channel for c in v.cameras) == ["ir", "visual"] for v in fleet.vehicles)
    e0, n0, e1, n1 = fleet.fire.plot_m
    assert (e1 - e0) * (n1 - n0) == 9 * 100 * 100                   # nine times gestosa_g520's plot
    for vehicle in fleet.vehicles:
        assert fleet.terrain.contains(*vehicle.start_enu_m[:2]), vehicle.name
        for camera in vehicle.cameras:                               # aimed at the ground near the burn
            east, north, up = camera.look_at_enu_m
            assert e0 - 50 <= east <= e1 + 50 and n0 - 50 <= north <= n1 + 50, (vehicle.name, camera.name)
            assert abs(up - fleet.terrain.height_at(east, north)) < 1.0, (vehicle.name, camera.name)


@pytest.mark.parametrize("body, where", [
    ("name: x\norigin: {lat_deg: 40, lon_deg: -8}\nterrain: {extent_m: [0, 0, 10, 10]}\n"
     "vehicles: [{name: a, kind: airship, start_enu_m: [0, 0, -5], cameras: [{name: v, channel: visual}]}]",
     "vehicles.0"),
    ("name: x\norigin: {lat_deg: 40, lon_deg: -8}\nterrain: {extent_m: [0, 0, 10, 10]}\n"
     "vehicles: [{name: a, kind: airship, start_enu_m: [0, 0, 5], cameras: [{name: v, channel: visual, "
     "hfov_deg: 0}]}]", "vehicles.0.cameras.0.hfov_deg"),
    ("name: x\norigin: {lat_deg: 140, lon_deg: -8}\nterrain: {extent_m: [0, 0, 10, 10]}\nvehicles: []",
     "origin.lat_deg"),
    ("name: x\norigin: {lat_deg: 40, lon_deg: -8}\nterrain: {extent_m: [0, 0, 10, 10]}\nvehicles: [{name: a}]",
     "vehicles.0.kind"),
    ("- just\n- a list", "a YAML mapping"),
    ("name: [unclosed", "not valid YAML"),
])
def test_bad_scenarios_name_the_file_and_the_field(tmp_path, body, where):
    path = tmp_path / "bad.yaml"
    path.write_text(textwrap.dedent(body))
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    assert str(path) in str(info.value) and where in str(info.value)


def test_unknown_scenario_lists_the_shipped_ones():
    with pytest.raises(ScenarioError, match="gestosa_g520"):
        load_scenario("nowhere")


def test_gps_error_statistics_match_the_configured_sigmas():
    spec = NoiseSpec(gps_sigma_gm_m=(2.0, 2.0, 4.0), gps_tau_s=20.0, gps_sigma_white_m=(0.5, 0.5, 1.0),
                     attitude_sigma_deg=(0.3, 0.3, 1.0))
    noise = NavigationNoise(spec, np.random.default_rng(3))
    dt, n = 0.1, 200_000
    steps = [noise.step(dt) for _ in range(n)]
    pos = np.array([p for p, _, _ in steps])
    att = np.array([a for _, a, _ in steps])
    np.testing.assert_allclose(pos.std(axis=0), spec.position_sigma_m, rtol=0.12)
    np.testing.assert_allclose(att.std(axis=0), spec.attitude_sigma_deg, rtol=0.03)
    # correlated, not white: at lag tau the correlation is exp(-1) of the Gauss-Markov share
    lag = int(spec.gps_tau_s / dt)
    x = pos[:, 0] - pos[:, 0].mean()
    rho = (x[:-lag] * x[lag:]).mean() / x.var()
    expected = np.exp(-1) * 2.0 ** 2 / (2.0 ** 2 + 0.5 ** 2)
    assert abs(rho - expected) < 0.1
    # the covariance reported with the telemetry is the stationary one
    assert np.allclose(np.sqrt(np.diag(spec.pose_covariance())[:3]), spec.position_sigma_m)


def test_telemetry_carries_the_noisy_pose_and_its_covariance(gestosa):
    world = World(gestosa)
    world.step(1.0)
    truth = world.vehicles["karma"].state.position_enu_m.copy()
    telemetry = world.telemetry("karma", 0.1, stamp_ns=123)
    error = np.array(telemetry.position_enu_m) - truth
    sigma = np.sqrt(np.diag(np.array(telemetry.pose_cov_m_deg))[:3])
    assert (np.abs(error) < 5 * sigma).all() and np.abs(error).sum() > 0
    assert world.frame.to_enu(telemetry.lat_deg, telemetry.lon_deg, telemetry.alt_m) == pytest.approx(
        np.array(telemetry.position_enu_m), abs=1e-3)


def test_the_same_seed_gives_byte_identical_frames(gestosa):
    def frames():
        world = World(gestosa)
        out = []
        for seq in range(3):
            for _ in range(10):
                world.step(0.05)
            out += [world.render(uav, cam, seq, stamp_ns=seq).frame.data
                    for uav, cam in (("marvin", "visual"), ("marvin", "ir"), ("karma", "visual"))]
        return out
    first, second = frames(), frames()
    assert first == second
    assert len(set(first)) == len(first)              # and they are not all the same picture


def test_gimbal_commands_move_the_camera_within_its_rate(gestosa):
    world = World(gestosa)
    heron = world.vehicles["heron"]
    gimbal = heron.gimbals["visual"]
    fixed = World(load_scenario("tracking")).vehicles["marvin"].gimbals["visual"]
    assert fixed.command(40, -10) == (0.0, -60.0)                       # a camera without pan-tilt stays
    pan0 = gimbal.pan_deg
    heron.point_gimbal("visual", pan0 + 30, -60)
    world.step(0.5)
    assert gimbal.pan_deg == pytest.approx(pan0 + 40 * 0.5)       # rate limited at 40 deg/s
    for _ in range(10):
        world.step(0.5)
    assert (gimbal.pan_deg, gimbal.tilt_deg) == pytest.approx((pan0 + 30, -60))
    before = world.camera_pose("heron", "visual", 0).R_world_from_cam[:, 2]
    heron.look_at("visual", (50.0, 50.0, 0.0))
    for _ in range(20):
        world.step(0.5)
    axis = world.camera_pose("heron", "visual", 0).R_world_from_cam[:, 2]
    to_target = np.array([50.0, 50.0, 0.0]) - heron.state.position_enu_m
    assert np.degrees(np.arccos(axis @ to_target / np.linalg.norm(to_target))) < 3.0
    assert not np.allclose(before, axis)


def test_goto_flies_the_vehicle_there(gestosa):
    world = World(gestosa)
    marvin = world.vehicles["marvin"]
    marvin.goto((0.0, 0.0, 30.0))
    for _ in range(600):
        world.step(0.1)
    assert np.linalg.norm(marvin.state.position_enu_m - [0, 0, 30]) < 2.0


def angle_to_deg(world: World, uav: str, camera: str, target) -> float:
    axis = world.camera_pose(uav, camera, 0).R_world_from_cam[:, 2]
    to_target = np.asarray(target, float) - world.vehicles[uav].state.position_enu_m
    return float(np.degrees(np.arccos(axis @ to_target / np.linalg.norm(to_target))))


def test_a_glance_looks_for_its_dwell_then_goes_back_to_the_camera_s_task(gestosa):
    world = World(gestosa)
    marvin = world.vehicles["marvin"]
    task, elsewhere, other = (50.0, 25.0, 3.0), (10.0, 60.0, 0.0), (80.0, 40.0, 0.0)   # the scenario's task

    def closest_deg(target, seconds: float) -> float:           # the gimbal lags while the helicopter turns
        angles = []
        for _ in range(int(round(seconds / 0.1))):
            world.step(0.1)
            angles.append(angle_to_deg(world, "marvin", "ir", target))
        return min(angles)

    assert closest_deg(task, 2.0) < 3.0
    marvin.look_at("ir", elsewhere, dwell_s=8.0)
    assert closest_deg(elsewhere, 6.0) < 3.0
    marvin.look_at("ir", other, dwell_s=4.0)             # a second glance before the first ends
    assert closest_deg(other, 3.9) < 3.0
    assert tuple(marvin.look_targets_enu_m["ir"]) == other
    world.step(0.2)                                      # its 4 s are over: back to the task, not to the first glance
    assert tuple(marvin.look_targets_enu_m["ir"]) == task and "ir" not in marvin.glances
    assert closest_deg(task, 6.0) < 3.0
    assert tuple(marvin.look_targets_enu_m["visual"]) == task          # the other camera never left it
    heron = world.vehicles["heron"]
    heron.point_gimbal("visual", 20.0, -40.0)
    heron.look_at("visual", elsewhere, dwell_s=2.0)
    for _ in range(30):
        world.step(0.1)
    assert "visual" not in heron.look_targets_enu_m                  # fixed angles before, fixed angles after
    assert (heron.gimbals["visual"].target_pan_deg, heron.gimbals["visual"].target_tilt_deg) == (20.0, -40.0)
