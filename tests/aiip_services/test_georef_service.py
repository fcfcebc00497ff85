"""The geo-reference service on a real blackboard: a simulated helicopter, the stabiliser and the georef."""

import threading
import time

import cv2
import numpy as np
import pytest

from aiip_services.georef_service import GeorefService
from aiip_services.stabilise_service import StabiliseService
from bbcs import keys, messages as m
from bbcs.delivery import Fifo
from bbcs.errors import BlackboardError
from uav_agents.agent import Agent
from uav_agents.scenario import load_scenario
from uav_agents.world_service import WorldService


def test_frames_are_placed_on_the_ground_and_pixels_answered(board_factory):
    reader = board_factory("reader")
    scenario = load_scenario("gestosa_g520")
    stabiliser = StabiliseService(board_factory("stabiliser"), uav="marvin", camera="visual")
    georef = GeorefService(board_factory("georef"), uav="marvin", camera="visual")
    start = time.time_ns()
    world = WorldService(board_factory("world"), scenario, duration_s=1.0, start_ns=start)
    agent = Agent(board_factory("agent-marvin"), scenario, "marvin", duration_s=8.0, start_ns=start,
                  drop_late_frames=False)      # every frame, however long the world took to build
    with reader.subscribe(keys.georef("demo", "marvin", "visual"), m.GeoReference, Fifo(200)) as georefs, \
            reader.subscribe(keys.truth("demo", "uav", "marvin", "camera", "visual", "frame"), m.TruthFrame,
                             Fifo(200)) as truths:
        for service in (stabiliser, georef):
            threading.Thread(target=service.run, daemon=True).start()
        assert reader.wait_for_presence("aiip", "georef", 30) and reader.wait_for_presence("aiip", "stabiliser", 30)
        world.run()                                          # publishes mission/landmarks
        agent_thread = threading.Thread(target=agent.run, daemon=True)
        agent_thread.start()
        agent_thread.join(120)
        truth = {e.message.seq: e.message for e in iter(lambda: truths.recv(timeout=5), None)}
        got = []
        while (entry := georefs.recv(timeout=10)) is not None:
            got.append(entry.message)
            if got[-1].seq == max(truth):
                break
        answer = reader.ask(keys.geolocate("demo", "marvin", "visual") + "?x=320;y=300", m.GeoPoint).message
        by_stamp = reader.ask(keys.geolocate("demo", "marvin", "visual") + f"?x=320;y=300;stamp={got[5].stamp_ns}",
                              m.GeoPoint).message
        assert by_stamp.seq == got[5].seq
        with pytest.raises(BlackboardError, match="numeric x and y"):
            reader.ask(keys.geolocate("demo", "marvin", "visual") + "?x=320", m.GeoPoint)
        with pytest.raises(BlackboardError, match="has no ground point: it looks at or above the horizon"):
            reader.ask(keys.geolocate("demo", "marvin", "visual") + "?x=320;y=-5000", m.GeoPoint)
    stabiliser.stop()
    georef.stop()
    assert len(georef.landmarks) == len(scenario.landmarks)    # read from mission/landmarks
    assert len(got) >= 20 and sum("tracking" in g.source for g in got) >= len(got) - 2
    errors = []
    for g in got:
        H_true = np.linalg.inv(np.asarray(truth[g.seq].H_image_from_ground))
        pixels = np.array([[[320.0, 300.0]], [[100.0, 400.0]], [[540.0, 400.0]]])
        ours = cv2.perspectiveTransform(pixels, np.asarray(g.H_ground_from_image))
        errors.append(np.linalg.norm(ours - cv2.perspectiveTransform(pixels, H_true), axis=2).max())
    assert np.median(errors[len(errors) // 2:]) < 2.0             # once the filter has a few frames
    true_point = cv2.perspectiveTransform(np.array([[[320.0, 300.0]]]), np.linalg.inv(
        np.asarray(truth[answer.seq].H_image_from_ground)))[0, 0]
    assert np.linalg.norm(np.array(answer.enu_m[:2]) - true_point) < 3 * np.sqrt(np.trace(np.asarray(answer.cov_m2)))
    assert abs(answer.lat_deg - scenario.origin.lat_deg) < 0.01 and answer.ellipse_m[0] >= answer.ellipse_m[1] > 0
