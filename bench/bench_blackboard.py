"""Blackboard throughput and store latency, each against raw Zenoh in the same run.

1. Publish/subscribe through one loopback router, publisher in this process,
   subscriber in another: raw Zenoh (bytes in, ``payload.to_bytes()`` out)
   against the typed path (model → codec → put → subscriber → decode →
   model), for telemetry messages and for 640×480 JPEG-sized frames
   (50 kB). Both paths use the same priority, express flag and blocking
   congestion control, so every message is delivered and counted.
   Telemetry is measured express (unbatched: how the blackboard sends it,
   for latency) and batched; frames batched (how the blackboard sends them).
2. ``get`` of one key's latest value from a store holding 10,000 keys,
   against a bare Zenoh queryable answering a fixed payload (the floor of a
   Zenoh query on this machine).

Run: ``.venv/bin/python bench/bench_blackboard.py [--quick]``
"""

from __future__ import annotations

import argparse
import dataclasses
import multiprocessing as mp
import os
import statistics
import subprocess
import sys
import tempfile
import threading
import time

import numpy as np
import zenoh

from bbcs import codec, keys, messages as m, qos, testing
from bbcs.board import Blackboard
from bbcs.delivery import Callback

MISSION = "bench"


def subscriber_main(endpoint: str, key: str, typed: bool, n: int, ready, result, shared_memory: bool | None) -> None:
    """Count n messages; report (monotonic ns of the last, decoded count)."""
    settings = testing.client_settings(endpoint, mission=MISSION, shared_memory=shared_memory)
    arrivals = {"count": 0, "last_ns": 0}
    finished = threading.Event()

    def count(_: object) -> None:
        arrivals["count"] += 1
        if arrivals["count"] == n:
            arrivals["last_ns"] = time.monotonic_ns()
            finished.set()

    with Blackboard(settings, component="bench-sub") as board:
        if typed:
            model = m.Frame if "/frame" in key else m.Telemetry
            board.subscribe(key, model, Callback(count))
        else:
            board.own(board.session.declare_subscriber(key, lambda s: count(s.payload.to_bytes())))
        ready.set()
        finished.wait(300)
        result.put((arrivals["last_ns"], arrivals["count"], board.rejections.total))


def run_stream(endpoint: str, key: str, messages: list[m.Message], typed: bool, express: bool,
               shared_memory: bool | None = None) -> float:
    """Messages per second from the first put to the last arrival."""
    ctx = mp.get_context("spawn")
    ready, result = ctx.Event(), ctx.Queue()
    proc = ctx.Process(target=subscriber_main,
                       args=(endpoint, key, typed, len(messages), ready, result, shared_memory))
    proc.start()
    ready.wait(60)
    quality = qos.for_schema(messages[0].schema_name)
    blocking = dataclasses.replace(quality, congestion=zenoh.CongestionControl.BLOCK,  # nothing dropped
                                   express=express)
    with Blackboard(testing.client_settings(endpoint, mission=MISSION, shared_memory=shared_memory),
                    component="bench-pub") as board:
        if typed:
            pub = board.publisher(key, type(messages[0]), quality=blocking)
            assert board.wait_for_subscribers(key)
            start = time.monotonic_ns()
            for message in messages:
                pub.put(message)
        else:
            payloads = [codec.encode(message) for message in messages]
            raw = board.session.declare_publisher(key, priority=blocking.priority,
                                                  congestion_control=blocking.congestion, express=blocking.express)
            assert board.wait_for_subscribers(key)
            start = time.monotonic_ns()
            for payload in payloads:
                raw.put(payload, timestamp=board.session.new_timestamp())
        last_ns, count, rejected = result.get(timeout=300)
    proc.join(30)
    if count != len(messages) or rejected:
        raise RuntimeError(f"subscriber got {count} of {len(messages)} ({rejected} rejected)")
    return len(messages) / ((last_ns - start) / 1e9)


