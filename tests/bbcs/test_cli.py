"""`comets` as a user types it, against a real router and store."""

import json
import os
import re
import signal
import time
import subprocess
import sys

import pytest

from bbcs import keys, messages as m, testing
from bbcs.board import Blackboard
from bbcs.delivery import Fifo
from service_layer.sharing import assign, instances

COMETS = [sys.executable, "-m", "bbcs"]


def comets(*args, endpoint=None, input=None):
    argv = [*COMETS, *args] + (["-e", endpoint] if endpoint else [])
    return subprocess.run(argv, capture_output=True, text=True, timeout=60, input=input)


def test_put_then_get_and_ls(board, store_factory, endpoint):
    store_factory(board)
    done = comets("bb", "put", "comets/demo/uav/marvin/cmd/gimbal", "--schema", "Command", "--json",
                  json.dumps({"uav": "marvin", "verb": "gimbal", "command_id": "c1", "issuer": "cli",
                              "pan_deg": 15, "tilt_deg": -30}), endpoint=endpoint)
    assert done.returncode == 0, done.stderr
    testing.wait_durable(board, "store", 1)
    got = comets("bb", "get", "comets/demo/uav/*/cmd/*", endpoint=endpoint)
    assert got.returncode == 0, got.stderr
    line = json.loads(got.stdout.strip())
    assert line["key"] == "comets/demo/uav/marvin/cmd/gimbal" and line["schema"] == "Command"
    assert line["value"]["pan_deg"] == 15.0 and line["value"]["tilt_deg"] == -30.0
    assert re.fullmatch(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d\.\d{6}Z", line["stamp"])
    listed = comets("bb", "ls", endpoint=endpoint).stdout.split()
    assert "comets/demo/uav/marvin/cmd/gimbal" in listed


def test_put_validates_before_sending(board, endpoint):
    with board.subscribe("comets/demo/**") as sub:
        bad_schema = comets("bb", "put", "comets/demo/ems/front", "--schema", "Telemetry", "--json",
                            testing.telemetry().model_dump_json(), endpoint=endpoint)
        bad_field = comets("bb", "put", "comets/demo/mission/status", "--schema", "MissionStatus",
                           "--json", '{"mission": "demo", "state": "flying"}', endpoint=endpoint)
        bad_key = comets("bb", "put", "comets/demo/mission/Status", "--schema", "MissionStatus",
                         "--json", '{"mission": "demo", "state": "running"}', endpoint=endpoint)
        not_json = comets("bb", "put", "comets/demo/mission/status", "--schema", "MissionStatus",
                          "--json", "{", endpoint=endpoint)
        assert sub.recv(timeout=0.5) is None                  # nothing reached the blackboard
    assert bad_schema.returncode == 2 and "takes FireFront messages, not Telemetry" in bad_schema.stderr
    assert bad_field.returncode == 2 and "state" in bad_field.stderr
    assert bad_key.returncode == 2 and "^" in bad_key.stderr
    assert not_json.returncode == 2 and "not JSON" in not_json.stderr


def test_get_of_nothing_says_so(endpoint):
    done = comets("bb", "get", "comets/demo/ems/front", "--timeout", "1", endpoint=endpoint)
    assert done.returncode == 1 and "nothing is stored" in done.stderr


def test_sub_streams_json_lines(board, endpoint):
    proc = subprocess.Popen([*COMETS, "bb", "sub", "comets/demo/uav/*/telemetry", "--count", "2", "-e", endpoint],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert "subscribed" in proc.stderr.readline()
    assert board.wait_for_subscribers(keys.telemetry("demo", "karma"))
    for east in (1.0, 2.0):
        board.put(keys.telemetry("demo", "karma"), testing.telemetry(east_m=east))
    out, _ = proc.communicate(timeout=30)
    easts = [json.loads(line)["value"]["position_enu_m"][0] for line in out.splitlines()]
    assert easts == [1.0, 2.0]


def test_up_starts_everything_and_stops_cleanly(tmp_path):
    endpoint = f"tcp/127.0.0.1:{testing.free_port()}"
    log = (tmp_path / "up.log").open("w")
    proc = subprocess.Popen([*COMETS, "up", "-l", endpoint, "--data", str(tmp_path / "store"), "--no-dashboard",
                             "--set", "tms.period_s=2"], stdout=subprocess.PIPE, stderr=log, text=True)
    try:
        lines = []
        for line in proc.stdout:
            lines.append(line)
            if "Ctrl-C stops everything" in line:
                break
        text = "".join(lines)
        assert endpoint in text, (tmp_path / "up.log").read_text()[-3000:]
        assert "dashboard" not in text                   # headless
        pids = [int(p) for p in re.findall(r"pid (\d+)", text)]
        assert len(pids) == 7             # store, world, the three UAVs of gestosa_g520, the image services (stabiliser,
        #                                   georef, tracker, fire service) in one process, the station (EMS, DACLE, TMS)
        with Blackboard(testing.client_settings(endpoint), component="tester") as board:
            present = board.presence()
            assert {("store", "store"), ("world", "gestosa_g520"), ("agent", "karma"), ("agent", "marvin"),
                    ("agent", "heron"), ("aiip", "stabiliser"), ("aiip", "georef"),
                    ("aiip", "tracker"), ("aiip", "fire"), ("ground", "ems"), ("ground", "dacle"),
                    ("ground", "tms")} <= set(present)
            assert ("station", "dashboard") not in present
            fronts = board.subscribe(keys.front("demo"), m.FireFront, Fifo(4))
            alarms = board.subscribe(keys.alarm("demo", "*"), m.Alarm, Fifo(256))
            maps = board.subscribe(keys.terrain_map("demo"), m.TerrainMap, Fifo(4))
            frame = board.subscribe(keys.frame("demo", "marvin", "ir"), m.Frame, Fifo(4))
            assert frame.recv(timeout=60).message.channel == "ir"
            motion = board.subscribe(keys.motion("demo", "marvin", "visual"), m.FrameMotion, Fifo(4))
            assert motion.recv(timeout=60).message.uav == "marvin"
            georef = board.subscribe(keys.georef("demo", "marvin", "visual"), m.GeoReference, Fifo(4))
            assert georef.recv(timeout=60).message.source.startswith("telemetry")
            fire = board.subscribe(keys.fire("demo", "marvin", "ir"), m.FireObservation, Fifo(4))
            assert fire.recv(timeout=60).message.H_ground_from_image is not None
            front = None                    # a front may first list only withheld regions (DACLE still confirming)
            while front is None and (entry := fronts.recv(timeout=120)) is not None:
                if entry.message.front_lonlat_deg:
                    front = entry.message
            assert front is not None, (tmp_path / "up.log").read_text()[-3000:]
            assert front.uavs
            terrain = maps.recv(timeout=60)
            assert terrain is not None and terrain.message.frames > 0
            # --set tms.period_s=2 reached the station (default 5): a map at the first frame past each period's end,
            # so three intervals in a row average about 2 s (with 5, over 4 s)
            later = [maps.recv(timeout=60) for _ in range(3)]
            assert all(entry is not None for entry in later)
            mean_interval_ns = (later[-1].message.stamp_ns - terrain.message.stamp_ns) / 3
            assert 1.5e9 <= mean_interval_ns < 3.5e9, mean_interval_ns
            confirmed = None                                  # the fire, ignited 10 s in, confirmed by a second UAV
            while confirmed is None and (entry := alarms.recv(timeout=60)) is not None:
                if entry.message.state == "confirmed":
                    confirmed = entry.message
            assert confirmed is not None and len(confirmed.uavs) >= 2
            board.put(keys.status("demo"), m.MissionStatus(stamp_ns=1, mission="demo", state="running"))
            deadline = time.monotonic() + 30            # the store is busy with every stream: poll its answer
            status = None
            while status is None and time.monotonic() < deadline:
                status = board.latest(keys.status("demo"), m.MissionStatus, timeout=2)
            assert status is not None and status.message.state == "running"
        proc.send_signal(signal.SIGINT)
        assert proc.wait(60) == 0
        for pid in pids:
            try:
                os.kill(pid, 0)
                alive = True
            except ProcessLookupError:
                alive = False
            assert not alive, f"process {pid} outlived comets up"
    finally:                                        # a failed assertion must not leave it all running
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            proc.wait(60)
    assert (tmp_path / "store" / "store.sqlite3").exists()


@pytest.mark.parametrize("setting, said", [
    ("nope.x=1", "no role comets up starts runs 'nope'"),
    ("tms.min_interval_s=soon", "--set tms.min_interval_s: Input should be a valid number"),
    ("fire.no_such_field=1", "--set fire.no_such_field: Extra inputs are not permitted"),
])
def test_up_refuses_a_setting_no_role_takes_before_starting_anything(tmp_path, setting, said):
    endpoint = f"tcp/127.0.0.1:{testing.free_port()}"
    done = subprocess.run([*COMETS, "up", "-l", endpoint, "--data", str(tmp_path / "store"), "--no-dashboard",
                           "--set", setting], capture_output=True, text=True, timeout=60)
    assert done.returncode == 2
    assert said in done.stderr and len(done.stderr.strip().splitlines()) == 1, done.stderr
    assert not (tmp_path / "store").exists()          # nothing started


def test_a_wildcard_listing_passes_over_queryables_that_need_parameters_quietly(board, store_factory, endpoint):
    store_factory(board)

    def geolocate(parameters: dict[str, str]) -> m.GeoPoint:
        raise ValueError("geolocate needs numeric x and y parameters, e.g. ?x=320;y=240")
    board.answer(keys.geolocate("demo", "marvin", "ir"), m.GeoPoint, geolocate)
    board.put(keys.telemetry("demo", "marvin"), testing.telemetry("marvin"))
    testing.wait_durable(board, "store", 1)
    for args in (("bb", "ls"), ("bb", "get", "comets/demo/**"), ("bb", "get", "comets/demo/**?_time=[now(-1h)..]")):
        done = comets(*args, endpoint=endpoint)
        assert done.returncode == 0, done.stderr
        assert "comets/demo/uav/marvin/telemetry" in done.stdout
        assert "geolocate" not in done.stdout + done.stderr and "refused" not in done.stderr, done.stderr
        assert "WARNING" not in done.stderr and "failed" not in done.stderr, done.stderr
    asked = comets("bb", "get", "comets/demo/aiip/marvin/ir/geolocate", endpoint=endpoint)   # asked by name
    assert asked.returncode != 0 and "geolocate needs numeric x and y" in asked.stderr


def test_a_sigterm_to_the_whole_group_stops_everything_in_order_and_loses_no_record(tmp_path):
    """As `timeout`, a container's stop or systemd end it: SIGTERM to every process of comets up's group; with
    two instances of each image service, which share the three UAVs."""
    endpoint = f"tcp/127.0.0.1:{testing.free_port()}"
    log_path = tmp_path / "up.log"
    proc = subprocess.Popen([*COMETS, "up", "-l", endpoint, "--data", str(tmp_path / "store"), "--no-dashboard",
                             "--workers", "2"],
                            stdout=subprocess.PIPE, stderr=log_path.open("w"), text=True, start_new_session=True,
                            env={**os.environ, "COMETS_LOG": "INFO"})
    try:
        text = ""
        for line in proc.stdout:
            text += line
            if "Ctrl-C stops everything" in line:
                break
        pids = [int(p) for p in re.findall(r"pid (\d+)", text)]
        assert len(pids) == 8, log_path.read_text()[-3000:]                   # a second image services' process
        assert "aiip services 2" in text
        with Blackboard(testing.client_settings(endpoint), component="tester") as board:
            shared = instances(board)
            assert {name: len(ids) for (role, name), ids in shared.items()} == \
                {"stabiliser": 2, "georef": 2, "tracker": 2, "fire": 2}
            stabilised = board.subscribe(keys.motion("demo", "*", "*"), m.FrameMotion, Fifo(256))
            writers: dict[str, set[str]] = {}
            while len(writers) < 3 and (entry := stabilised.recv(timeout=60)) is not None:
                writers.setdefault(entry.message.uav, set()).add(entry.writer)
            served = assign(shared[("aiip", "stabiliser")], ["karma", "marvin", "heron"])
            assert {uav: {served[uav]} for uav in writers} == writers         # 2 + 1: both instances at work

            victim = int(re.search(r"aiip services 1\s+pid (\d+)", text).group(1))
            os.kill(victim, signal.SIGKILL)                  # an instance dies: the mission goes on
            deadline = time.monotonic() + 90
            while len(again := instances(board).get(("aiip", "stabiliser"), {})) < 2 or \
                    set(again) == set(shared[("aiip", "stabiliser")]):
                assert proc.poll() is None and time.monotonic() < deadline, log_path.read_text()[-3000:]
            assert "aiip services 1 stopped (code -9); started again" in log_path.read_text()
            writers = {}                                     # the restarted instance and the survivor
            while len(writers) < 3 and (entry := stabilised.recv(timeout=60)) is not None:
                if entry.writer in again:
                    writers.setdefault(entry.message.uav, set()).add(entry.writer)
            assert set(writers) == {"karma", "marvin", "heron"}                # every UAV still served
            pids.append(int(re.findall(r"started aiip services 1 again \(pid (\d+)", log_path.read_text())[0]))
            fronts = board.subscribe(keys.front("demo"), m.FireFront, Fifo(4))
            assert fronts.recv(timeout=120) is not None        # EMS has put records that must reach the disk
            alarms = board.subscribe(keys.alarm("demo", "*"), m.Alarm, Fifo(64))
            assert alarms.recv(timeout=60) is not None          # and DACLE one this moment, not yet on disk
            os.killpg(proc.pid, signal.SIGTERM)
        assert proc.wait(30) == 0, log_path.read_text()[-3000:]    # 3-4 s here (issue 21 asks 10: once over it)
        for pid in pids:
            with pytest.raises(ProcessLookupError):
                os.kill(pid, 0)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(10)
    log = log_path.read_text()
    assert "not confirmed on disk" not in log and "ignored SIGINT" not in log
    assert "ems: " in log                                      # its summary: it stopped by itself, records done
