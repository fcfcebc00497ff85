"""The tracking service on a real blackboard: the airship follows the helicopter and steers its camera."""

import threading
import time

import numpy as np

from aiip_services.stabilise_service import StabiliseService
from aiip_services.track_service import TrackService
from bbcs import keys, messages as m
from bbcs.delivery import Fifo
from uav_agents.agent import Agent
from uav_agents.scenario import load_scenario
from uav_agents.world import World


def run(board_factory, steer: bool, seconds: float = 14.0, speed: float = 1.0):
    """Track sets, and marvin's true box centres in karma's frames, over a real-time run."""
    scenario = load_scenario("tracking")
    reader = board_factory("reader")
    stabiliser = StabiliseService(board_factory("stabiliser"), uav="karma", camera="visual")
    tracker = TrackService(board_factory("tracker"), uav="karma", camera="visual", steer=steer)
    start = time.time_ns()
    agents = [Agent(board_factory(f"agent-{u}"), scenario, u, duration_s=seconds, start_ns=start, speed=speed,
                    drop_late_frames=False)        # every frame from the start, however late the worlds were built
              for u in ("karma", "marvin")]
    with reader.subscribe(keys.tracks("demo", "karma", "visual"), m.TrackSet, Fifo(500)) as sets, \
            reader.subscribe(keys.truth("demo", "uav", "karma", "camera", "visual", "frame"), m.TruthFrame,
                             Fifo(500)) as truths:
        for service in (stabiliser, tracker):
            threading.Thread(target=service.run, daemon=True).start()
        assert reader.wait_for_presence("aiip", "tracker", 30)
        reader.put(keys.command("demo", "karma", "track"), m.Command(
            stamp_ns=start, uav="karma", verb=m.CommandVerb.TRACK, camera="visual", command_id="heli",
            issuer="tester", template_png=World(scenario).template("karma", "visual", "marvin")))
        threads = [threading.Thread(target=a.run, daemon=True) for a in agents]
        for t in threads:
            t.start()
        for t in threads:
            t.join(120)
        truth = {e.message.seq: e.message for e in iter(lambda: truths.recv(timeout=5), None)}
        got = []
        while (entry := sets.recv(timeout=10)) is not None:
            got.append(entry.message)
            if got[-1].seq == max(truth):
                break
    stabiliser.stop()
    tracker.stop()
    return got, truth, tracker


def test_the_service_follows_the_helicopter_and_keeps_it_centred(board_factory):
    got, truth, tracker = run(board_factory, steer=True)
    assert len(got) >= 20                       # of about 70 frames: a busy machine drops some (counted)
    found = [s for s in got if s.tracks and s.tracks[0].state == "found"]
    assert len(found) >= 0.8 * len(got)
    boxes = {seq: next((b.box_px for b in t.boxes if b.name == "marvin"), None) for seq, t in truth.items()}
    errors = [np.inf if boxes[s.seq] is None else            # a fix where the helicopter is not in view: wrong
              np.hypot(s.tracks[0].centre_px[0] - boxes[s.seq][0] - boxes[s.seq][2] / 2,
                       s.tracks[0].centre_px[1] - boxes[s.seq][1] - boxes[s.seq][3] / 2) for s in found]
    assert np.median(errors) < 1.0 and np.mean(np.array(errors) < 5.0) >= 0.9
    assert tracker.gimbal_commands >= 10
    # the commands brought the helicopter in from the corner where it started (about 300 px out) without
    # losing it from view, and kept it near the centre
    assert all(box is not None for box in boxes.values())
    offsets = [np.hypot(x + w / 2 - 320, y + h / 2 - 240) for _, (x, y, w, h) in sorted(boxes.items())]
    assert offsets[0] > 250 and np.median(offsets[-len(offsets) // 3:]) < 80
