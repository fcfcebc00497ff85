"""The consumer plug-in API with a real third-party package: examples/hotspot-alarms installed (into a
folder of its own), discovered through comets.consumers, run by ``comets station`` on a real blackboard;
its crashing and broken siblings reported and isolated."""

import signal
import subprocess
import sys

import pytest

from bbcs import keys, messages as m, testing
from bbcs.delivery import Fifo
from ground_segment.consumer import API_VERSION, Consumer, check
from tests.examples import installed, listed, names
from tests.ground_segment.test_alarms import observation, region



@pytest.fixture(scope="module")
def example_path(tmp_path_factory):
    """The environment under which the example package is installed."""
    return installed("hotspot-alarms", tmp_path_factory)


def test_the_installed_consumers_are_listed_with_what_is_wrong_with_the_broken_one(example_path):
    lines = listed("consumers", example_path)
    assert names(lines) == ["broken", "crashy", "dacle", "ems", "hotspot-alarms", "tms"]
    broken = next(line for line in lines if line.startswith("broken"))
    assert "unusable" in broken and "does not load: ModuleNotFoundError" in broken
    hotspot = lines.index(next(line for line in lines if line.startswith("hotspot-alarms")))
    assert "hotspot_alarms:HotspotAlarms" in lines[hotspot] and "aiip/*/*/fire" in lines[hotspot + 1]


def test_what_is_not_a_consumer_of_this_api_says_why():
    class Later(Consumer):
        api_version = API_VERSION + 1
        name = "later"

    class Shouting(Consumer):
        name = "Shouting"

    assert check(len) == "it is a builtin_function_or_method, not a class"
    assert check(int).startswith("it lacks name, reads, writes, run, stop")
    assert check(Later) == f"it needs consumer API {API_VERSION + 1}; this is API {API_VERSION}"
    assert "'Shouting' has 'S'" in check(Shouting)


def test_the_station_runs_the_example_and_a_crashing_consumer_does_not_stop_it(example_path, board, endpoint):
    station = subprocess.Popen([sys.executable, "-m", "bbcs", "station", "--consumer", "hotspot-alarms",
                                "--consumer", "crashy", "--consumer", "broken", "-e", endpoint, "--mode", "client"],
                               stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=example_path)
    try:
        with board.subscribe(keys.alarm("demo", "*"), m.Alarm, Fifo(64)) as alarms, \
                board.subscribe(keys.errors("demo", "station"), m.ErrorReport, Fifo(16)) as errors:
            assert board.wait_for_presence("station", "station", 60), station.stderr.read() if station.poll() else ""
            assert board.wait_for_presence("consumer", "hotspot-alarms", 20)
            board.put(keys.telemetry("demo", "marvin"), testing.telemetry("marvin"))
            assert board.wait_for_subscribers(keys.fire("demo", "marvin", "ir"))
            got = []
            for seq in range(40):                         # crashy dies on its third; hotspot-alarms goes on
                peak = 900.0 if seq % 2 == 0 else 400.0
                board.put(keys.fire("demo", "marvin", "ir"),
                          observation("marvin", "ir", 0.2 * seq, [region(12.0, 27.0, peak=peak)], seq=seq))
                if (entry := alarms.recv(timeout=0.2)) is not None:
                    got.append(entry.message)
            while len(got) < 20 and (entry := alarms.recv(timeout=10)) is not None:
                got.append(entry.message)
            reports = []
            while len(reports) < 2 and (entry := errors.recv(timeout=20)) is not None:
                reports.append(entry.message)
        assert len(got) == 20                                        # the 20 observations of 900 K, none of 400 K
        assert {a.alarm_id for a in got} == {"hotspot-1_2"} and got[-1].uavs == ["marvin"]
        assert got[-1].reason == "hot spot of 900 K (hotspot-alarms)" and got[-1].frames == ["marvin/ir/38"]
        assert sorted(r.kind for r in reports) == ["consumer_failed", "consumer_failed"]
        reasons = " ".join(r.reason for r in reports)
        assert "crashy: RuntimeError: crashy gives up on its third message" in reasons
        assert "broken: does not load: ModuleNotFoundError" in reasons
        assert station.poll() is None                                # still running
        station.send_signal(signal.SIGINT)
        assert station.wait(30) == 0
    finally:
        if station.poll() is None:
            station.kill()
            station.wait(10)
