"""The stabilisation service on a real blackboard, fed by a simulated helicopter."""

import threading

import cv2
import numpy as np

from aiip_core.homography import corner_error_px
from aiip_services.stabilise_service import StabiliseService
from bbcs import keys, messages as m
from bbcs.delivery import Fifo
from uav_agents.agent import Agent
from uav_agents.scenario import load_scenario


def test_service_publishes_motion_that_agrees_with_the_truth(board_factory):
    reader = board_factory("reader")
    service = StabiliseService(board_factory("stabiliser"), uav="marvin", camera="visual", scale=0.5)
    service_thread = threading.Thread(target=service.run, daemon=True)
    agent = Agent(board_factory("agent-marvin"), load_scenario("gestosa_g520"), "marvin", speed=1.0,
                  duration_s=5.0)          # its clock starts once its world is built
    with reader.subscribe(keys.motion("demo", "marvin", "visual"), m.FrameMotion, Fifo(200)) as motions, \
            reader.subscribe(keys.stabilised("demo", "marvin", "visual"), m.StabilisedFrame, Fifo(200)) as stab, \
            reader.subscribe(keys.truth("demo", "uav", "marvin", "camera", "visual", "frame"), m.TruthFrame,
                             Fifo(200)) as truths:
        service_thread.start()
        assert reader.wait_for_presence("aiip", "stabiliser", 30)
        agent_thread = threading.Thread(target=agent.run, daemon=True)
        agent_thread.start()
        agent_thread.join(120)
        truth = {e.message.seq: e.message for e in iter(lambda: truths.recv(timeout=5), None)}
        got = []
        while (entry := motions.recv(timeout=10)) is not None:
            got.append(entry.message)
            if got[-1].seq == max(truth):
                break
        first_stabilised = stab.recv(timeout=10).message
    service.stop()
    assert len(got) >= 10 and all(g.status == "ok" for g in got), [g.status for g in got]
    assert service.processed + sum(service.skipped.values()) >= len(got)
    errors = []
    for g in got:
        if g.seq == g.ref_seq:
            continue
        H_true = np.asarray(truth[g.ref_seq].H_image_from_ground) @ np.linalg.inv(
            np.asarray(truth[g.seq].H_image_from_ground))
        errors.append(corner_error_px(np.asarray(g.H_ref_from_cur), H_true, 640, 480))
        assert len(g.inliers_px) >= 40 and g.elapsed_ms > 0
    assert errors and np.mean(errors) < 1.5
    image = cv2.imdecode(np.frombuffer(first_stabilised.data, np.uint8), cv2.IMREAD_UNCHANGED)
    assert image.shape[:2] == (240, 320) and first_stabilised.scale == 0.5
