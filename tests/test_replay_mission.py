"""A mission recorded and run again: `comets record` beside `comets up` (gestosa_g520) until EMS has
published its second front with lines, then `comets replay` of the recording (the sources' keys only) into another
mission where the image services, DACLE and EMS run again: the replayed mission's front covers the
recorded one's burnt area within tolerance."""

from __future__ import annotations

import signal
import subprocess
import sys

import numpy as np
import pytest
from mcap.reader import make_reader

from bbcs import keys, messages as m, testing
from bbcs.board import Blackboard
from bbcs.delivery import Fifo

COMETS = [sys.executable, "-m", "bbcs"]


def ring_area_m2(lonlat: np.ndarray) -> float:
    """The area of a (lon, lat) ring, m² (the shoelace formula on a local equirectangular projection)."""
    lon, lat = np.radians(lonlat[:, 0]), np.radians(lonlat[:, 1])
    x = (lon - lon.mean()) * np.cos(lat.mean()) * 6_371_000.0
    y = (lat - lat.mean()) * 6_371_000.0
    return float(abs(np.dot(x, np.roll(y, 1)) - np.dot(y, np.roll(x, 1))) / 2)


def stop(process: subprocess.Popen) -> None:
    if process.poll() is None:
        process.send_signal(signal.SIGINT)
        try:
            process.wait(60)
        except subprocess.TimeoutExpired:
            process.kill()


@pytest.mark.timeout(600)                  # a mission recorded for a minute, then replayed for as long
def test_a_recorded_mission_replayed_through_the_services_gives_the_same_front(tmp_path):
    out = tmp_path / "mission.mcap"
    endpoint = f"tcp/127.0.0.1:{testing.free_port()}"
    up = subprocess.Popen([*COMETS, "up", "-l", endpoint, "--data", str(tmp_path / "store"), "--no-dashboard"],
                          stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        for line in up.stdout:
            if "Ctrl-C stops everything" in line:
                break
        recorder = subprocess.Popen([*COMETS, "record", "--out", str(out), "--no-foxglove", "-e", endpoint,
                                     "uav/**", "mission/**", "ems/front"], stderr=subprocess.PIPE, text=True)
        assert "recording" in recorder.stderr.readline()
        with Blackboard(testing.client_settings(endpoint), component="tester") as board:
            fronts = board.subscribe(keys.front("demo"), m.FireFront, Fifo(8))
            with_lines = []                 # the second front with lines: the first is a strip a few metres wide,
            while len(with_lines) < 2 and (entry := fronts.recv(timeout=180)) is not None:   # all edge
                if entry.message.front_lonlat_deg and len(entry.message.burnt_lonlat_deg) >= 3:
                    with_lines.append(entry.message)
        assert len(with_lines) == 2
        recorded_front = with_lines[-1]
        stop(recorder)
    finally:
        stop(up)
    with open(out, "rb") as f:                                    # what was recorded, as the mcap reader sees it
        recorded = [(channel.topic, message.log_time) for _, channel, message in make_reader(f).iter_messages()]
    topics = {topic for topic, _ in recorded}
    assert {"comets/demo/mission/origin", "comets/demo/uav/marvin/camera/ir/frame", "comets/demo/ems/front"} <= topics

    replay_endpoint = f"tcp/127.0.0.1:{testing.free_port()}"
    router = subprocess.Popen([*COMETS, "router", "-l", replay_endpoint], stderr=subprocess.PIPE, text=True)
    services = []
    try:
        assert "listening on" in router.stderr.readline()
        common = ["--mission", "again", "-e", replay_endpoint]
        for argv in (["services", "run", "stabiliser", "georef", "fire"], ["station", "--consumer", "dacle",
                                                                            "--consumer", "ems"]):
            services.append(subprocess.Popen([*COMETS, *argv, *common], stderr=subprocess.DEVNULL))
        with Blackboard(testing.client_settings(replay_endpoint, mission="again"), component="tester") as board:
            for role, name in (("aiip", "stabiliser"), ("aiip", "georef"), ("aiip", "fire"), ("ground", "dacle"),
                               ("ground", "ems")):
                assert board.wait_for_presence(role, name, 120), name
            fronts = board.subscribe(keys.front("again"), m.FireFront, Fifo(16))
            replay = subprocess.run([*COMETS, "replay", str(out), *common], capture_output=True, text=True,
                                    timeout=600)
            assert replay.returncode == 0, replay.stderr[-2000:]
            replayed = []
            while (entry := fronts.recv(timeout=40)) is not None:   # EMS's period is 20 s: the last ones too
                if entry.message.front_lonlat_deg and len(entry.message.burnt_lonlat_deg) >= 3:
                    replayed.append(entry.message)
    finally:
        for process in services:
            stop(process)
        stop(router)
    assert replayed, "the replayed mission gave no front with lines"
    closest = min(replayed, key=lambda f: abs(f.stamp_ns - recorded_front.stamp_ns))
    recorded_area, replayed_area = ring_area_m2(recorded_front.burnt_lonlat_deg), ring_area_m2(closest.burnt_lonlat_deg)
    assert abs(closest.stamp_ns - recorded_front.stamp_ns) < 25e9          # the same moment of the fire
    assert replayed_area == pytest.approx(recorded_area, rel=0.35), (recorded_area, replayed_area)
