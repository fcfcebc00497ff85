"""Simulator speed: frames rendered per second on one core, and a scenario's real-time factor.

1. Rendering at 640×480 for each channel of gestosa_g520 (visual JPEG, and
   infrared 16-bit PNG), with the fire burning, against the floor of the same
   work: OpenCV warping the same terrain texture into the same view (the ratio
   says what noise, fire, flames and encoding cost on top).
2. Real-time factor: the three UAVs of gestosa_g520 running as ``comets up``
   runs them, each its own process, on a real router and store, at 1-8 × the
   wall clock: the share of each camera's configured frames that reach the
   blackboard (an agent late by a frame period drops that frame, as a camera
   would) and the agents' CPU per frame; the factor is the fastest speed at
   which every camera keeps 0.99 of its frames.

Run: ``.venv/bin/python bench/bench_agents.py [--quick]``
"""

from __future__ import annotations

import argparse
import math
import os
import subprocess
import sys
import tempfile
import threading
import time
from collections import Counter

import cv2

from bbcs import keys, messages as m, testing
from bbcs.board import Blackboard
from bbcs.cli.launch import process_cpu_s
from bbcs.delivery import Callback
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


SPEEDS = (1.0, 2.0, 4.0, 8.0)
STARTUP_S = 15.0
"""The agents start this long before the run's epoch (imports, the world, the fire's arrival map)."""


def at_speed(speed: float, sim_s: float) -> tuple[dict[tuple[str, str], float], float]:
    """gestosa_g520's three UAVs as ``comets up`` runs them (each its own process, on a real router and
    store) for ``sim_s`` simulated s at ``speed`` × the wall clock: each camera's share of the frames its
    rate configures that reached the blackboard (an agent drops a frame it is a frame period late for,
    as a camera would), and the agents' CPU-ms per frame published from the epoch on (their start
    before it not counted)."""
    scenario = load_scenario("gestosa_g520")
    configured = {(v.name, c.name): math.floor(c.frame_hz * sim_s + 1e-9) + 1   # at 0, 1/rate, ... sim_s
                  for v in scenario.vehicles for c in v.cameras}
    seen: Counter = Counter()
    arrived = threading.Event()

    def count(entry) -> None:
        seen.update([(entry.message.uav, entry.message.camera)])
        arrived.set()
    with testing.local_router(mission="bench") as endpoint:
        data = tempfile.mkdtemp(prefix="comets-bench-")
        common = ["--mission", "bench", "-e", endpoint]
        store = subprocess.Popen([sys.executable, "-m", "bbcs", "store", "--data", data, *common],
                                 stderr=subprocess.DEVNULL)
        with Blackboard(testing.client_settings(endpoint, mission="bench"), component="bench") as board:
            board.wait_for_presence("store", "store", 60)
            board.subscribe(keys.frame_header("bench", "*", "*"), m.FrameHeader,
                            Callback(count, direct=True))
            epoch = time.time_ns() + int(STARTUP_S * 1e9)
            procs = [subprocess.Popen([sys.executable, "-m", "bbcs", "agent", "--uav", v.name, "--speed", str(speed),
                                       "--duration", str(sim_s), "--epoch-ns", str(epoch), *common],
                                      stderr=subprocess.DEVNULL) for v in scenario.vehicles]
            for v in scenario.vehicles:
                board.wait_for_presence("agent", v.name, 60)
            if time.time_ns() > epoch:
                print(f"  (an agent was not ready {STARTUP_S:g} s after it started: its first frames are late)")
            time.sleep(max(0.0, (epoch - time.time_ns()) / 1e9))      # the run starts at the epoch
            started = [process_cpu_s(proc.pid) for proc in procs]
            cpu_s = 0.0
            for proc, before in zip(procs, started):
                _, _, usage = os.wait4(proc.pid, 0)
                cpu_s += usage.ru_utime + usage.ru_stime - before
            arrived.clear()
            while arrived.wait(1.0):                     # the last frames still on their way
                arrived.clear()
        store.send_signal(2)
        store.wait(30)
    shares = {camera: seen[camera] / frames for camera, frames in configured.items()}
    return shares, 1e3 * cpu_s / max(1, sum(seen.values()))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    args = parser.parse_args()
    n, sim_s = (10, 10.0) if args.quick else (60, 60.0)
    print(f"machine: {os.cpu_count()} cores; rendering on one core (cv2.setNumThreads(1))")
    for label, ours, floor in render_rates(n):
        print(f"{label:26s} {ours:7.1f} frames/s   bare texture warp {floor:7.1f}/s   ratio {ours / floor:.2f}")
    print(f"gestosa_g520's 3 agents, {sim_s:.0f} simulated s at each speed: each camera's share of its configured "
          "frames on the blackboard; the agents' CPU-ms a frame")
    factor = 0.0
    for speed in SPEEDS:
        shares, cpu_ms = at_speed(speed, sim_s)
        cells = "  ".join(f"{uav}/{camera} {share:.2f}" for (uav, camera), share in sorted(shares.items()))
        print(f"  speed {speed:g}x: {cells}  | {cpu_ms:.1f} CPU-ms a frame")
        if min(shares.values()) >= 0.99:
            factor = speed
    print(f"real-time factor (the fastest speed at which every camera publishes 0.99 of its frames): {factor:g}"
          + (f" or more (the fastest tried)" if factor == SPEEDS[-1] else ""))


if __name__ == "__main__":
    main()
