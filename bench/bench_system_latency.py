"""End-to-end latency with the whole system live: `comets up` on gestosa_g520 in real time on this machine.

For ``--seconds`` (default 120) after a 20-s warm-up, every stabilised frame (``aiip/*/*/stabilised``)
and every fire observation (``aiip/*/*/fire``) is timed from its frame's exposure stamp to its arrival
here, and so are the stages between (the frame's motion, ``aiip/*/*/motion``, and its geo-reference,
``aiip/*/*/georef``, which the fire observation waits for); the raw frames (``uav/*/camera/*/frame``) are timed the same way, the baseline (what the agents'
own publication costs before any processing). The real-time factor is the simulated time the UAVs'
telemetry advanced over the wall-clock time it took. Target: p95 under 250 ms with all three UAVs.

Run: ``.venv/bin/python bench/bench_system_latency.py [--seconds S]``
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from bbcs import keys, messages as m, testing
from bbcs.board import Blackboard
from bbcs.delivery import Callback
from live_system import comets_up


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=120.0, help="wall-clock seconds measured")
    parser.add_argument("--warm-up", type=float, default=20.0, help="wall-clock seconds before measuring")
    args = parser.parse_args()
    latencies: dict[str, list[float]] = {"frame": [], "motion": [], "stabilised": [], "georef": [], "fire": []}
    telemetry: list[tuple[float, int]] = []
    measuring = False

    def timer(kind: str):
        def on_entry(entry) -> None:
            if measuring:
                latencies[kind].append((time.time_ns() - entry.message.stamp_ns) / 1e6)
        return on_entry

    def on_telemetry(entry) -> None:
        if measuring and entry.message.uav == "karma":
            telemetry.append((time.monotonic(), entry.message.stamp_ns))

    with comets_up() as system:
        with Blackboard(testing.client_settings(system.endpoint), component="bench") as board:
            mission = board.mission
            board.subscribe(keys.frame(mission, "*", "*"), m.Frame, Callback(timer("frame"), direct=True))
            board.subscribe(keys.stabilised(mission, "*", "*"), m.StabilisedFrame,
                            Callback(timer("stabilised"), direct=True))
            board.subscribe(keys.fire(mission, "*", "*"), m.FireObservation, Callback(timer("fire"), direct=True))
            board.subscribe(keys.motion(mission, "*", "*"), m.FrameMotion, Callback(timer("motion"), direct=True))
            board.subscribe(keys.georef(mission, "*", "*"), m.GeoReference, Callback(timer("georef"), direct=True))
            board.subscribe(keys.telemetry(mission, "*"), m.Telemetry, Callback(on_telemetry, direct=True))
            time.sleep(args.warm_up)                  # pacing the benchmark, not synchronising
            measuring = True
            time.sleep(args.seconds)
            measuring = False
        if not latencies["fire"]:
            print(system.log_tail(), file=sys.stderr)
            return 1
    baseline = np.median(latencies["frame"])
    print(f"{args.seconds:g} s of gestosa_g520 live (three UAVs, every service), after {args.warm_up:g} s warm-up")
    print("what | count | median ms | p95 ms | median / the raw frame's")
    for kind, values in latencies.items():
        v = np.asarray(values)
        print(f"{kind} | {len(v)} | {np.median(v):.0f} | {np.percentile(v, 95):.0f} | {np.median(v) / baseline:.1f}")
    (w0, s0), (w1, s1) = telemetry[0], telemetry[-1]
    print(f"real-time factor: {(s1 - s0) / 1e9 / (w1 - w0):.3f} (simulated seconds per wall-clock second)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
