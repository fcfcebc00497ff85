"""`comets world`'s fire truth on a real blackboard."""

import threading
import time

import numpy as np

from bbcs import keys, messages as m
from bbcs.delivery import Fifo
from uav_agents.scenario import load_scenario
from uav_agents.world_service import WorldService


def test_world_publishes_the_advancing_front(board_factory):
    reader = board_factory("reader")
    world_board = board_factory("world")
    service = WorldService(world_board, load_scenario("gestosa_g520"), speed=100.0,
                           duration_s=60.0, start_ns=time.time_ns())
    with reader.subscribe(keys.truth("demo", "fire"), m.TruthFire, Fifo(1000)) as truths:
        assert world_board.wait_for_subscribers(keys.truth("demo", "fire"))     # nothing published is missed
        worker = threading.Thread(target=service.run, daemon=True)
        worker.start()
        worker.join(120)
        got = [truths.recv(timeout=10).message for _ in range(service.published)]
    assert service.published == 60
    assert [g.stamp_ns - got[0].stamp_ns for g in got[:3]] == [0, 1_000_000_000, 2_000_000_000]
    before = [g for g in got if not g.front_enu_m]
    assert len(before) >= 8                               # nothing burns before the ignition at 10 s
    heads = [max(line[:, 0].max() for line in g.front_enu_m) for g in got if g.front_enu_m]
    assert heads[-1] > heads[0] + 5 and np.all(np.diff(heads) >= -0.5)
    assert 0.05 < got[-1].rate_of_spread_mps < 2.0 and got[-1].flame_height_m > 0
