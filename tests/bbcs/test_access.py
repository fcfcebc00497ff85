"""Authentication and access control on a real router process (`comets router --access`): bad credentials
refused, each UAV confined to its own keys and its own commands."""

from __future__ import annotations

import os
import subprocess
import sys
import threading

import pytest

from bbcs import codec, keys, messages as m, testing
from bbcs.access import policy, users
from bbcs.board import Blackboard
from bbcs.delivery import Callback, Fifo
from bbcs.errors import SessionError
from bbcs.settings import Settings, ZenohSettings
from tests.test_faults import wait_listening


def credentials(folder, user: str) -> dict[str, str]:
    return dict(line.split("=", 1) for line in (folder / f"{user}.env").read_text().split())


@pytest.fixture
def secured(tmp_path):
    """A router enforcing the users and rules of `comets access init` for karma and marvin."""
    folder = tmp_path / "access"
    init = subprocess.run([sys.executable, "-m", "bbcs", "access", "init", "--out", str(folder), "--uav", "karma",
                           "--uav", "marvin"], capture_output=True, text=True, timeout=60)
    assert init.returncode == 0, init.stderr
    assert oct(folder.stat().st_mode & 0o777) == "0o700" and oct((folder / "credentials.txt").stat().st_mode & 0o777) == "0o600"
    port = testing.free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    router = subprocess.Popen([sys.executable, "-m", "bbcs", "router", "-l", endpoint, "--access", str(folder)],
                              stderr=subprocess.PIPE, text=True)
    assert wait_listening(port), router.stderr.read() if router.poll() is not None else "no router"
    opened: list[Blackboard] = []

    def board_as(user: str | None, password: str | None = None) -> Blackboard:
        if user is not None and password is None:
            password = credentials(folder, user)["COMETS_ZENOH__PASSWORD"]
        settings = Settings(zenoh=ZenohSettings(mode="client", connect=[endpoint], user=user, password=password))
        board = Blackboard(settings, component=(user or "anonymous").replace("uav-", "")).open()
        opened.append(board)
        return board
    yield board_as, endpoint, folder
    for board in opened:
        board.close()
    router.terminate()
    router.wait(20)


def test_bad_or_missing_credentials_are_refused(secured):
    board_as, _, _ = secured
    for user, password in (("uav-karma", "not-its-password"), ("nobody", "x"), (None, None)):
        with pytest.raises(SessionError, match="cannot join the key space"):
            board_as(user, password)
    assert board_as("uav-karma").session is not None                 # its own password works


def test_a_uav_writes_only_under_its_own_keys_and_gets_only_its_own_commands(secured):
    board_as, _, _ = secured
    ground, karma, karma_too = board_as("ground"), board_as("uav-karma"), board_as("uav-karma")
    seen = ground.subscribe(keys.mission_root("demo"), None, Fifo(64))
    arrivals: list[tuple[str, bool]] = []
    arrived = threading.Event()

    def on_presence(role: str, name: str, alive: bool) -> None:
        arrivals.append((name, alive))
        if name == "karma":
            arrived.set()
    ground.watch_presence(on_presence, role="agent")
    orders: list[str] = []
    ordered = threading.Event()

    def on_command(entry) -> None:
        orders.append(entry.message.command_id)
        if entry.message.command_id == "to-karma":
            ordered.set()
    for uav in ("karma", "marvin"):            # its own commands, and (refused: a wildcard would be too) marvin's
        karma.subscribe(f"{keys.ROOT}/demo/uav/{uav}/cmd/*", m.Command, Callback(on_command, direct=True))
    assert ground.wait_for_subscribers(keys.command("demo", "karma", "hold"))

    # in order, from one session: had the first got through, it would arrive before the last
    # raw puts, as a client that does not check its rights itself (Blackboard.put raises AccessDenied)
    karma_too.session.put(keys.telemetry("demo", "marvin"), codec.encode(testing.telemetry("marvin")))  # dropped
    karma_too.session.put(keys.command("demo", "karma", "goto"), codec.encode(m.Command(   # orders to itself: dropped
        stamp_ns=1, uav="karma", verb="goto", command_id="self", issuer="karma", target_enu_m=(0, 0, 0))))
    karma_too.put(keys.telemetry("demo", "karma"), testing.telemetry("karma"))
    entry = seen.recv(timeout=20)
    assert entry is not None and entry.key == keys.telemetry("demo", "karma")

    for uav in ("marvin", "karma"):
        ground.put(keys.command("demo", uav, "hold"), m.Command(stamp_ns=1, uav=uav, verb="hold",
                                                                command_id=f"to-{uav}", issuer="ground"))
    assert ordered.wait(20) and orders == ["to-karma"]                          # marvin's never reached it

    karma.declare_presence("agent", "marvin")                                   # posing as another UAV: dropped
    karma.declare_presence("agent", "karma")
    assert arrived.wait(20) and ("marvin", True) not in arrivals


def test_an_agent_runs_with_its_own_user(secured, tmp_path):
    board_as, endpoint, folder = secured
    ground = board_as("ground")
    telemetry = ground.subscribe(keys.telemetry("demo", "karma"), m.Telemetry, Fifo(16))
    frames = ground.subscribe(keys.frame("demo", "karma", "visual"), m.Frame, Fifo(4))
    agent = subprocess.Popen([sys.executable, "-m", "bbcs", "agent", "--uav", "karma", "--scenario", "gestosa_g520",
                              "--duration", "30", "-e", endpoint, "--mode", "client"],
                             env={**os.environ, **credentials(folder, "uav-karma")}, stderr=subprocess.DEVNULL)
    try:
        assert ground.wait_for_presence("agent", "karma", 60)
        assert telemetry.recv(timeout=30) is not None and frames.recv(timeout=30) is not None
    finally:
        agent.kill()
        agent.wait(10)


def test_every_user_has_a_subject_and_nobody_but_admin_writes_everywhere():
    rules = policy("demo", ["karma"])
    assert rules["default_permission"] == "deny"
    assert [s["id"] for s in rules["subjects"]] == users(["karma"])
    wide = {r["id"] for r in rules["rules"] if "ingress" in r["flows"] and "put" in r["messages"]
            and "comets/demo/**" in r["key_exprs"]}
    assert wide == {"admin:all"}
