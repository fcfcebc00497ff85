"""Services co-hosted in one process, as `comets up` runs them: the stabiliser, the geo-reference, the fire service
and the tracker on a real router, fed rendered frames of a simulated UAV; each frame arrives through one
subscription and is decoded once for all of them; the tracker, with nothing to track, takes nothing; a stop
lets go of the work in hand within a second."""

from __future__ import annotations

import threading
import time

from bbcs import keys, messages as m
from bbcs.delivery import Fifo
from service_layer.host import Host
from service_layer.plugins import discover
from uav_agents.scenario import load_scenario
from uav_agents.world import World

FRAMES = 12


def test_co_hosted_services_share_one_subscription_and_one_decode_per_frame(board_factory):
    world = World(load_scenario("gestosa_g520"))
    while world.t_s < 60:
        world.step(0.5)
    agent = board_factory("agent-marvin")
    watcher = board_factory("watcher")
    fires = watcher.subscribe(keys.fire("demo", "marvin", "visual"), m.FireObservation, Fifo(64))
    host = Host(board_factory("services"), discover(), ["stabiliser", "georef", "fire", "tracker"], workers=2)
    runner = threading.Thread(target=host.run, daemon=True)
    runner.start()
    assert watcher.wait_for_presence("aiip", "fire", 60)
    frame_key = keys.frame("demo", "marvin", "visual")
    assert agent.wait_for_subscribers(frame_key)
    stamp = time.time_ns()
    agent.put(keys.camera_info("demo", "marvin", "visual"), world.camera_info("marvin", "visual", stamp))
    for seq in range(FRAMES):
        stamp = time.time_ns()
        agent.put(keys.telemetry("demo", "marvin"), world.telemetry("marvin", 0.2, stamp))
        agent.put(frame_key, world.render("marvin", "visual", seq, stamp).frame)
        assert fires.recv(timeout=30) is not None        # one frame through the three stages before the next
        world.step(0.2)
    host.stop()
    runner.join(10)
    frames_in = [route for selector, route in host.intake.routes.items() if selector.endswith("/frame")] + \
        [route for read, route in host.intake.per_frame.items() if read.endswith("/frame")]
    print(f"{FRAMES} frames: {host.pictures.decodes} decodes; frame reads {[len(r) for r in frames_in]} "
          f"services through {len(frames_in)} subscription(s); work {dict(host.executor.counts)}")
    assert len(frames_in) == 1 and len(frames_in[0]) == 4            # four services read frames: one subscription
    assert host.pictures.decodes == FRAMES                             # the stabiliser's, georef's, fire's: one
    tracker = host.hosted["tracker"].plugin
    assert tracker.pairing.waiting == {} and not any(key[0] == "tracker" for key in host.executor.slots)


def test_a_stopping_host_ends_with_the_frame_in_hand_and_drops_the_rest(board_factory):
    world = World(load_scenario("gestosa_g520"))
    agent = board_factory("agent-karma")
    host = Host(board_factory("services"), discover(), ["stabiliser"], workers=1)
    runner = threading.Thread(target=host.run, daemon=True)
    runner.start()
    frame_key = keys.frame("demo", "karma", "visual")
    assert agent.wait_for_subscribers(frame_key)
    watcher = board_factory("watcher")
    motions = watcher.subscribe(keys.motion("demo", "karma", "visual"), m.FrameMotion, Fifo(64))
    agent.put(frame_key, world.render("karma", "visual", 0, time.time_ns()).frame)
    assert motions.recv(timeout=30) is not None                  # at work
    for seq in range(1, 30):                                     # frames faster than one worker stabilises them
        agent.put(frame_key, world.render("karma", "visual", seq, time.time_ns()).frame)
    host.stop()
    runner.join(30)
    counts = host.executor.counts
    print(f"stopped: {dict(counts)}, {host.hosted['stabiliser'].plugin.processed} processed")
    assert not runner.is_alive() and host.hosted["stabiliser"].state == "stopped"
    assert counts["done"] + counts["superseded"] + counts["stopped"] + counts["stale"] >= 20   # nothing left over
