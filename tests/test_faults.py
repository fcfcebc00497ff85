"""Faults survived, with real processes on loopback: the router killed and restarted, an agent frozen with
SIGSTOP and resumed, a consumer that does not keep up. Each test prints what it measured (docs/RELIABILITY.md)."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np

from bbcs import keys, messages as m, testing
from bbcs.board import Blackboard
from bbcs.delivery import Callback

COMETS = [sys.executable, "-m", "bbcs"]
LEASE_S = 10.0                                  # Zenoh's default lease: a silent session is closed after it


def wait_listening(port: int, timeout: float = 30.0) -> bool:
    """Whether something accepts TCP connections on 127.0.0.1:port within ``timeout`` s (a router started)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            socket.create_connection(("127.0.0.1", port), timeout=1.0).close()
            return True
        except OSError:
            time.sleep(0.05)
    return False


class Processes:
    """Processes started for a test, all stopped at its end."""

    def __init__(self, logs: Path) -> None:
        self.logs = logs
        self.started: list[subprocess.Popen] = []

    def start(self, name: str, *argv: str) -> subprocess.Popen:
        process = subprocess.Popen([*COMETS, *argv], stdout=subprocess.DEVNULL,
                                   stderr=(self.logs / f"{name}.log").open("a"))
        self.started.append(process)
        return process

    def stop_all(self) -> None:
        for process in self.started:
            if process.poll() is None:
                process.send_signal(signal.SIGCONT)
                process.kill()
                process.wait(10)


class Arrivals:
    """When messages last arrived on each key expression watched (time.monotonic())."""

    def __init__(self, board: Blackboard, watched: dict[str, tuple[str, type]]) -> None:
        self.last = dict.fromkeys(watched, 0.0)
        self._changed = threading.Condition()
        for name, (selector, model) in watched.items():
            board.subscribe(selector, model, Callback(self._arrived(name), direct=True))

    def _arrived(self, name: str):
        def on_entry(_entry) -> None:
            with self._changed:
                self.last[name] = time.monotonic()
                self._changed.notify_all()
        return on_entry

    def wait_all_after(self, since: float, timeout: float) -> float | None:
        """Seconds from ``since`` until every watched stream had a message after it; None on timeout."""
        with self._changed:
            if not self._changed.wait_for(lambda: min(self.last.values()) > since, timeout):
                return None
            return max(self.last.values()) - since if max(self.last.values()) - since >= 0 else 0.0


def test_everyone_reconnects_after_the_router_is_killed_and_restarted(tmp_path):
    port = testing.free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    processes = Processes(tmp_path)
    try:
        router = processes.start("router", "router", "-l", endpoint)
        assert wait_listening(port)
        client = ["-e", endpoint, "--mode", "client"]
        with Blackboard(testing.client_settings(endpoint), component="tester") as board:
            processes.start("store", "store", "--data", str(tmp_path / "store"), *client)
            processes.start("agent", "agent", "--uav", "marvin", "--scenario", "gestosa_g520", "--duration", "300",
                            *client)
            processes.start("stabiliser", "services", "run", "stabiliser", "--uav", "marvin", *client)
            processes.start("station", "station", "--consumer", "ems", *client)
            for role, name in (("store", "store"), ("agent", "marvin"), ("aiip", "stabiliser"), ("ground", "ems")):
                assert board.wait_for_presence(role, name, 60), (tmp_path / f"{role}.log")
            flows = Arrivals(board, {
                "telemetry": (keys.telemetry("demo", "marvin"), m.Telemetry),
                "stabilised": (keys.stabilised("demo", "marvin", "visual"), m.StabilisedFrame)})
            assert flows.wait_all_after(time.monotonic(), 60) is not None

            router.kill()
            router.wait(10)
            killed = time.monotonic()
            router = processes.start("router", "router", "-l", endpoint)
            back = flows.wait_all_after(time.monotonic(), 60)
            restarted_after = time.monotonic() - killed
            assert back is not None, "data did not flow again within 60 s of the router's restart"
            present = {(role, name) for role, name in board.presence(timeout=10)}
            assert {("store", "store"), ("agent", "marvin"), ("aiip", "stabiliser"), ("ground", "ems")} <= present
            deadline, stored = time.monotonic() + 30, None          # the store answers again: poll it
            while stored is None and time.monotonic() < deadline:
                stored = board.latest(keys.telemetry("demo", "marvin"), m.Telemetry, timeout=2)
            assert stored is not None and stored.message.stamp_ns > time.time_ns() - 30e9
            print(f"router restarted: telemetry and stabilised frames flowing again {back:.1f} s after the restart "
                  f"({restarted_after:.1f} s after the kill); store, agent, stabiliser, station present again")
            assert back < 30
    finally:
        processes.stop_all()


