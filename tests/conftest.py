"""Shared fixtures: a real Zenoh router on a fresh loopback port per test,
multicast scouting off, and blackboard clients of it."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from bbcs.board import Blackboard
from bbcs.testing import client_settings, local_router

ROOT = Path(__file__).resolve().parent.parent
SHARED_DATA = ROOT.parent / "shared" / "data"


@pytest.fixture(scope="session", autouse=True)
def fire_cache(tmp_path_factory):
    """ForeFire runs are cached on disk: one cache for the test session, not the user's."""
    path = tmp_path_factory.mktemp("fire-cache")
    previous = os.environ.get("COMETS_CACHE")
    os.environ["COMETS_CACHE"] = str(path)
    yield path
    if previous is None:
        os.environ.pop("COMETS_CACHE", None)
    else:
        os.environ["COMETS_CACHE"] = previous


@pytest.fixture(scope="module")
def burning_world():
    """gestosa_g520 at 200 s: the front half-way across the plot, in every camera's view."""
    from uav_agents.scenario import load_scenario
    from uav_agents.world import World

    world = World(load_scenario("gestosa_g520"))
    while world.t_s < 200:
        world.step(0.5)
    return world


@pytest.fixture
def endpoint():
    with local_router() as ep:
        yield ep


@pytest.fixture
def board_factory(endpoint):
    opened: list[Blackboard] = []

    def make(component: str = "tester", **settings) -> Blackboard:
        board = Blackboard(client_settings(endpoint, **settings), component=component).open()
        opened.append(board)
        return board

    yield make
    for board in reversed(opened):
        board.close()


@pytest.fixture
def board(board_factory):
    return board_factory()


class StoreProcess:
    """A ``comets store`` in its own process, as a user runs it."""

    def __init__(self, endpoint: str, data_dir: Path, name: str = "store", *extra: str) -> None:
        self.argv = [sys.executable, "-m", "bbcs", "store", "--data", str(data_dir), "--name", name,
                     "-e", endpoint, *extra]
        self.name = name
        self.process: subprocess.Popen | None = None
        self.board: Blackboard | None = None

    def start(self, board: Blackboard, timeout: float = 30.0) -> StoreProcess:
        self.board = board
        self.process = subprocess.Popen(self.argv, env={**os.environ, "COMETS_LOG": "INFO"},
                                        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        if not board.wait_for_presence("store", self.name, timeout):
            self.process.kill()
            raise RuntimeError(f"store {self.name} did not come up: {self.process.stderr.read().decode()[-2000:]}")
        return self

    def kill9(self, timeout: float = 20.0) -> None:
        """SIGKILL, then wait until the router has dropped the dead store's presence
        (a restarted store would otherwise be "seen" by the old token)."""
        self.process.kill()
        self.process.wait(10)
        deadline = time.monotonic() + timeout
        while ("store", self.name) in self.board.presence("store"):
            if time.monotonic() > deadline:
                raise TimeoutError(f"the router still lists the killed store {self.name} after {timeout} s")

    def stop(self) -> int:
        if self.process and self.process.poll() is None:
            self.process.send_signal(2)
            try:
                return self.process.wait(20)
            except subprocess.TimeoutExpired:
                self.process.kill()
                return self.process.wait(10)
        return self.process.returncode if self.process else 0


@pytest.fixture
def store_factory(endpoint, tmp_path):
    started: list[StoreProcess] = []

    def make(board: Blackboard, name: str = "store", data_dir: Path | None = None, *extra: str) -> StoreProcess:
        proc = StoreProcess(endpoint, data_dir or tmp_path / name, name, *extra).start(board)
        started.append(proc)
        return proc

    yield make
    for proc in started:
        proc.stop()
