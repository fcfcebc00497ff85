"""End-to-end latency with the whole system live: `comets up` on a scenario in real time on this machine.

For ``--seconds`` (default 120) after a 20-s warm-up, every stabilised frame (``aiip/*/*/stabilised``)
and every fire observation (``aiip/*/*/fire``) is timed from its frame's exposure stamp to its arrival
here, and so are the stages between (the frame's motion, ``aiip/*/*/motion``, and its geo-reference,
``aiip/*/*/georef``, which the fire observation waits for); the raw frames (``uav/*/camera/*/frame``) are timed the same way, the baseline (what the agents'
own publication costs before any processing). The real-time factor is the simulated time the UAVs'
telemetry advanced over the wall-clock time it took; the share of each camera stream's frames that got a
motion and a geo-reference (the worst stream is the figure), and the frames processed per second.
Target (issue 21): p95 under 250 ms, every stream at least 98 % served.

Run: ``.venv/bin/python bench/bench_system_latency.py [--seconds S] [--scenario NAME] [--workers N]``
"""

from __future__ import annotations

import argparse
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from bbcs import keys, messages as m, testing
from bbcs.board import Blackboard
from bbcs.delivery import Callback
from live_system import comets_up


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=120.0, help="wall-clock seconds measured")
    parser.add_argument("--warm-up", type=float, default=20.0, help="wall-clock seconds before measuring")
    parser.add_argument("--scenario", default="gestosa_g520")
    parser.add_argument("--workers", type=int, default=1, help="instances of each image service")
    parser.add_argument("--record", action="store_true", help="with `comets record` recording the whole mission")
    args = parser.parse_args()
    latencies: dict[str, list[float]] = {"frame": [], "motion": [], "stabilised": [], "georef": [], "fire": []}
    seen: dict[str, set] = {kind: set() for kind in latencies}       # (uav, camera, seq) of each kind
    telemetry: list[tuple[float, int]] = []
    measuring = False

    def timer(kind: str):
        def on_entry(entry) -> None:
            if measuring:
                message = entry.message
                latencies[kind].append((time.time_ns() - message.stamp_ns) / 1e6)
                seen[kind].add((message.uav, message.camera, message.seq))
        return on_entry

    def on_telemetry(entry) -> None:
        if measuring and entry.message.uav == "karma":
            telemetry.append((time.monotonic(), entry.message.stamp_ns))

    with comets_up(args.scenario, workers=args.workers) as system, tempfile.TemporaryDirectory() as folder:
        recorder = (subprocess.Popen([sys.executable, "-m", "bbcs", "record", "--out", f"{folder}/mission.mcap", "-e",
                                      system.endpoint], stderr=subprocess.DEVNULL) if args.record else None)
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
        if recorder is not None:
            recorder.send_signal(signal.SIGINT)
            recorder.wait(60)
            print(f"recorded {Path(folder, 'mission.mcap').stat().st_size / 1e6:.0f} MB")
        if not latencies["fire"]:
            print(system.log_tail(), file=sys.stderr)
            return 1
    baseline = np.median(latencies["frame"])
    print(f"{args.seconds:g} s of {args.scenario} live with {args.workers} instance(s) of each image service"
          f"{', recorded by comets record' if args.record else ''}, after {args.warm_up:g} s warm-up")
    print("what | count | per s | median ms | p95 ms | median / the raw frame's | worst stream served")
    frames = {}
    for uav, camera, seq in seen["frame"]:
        frames.setdefault((uav, camera), set()).add(seq)
    for kind, values in latencies.items():
        v = np.asarray(values)
        shares = {stream: len({s for u, c, s in seen[kind] if (u, c) == stream} & seqs) / len(seqs)
                  for stream, seqs in frames.items()}
        worst = min(shares, key=shares.get)
        print(f"{kind} | {len(v)} | {len(v) / args.seconds:.1f} | {np.median(v):.0f} | {np.percentile(v, 95):.0f} | "
              f"{np.median(v) / baseline:.1f} | {shares[worst]:.0%} ({'/'.join(worst)})")
    (w0, s0), (w1, s1) = telemetry[0], telemetry[-1]
    print(f"real-time factor: {(s1 - s0) / 1e9 / (w1 - w0):.3f} (simulated seconds per wall-clock second)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
