"""The second attack on the running system (docs/RELIABILITY.md, "Attacks tried"): each finding reproduced
against real processes (a router with access control, a store, the dashboard, the stabiliser, an agent),
and what each now gets."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
import urllib.error
import urllib.request
from collections import Counter

import msgpack
import numpy as np
import pytest
from websockets.exceptions import InvalidStatus
from websockets.sync.client import connect as ws_connect

from bbcs import codec, keys, messages as m, testing
from bbcs.board import Blackboard
from bbcs.delivery import Fifo
from bbcs.durable import put_durable
from bbcs.errors import AccessDenied, InvalidKeyError, SessionError
from bbcs.settings import Settings, ZenohSettings
from ground_segment.control import send_command
from tests.bbcs.test_access import credentials, secured  # noqa: F401  (the fixture)
from tests.test_faults import wait_listening
from uav_agents.agent import Agent
from uav_agents.scenario import load_scenario

YEAR_2100_NS = 4_102_444_800 * 10**9


def comets_process(*argv: str, env: dict | None = None) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "bbcs", *argv], env={**os.environ, **(env or {})},
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)


def reports_until(subscription, wanted: set[tuple[str, str]], timeout: float = 30.0) -> Counter:
    """(component, kind) → the highest count reported, read until every wanted pair came (or ``timeout``)."""
    got: Counter = Counter()
    deadline = time.monotonic() + timeout
    while not wanted <= set(got) and (entry := subscription.recv(timeout=max(0.1, deadline - time.monotonic()))):
        which = (entry.message.component, entry.message.kind)
        got[which] = max(got[which], entry.message.count)
    return got


# -- 1. the store writes on behalf of nobody ------------------------------------------------------------

def test_a_record_carried_by_a_durability_query_is_not_stored_but_reported(secured, tmp_path):
    board_as, endpoint, folder = secured
    ground = board_as("ground")
    reports = ground.subscribe(keys.errors("demo", "*"), m.ErrorReport, Fifo(64))
    store = comets_process("store", "--data", str(tmp_path / "store"), "-e", endpoint,
                           env=credentials(folder, "store"))
    try:
        assert ground.wait_for_presence("store", "store", 60), store.stderr.read() if store.poll() else ""
        aiip = board_as("aiip")
        forged = [
            (keys.status("demo"), m.MissionStatus(stamp_ns=YEAR_2100_NS, mission="demo", state="aborted")),
            (keys.alarm("demo", "forged"), m.Alarm(stamp_ns=YEAR_2100_NS, alarm_id="forged", state="confirmed",
                                                   position_enu_m=(0, 0, 0), lat_deg=40.1, lon_deg=-8.2,
                                                   cov_m2=np.eye(2), first_detected_ns=1)),
            (keys.front("demo"), m.FireFront(stamp_ns=YEAR_2100_NS, front_lonlat_deg=[], burnt_lonlat_deg=np.zeros((0, 2)))),
            (keys.status("other"), m.MissionStatus(stamp_ns=YEAR_2100_NS, mission="other", state="aborted")),
        ]
        answers = []
        for key, message in forged:                      # the attack: the record as the query's payload
            timestamp = aiip.session.new_timestamp()
            selector = (f"{keys.durable('demo', '*')}?key={key};t={timestamp.get_time_as_ntp64().as_nanos()};"
                        f"id={bytes(timestamp.get_id()).hex()};wait=1")
            for reply in aiip.session.get(selector, payload=codec.encode(message),
                                          encoding=codec.encoding_of(type(message)), timeout=10):
                answers.append(codec.decode(reply.ok.payload.to_bytes(), m.DurableReceipt))
        assert len(answers) == len(forged) and not any(a.durable for a in answers)
        with pytest.raises(AccessDenied, match="user 'aiip' may not write comets/demo/mission/status"):
            aiip.put(keys.status("demo"), forged[0][1])   # the client refuses it before the router drops it
        aiip.session.put(keys.status("demo"), codec.encode(forged[0][1]))    # raw: the router drops it

        genuine = m.MissionStatus(stamp_ns=time.time_ns(), mission="demo", state="running")
        assert put_durable(ground, keys.status("demo"), genuine) == ("store",)
        stored = ground.get(keys.status("demo"), m.MissionStatus)
        assert [e.message.state for e in stored] == [m.MissionState.RUNNING]
        for key in (keys.alarm("demo", "*"), keys.front("demo")):
            assert ground.get(key) == []
        got = reports_until(reports, {("store", "refused_write")})
        print(f"{len(forged)} forged records in durability queries: none stored, reports {dict(got)}")
        assert got[("store", "refused_write")] >= 1
    finally:
        store.terminate()
        store.wait(20)


def test_a_record_the_put_missed_reaches_a_late_store_by_a_put_again(board_factory, store_factory):
    writer = board_factory("writer")
    watcher = board_factory("watcher")
    seen = watcher.subscribe(keys.alarm("demo", "*"), m.Alarm, Fifo(16))
    alarm = m.Alarm(stamp_ns=time.time_ns(), alarm_id="a7", state="detected", position_enu_m=(1, 2, 0),
                    lat_deg=40.1, lon_deg=-8.2, cov_m2=np.eye(2), first_detected_ns=1)
    assert watcher.wait_for_subscribers(keys.alarm("demo", "a7"))
    done: list[tuple[str, ...]] = []
    thread = threading.Thread(target=lambda: done.append(put_durable(writer, keys.alarm("demo", "a7"), alarm,
                                                                      timeout=60, resend_s=1.0)))
    thread.start()                                       # no store yet: the first put reaches none
    assert seen.recv(timeout=20) is not None
    store_factory(watcher)
    thread.join(60)
    assert done == [("store",)]
    assert seen.recv(timeout=1.0) is None and seen.repeated >= 1     # the put again reached the watcher once


# -- 2, 3. the dashboard: long names, foreign pages, big bodies, NaN ----------------------------------

def http(url: str, body: bytes | None = None, headers: dict | None = None) -> tuple[int, dict]:
    request = urllib.request.Request(url, data=body, headers={"Content-Type": "application/json", **(headers or {})})
    try:
        with urllib.request.urlopen(request, timeout=30) as answer:
            return answer.status, json.loads(answer.read() or b"{}")
    except urllib.error.HTTPError as error:
        return error.code, json.loads(error.read() or b"{}")


@pytest.fixture
def dashboard_process(endpoint, board_factory):
    """``comets dashboard`` as its own process (``start(*flags)``); yields its URL."""
    started: list[subprocess.Popen] = []

    def start(*flags: str) -> tuple[str, subprocess.Popen]:
        port = testing.free_port()
        process = comets_process("dashboard", "--port", str(port), *flags, "-e", endpoint)
        started.append(process)
        assert wait_listening(port), process.stderr.read() if process.poll() is not None else "no dashboard"
        return f"http://127.0.0.1:{port}", process
    yield start
    for process in started:
        if process.poll() is None:
            process.kill()
        process.wait(10)


def test_the_dashboard_refuses_a_huge_uav_name_and_still_answers_and_stops(dashboard_process, board_factory):
    url, process = dashboard_process()
    errors = board_factory("watcher").subscribe(keys.errors("demo", "dashboard"), m.ErrorReport, Fifo(16))
    status, answer = http(url + "/api/command", json.dumps({"uav": "k" * 70_000, "verb": "hold"}).encode())
    assert status == 422 and "at most 64 characters" in answer["detail"]
    status, answer = http(url + "/api/command", b'{"uav": "heron", "verb": "hold", "wait_s": NaN}')
    assert status == 422 and "wait_s" in answer["detail"]
    status, answer = http(url + "/api/command", b'{"uav": "heron", "verb": "hold", "x": "' + b"y" * 300_000 + b'"}')
    assert status == 413
    status, answer = http(url + "/api/command", json.dumps({"uav": "heron", "verb": "hold", "wait_s": 1}).encode())
    assert status == 503 and "nobody listens" in answer["detail"]      # the session is fine
    assert http(url + "/api/state")[0] == 200
    assert errors.recv(timeout=20).message.kind in ("invalid_command", "invalid_request", "refused_request")
    process.send_signal(signal.SIGTERM)
    assert process.wait(20) == 0


def test_a_foreign_page_can_neither_command_nor_watch(dashboard_process):
    url, _ = dashboard_process()
    command = json.dumps({"uav": "heron", "verb": "goto", "target_enu_m": [0, 0, -500], "wait_s": 1}).encode()
    for headers, refused in (({"Origin": "http://evil.example"}, 403), ({"Host": "evil.example"}, 421),
                             ({"Host": "evil.example:80", "Origin": "http://evil.example:80"}, 421)):
        status, answer = http(url + "/api/command", command, headers)
        assert status == refused, (headers, status, answer)
        assert http(url + "/api/state", headers=headers)[0] == refused
    with pytest.raises(InvalidStatus) as refusal:
        ws_connect(url.replace("http", "ws") + "/ws", origin="http://evil.example", open_timeout=20)
    assert refusal.value.response.status_code == 403
    own = url.replace("http://", "")
    assert http(url + "/api/command", command, {"Origin": url})[0] == 503            # its own page passes
    with ws_connect(url.replace("http", "ws") + "/ws", origin=url, open_timeout=20) as socket:
        assert json.loads(socket.recv(timeout=20)) == {"mission": "demo"}
    assert http(f"http://localhost:{own.split(':')[1]}/api/state")[0] == 200


def test_beyond_loopback_commands_need_the_token(dashboard_process):
    url, _ = dashboard_process("--host", "0.0.0.0", "--token", "s3cret-token")
    command = json.dumps({"uav": "heron", "verb": "hold", "wait_s": 1}).encode()
    assert http(url + "/api/command", command)[0] == 401
    assert http(url + "/api/command", command, {"X-Comets-Token": "wrong"})[0] == 401
    assert http(url + "/api/command", command, {"X-Comets-Token": "s3cret-token"})[0] == 503
    assert http(url + "/api/state")[0] == 200                          # watching needs no token


# -- 4. decompression bombs and invented cameras ---------------------------------------------------------

def rss_mb(pid: int) -> float:
    with open(f"/proc/{pid}/status") as status:
        return next(int(line.split()[1]) for line in status if line.startswith("VmRSS")) / 1024


def test_bomb_frames_are_refused_before_decoding_and_cameras_are_bounded(board_factory, endpoint):
    attacker, watcher = board_factory("attacker"), board_factory("watcher")
    reports = watcher.subscribe(keys.errors("demo", "stabiliser"), m.ErrorReport, Fifo(256))
    stabiliser = comets_process("services", "run", "stabiliser", "-e", endpoint)
    try:
        assert watcher.wait_for_presence("aiip", "stabiliser", 60)
        before = rss_mb(stabiliser.pid)
        bomb = testing.png_bomb(20000, 20000)
        body = msgpack.unpackb(codec.encode(testing.frame("karma", "visual")), raw=False)
        for k in range(5):                                 # each under a camera name of its own
            attacker.session.put(keys.frame("demo", "karma", f"bomb{k}"), msgpack.packb(
                {**body, "camera": f"bomb{k}", "seq": k, "data": bomb, "width_px": 20000, "height_px": 20000},
                use_bin_type=True))
        for k in range(12):                                # twelve cameras of one UAV: eight are admitted
            attacker.put(keys.frame("demo", "kite", f"cam{k}"), testing.frame("kite", f"cam{k}", seq=k))
        got = reports_until(reports, {("stabiliser", "invalid"), ("stabiliser", "too_many_streams")})
        grown = rss_mb(stabiliser.pid) - before
        print(f"5 bomb frames of {len(bomb)} bytes declaring 20000 x 20000: refused, the stabiliser grew "
              f"{grown:.1f} MB; 12 cameras of one UAV: reports {dict(got)}")
        assert got[("stabiliser", "invalid")] >= 1 and got[("stabiliser", "too_many_streams")] >= 1
        assert grown < 50
        assert stabiliser.poll() is None
    finally:
        stabiliser.kill()
        stabiliser.wait(10)


# -- 5. commands outside the envelope ---------------------------------------------------------------------

def test_impossible_commands_are_rejected_with_the_reason(board_factory):
    agent = Agent(board_factory("agent-heron"), load_scenario("gestosa_g520"), "heron", duration_s=120.0)
    thread = threading.Thread(target=agent.run, daemon=True)
    thread.start()
    station = board_factory("station")
    try:
        assert station.wait_for_presence("agent", "heron", 30)
        cases = [((1e300, 0.0, 50.0), "outside the mission area"),       # the ground is 6 m up at north 50
                 ((50.0, 50.0, -500.0), "height -506 m above the ground is outside"),
                 ((50.0, 50.0, 5000.0), "height 4994 m above the ground is outside"), ((60.0, 40.0, 30.0), None)]
        for k, (target, refusal) in enumerate(cases):
            sent = send_command(station, m.Command(stamp_ns=time.time_ns(), uav="heron", verb="goto",
                                                   command_id=f"g{k}", issuer="tester", target_enu_m=target), 20)
            assert sent.ack is not None
            if refusal is None:
                assert sent.ack.status is m.AckStatus.APPLIED and "flying to (60.0, 40.0, 30.0)" in sent.ack.reason
            else:
                assert sent.ack.status is m.AckStatus.REJECTED and refusal in sent.ack.reason, sent.ack.reason
        sent = send_command(station, m.Command(stamp_ns=time.time_ns(), uav="heron", verb="look_at", command_id="l1",
                                               issuer="tester", target_enu_m=(50, 50, 0), dwell_s=1e9), 20)
        assert sent.ack.status is m.AckStatus.REJECTED and "longer than 600 s" in sent.ack.reason
    finally:
        agent.stop()
        thread.join(30)


# -- 6. command lines: one clear line, a non-zero exit, no traceback ---------------------------------------

def _mission_with(tmp_path, standoff: str):
    path = tmp_path / "mission.yaml"
    path.write_text("mission: demo\narea_m: [0, 0, 100, 100]\ntargets: [{name: t, enu_m: [50, 50]}]\n"
                    f"uavs: [{{name: marvin, kind: helicopter, role: close_view, altitude_m: 40, target: t, "
                    f"standoff_m: {standoff}}}]\n")
    return path


def _scenario_with(tmp_path, **changes):
    import yaml

    data = yaml.safe_load(load_scenario("gestosa_g520").model_dump_json())
    for dotted, value in changes.items():
        where = data
        *path, last = dotted.split(".")
        for part in path:
            where = where[int(part)] if part.isdigit() else where[part]
        where[last] = value
    path = tmp_path / "scenario.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


CLI_CASES = {
    "plan: infinite standoff": lambda t: ["plan", str(_mission_with(t, ".inf")), "--dry-run"],
    "plan: a binary file": lambda t: ["plan", str(_write(t / "m.yaml", bytes(range(256)) * 4)), "--dry-run"],
    "plan: invalid UTF-8": lambda t: ["plan", str(_write(t / "m.yaml", b"mission: d\xe9mo\n")), "--dry-run"],
    "agent: a binary scenario": lambda t: ["agent", "--uav", "marvin", "--scenario",
                                           str(_write(t / "s.yaml", bytes(range(256))))],
    "agent: a folder as scenario": lambda t: ["agent", "--uav", "marvin", "--scenario", str(t)],
    "agent: an inverted fire plot": lambda t: ["agent", "--uav", "marvin", "--scenario",
                                               str(_scenario_with(t, **{"fire.plot_m": [100, 100, 0, 0]}))],
    "agent: a 58 TiB terrain": lambda t: ["agent", "--uav", "marvin", "--scenario", str(_scenario_with(
        t, **{"terrain.extent_m": [-1e6, -1e6, 1e6, 1e6], "terrain.resolution_m_per_px": 0.001}))],
    "agent: ignition off the terrain": lambda t: ["agent", "--uav", "marvin", "--scenario", str(_scenario_with(
        t, **{"fire.plot_m": [0, 0, 1000, 100], "fire.ignition_line_m": [[900, 5], [900, 95]]}))],
    "agent: a start 1e300 m away": lambda t: ["agent", "--uav", "marvin", "--scenario", str(_scenario_with(
        t, **{"vehicles.1.start_enu_m": [1e300, 0, 45]}))],
    "bb put: 100,000-deep JSON": lambda t: ["bb", "put", "comets/demo/mission/status", "--schema", "MissionStatus",
                                            "--json", "-", "<", "[" * 100_000 + "]" * 100_000],
    "stabilise: --out an existing file": lambda t: ["aiip", "stabilise", str(_frames(t)), "--out",
                                                    str(_write(t / "taken", b"x"))],
    "stabilise: a text file as video": lambda t: ["aiip", "stabilise", str(_write(t / "v.mp4", b"hello\n" * 100)),
                                                  "--out", str(t / "out")],
    "stabilise: an empty folder": lambda t: ["aiip", "stabilise", str(_mkdir(t / "empty")), "--out", str(t / "out")],
    "fire-mask: --out under a missing folder": lambda t: ["aiip", "fire-mask", str(_frames(t) / "f0.png"),
                                                          "--out", "/nonexistent-comets/deeper/mask.png"],
    "homography: a decompression bomb": lambda t: ["aiip", "homography", str(_write(t / "b.png", testing.png_bomb())),
                                                   str(_frames(t) / "f0.png")],
    "geolocate: a decompression bomb": lambda t: ["aiip", "geolocate", "--image",
                                                  str(_write(t / "b.png", testing.png_bomb())), "--pixel", "1,1"],
}


def _write(path, data: bytes):
    path.write_bytes(data)
    return path


def _mkdir(path):
    path.mkdir()
    return path


def _frames(tmp_path):
    import cv2

    folder = tmp_path / "frames"
    folder.mkdir(exist_ok=True)
    cv2.imwrite(str(folder / "f0.png"), np.random.default_rng(0).integers(0, 255, (120, 160, 3), dtype=np.uint8))
    return folder


@pytest.mark.parametrize("case", list(CLI_CASES))
def test_a_bad_command_line_gets_one_clear_line(case, tmp_path, endpoint):
    argv = CLI_CASES[case](tmp_path)
    stdin = argv.pop() if argv[-2] == "<" else None       # "<", text: given on standard input
    if stdin is not None:
        argv.pop()
    if argv[0] in ("agent", "bb"):
        argv += ["-e", endpoint]
    done = subprocess.run([sys.executable, "-m", "bbcs", *argv], capture_output=True, text=True, timeout=120,
                          input=stdin)
    lines = [line for line in done.stderr.splitlines() if line.strip()]
    assert done.returncode != 0, (case, done.stderr[-500:])
    assert "Traceback" not in done.stderr, (case, done.stderr[-2000:])
    assert lines and lines[-1].startswith("error: "), (case, done.stderr[-500:])
    print(f"{case}: exit {done.returncode}: {lines[-1][:160]}")


# -- 7. the store answers any time range, and bounds what errors/ may make it keep ----------------------

def test_the_store_answers_extreme_time_ranges(board_factory, store_factory):
    board = board_factory()
    store_factory(board)
    board.put(keys.telemetry("demo", "karma"), testing.telemetry("karma", east_m=3.0))
    testing.wait_durable(board, "store", 1)
    selector = keys.telemetry("demo", "karma")
    for window in ("[0001-01-01T00:00:00Z..9999-12-31T23:59:59Z]", "[now(-1h);2h]", "[now(-1h);2h];x=1",
                   "[now(-99999999999999w)..now(99999999999999w)]", "]..["):
        errors: list[str] = []
        found = board.get(f"{selector}?_time={window}", m.Telemetry, errors=errors)
        assert errors == [] and [e.message.position_enu_m[0] for e in found] == [3.0], window
    errors = []
    assert board.get(f"{selector}?_time=[now(-1{'9' * 400}h)..]", errors=errors) == [] and errors


def test_error_reports_are_bounded_in_keys_and_history(board_factory, store_factory):
    board = board_factory()
    store_factory(board, "store", None, "--max-error-keys", "5", "--error-history", "3")
    for k in range(12):
        component = f"c{k}"
        for n in range(1 if k else 10):
            board.put(keys.errors("demo", component), m.ErrorReport(stamp_ns=time.time_ns(), component=component,
                                                                      key="x", kind="invalid", reason=f"{n}"))
    own = keys.errors("demo", "store")
    deadline = time.monotonic() + 30                  # until the store's own report of the refusals is in it
    while board.latest(own, m.ErrorReport) is None and time.monotonic() < deadline:
        pass
    kept = {e.key for e in board.get(keys.errors("demo", "*"), m.ErrorReport)}
    history = board.get(f"{keys.errors('demo', 'c0')}?_time=[..]", m.ErrorReport)
    print(f"12 components reported errors, 10 reports from one: the store kept {len(kept)} error keys "
          f"({sorted(kept)}), {len(history)} reports of c0")
    assert len(kept - {own}) == 5 and keys.errors("demo", "c11") not in kept
    assert own in kept                                           # it said so, under its own key
    assert len(history) <= 4                                     # 3, trimmed once 10 % over


# -- 8. refusals that say what to fix -----------------------------------------------------------------------

def test_a_wrong_password_and_a_router_that_is_down_are_told_apart(secured):
    board_as, endpoint, _ = secured
    with pytest.raises(SessionError, match="refused this client: a wrong user name or password for user 'uav-karma'"):
        board_as("uav-karma", "not-its-password")
    down = f"tcp/127.0.0.1:{testing.free_port()}"
    with pytest.raises(SessionError, match=f"no router answers at {down}"):
        Blackboard(Settings(zenoh=ZenohSettings(mode="client", connect=[down]))).open()


def test_bb_put_outside_the_users_rights_exits_non_zero(secured):
    _, endpoint, folder = secured
    env = {**os.environ, **credentials(folder, "aiip")}
    done = subprocess.run([sys.executable, "-m", "bbcs", "bb", "put", keys.status("demo"), "--schema", "MissionStatus",
                           "--json", '{"mission": "demo", "state": "running"}', "-e", endpoint],
                          capture_output=True, text=True, timeout=60, env=env)
    assert done.returncode == 2 and "user 'aiip' may not write comets/demo/mission/status" in done.stderr
    assert "put MissionStatus" not in done.stderr


def test_keys_and_selectors_have_a_length_limit():
    with pytest.raises(InvalidKeyError, match="at most 64"):
        keys.command("demo", "k" * 70_000, "hold")
    with pytest.raises(InvalidKeyError, match="keys are at most 512"):
        keys.parse("comets/demo/truth/" + "/".join(["abcdefgh"] * 80))
    with pytest.raises(InvalidKeyError, match="parameters"):
        keys.validate_selector("comets/demo/**?x=" + "y" * 5000)
