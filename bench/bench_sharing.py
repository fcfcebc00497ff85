"""Stabiliser instances sharing the streams over routers in a mesh: throughput against the number of
instances, and the hand-over when one is killed.

Three `comets router` processes in a chain (vehicles <- ground-1 <- ground-2, as on three hosts); a
publisher on the first puts ``--uavs`` UAVs' 640x480 visual frames at ``--rate`` Hz (a textured ground
panning); 1, 2, then 3 `comets aiip stabilise-service` instances join, each on the next router, and for
``--seconds`` after each join the motions arriving at a client of the last router are counted: motions
per second (and per instance), the share of the frames served, p95 latency from the frame's exposure
stamp. The baseline is one instance (the ratio of each row to it), and the frames put (the share).
Then the busiest instance is killed (SIGKILL): how long after it each of its UAVs got a motion from
another instance, and how many (uav, seq) were served twice over the whole run.

Run: ``.venv/bin/python bench/bench_sharing.py [--seconds 20] [--uavs 12] [--rate 10]``
"""

from __future__ import annotations

import argparse
import signal
import subprocess
import sys
import threading
import time
from collections import defaultdict

import cv2
import numpy as np
import zenoh

from bbcs import keys, messages as m, testing
from bbcs.board import Blackboard
from bbcs.delivery import Callback
from service_layer.sharing import assign

MISSION = "bench"


class Seen:
    """Every motion: its arrival, writer and latency; the frames put."""

    def __init__(self) -> None:
        self.motions: list[tuple[float, str, str, int, float, float]] = []
        """arrival, writer, uav, seq, latency ms, the stabiliser's own time ms"""
        self.frames: list[tuple[float, str, int]] = []
        self.lock = threading.Lock()

    def on_motion(self, entry) -> None:
        with self.lock:
            message = entry.message
            self.motions.append((time.monotonic(), entry.writer, message.uav, message.seq,
                                 (time.time_ns() - message.stamp_ns) / 1e6, message.elapsed_ms))

    def window(self, start: float, end: float):
        with self.lock:
            return ([x for x in self.motions if start <= x[0] < end], [x for x in self.frames if start <= x[0] < end])


