"""Fixtures of the AIIP tests."""

import pytest

from uav_agents.scenario import load_scenario
from uav_agents.world import World


@pytest.fixture(scope="module")
def burning_world():
    """gestosa_g520 at 200 s: the front half-way across the plot, in every camera's view."""
    world = World(load_scenario("gestosa_g520"))
    while world.t_s < 200:
        world.step(0.5)
    return world
