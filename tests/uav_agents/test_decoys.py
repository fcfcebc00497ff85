"""False-alarm sources in the simulator (gestosa_g520_decoys): what each camera makes of them before the
fire, with the same segmentation the fire service uses."""

import cv2
import numpy as np
import pytest

from aiip_core.fire_segmentation import Unit, infrared_mask, visual_mask
from service_layer.pictures import Picture
from uav_agents.errors import ScenarioError
from uav_agents.scenario import load_scenario
from uav_agents.world import World


@pytest.fixture(scope="module")
def world():
    return World(load_scenario("gestosa_g520_decoys"))      # t = 0: the fire is lit at 10 s


def seen(world, uav, camera):
    """The camera's fire mask and, per decoy in view, whether its centre pixel is in it; and the mask's
    pixels outside every decoy's disc (grown by 3 px)."""
    rendered = world.render(uav, camera, 1, 1)
    image = cv2.imdecode(np.frombuffer(rendered.frame.data, np.uint8), cv2.IMREAD_UNCHANGED)
    mask = infrared_mask(Picture(rendered.frame, image).kelvin, unit=Unit.kelvin)[0] if camera == "ir" else visual_mask(image)
    flagged, discs = {}, np.zeros(mask.shape, np.uint8)
    for decoy in world.scenario.decoys:
        ring = np.array([[decoy.enu_m[0] + decoy.radius_m * np.cos(a), decoy.enu_m[1] + decoy.radius_m * np.sin(a), 1]
                         for a in np.linspace(0, 2 * np.pi, 24)]) @ rendered.H_image_from_ground.T
        ring = ring[:, :2] / ring[:, 2:]
        x, y = ring.mean(axis=0)
        if 0 <= x < mask.shape[1] and 0 <= y < mask.shape[0]:
            flagged[decoy.name] = bool(mask[int(y), int(x)])
            cv2.fillPoly(discs, [np.round(ring).astype(np.int32)], 1)
    discs = cv2.dilate(discs, np.ones((7, 7), np.uint8)) > 0
    return flagged, int((mask & ~discs).sum())


def test_infrared_sees_the_hot_rock_and_the_warm_vehicle_below_the_heat_of_burning(world):
    flagged, elsewhere = seen(world, "marvin", "ir")
    assert flagged == {"rock": False, "engine": False}        # 345 K and 312 K: far below 373 K
    assert elsewhere == 0


@pytest.mark.parametrize("uav", ["marvin", "karma"])
def test_colour_alone_flags_the_red_vehicle_and_the_glint_not_the_rock(world, uav):
    flagged, elsewhere = seen(world, uav, "visual")
    assert flagged["engine"] and not flagged["rock"] and flagged.get("pond", True)
    assert elsewhere <= 20                                   # noise specks at most


def test_a_decoy_off_the_terrain_is_a_clear_error():
    scenario = load_scenario("gestosa_g520_decoys")
    far = scenario.model_copy(update={"decoys": [scenario.decoys[0].model_copy(update={"enu_m": (900.0, 0.0)})]})
    with pytest.raises(ScenarioError, match="decoy rock"):
        World(far)
