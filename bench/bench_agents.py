"""Simulator speed: frames rendered per second on one core, and a scenario's real-time factor.

1. Rendering at 640×480 for each channel of gestosa_g520 (visual JPEG, and
   infrared 16-bit PNG), with the fire burning, against the floor of the same
   work: OpenCV warping the same terrain texture into the same view (the ratio
   says what noise, fire, flames and encoding cost on top).
2. Real-time factor: the three UAVs of gestosa_g520 running as ``comets up``
   runs them, each its own process, as fast as the machine allows, on a real
   router and store; simulated seconds per wall second.

Run: ``.venv/bin/python bench/bench_agents.py [--quick]``
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time

import cv2

from bbcs import keys, testing
from bbcs.board import Blackboard
from uav_agents.render import image_from_texture
from uav_agents.scenario import load_scenario
from uav_agents.world import World

CAMERAS = (("marvin", "visual"), ("marvin", "ir"), ("karma", "visual"), ("heron", "visual"))


def render_rates(n: int) -> list[tuple[str, float, float]]:
    cv2.setNumThreads(1)
    world = World(load_scenario("gestosa_g520"))
    for _ in range(200 * 20):                 # 200 s in: the front is in every view
        world.step(0.05)
    rows = []
    for uav, camera in CAMERAS:
        spec = world.camera_spec(uav, camera)
        K = world.intrinsics[(uav, camera)]
        t = time.perf_counter()
        for seq in range(n):
            world.render(uav, camera, seq, 0)
        ours = n / (time.perf_counter() - t)
        pose = world.camera_pose(uav, camera, 0)
        H = image_from_texture(K, pose, world.terrain)
        t = time.perf_counter()
        for _ in range(n):
            cv2.warpPerspective(world.terrain.image_bgr, H, (spec.width_px, spec.height_px))
        floor = n / (time.perf_counter() - t)
        rows.append((f"{uav}/{camera} ({spec.channel})", ours, floor))
    return rows


def real_time_factor(sim_s: float) -> tuple[float, int]:
    """Simulated s per wall s of gestosa_g520's world and 3 agents at full speed, and frames seen."""
    scenario = load_scenario("gestosa_g520")
    with testing.local_router(mission="bench") as endpoint:
        data = tempfile.mkdtemp(prefix="comets-bench-")
        common = ["--mission", "bench", "-e", endpoint]
        store = subprocess.Popen([sys.executable, "-m", "bbcs", "store", "--data", data, *common],
                                 stderr=subprocess.DEVNULL)
        with Blackboard(testing.client_settings(endpoint, mission="bench"), component="bench") as board:
            board.wait_for_presence("store", "store", 60)
            epoch = time.time_ns() + 4_000_000_000
            procs = [subprocess.Popen([sys.executable, "-m", "bbcs", "agent", "--uav", v.name, "--speed", "1000",
                                       "--duration", str(sim_s), "--epoch-ns", str(epoch), *common],
                                      stderr=subprocess.DEVNULL) for v in scenario.vehicles]
            frames = board.subscribe(keys.frame("bench", "*", "*"))
            for v in scenario.vehicles:
                board.wait_for_presence("agent", v.name, 60)
            start = max(time.time_ns(), epoch)
            for proc in procs:
                proc.wait(3600)
            wall = (time.time_ns() - start) / 1e9
            seen = frames.arrived
        store.send_signal(2)
        store.wait(30)
    return sim_s / wall, seen


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    args = parser.parse_args()
    n, sim_s = (10, 10.0) if args.quick else (60, 60.0)
    print(f"machine: {os.cpu_count()} cores; rendering on one core (cv2.setNumThreads(1))")
    for label, ours, floor in render_rates(n):
        print(f"{label:26s} {ours:7.1f} frames/s   bare texture warp {floor:7.1f}/s   ratio {ours / floor:.2f}")
    factor, seen = real_time_factor(sim_s)
    print(f"gestosa_g520, 3 agents at full speed: real-time factor {factor:.2f} ({seen} frames on the blackboard "
          f"in {sim_s:.0f} simulated s)")


if __name__ == "__main__":
    main()
