"""The secured deployment of docker-compose.yml, as processes on loopback: `comets secrets` writes users,
rules, certificates and the router's configuration; the router runs from that file; every role runs as
its own user over mutual TLS, and the system works with only the rights each role is given."""

from __future__ import annotations

import os
import subprocess
import sys

import yaml

from bbcs import keys, messages as m, testing
from bbcs.board import Blackboard
from bbcs.delivery import Fifo
from bbcs.settings import Settings, ZenohSettings
from tests.test_deploy import COMPOSE
from tests.test_faults import Processes, wait_listening


def env_of(path) -> dict[str, str]:
    return dict(line.split("=", 1) for line in path.read_text().split())


def test_every_role_works_as_its_own_user_over_mutual_tls(tmp_path):
    secrets = tmp_path / "secrets"
    port = testing.free_port()
    endpoint = f"tls/localhost:{port}"
    made = subprocess.run([sys.executable, "-m", "bbcs", "secrets", "--out", str(secrets), "--uav", "karma",
                           "--uav", "marvin", "--uav", "heron", "--mounted-at", str(secrets), "--listen", endpoint],
                          capture_output=True, text=True, timeout=60)
    assert made.returncode == 0, made.stderr
    token = (secrets / "access" / "dashboard.env").read_text().strip().split("=", 1)
    assert token[0] == "COMETS_DASHBOARD_TOKEN" and len(token[1]) >= 20 and f"#token={token[1]}" in made.stdout
    processes = Processes(tmp_path)
    services = {name: s for name, s in COMPOSE["services"].items() if name not in ("router", "dashboard")}
    try:
        processes.start("router", "router", "-c", str(secrets / "router.json5"))
        assert wait_listening(port)
        for name, service in services.items():          # what the compose file runs, as whom it says
            user = env_files(service)[0].removesuffix(".env")
            argv = [arg.replace("${COMETS_SCENARIO:-gestosa_g520}", "gestosa_g520") for arg in service["command"]]
            if name == "store":
                argv = ["store", "--data", str(tmp_path / "store")]
            env = {**os.environ, **env_of(secrets / "access" / f"{user}.env"), "COMETS_ZENOH__MODE": "client",
                   "COMETS_ZENOH__CONNECT": f'["{endpoint}"]', "COMETS_ZENOH__TLS": str(secrets / "certs")}
            process = subprocess.Popen([sys.executable, "-m", "bbcs", *argv], env=env, stdout=subprocess.DEVNULL,
                                       stderr=(tmp_path / f"{name}.log").open("w"))
            processes.started.append(process)
        ground = env_of(secrets / "access" / "ground.env")
        settings = Settings(zenoh=ZenohSettings(mode="client", connect=[endpoint], tls=secrets / "certs",
                                                user="ground", password=ground["COMETS_ZENOH__PASSWORD"]))
        with Blackboard(settings, component="operator") as board:
            for role, name in (("store", "store"), ("world", "gestosa_g520"), ("agent", "karma"),
                               ("agent", "marvin"), ("agent", "heron"), ("aiip", "stabiliser"), ("aiip", "georef"),
                               ("aiip", "fire"), ("aiip", "tracker"), ("ground", "ems"), ("ground", "dacle"),
                               ("ground", "tms")):
                assert board.wait_for_presence(role, name, 90), f"{role} {name}: see {tmp_path}"
            for key, model in ((keys.stabilised("demo", "marvin", "visual"), m.StabilisedFrame),
                               (keys.georef("demo", "marvin", "visual"), m.GeoReference),
                               (keys.fire("demo", "marvin", "ir"), m.FireObservation),
                               (keys.terrain_map("demo"), m.TerrainMap)):
                with board.subscribe(key, model, Fifo(4)) as stream:
                    assert stream.recv(timeout=90) is not None, f"nothing on {key}: see {tmp_path}"
            stored = None
            for _ in range(15):                                  # the store answers the operator's query
                stored = stored or board.latest(keys.telemetry("demo", "karma"), m.Telemetry, timeout=2)
            assert stored is not None
    finally:
        processes.stop_all()


def env_files(service: dict) -> list[str]:
    files = service.get("env_file", [])
    return [f.rsplit("/", 1)[1] for f in ([files] if isinstance(files, str) else files)]


def test_the_compose_file_runs_each_service_as_the_user_of_its_role():
    users = {name: env_files(s)[0] for name, s in COMPOSE["services"].items() if "env_file" in s}
    assert env_files(COMPOSE["services"]["dashboard"])[1] == "dashboard.env"        # its command token
    assert {name: u for name, u in users.items() if name.startswith("agent-")} == {
        "agent-karma": "uav-karma.env", "agent-marvin": "uav-marvin.env", "agent-heron": "uav-heron.env"}
    assert users["aiip"] == "aiip.env"                                                # the image services
    assert {users[s] for s in ("station", "dashboard")} == {"ground.env"}              # EMS, DACLE, TMS
    assert users["store"] == "store.env" and users["world"] == "world.env"
    router = COMPOSE["services"]["router"]
    assert router["command"] == ["-c", "/secrets/router.json5"] and "env_file" not in router
    assert yaml.safe_load(COMPOSE["x-comets"]["environment"]["COMETS_ZENOH__CONNECT"]) == ["tls/router:7447"]