def store_latency(endpoint: str, n_keys: int, n_gets: int) -> tuple[float, float]:
    """Median ms of a get of one key from a store of n_keys, and of a bare queryable."""
    data = tempfile.mkdtemp(prefix="comets-bench-store-")
    store = subprocess.Popen([sys.executable, "-m", "bbcs", "store", "--data", data, "-e", endpoint,
                              "--mission", MISSION], stderr=subprocess.DEVNULL)
    try:
        with Blackboard(testing.client_settings(endpoint, mission=MISSION), component="bench") as board:
            if not board.wait_for_presence("store", "store", 60):
                raise RuntimeError("store did not start")
            for i in range(n_keys):
                board.put(keys.telemetry(MISSION, f"u{i}"), testing.telemetry(f"u{i}"))
            testing.wait_durable(board, "store", n_keys, timeout=300)
            rng = np.random.default_rng(1)
            targets = [keys.telemetry(MISSION, f"u{i}") for i in rng.integers(0, n_keys, n_gets)]
            ours = []
            for key in targets:
                t = time.perf_counter()
                entry = board.latest(key, m.Telemetry)
                ours.append(time.perf_counter() - t)
                assert entry is not None and entry.key == key
            payload = codec.encode(testing.telemetry())
            floor_key = f"comets/{MISSION}/truth/floor"
            queryable = board.session.declare_queryable(
                floor_key, lambda q: (q.reply(floor_key, payload), q.drop()))
            floor = []
            for _ in targets:
                t = time.perf_counter()
                replies = [r for r in board.session.get(floor_key, target=zenoh.QueryTarget.ALL) if r.ok]
                floor.append(time.perf_counter() - t)
                assert len(replies) == 1
            queryable.undeclare()
    finally:
        store.send_signal(2)
        store.wait(30)
    return statistics.median(ours) * 1e3, statistics.median(floor) * 1e3


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer messages (a smoke run)")
    parser.add_argument("--repeat", type=int, default=3, help="runs of each stream; the median is printed")
    args = parser.parse_args()
    n_tel, n_frames, n_keys, n_gets = (2000, 300, 1000, 100) if args.quick else (20000, 3000, 10000, 500)
    rng = np.random.default_rng(0)
    telemetry = [testing.telemetry(stamp_ns=i + 1, east_m=float(i), rng=rng) for i in range(n_tel)]
    jpeg = testing.jpeg_header(640, 480) + rng.integers(0, 256, 50_000, dtype=np.uint8).tobytes()
    frames = [m.Frame(stamp_ns=i + 1, uav="karma", camera="visual", channel="visual", seq=i, width_px=640,
                      height_px=480, encoding="jpeg", data=jpeg) for i in range(n_frames)]
    print(f"machine: {os.cpu_count()} cores, python {sys.version.split()[0]}")
    tel_key, frame_key = keys.telemetry(MISSION, "karma"), keys.frame(MISSION, "karma", "visual")
    rows = (("telemetry, express", tel_key, telemetry, True, None),      # as the blackboard sends telemetry
            ("telemetry, batched", tel_key, telemetry, False, None),
            ("frame 50 kB, batched", frame_key, frames, False, None),    # as the blackboard sends frames
            ("frame, no shared memory", frame_key, frames, False, False))  # as between hosts
    rates = {}
    for label, key, batch, express, shared_memory in rows:
        with testing.local_router(mission=MISSION, shared_memory=shared_memory) as endpoint:
            raws, typeds = [], []
            for _ in range(args.repeat):   # alternate, so drifts of the machine hit both alike
                raws.append(run_stream(endpoint, key, batch, False, express, shared_memory))
                typeds.append(run_stream(endpoint, key, batch, True, express, shared_memory))
        raw, typed = rates[label] = statistics.median(raws), statistics.median(typeds)
        print(f"{label:26s} raw {raw:9.0f} msg/s  typed {typed:9.0f} msg/s  ratio typed/raw {typed / raw:.2f}"
              f"  (median of {args.repeat})")
    (raw_shm, typed_shm), (raw_link, typed_link) = rates["frame 50 kB, batched"], rates["frame, no shared memory"]
    print(f"frames through shared memory / over the link: raw {raw_shm / raw_link:.2f}, typed {typed_shm / typed_link:.2f}")
    with testing.local_router(mission=MISSION) as endpoint:
        ours, floor = store_latency(endpoint, n_keys, n_gets)
        print(f"store get, 1 key of {n_keys}: median {ours:.3f} ms   bare Zenoh queryable {floor:.3f} ms   "
              f"ratio {ours / floor:.2f}")


if __name__ == "__main__":
    main()
