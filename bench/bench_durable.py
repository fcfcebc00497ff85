"""Acknowledged writes against plain puts, into the same store in the same run.

A `comets store` process (with and without ``--fsync``) on a loopback router; this process writes alarms:

- **plain**: ``board.put`` of N alarms as fast as they go, then waits until the store's stats say all N
  are committed: the rate at which records reach the disk when nobody waits for each;
- **acknowledged**: ``put_durable`` of N alarms one after another (each returns once the store has it
  on disk): the rate and the latency of one acknowledged write;
- **outbox**: N alarms through an ``Outbox`` (sent at once, confirmed in order in the background), then
  ``flush``: what a consumer's records cost.

Run: ``.venv/bin/python bench/bench_durable.py [--records 300]``
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time

import numpy as np

from bbcs import keys, messages as m, testing
from bbcs.board import Blackboard
from bbcs.durable import Outbox, put_durable


def alarm(k: int) -> m.Alarm:
    return m.Alarm(stamp_ns=time.time_ns(), alarm_id=f"a{k % 50}", state=m.AlarmState.DETECTED,
                   position_enu_m=(float(k), 0.0, 0.0), lat_deg=40.2, lon_deg=-8.4, cov_m2=np.eye(2),
                   first_detected_ns=1, reason="bench")


def committed(board: Blackboard) -> int:
    stats = board.latest(keys.store_stats(board.mission, "store"), m.StoreStats, timeout=5)
    return stats.message.durable if stats else -1


def run(endpoint: str, fsync: bool, n: int) -> dict[str, float]:
    with tempfile.TemporaryDirectory() as data:
        store = subprocess.Popen([sys.executable, "-m", "bbcs", "store", "--data", data, "-e", endpoint,
                                  "--mode", "client", *(["--fsync"] if fsync else [])],
                                 stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        try:
            with Blackboard(testing.client_settings(endpoint), component="bench") as board:
                if not board.wait_for_presence("store", "store", 30):
                    raise SystemExit("the store did not come up")
                start = time.perf_counter()
                for k in range(n):
                    board.put(keys.alarm(board.mission, f"a{k % 50}"), alarm(k))
                while committed(board) < n:
                    time.sleep(0.01)               # polling the store's stats, pacing only
                plain = n / (time.perf_counter() - start)

                latencies = []
                start = time.perf_counter()
                for k in range(n):
                    began = time.perf_counter()
                    put_durable(board, keys.alarm(board.mission, f"a{k % 50}"), alarm(k))
                    latencies.append((time.perf_counter() - began) * 1e3)
                acknowledged = n / (time.perf_counter() - start)

                outbox = Outbox(board)
                start = time.perf_counter()
                for k in range(n):
                    outbox.put(keys.alarm(board.mission, f"a{k % 50}"), alarm(k))
                if not outbox.flush(120):
                    raise SystemExit("the outbox did not flush")
                through_outbox = n / (time.perf_counter() - start)
                outbox.close()
        finally:
            store.terminate()
            store.wait(30)
    return {"plain": plain, "acknowledged": acknowledged, "outbox": through_outbox,
            "median_ms": float(np.median(latencies)), "p95_ms": float(np.percentile(latencies, 95))}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--records", type=int, default=300)
    args = parser.parse_args()
    with testing.local_router() as endpoint:
        print(f"{args.records} alarms (~{len(alarm(0).model_dump_json())} B) each way, one store on loopback")
        print("store | plain records/s to disk | acknowledged /s | outbox /s | acknowledged / plain | "
              "one acknowledged write: median, p95 ms")
        for fsync in (False, True):
            r = run(endpoint, fsync, args.records)
            print(f"{'--fsync' if fsync else 'default'} | {r['plain']:.0f} | {r['acknowledged']:.0f} | "
                  f"{r['outbox']:.0f} | {r['acknowledged'] / r['plain']:.2f} | {r['median_ms']:.1f}, {r['p95_ms']:.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
