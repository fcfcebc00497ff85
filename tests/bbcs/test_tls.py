"""Mutual TLS between hosts: `comets certs` makes the authority and certificates, a router process checks
every client's certificate, and the users and rules of `comets access` still apply."""

from __future__ import annotations

import subprocess
import sys

import pytest

from bbcs import codec, keys, messages as m, testing
from bbcs.board import Blackboard
from bbcs.cli.certificates import make_certificates
from bbcs.delivery import Fifo
from bbcs.errors import SessionError
from bbcs.settings import Settings, ZenohSettings
from tests.bbcs.test_access import credentials
from tests.test_faults import wait_listening


def comets(*argv: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "bbcs", *argv], capture_output=True, text=True, timeout=60)


def test_only_clients_with_a_certificate_of_the_authority_and_a_password_join(tmp_path):
    certs, access = tmp_path / "certs", tmp_path / "access"
    assert comets("certs", "--out", str(certs), "--host", "localhost", "--uav", "karma").returncode == 0
    assert comets("access", "init", "--out", str(access), "--uav", "karma").returncode == 0
    port = testing.free_port()
    endpoint = f"tls/localhost:{port}"
    router = subprocess.Popen([sys.executable, "-m", "bbcs", "router", "-l", endpoint, "--tls", str(certs),
                               "--access", str(access)], stderr=subprocess.DEVNULL)
    opened = []

    def board_as(user: str, folder=certs, tls_name: str | None = None) -> Blackboard:
        settings = Settings(zenoh=ZenohSettings(
            mode="client", connect=[endpoint], user=user, tls=folder, tls_name=tls_name,
            password=credentials(access, user)["COMETS_ZENOH__PASSWORD"]))
        board = Blackboard(settings, component="tester").open()
        opened.append(board)
        return board
    try:
        assert wait_listening(port)
        ground, karma = board_as("ground"), board_as("uav-karma")
        seen = ground.subscribe(keys.telemetry("demo", "*"), m.Telemetry, Fifo(8))
        assert karma.wait_for_subscribers(keys.telemetry("demo", "karma"), 20)
        karma.session.put(keys.telemetry("demo", "marvin"), codec.encode(testing.telemetry("marvin")))  # not its key
        karma.put(keys.telemetry("demo", "karma"), testing.telemetry("karma"))
        entry = seen.recv(timeout=20)
        assert entry is not None and entry.key == keys.telemetry("demo", "karma")

        foreign = tmp_path / "foreign"                 # a certificate from another authority, same name
        make_certificates(foreign, routers={}, clients=["uav-karma"])
        (foreign / "ca.pem").write_bytes((certs / "ca.pem").read_bytes())        # it trusts our router
        with pytest.raises(SessionError, match="cannot join the key space"):
            board_as("uav-karma", folder=foreign)
        with pytest.raises(SessionError, match="uav-nobody-key.pem is missing"):
            board_as("uav-karma", tls_name="uav-nobody")
        plain = Settings(zenoh=ZenohSettings(mode="client", connect=[f"tcp/localhost:{port}"]))
        with pytest.raises(SessionError, match="cannot join the key space"):
            Blackboard(plain, component="tester").open()                          # no TLS at all
    finally:
        for board in opened:
            board.close()
        router.terminate()
        router.wait(20)
