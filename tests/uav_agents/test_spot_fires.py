"""gestosa_g520_spots: what breaks fire segmenters on real thermal frames, in the simulator: spot fires
landing ahead of the front, sun-baked ground, an oblique infrared camera with the cold sky in view."""

import cv2
import numpy as np
import pytest

from aiip_core.fire_segmentation import Unit, infrared_mask
from service_layer.pictures import Picture
from uav_agents.errors import ScenarioError
from uav_agents.scenario import load_scenario
from uav_agents.world import World

SPOT = np.array([45.0, 30.0])          # the first spot fire: it lands at 40 s, the main front is then at 8 m


@pytest.fixture(scope="module")
def world():
    return World(load_scenario("gestosa_g520_spots"))


def infrared(world, uav):
    rendered = world.render(uav, "ir", 0, 0)
    counts = cv2.imdecode(np.frombuffer(rendered.frame.data, np.uint8), cv2.IMREAD_UNCHANGED)
    return rendered, Picture(rendered.frame, counts).kelvin


def test_sun_baked_ground_alone_is_no_fire_and_says_why(world):
    assert world.t_s < world.scenario.fire.ignition_time_s          # the first test: nothing burns yet
    for uav in ("marvin", "heron"):                                  # 290-320 K of ground, and the sky
        _, kelvin = infrared(world, uav)
        mask, threshold = infrared_mask(kelvin, unit=Unit.kelvin)
        assert kelvin.max() > 310.0 and not mask.any() and not threshold.fire
        assert "no pixel as hot as burning: the hottest is 4" in threshold.reason


def test_a_spot_fire_burns_from_where_it_lands_and_not_before(world):
    fire = world.fire
    cell = np.round(fire.ground_to_grid(SPOT[None])).astype(int)[0]
    assert 40.0 <= fire.arrival_s[cell[1], cell[0]] < 41.0           # it lands at 40 s, a cell from here
    burnt = fire.burnt(45.0)
    ground = fire.grid_to_ground(np.argwhere(burnt)[:, ::-1].astype(float))
    near = np.linalg.norm(ground - SPOT, axis=1) < 5.0
    assert 0 < near.sum() * fire.resolution_m ** 2 < 20.0            # a few square metres after 5 s
    assert ground[~near, 0].max() < 20.0                             # the main front is still far behind


def test_the_oblique_infrared_finds_the_young_spot_fire_and_never_the_sky_or_the_sun_baked_ground(world):
    while world.t_s < 43.5:
        world.step(0.5)
    rendered, kelvin = infrared(world, "heron")
    mask, threshold = infrared_mask(kelvin, unit=Unit.kelvin)
    sky = kelvin < 240.0
    assert 0.02 < sky.mean() < 0.5 and not (mask & sky).any()       # the sky in view, none of it fire
    assert threshold.fire and threshold.value == pytest.approx(373.15)
    spot = np.array([*SPOT, 1.0]) @ np.asarray(rendered.H_image_from_ground).T
    x, y = np.round(spot[:2] / spot[2]).astype(int)
    count, labels, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
    near = labels[max(y - 6, 0):y + 7, max(x - 6, 0):x + 7]
    found = set(np.unique(near[near > 0]))
    assert len(found) == 1                                           # a region of its own at the spot ...
    area = stats[found.pop(), cv2.CC_STAT_AREA]
    assert 4 <= area < 0.003 * mask.size                             # ... of a few to a few hundred pixels
    ground = ~mask & ~sky
    assert kelvin[ground].max() < 373.15 and np.percentile(kelvin[ground], 99) > 310.0   # warm, not burning


def test_a_spot_fire_outside_the_plot_or_before_the_ignition_is_refused():
    scenario = load_scenario("gestosa_g520_spots")
    for spot, words in (({"enu_m": (150.0, 30.0), "time_s": 40.0}, "outside the plot"),
                        ({"enu_m": (45.0, 30.0), "time_s": 5.0}, "before the ignition")):
        fire = scenario.fire.model_dump()
        fire["spot_fires"] = [spot]
        with pytest.raises((ScenarioError, ValueError), match=words):
            type(scenario.fire).model_validate(fire)
