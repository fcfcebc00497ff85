"""Does the stabilisation service keep up with three cameras at 10 frames/s on this machine?

The three UAVs of gestosa_g520, each with one visual camera at 10 frames/s, run as
agent processes in real time on a real router, with the stabilisation service in its
own process; for 30 simulated seconds we count frames published and motions
published, and the latency from a frame's exposure stamp to its motion's arrival.
The baseline is the frame rate itself: keeping up means motions/frames = 1.

Run: ``.venv/bin/python bench/bench_stabilise_service.py [--seconds 30]``
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import yaml

from bbcs import keys, messages as m, testing
from bbcs.board import Blackboard
from bbcs.delivery import Callback
from uav_agents.scenario import scenario_path


def three_cameras_at_10hz() -> Path:
    data = yaml.safe_load(scenario_path("gestosa_g520").read_text())
    for vehicle in data["vehicles"]:
        vehicle["cameras"] = [dict(vehicle["cameras"][0], frame_hz=10, channel="visual", name="visual")]
    path = Path(tempfile.mkdtemp(prefix="comets-bench-")) / "three_at_10hz.yaml"
    data["name"] = "three_at_10hz"
    path.write_text(yaml.safe_dump(data))
    return path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=30.0)
    args = parser.parse_args()
    scenario = three_cameras_at_10hz()
    frames, motions, motions_ok, latency_ms = [0], [0], [0], []
    lock = threading.Lock()

    def on_frame(_):
        with lock:
            frames[0] += 1

    def on_motion(entry):
        with lock:
            motions[0] += 1
            motions_ok[0] += entry.message.status == "ok"
            latency_ms.append((time.time_ns() - entry.message.stamp_ns) / 1e6)

    with testing.local_router(mission="bench") as endpoint:
        common = ["--mission", "bench", "-e", endpoint]
        with Blackboard(testing.client_settings(endpoint, mission="bench"), component="bench") as board:
            board.subscribe(keys.frame("bench", "*", "*"), m.Frame, Callback(on_frame))
            board.subscribe(keys.motion("bench", "*", "*"), m.FrameMotion, Callback(on_motion))
            service = subprocess.Popen([sys.executable, "-m", "bbcs", "aiip", "stabilise-service", *common],
                                       stderr=subprocess.DEVNULL)
            board.wait_for_presence("aiip", "stabiliser", 60)
            epoch = time.time_ns() + 5_000_000_000
            agents = [subprocess.Popen([sys.executable, "-m", "bbcs", "agent", "--scenario", str(scenario), "--uav",
                                        uav, "--duration", str(args.seconds), "--epoch-ns", str(epoch), *common],
                                       stderr=subprocess.DEVNULL) for uav in ("karma", "marvin", "heron")]
            for agent in agents:
                agent.wait(3600)
            time.sleep(2.0)   # let the last motions arrive: a fixed drain, this is a measurement, not a test
            service.send_signal(2)
            service.wait(30)
    with lock:
        ratio = motions[0] / max(1, frames[0])
        p50 = statistics.median(latency_ms) if latency_ms else float("nan")
        p95 = statistics.quantiles(latency_ms, n=20)[18] if len(latency_ms) >= 20 else float("nan")
    print(f"3 cameras at 10 frames/s for {args.seconds:.0f} s: {frames[0]} frames, {motions[0]} motions "
          f"({motions_ok[0]} ok), motions/frames {ratio:.2f}; exposure-to-motion latency median {p50:.0f} ms, "
          f"p95 {p95:.0f} ms")


if __name__ == "__main__":
    main()