def publish(board: Blackboard, uavs: list[str], rate: float, seen: Seen, stop: threading.Event) -> None:
    rng = np.random.default_rng(3)
    ground = cv2.resize(rng.integers(0, 255, (180, 240), dtype=np.uint8), (1440, 1080), interpolation=cv2.INTER_CUBIC)
    ground = cv2.cvtColor(ground, cv2.COLOR_GRAY2BGR)
    publishers = {uav: board.publisher(keys.frame(MISSION, uav, "visual"), m.Frame) for uav in uavs}
    seq, next_at = 0, time.monotonic()
    while not stop.is_set():
        x = 40 + (seq * 6) % 600
        jpeg = cv2.imencode(".jpg", ground[200:680, x:x + 640], [cv2.IMWRITE_JPEG_QUALITY, 85])[1].tobytes()
        for uav in uavs:
            publishers[uav].put(testing.frame(uav, data=jpeg, seq=seq))
            with seen.lock:
                seen.frames.append((time.monotonic(), uav, seq))
        seq += 1
        next_at += 1.0 / rate
        stop.wait(max(0.0, next_at - time.monotonic()))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=20.0, help="measured after each join")
    parser.add_argument("--uavs", type=int, default=12)
    parser.add_argument("--rate", type=float, default=10.0, help="frames per second of each UAV")
    args = parser.parse_args()
    uavs = [f"u{i:02d}" for i in range(args.uavs)]
    endpoints = [f"tcp/127.0.0.1:{testing.free_port()}" for _ in range(3)]
    routers = [subprocess.Popen([sys.executable, "-m", "bbcs", "router", "-l", listen, *connect],
                                stderr=subprocess.PIPE, text=True)
               for listen, connect in zip(endpoints, ([], ["--connect", endpoints[0]], ["--connect", endpoints[1]]))]
    workers: dict[str, subprocess.Popen] = {}
    stop = threading.Event()
    try:
        for router in routers:
            assert "listening on" in router.stderr.readline()
        with Blackboard(testing.client_settings(endpoints[0], mission=MISSION), component="fleet") as fleet, \
                Blackboard(testing.client_settings(endpoints[2], mission=MISSION), component="ground") as ground:
            for uav in uavs:
                fleet.declare_presence("agent", uav)
            seen = Seen()
            ground.subscribe(keys.motion(MISSION, "*", "visual"), m.FrameMotion, Callback(seen.on_motion, direct=True))
            members: set[str] = set()
            changed = threading.Condition()

            def on_token(sample) -> None:
                with changed:
                    instance = str(sample.key_expr).rsplit("/", 1)[1]
                    (members.add if sample.kind == zenoh.SampleKind.PUT else members.discard)(instance)
                    changed.notify_all()
            ground.own(ground.session.liveliness().declare_subscriber(
                keys.worker(MISSION, "aiip", "stabiliser", "*"), on_token, history=True))
            publisher = threading.Thread(target=publish, args=(fleet, uavs, args.rate, seen, stop), daemon=True)
            publisher.start()
            print(f"{args.uavs} UAVs x {args.rate:g} frames/s of 640x480 JPEG, stabiliser instances on three "
                  f"routers in a chain, {args.seconds:g} s measured after each join")
            print("instances | motions/s | each instance's | / one instance's | frames served | p95 latency ms | "
                  "the stabiliser's own ms a frame (median)")
            one = None
            for k, endpoint in enumerate(endpoints, start=1):
                before = set(members)
                workers_before = len(workers)
                process = subprocess.Popen([sys.executable, "-m", "bbcs", "aiip", "stabilise-service", "--mission",
                                            MISSION, "-e", endpoint], stdout=subprocess.DEVNULL,
                                           stderr=subprocess.DEVNULL)
                with changed:
                    assert changed.wait_for(lambda: len(members) == workers_before + 1, 120)
                    workers[(members - before).pop()] = process
                time.sleep(3.0 + (5.0 if k == 1 else 0.0))     # pacing: settle (the first also warms up)
                start = time.monotonic()
                time.sleep(args.seconds)
                motions, frames = seen.window(start, time.monotonic())
                rate = len(motions) / args.seconds
                one = one or rate
                served = len({(u, s) for _, _, u, s, _, _ in motions} & {(u, s) for _, u, s in frames}) / len(frames)
                p95 = np.percentile([x[4] for x in motions], 95)
                own = np.median([x[5] for x in motions])
                each = sorted((sum(x[1] == w for x in motions) / args.seconds for w in workers), reverse=True)
                print(f"{k} | {rate:.1f} | {' + '.join(f'{r:.0f}' for r in each)} | {rate / one:.2f} | {served:.0%} | "
                      f"{p95:.0f} | {own:.0f}")
            table = assign(workers, uavs)
            victim = max(workers, key=lambda w: sum(o == w for o in table.values()))
            orphans = [uav for uav, o in table.items() if o == victim]
            killed = time.monotonic()
            workers[victim].send_signal(signal.SIGKILL)
            with changed:
                assert changed.wait_for(lambda: victim not in members, 30)
            gone_after = time.monotonic() - killed
            time.sleep(5.0)                                    # pacing: let the survivors take over
            with seen.lock:
                resumed = {uav: min((t for t, w, u, _, _, _ in seen.motions if u == uav and t > killed and w != victim),
                                    default=float("nan")) - killed for uav in orphans}
                writers = defaultdict(set)
                for _, w, u, s, _, _ in seen.motions:
                    writers[(u, s)].add(w)
            twice = sum(1 for ws in writers.values() if len(ws) > 1)
            print(f"SIGKILL of the instance serving {len(orphans)} UAVs: its token gone after {gone_after:.2f} s; "
                  f"its UAVs resumed after {min(resumed.values()):.2f} to {max(resumed.values()):.2f} s "
                  f"(the lease is 10 s)")
            print(f"(uav, seq) served twice over the whole run: {twice} of {len(writers)}")
            stop.set()
            publisher.join(10)                                  # before the boards close
    finally:
        stop.set()
        for process in list(workers.values()) + routers:
            if process.poll() is None:
                process.send_signal(signal.SIGINT)
        for process in list(workers.values()) + routers:
            try:
                process.wait(20)
            except subprocess.TimeoutExpired:
                process.kill()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
