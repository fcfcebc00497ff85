"""Mission planning: tasks that fit each vehicle, clear errors for those that cannot be flown, and an
agent flying its task once `comets plan` has published it."""

import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from bbcs import keys, messages as m
from bbcs.delivery import Fifo
from ground_segment.core.planning import PlanError, plan, read_mission
from uav_agents.agent import Agent
from uav_agents.scenario import load_scenario

MISSION_FILE = Path(__file__).resolve().parents[2] / "examples" / "missions" / "gestosa_g520.yaml"


def mission(**changes):
    data = yaml.safe_load(MISSION_FILE.read_text())
    data.update(changes)
    return read_mission(data)


def test_each_vehicle_gets_a_task_it_can_fly():
    tasks = {t.uav: t for t in plan(mission()).tasks}
    survey, close, operator = tasks["karma"], tasks["marvin"], tasks["heron"]
    loop = np.array(survey.waypoints_enu_m)
    assert (loop[:, 2] == 160).all() and survey.look_at_enu_m == (50.0, 50.0, 0.0)
    assert loop[:, 0].min() < 0 and loop[:, 0].max() > 100 and loop[:, 1].min() < 0 and loop[:, 1].max() > 100
    station = np.array(close.waypoints_enu_m)
    assert np.linalg.norm(station[:, :2].mean(axis=0) - (2, 50)) == pytest.approx(40.0)     # its standoff
    assert np.linalg.norm(station[0] - station[1]) == pytest.approx(10.0) and (station[:, 2] == 45).all()
    assert close.look_at_enu_m == (2.0, 50.0, 0.0) and close.instructions == ""
    assert "keep the camera on plot" in operator.instructions and "70 m away" in operator.instructions


@pytest.mark.parametrize("change, message", [
    ({"uavs": [{"name": "karma", "kind": "airship", "role": "close_view", "target": "plot", "altitude_m": 160}]},
     "karma: a airship cannot fly close_view (it can: survey)"),
    ({"uavs": [{"name": "marvin", "kind": "helicopter", "role": "close_view", "target": "plot", "altitude_m": 400}]},
     "marvin: a helicopter flies between 10 and 150 m, not 400 m"),
    ({"uavs": [{"name": "marvin", "kind": "helicopter", "role": "close_view", "target": "lake", "altitude_m": 40}]},
     "marvin: no target 'lake' (there are: ignition-line, plot)"),
    ({"targets": [{"name": "plot", "enu_m": [500, 50]}]}, "target plot at (500, 50) lies outside the area"),
])
def test_a_task_that_cannot_be_flown_is_refused_naming_the_uav(change, message):
    with pytest.raises(PlanError, match=message.replace("(", r"\(").replace(")", r"\)")):
        plan(mission(**change))


def test_a_malformed_mission_file_says_where(tmp_path):
    with pytest.raises(PlanError, match="area_m: it runs from its minimum to its maximum"):
        read_mission({"mission": "demo", "area_m": [10, 0, 0, 10], "uavs": [
            {"name": "k", "kind": "airship", "role": "survey", "altitude_m": 100}]})
    bad = tmp_path / "bad.yaml"
    bad.write_text("mission: demo\nuavs: []\narea_m: [0, 0, 1, 1]\n")
    done = subprocess.run([sys.executable, "-m", "bbcs", "plan", str(bad), "--dry-run"], capture_output=True,
                          text=True, timeout=60)
    assert done.returncode == 2 and "bad.yaml: uavs: List should have at least 1 item" in " ".join(done.stderr.split())


def test_an_agent_flies_its_task_once_the_plan_is_published(board_factory, endpoint, store_factory):
    agent = Agent(board_factory("agent-marvin"), load_scenario("gestosa_g520"), "marvin", speed=4.0,
                  duration_s=400.0, start_ns=time.time_ns())
    thread = threading.Thread(target=agent.run, daemon=True)
    thread.start()
    watcher = board_factory("watcher")
    try:
        assert watcher.wait_for_presence("agent", "marvin", 20)
        assert watcher.wait_for_subscribers(keys.plan("demo"))
        planning = [sys.executable, "-m", "bbcs", "plan", str(MISSION_FILE), "-e", endpoint, "--mode", "client"]
        no_store = subprocess.run([*planning, "--wait", "1"], capture_output=True, text=True, timeout=60)
        assert no_store.returncode == 1 and "published comets/demo/mission/plan to the agents, but it is not on " \
            "disk" in " ".join(no_store.stderr.split())
        store_factory(watcher)
        done = subprocess.run(planning, capture_output=True, text=True, timeout=60)
        assert done.returncode == 0, done.stderr
        assert "published comets/demo/mission/plan: 3 tasks (on disk in store)" in done.stdout
        task = next(t for t in plan(mission()).tasks if t.uav == "marvin")
        with watcher.subscribe(keys.telemetry("demo", "marvin"), m.Telemetry, Fifo(16)) as telemetry:
            deadline, near = time.monotonic() + 60, False
            while not near and time.monotonic() < deadline:          # it flies there (4x real time)
                entry = telemetry.recv(timeout=5)
                station = np.array(task.waypoints_enu_m)[:, :2].mean(axis=0)
                near = entry is not None and np.linalg.norm(np.array(entry.message.position_enu_m[:2]) - station) < 8
        assert near and agent.tasks_followed == 2          # the same plan twice: without a store, then with
        vehicle = agent.world.vehicles["marvin"]
        assert [tuple(w) for w in vehicle.waypoints_enu_m] == task.waypoints_enu_m
        assert tuple(vehicle.look_targets_enu_m["ir"]) == task.look_at_enu_m
    finally:
        agent.stop()
        thread.join(30)
