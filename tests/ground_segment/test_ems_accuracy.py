"""EMS against the simulator's truth on gestosa_g520: every camera's frames through the fire service's
observation (true geo-references: the perception alone) into the EMS core, fronts compared with the
fire's (the full run at every camera's rate is bench/bench_fire_front.py)."""

import cv2
import numpy as np
import pytest

from bbcs import messages as m
from geometry.geodesy import LocalFrame
from aiip_services.fire_service import FireService
from service_layer.pictures import Picture
from evaluation.fire_chain import true_georef
from ground_segment.core.event_monitor import EventMonitor, MonitorParams
from ground_segment.core.fire_map import GroundGrid
from uav_agents.scenario import load_scenario
from uav_agents.world import World

CAMERAS = (("marvin", "ir"), ("marvin", "visual"), ("heron", "visual"), ("karma", "visual"))


@pytest.fixture(scope="module")
def fronts_both_ways():
    """{outlines: [(front, truth)]}: every 20 s from 60 to 140 s, each camera at its frame rate; the
    observations placed from their masks (the default, ``False``) or from their outlines on the ground
    (the fire service's ``outlines``, ``True``), both from the same frames, rendered once."""
    scenario = load_scenario("gestosa_g520")
    world = World(scenario)
    params = MonitorParams()
    ways = {outlines: (FireService(board=None, outlines=outlines), EventMonitor(GroundGrid(-20, -20, 120, 120, 0.25), params))
            for outlines in (False, True)}
    origin = LocalFrame(scenario.origin.lat_deg, scenario.origin.lon_deg, scenario.origin.alt_m)
    out = {outlines: [] for outlines in ways}
    for stamp, frames in world.frames_at_rates(list(CAMERAS), 140.0, epoch_ns=10**12):
        for uav, camera, rendered in frames:
            georef = true_georef(rendered, uav, camera, stamp, world.ground)
            image = cv2.imdecode(np.frombuffer(rendered.frame.data, np.uint8), cv2.IMREAD_UNCHANGED)
            for service, monitor in ways.values():
                monitor.add(service.observe(Picture(rendered.frame, image), world.intrinsics[(uav, camera)], georef))
        if world.t_s >= 60 - 1e-9 and abs((world.t_s + 1e-9) % 20) < 0.05 - 2e-9:
            true_front = world.fire.active_front(world.t_s, params.active_s)
            period = [world.fire.metrics(t) for t in np.arange(world.t_s - 20, world.t_s, 1.0)]
            height = np.median([p.flame_height_m for p in period if p is not None])
            for outlines, (_, monitor) in ways.items():
                front = monitor.front(stamp, origin)
                ours = monitor.map.front_enu_m(monitor.seconds(stamp))
                distance = np.linalg.norm(ours[:, None] - true_front[None], axis=2)
                nearest = true_front[distance.argmin(axis=1)]
                advance = world.fire.advance(nearest, world.t_s, params.ros_window_s) / params.ros_window_s
                out[outlines].append((front, dict(distance=distance.min(axis=1), ros=np.median(advance), height=height)))
    return out


@pytest.fixture(params=[False, True], ids=["from-masks", "from-outlines"])
def fronts(request, fronts_both_ways):
    """(front, truth) every 20 s from 60 to 140 s, the observations placed from their masks or their outlines."""
    return fronts_both_ways[request.param]


def test_the_front_lies_within_a_metre_of_the_true_front(fronts):
    assert len(fronts) == 5
    # over the run within a metre; at 60 s, when the young fire runs fastest up the hillside, the airship's
    # view lags the true front by 4 s (1.05 m; 0.94 m on flat ground, the same lag): no snapshot beyond 1.25 m
    assert np.mean([truth["distance"].mean() for _, truth in fronts]) <= 1.0
    for front, truth in fronts:
        assert truth["distance"].mean() <= 1.25
        assert set(front.uavs) == {"karma", "marvin", "heron"}


def test_the_rate_of_spread_is_the_true_front_s_advance_within_10_percent(fronts):
    for front, truth in fronts:
        assert front.rate_of_spread_mps.value == pytest.approx(truth["ros"], rel=0.10)
        assert 0 < front.rate_of_spread_mps.sigma < 0.2 * front.rate_of_spread_mps.value


def test_the_flame_height_is_the_fire_s_within_20_percent(fronts):
    for front, truth in fronts:
        assert front.flame_height_m.value == pytest.approx(truth["height"], rel=0.20)
