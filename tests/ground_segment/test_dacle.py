"""The DACLE consumer on a real blackboard with a real store: an alarm raised, a second look asked of
the infrared camera through the blackboard, the alarm rejected when that look finds it cold, its whole
history kept in the store and listed by ``comets dacle alarms``; a bad observation reported."""

import subprocess
import sys
import threading

import numpy as np
import pytest

from bbcs import keys, messages as m, testing
from bbcs.delivery import Fifo
from ground_segment.dacle import DacleConsumer
from tests.ground_segment.test_alarms import observation, region

K = ((500.0, 0.0, 320.0), (0.0, 500.0, 240.0), (0.0, 0.0, 1.0))


def infrared_info() -> m.CameraInfo:
    return m.CameraInfo(stamp_ns=1, uav="marvin", camera="ir", channel="ir", width_px=400, height_px=400,
                        camera_matrix_px=K, has_pan_tilt=True, pan_limits_deg=(-170, 170), tilt_limits_deg=(-90, 0))


def test_dacle_asks_for_a_second_look_rejects_a_cold_alarm_and_the_store_keeps_its_history(
        board_factory, store_factory, endpoint):
    writer = board_factory("writer")
    store_factory(writer)
    dacle = DacleConsumer(board_factory("dacle"))
    worker = threading.Thread(target=dacle.run, daemon=True)
    mission = "demo"
    with writer.subscribe(keys.command(mission, "marvin", "look_at"), m.Command, Fifo(8)) as commands, \
            writer.subscribe(keys.alarm(mission, "*"), m.Alarm, Fifo(64)) as alarms, \
            writer.subscribe(keys.errors(mission, "dacle"), m.ErrorReport, Fifo(8)) as errors:
        worker.start()
        assert writer.wait_for_presence("ground", "dacle", 20)
        for uav, east in (("karma", 10.0), ("marvin", 50.0)):
            writer.put(keys.telemetry(mission, uav), testing.telemetry(uav, east_m=east))
        writer.put(keys.camera_info(mission, "marvin", "ir"), infrared_info())
        assert writer.wait_for_subscribers(keys.fire(mission, "karma", "visual"))
        deadline_looks = 0
        ask = None
        while ask is None and deadline_looks < 50:     # until DACLE has the fleet: its telemetry and camera info
            writer.put(keys.fire(mission, "karma", "visual"),
                       observation("karma", "visual", 0.1 * deadline_looks, [region(20, 60)], seq=deadline_looks))
            ask = commands.recv(timeout=0.5)
            deadline_looks += 1
        assert ask is not None, "no look_at asked of marvin/ir"
        command = ask.message
        assert (command.verb, command.camera, command.issuer) == ("look_at", "ir", "dacle")
        assert command.target_enu_m == pytest.approx((20.0, 60.0, 0.0)) and command.dwell_s == 8.0
        for i in range(2):                                   # marvin looks: 330 K, not a fire
            writer.put(keys.fire(mission, "marvin", "ir"),
                       observation("marvin", "ir", 6.0 + 0.2 * i, [region(20.5, 60.0, peak=330.0)], seq=i))
        bad = observation("marvin", "ir", 6.5, [region(20, 60, peak=900.0)], seq=9)
        writer.put(keys.fire(mission, "marvin", "ir"),
                   bad.model_copy(update={"regions": [bad.regions[0].model_copy(update={"cov_m2": np.array([[1.0, 2.0], [2.0, 1.0]])})]}))
        states = []
        while "rejected" not in states:
            entry = alarms.recv(timeout=20)
            assert entry is not None, states
            states.append(entry.message.state.value)
        rejected = entry.message
        report = errors.recv(timeout=20)
    dacle.stop()
    worker.join(10)
    assert states[0] in ("detected", "confirming") and "confirming" in states
    assert "330 K" in rejected.reason and rejected.asked == ["marvin/ir"]
    assert report.message.kind == "invalid_observation" and "marvin/ir frame 9" in report.message.reason
    assert dacle.refused == 1
    testing.wait_durable(writer, "store", 6)
    listed = subprocess.run([sys.executable, "-m", "bbcs", "dacle", "alarms", "-e", endpoint, "--mode", "client"],
                            capture_output=True, text=True, timeout=60)
    assert listed.returncode == 0, listed.stderr
    row, = [line for line in listed.stdout.splitlines() if line.startswith(rejected.alarm_id)]
    assert "rejected" in row and "330 K" in row
    history = subprocess.run([sys.executable, "-m", "bbcs", "dacle", "alarms", "--history", rejected.alarm_id,
                              "-e", endpoint, "--mode", "client"], capture_output=True, text=True, timeout=60)
    lines = history.stdout.splitlines()
    assert len(lines) >= 2 and "rejected" in lines[-1] and any("confirming" in line for line in lines[:-1])


def test_comets_dacle_alarms_says_when_there_are_none(board, store_factory, endpoint):
    store_factory(board)
    done = subprocess.run([sys.executable, "-m", "bbcs", "dacle", "alarms", "-e", endpoint, "--mode", "client"],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 1 and "no alarms under comets/demo/dacle/alarm/*" in " ".join(done.stderr.split())


class Board:
    """Stands in for the blackboard where only put is used: what DACLE publishes (plain or as a record), kept."""
    mission = "demo"

    def __init__(self):
        self.puts = []

    def put(self, key, message):
        self.puts.append((key, message))


def offline(dacle: DacleConsumer) -> DacleConsumer:
    """DACLE on the stand-in board: its records kept there too, not confirmed with a store."""
    dacle.put_record = dacle.board.put
    return dacle


def uav_state(uav: str, cameras: list[str]) -> m.UavState:
    return m.UavState(stamp_ns=1, uav=uav, kind="helicopter", mode="mission", cameras=cameras)


def test_two_visual_uavs_confirm_only_once_dacle_knows_the_fleet_has_no_infrared():
    dacle = offline(DacleConsumer(Board()))
    for uav, east in (("karma", 10.0), ("heron", 140.0)):
        dacle.keep(testing.telemetry(uav, east_m=east))
    looks = [("karma", 0.0), ("heron", 0.1), ("karma", 0.5), ("heron", 0.6)]
    for seq, (uav, t) in enumerate(looks):
        dacle.handle("k", observation(uav, "visual", t, [region(30, 30)], seq=seq))
    alarm, = dacle.book.alarms.values()
    assert not dacle.fleet_known() and alarm.state == "confirming"        # an infrared camera may yet exist
    for uav in ("karma", "heron"):
        dacle.handle(keys.state("demo", uav), uav_state(uav, ["visual"]))
        info = infrared_info().model_copy(update={"uav": uav, "camera": "visual", "channel": "visual"})
        dacle.keep(info)
    assert dacle.fleet_known()
    dacle.handle("k", observation("karma", "visual", 1.0, [region(30, 30)], seq=9))
    assert alarm.state == "confirmed" and "no infrared camera can look" in alarm.reason
    published = [message for key, message in dacle.board.puts if key.startswith("comets/demo/dacle/alarm/")]
    assert [a.state.value for a in published][-1] == "confirmed"
