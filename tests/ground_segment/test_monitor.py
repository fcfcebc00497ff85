"""The fleet watched on a real blackboard: a running agent's status, and a killed agent shown as gone
within its Zenoh lease."""

import signal
import subprocess
import sys
import time

import pytest

from ground_segment.monitor import FleetWatch

LEASE_S = 10.0                                   # Zenoh's default lease (docs/keyspace.md)


def wait_for(predicate, timeout_s: float, poll_s: float = 0.2):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(poll_s)                       # polling a status, not synchronising on time
    return None


def test_a_running_agent_s_status_and_a_killed_one_gone_within_the_lease(board, endpoint):
    agent = subprocess.Popen([sys.executable, "-m", "bbcs", "agent", "--uav", "heron", "-e", endpoint, "--mode",
                              "client"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        with FleetWatch(board) as watch:
            def heron_ok():
                statuses = [s for s in watch.status() if s.uav == "heron"]
                ok = statuses and statuses[0].link == "ok" and statuses[0].cameras and statuses[0].telemetry_hz > 17.5
                return statuses[0] if ok and statuses[0].cameras[0].frame_hz > 3 else None     # a full window

            heron = wait_for(heron_ok, 90)
            assert heron is not None, watch.status()
            assert heron.present and heron.mode == "mission" and 0 < heron.battery_fraction <= 1
            assert heron.telemetry_hz == pytest.approx(20.0, abs=3.0)           # heron's telemetry: 20 Hz
            assert heron.cameras[0].frame_hz == pytest.approx(4.0, abs=1.0)    # its camera: 4 frames/s
            assert 0 < heron.cameras[0].latency_ms < 2000
            listed = subprocess.run([sys.executable, "-m", "bbcs", "status", "--once", "--interval", "3", "-e",
                                     endpoint, "--mode", "client"], capture_output=True, text=True, timeout=60)
            row, = [line for line in listed.stdout.splitlines() if line.startswith("heron")]
            assert row.split()[1] == "ok"
            services, = [line for line in listed.stdout.splitlines() if line.startswith("services:")]
            assert services == "services: router/router"         # the test's router; the agent is in the table
            assert ("agent", "heron") in watch.participants and watch.participants[("agent", "heron")]
            killed = time.monotonic()
            agent.send_signal(signal.SIGKILL)
            agent.wait(10)
            gone = wait_for(lambda: [s for s in watch.status() if s.uav == "heron" and s.link == "gone"], LEASE_S + 10)
            took = time.monotonic() - killed
            print(f"killed agent shown gone after {took:.1f} s (lease {LEASE_S:g} s)")
            assert gone, watch.status()
            assert watch.participants[("agent", "heron")] is False
            assert took <= LEASE_S + 5.0
    finally:
        if agent.poll() is None:
            agent.kill()
            agent.wait(10)