def test_a_frozen_agent_is_gone_within_the_lease_and_back_when_resumed(tmp_path):
    with testing.local_router() as endpoint, Blackboard(testing.client_settings(endpoint), component="tester") as board:
        processes = Processes(tmp_path)
        changes: list[tuple[float, bool]] = []
        changed = threading.Condition()

        def on_presence(role: str, name: str, alive: bool) -> None:
            if (role, name) == ("agent", "karma"):
                with changed:
                    changes.append((time.monotonic(), alive))
                    changed.notify_all()
        try:
            agent = processes.start("agent", "agent", "--uav", "karma", "--scenario", "gestosa_g520",
                                    "--duration", "300", "-e", endpoint, "--mode", "client")
            board.watch_presence(on_presence, role="agent")
            with changed:
                assert changed.wait_for(lambda: changes and changes[-1][1], 60)
            os.kill(agent.pid, signal.SIGSTOP)
            frozen = time.monotonic()
            with changed:
                assert changed.wait_for(lambda: not changes[-1][1], LEASE_S + 15)
            gone_after = changes[-1][0] - frozen
            os.kill(agent.pid, signal.SIGCONT)
            resumed = time.monotonic()
            with changed:
                assert changed.wait_for(lambda: changes[-1][1], 30)
            back_after = changes[-1][0] - resumed
            print(f"frozen agent reported gone {gone_after:.1f} s after SIGSTOP (lease {LEASE_S:g} s), "
                  f"present again {back_after:.1f} s after SIGCONT")
            assert gone_after <= LEASE_S + 5 and agent.poll() is None
        finally:
            processes.stop_all()


SLOW_READER = """
import sys, time
from bbcs import keys, messages as m, testing
from bbcs.board import Blackboard
from bbcs.delivery import Fifo
with Blackboard(testing.client_settings(sys.argv[1]), component="slow") as board:
    inbox = board.subscribe(keys.telemetry("demo", "*"), m.Telemetry, Fifo(16))
    board.declare_presence("test", "slow")
    while True:                      # takes one message a second: it falls behind at once
        inbox.recv(timeout=1.0)
        time.sleep(1.0)
"""


def test_a_slow_consumer_delays_neither_the_writer_nor_the_other_readers(board_factory, endpoint):
    def measure(n: int = 3000) -> tuple[float, float, float]:
        """The other reader's latency (median, p95 ms) and the writer's longest put (ms), n messages."""
        writer, reader = board_factory("writer"), board_factory("reader")
        latencies: list[float] = []
        arrived = threading.Event()

        def on_entry(entry) -> None:
            latencies.append((time.time_ns() - entry.message.stamp_ns) / 1e6)
            if len(latencies) == n:
                arrived.set()
        subscription = reader.subscribe(keys.telemetry("demo", "*"), m.Telemetry, Callback(on_entry, direct=True))
        assert writer.wait_for_subscribers(keys.telemetry("demo", "karma"))
        puts = []
        for _ in range(n):
            started = time.perf_counter()
            writer.put(keys.telemetry("demo", "karma"), testing.telemetry("karma"))
            puts.append((time.perf_counter() - started) * 1e3)
            time.sleep(0.001)                               # pacing: 1000 telemetry messages a second at most
        assert arrived.wait(60), f"{len(latencies)} of {n} arrived"
        subscription.close()
        return float(np.median(latencies)), float(np.percentile(latencies, 95)), max(puts)

    alone = measure()
    slow = subprocess.Popen([sys.executable, "-c", SLOW_READER, endpoint], stderr=subprocess.DEVNULL,
                            cwd=Path(__file__).resolve().parents[1])
    try:
        assert board_factory("watcher").wait_for_presence("test", "slow", 30)
        beside_slow = measure()
    finally:
        slow.kill()
        slow.wait(10)
    print(f"other reader's latency median/p95 {alone[0]:.2f}/{alone[1]:.2f} ms alone, "
          f"{beside_slow[0]:.2f}/{beside_slow[1]:.2f} ms beside a reader that takes 1 message/s; "
          f"longest put {alone[2]:.1f} ms, {beside_slow[2]:.1f} ms")
    assert beside_slow[1] < max(5 * alone[1], 20.0)         # the same order: nobody waits for the slow one
    assert beside_slow[2] < 1000.0                          # the writer never blocked on it
