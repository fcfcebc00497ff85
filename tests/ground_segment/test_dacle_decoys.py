"""DACLE in the loop on gestosa_g520_decoys, in simulated time, against the simulator's truth: the real
fire confirmed in the scenario's time, every decoy rejected and none confirmed, the fused location
closer to the truth than a single UAV's and its covariance consistent with its errors.

Every camera at its rate, geo-referenced from its UAV's noisy telemetry, second looks applied to the
vehicles (the full 120 s run is bench/bench_dacle.py)."""

import numpy as np
import pytest

from evaluation.dacle_loop import closed_loop, paired_errors, snapshots_at
from uav_agents.scenario import load_scenario
from uav_agents.world import World

CAMERAS = [("marvin", "ir"), ("marvin", "visual"), ("heron", "visual"), ("karma", "visual")]
CHI2_2DOF_95 = 5.99


@pytest.fixture(scope="module")
def loop():
    scenario = load_scenario("gestosa_g520_decoys")
    world = World(scenario)
    return scenario, world, closed_loop(world, CAMERAS, 45.0)


def distance_to_fire_m(world, point, t_s) -> float:
    cells = np.argwhere(world.fire.burnt(t_s))
    if len(cells) == 0:
        return np.inf
    ground = world.fire.grid_to_ground(cells[:, ::-1].astype(np.float64))
    return float(np.linalg.norm(ground - point, axis=1).min())


def test_the_real_fire_is_confirmed_within_the_scenario_s_time(loop):
    scenario, world, run = loop
    confirmed = [a for a in run.book.alarms.values() if a.confirmed_ns is not None]
    assert confirmed, run.changes
    fire = min(confirmed, key=lambda a: a.first_ns)
    ignition_ns = 10**12 + int(scenario.fire.ignition_time_s * 1e9)
    assert 0 <= fire.first_ns - ignition_ns < 5e9                                    # detected within 5 s of ignition
    assert (fire.confirmed_ns - fire.first_ns) / 1e9 <= scenario.alarm_confirm_within_s
    assert {"karma", "heron", "marvin"} & {uav for uav, _ in fire.evidence} and "infrared marvin/ir" in fire.reason


def test_no_alarm_is_confirmed_where_there_is_no_fire(loop):
    _, world, run = loop
    for alarm in run.book.alarms.values():
        if alarm.confirmed_ns is not None:
            t = (alarm.confirmed_ns - 10**12) / 1e9
            assert distance_to_fire_m(world, alarm.position_m, t) <= alarm.radius_m + 3 * np.sqrt(alarm.cov_m2.trace())


def test_every_fire_coloured_decoy_raises_an_alarm_that_a_second_look_rejects(loop):
    scenario, _, run = loop
    for decoy in scenario.decoys:
        near = [a for a in run.book.alarms.values()
                if np.linalg.norm(a.position_m - decoy.enu_m) < decoy.radius_m + 8.0]
        if decoy.kind == "hot_rock":                   # grey to the eye, 345 K to the infrared: no fire at all
            assert not near, [a.reason for a in near]
            continue
        assert near, f"no alarm at {decoy.name}"
        for alarm in near:
            assert alarm.state == "rejected" and alarm.confirmed_ns is None, (decoy.name, alarm.reason)
            assert "not fire-hot: infrared marvin/ir" in alarm.reason


def decoy_snapshots(scenario, run, name):
    decoy = next(d for d in scenario.decoys if d.name == name)
    truth = np.asarray(decoy.enu_m, float)
    return truth, snapshots_at(run, truth, decoy.radius_m + 8.0)


@pytest.mark.parametrize("name", ["engine", "pond"])
def test_the_fused_location_is_closer_than_any_single_uav_s_and_its_covariance_holds_its_errors(loop, name):
    scenario, _, run = loop
    truth, snapshots = decoy_snapshots(scenario, run, name)
    assert len(snapshots) >= 30
    paired = paired_errors(snapshots, truth)
    assert len(paired) >= 2                                                        # a fusion of several UAVs
    for uav, errors in paired.items():                 # the same instants: fused against this UAV's own looks
        assert errors["fused"].mean() < errors["single"].mean(), (uav, errors["fused"].mean(), errors["single"].mean())
    nees = np.array([(s.position_m - truth) @ np.linalg.solve(s.cov_m2, s.position_m - truth) for s in snapshots])
    assert np.percentile(nees, 95) < CHI2_2DOF_95           # the stated 1-σ is not overconfident ...
    assert nees.mean() > 0.2                               # ... nor uselessly wide (2 if exactly right)
