"""The fire front holds only fire: gestosa_g520_decoys for 300 simulated seconds, every camera's frames
through the fire service's observation (true geo-references) into DACLE, whose second looks steer the
cameras, and into the EMS core, which takes DACLE's alarms as DACLE publishes them; against the truth."""

import numpy as np
import pytest

from bbcs import messages as m
from ground_segment.core.event_monitor import EventMonitor, MonitorParams
from ground_segment.core.fire_map import GroundGrid
from evaluation.dacle_loop import closed_loop
from uav_agents.scenario import load_scenario
from uav_agents.world import World

CAMERAS = [("marvin", "ir"), ("marvin", "visual"), ("heron", "visual"), ("karma", "visual")]
NEAR_M = 5.0
pytestmark = pytest.mark.timeout(1200)          # 300 simulated seconds of four cameras: minutes


@pytest.fixture(scope="module")
def snapshots():
    """Every 20 s from 40 to 300 s: (burnt cells on the ground (N, 2), front points (M, 2), the true
    front, the decoys the true fire is still more than 10 m from, the withheld regions, DACLE's alarms'
    states by id)."""
    scenario = load_scenario("gestosa_g520_decoys")
    world = World(scenario)
    params = MonitorParams()
    monitor = EventMonitor(GroundGrid(-20, -20, 120, 120, 0.25), params)
    decoys = np.array([d.enu_m for d in scenario.decoys], np.float64)
    out = []

    def beside_dacle(step, run) -> None:
        for observation in step.observations:
            monitor.add(observation)
        for alarm in run.book.due(step.stamp_ns):               # what DACLE publishes, EMS reads
            monitor.rule(alarm.to_message(world.frame), world.frame)
        if world.t_s >= 40 - 1e-9 and abs((world.t_s + 1e-9) % 20) < 0.05 - 2e-9:
            t_s = monitor.seconds(step.stamp_ns)
            burnt = monitor.map.burnt(t_s)
            cells = monitor.grid.to_ground(np.argwhere(burnt)) if burnt.any() else np.zeros((0, 2))
            away = decoys[[world.fire.distance_to_burnt(d, world.t_s) > 2 * NEAR_M for d in decoys]]
            states = {a.alarm_id: a.state for a in run.book.alarms.values()}
            out.append((cells, monitor.map.front_enu_m(t_s), world.fire.active_front(world.t_s, params.active_s), away,
                        monitor.map.withheld(t_s), states))
    closed_loop(world, CAMERAS, 300.0, georef="truth", each_step=beside_dacle)
    return out


def test_no_fire_is_mapped_at_a_decoy_while_the_true_fire_is_away(snapshots):
    assert len(snapshots) == 14
    assert sum(len(away) for _, _, _, away, _, _ in snapshots) >= 30      # the decoys watched for most of the run
    for cells, front, _, away, _, _ in snapshots:
        for decoy in away:
            for points in (cells, front):
                assert not len(points) or np.linalg.norm(points - decoy, axis=1).min() >= NEAR_M


def test_the_front_stays_within_a_metre_of_the_truth(snapshots):
    distances = [np.linalg.norm(front[:, None] - truth[None], axis=2).min(axis=1).mean()
                 for _, front, truth, _, _, _ in snapshots if len(front) and len(truth)]
    assert len(distances) >= 12 and np.mean(distances) <= 1.0


def test_what_dacle_has_rejected_or_not_confirmed_the_front_lists_as_withheld_by_that_alarm(snapshots):
    assert any(m.AlarmState.REJECTED in states.values() for *_, states in snapshots)   # the decoys' alarms
    for _, _, _, _, withheld, states in snapshots:
        for region in withheld:
            assert region.reason
            if region.alarm_id is None:
                continue
            state = states[region.alarm_id]                                # an alarm DACLE holds, in its state
            assert state is not m.AlarmState.CONFIRMED
            assert region.status == ("rejected" if state is m.AlarmState.REJECTED else "unconfirmed")
