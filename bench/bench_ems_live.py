"""The whole chain live: `comets up` on gestosa_g520 in real time on this machine, the EMS's fronts
against the world's truth, with the system's own geo-reference (telemetry, tracking, the plot's markers).

Starts `comets up` (router, store, world, the three UAVs, stabiliser, geo-reference, tracker, fire
service, EMS) for ``--seconds`` (default 200) on a fresh port and data folder, listens to ``ems/front``
and ``truth/fire``, then stops it. For each front: the mean distance from its points to the true front
lines at the same time, its rate of spread against the engine's (the same-process baseline: the
perception-only figures of bench_fire_front.py on true poses), its flame height against the fire's.

Run: ``.venv/bin/python bench/bench_ems_live.py [--seconds S]``
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from bbcs import keys, messages as m, testing
from bbcs.board import Blackboard
from bbcs.delivery import Fifo
from geometry.geodesy import origin_from
from live_system import comets_up


def distance_to_lines(points: np.ndarray, lines: list[np.ndarray]) -> np.ndarray:
    """(N,) metres from each point (N, 2) to the nearest segment of the polylines."""
    best = np.full(len(points), np.inf)
    for line in lines:
        a, b = line[:-1], line[1:]
        ab = b - a
        t = np.clip(((points[:, None] - a[None]) * ab[None]).sum(-1) / np.maximum((ab ** 2).sum(-1), 1e-12), 0, 1)
        nearest = a[None] + t[..., None] * ab[None]
        best = np.minimum(best, np.linalg.norm(points[:, None] - nearest, axis=2).min(axis=1))
    return best


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=200.0, help="wall-clock seconds of the run")
    args = parser.parse_args()
    with comets_up() as system:
        with Blackboard(testing.client_settings(system.endpoint), component="bench") as board, \
                board.subscribe(keys.front("demo"), m.FireFront, Fifo(64)) as fronts, \
                board.subscribe(keys.truth("demo", "fire"), m.TruthFire, Fifo(4096)) as truths:
            with board.subscribe(keys.telemetry("demo", "karma"), m.Telemetry, Fifo(4)) as telemetry:
                origin = origin_from(telemetry.recv(timeout=60).message)   # then closed: a full FIFO
            got, truth = [], {}                                              # would hold the publisher back
            deadline = time.monotonic() + args.seconds
            while time.monotonic() < deadline:
                if (entry := fronts.recv(timeout=1.0)) is not None:
                    got.append(entry.message)
                while (t := truths.recv(timeout=0)) is not None:
                    truth[t.message.stamp_ns] = t.message
            while (t := truths.recv(timeout=0)) is not None:       # what is queued (it never ends)
                truth[t.message.stamp_ns] = t.message
        if not got:
            print(system.log_tail(), file=sys.stderr)
    print("front time | mean / median distance to the true front, m | ROS ours / engine m/s | "
          "flame height ours / true m | UAVs")
    rows = []
    for front in got:
        true_fire = truth.get(front.stamp_ns) or truth[min(truth, key=lambda s: abs(s - front.stamp_ns))]
        points = np.array([origin.to_enu(lat, lon, origin.alt_m)[:2] for line in front.front_lonlat_deg
                           for lon, lat in line])
        lines = [np.asarray(line) for line in true_fire.front_enu_m if len(line) >= 2]
        d = distance_to_lines(points, lines) if len(points) and lines else np.array([np.nan])
        ros = front.rate_of_spread_mps.value if front.rate_of_spread_mps else np.nan
        height = front.flame_height_m.value if front.flame_height_m else np.nan
        rows.append((d.mean(), ros / true_fire.rate_of_spread_mps - 1, height / true_fire.flame_height_m - 1))
        print(f"{(front.stamp_ns - got[0].stamp_ns) / 1e9:5.0f} s | {d.mean():.2f} / {np.median(d):.2f} | "
              f"{ros:.3f} / {true_fire.rate_of_spread_mps:.3f} | {height:.2f} / {true_fire.flame_height_m:.2f} | "
              f"{' '.join(front.uavs)}")
    if rows:
        r = np.array(rows)
        print(f"\n{len(rows)} fronts: mean distance {np.nanmin(r[:, 0]):.2f}-{np.nanmax(r[:, 0]):.2f} m; rate of spread "
              f"{np.nanmin(r[:, 1]):+.0%} to {np.nanmax(r[:, 1]):+.0%} of the engine's; flame height "
              f"{np.nanmin(r[:, 2]):+.0%} to {np.nanmax(r[:, 2]):+.0%}")
    return 0 if got else 1


if __name__ == "__main__":
    raise SystemExit(main())
