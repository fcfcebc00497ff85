"""DACLE and TMS live: `comets up` on gestosa_g520_decoys in real time on this machine, with the system's
own geo-reference (telemetry, tracking, the plot's markers), against the world's truth.

Starts `comets up` for ``--seconds`` (default 150) on a fresh port and data folder, listens to every
``dacle/alarm/*`` and ``truth/fire``, takes the last ``tms/map``, then stops it. Prints:

- each alarm's final state and reason, the time from its first detection to its confirmation, and
  whether true fire was within its reach then (a confirmed alarm without it is a false alarm);
- for the alarms on a decoy: the fused location's error against each camera's own location's error
  (the baseline, from the same alarm's evidence);
- the terrain map's alignment with the true terrain texture over the 100 m plot (tiles of 16 m, phase
  correlation, tiles on burnt ground left out), against the same measure of the map shifted by a
  known 1 m (the measure's own check).

Run: ``.venv/bin/python bench/bench_dacle_tms_live.py [--seconds S] [-- extra comets up flags]``
"""

from __future__ import annotations

import argparse
import sys
import time

import cv2
import numpy as np

from bbcs import keys, messages as m, testing
from bbcs.board import Blackboard
from bbcs.delivery import Fifo
from live_system import comets_up
from ground_segment.core.mosaic import Mosaic, local_shifts_m
from uav_agents.scenario import load_scenario
from uav_agents.world import World

SCENARIO = "gestosa_g520_decoys"


def burnt_within(truth: m.TruthFire | None, point: np.ndarray, reach_m: float) -> bool:
    if truth is None or len(truth.burnt_enu_m) < 3:
        return False
    contour = np.asarray(truth.burnt_enu_m, np.float32).reshape(-1, 1, 2)
    return cv2.pointPolygonTest(contour, (float(point[0]), float(point[1])), True) >= -reach_m


def map_alignment(terrain: m.TerrainMap, truth: m.TruthFire | None) -> tuple[np.ndarray, np.ndarray]:
    """Tile shifts (N, 2) m of the map over the plot, and of the map moved 1 m east (the check)."""
    world = World(load_scenario(SCENARIO))
    image = cv2.imdecode(np.frombuffer(terrain.data, np.uint8), cv2.IMREAD_COLOR)
    seen = cv2.imdecode(np.frombuffer(terrain.coverage_png, np.uint8), cv2.IMREAD_GRAYSCALE) > 0
    grid = Mosaic(terrain.extent_m, terrain.resolution_m_per_px)
    reference = cv2.warpPerspective(world.terrain.image_bgr, grid.G_grid_from_ground @ world.terrain.G_ground_from_texture,
                                    (grid.width, grid.height), flags=cv2.INTER_AREA)
    usable = seen.copy()
    if truth is not None and len(truth.burnt_enu_m) >= 3:
        burnt = np.zeros(seen.shape, np.uint8)
        cells = np.column_stack([truth.burnt_enu_m, np.ones(len(truth.burnt_enu_m))]) @ grid.G_grid_from_ground.T
        cv2.fillPoly(burnt, [np.round(cells[:, :2]).astype(np.int32)], 1)
        usable &= cv2.dilate(burnt, np.ones((41, 41), np.uint8)) == 0          # 5 m around the burnt area
    r = terrain.resolution_m_per_px
    c0, r0 = int(round((0 - grid.east_min) / r)), int(round((grid.north_max - 100) / r))
    plot = (slice(r0, r0 + int(100 / r)), slice(c0, c0 + int(100 / r)))
    shifts = local_shifts_m(image[plot], reference[plot], usable[plot], r)
    moved = local_shifts_m(np.roll(image, int(round(1 / r)), axis=1)[plot], reference[plot], usable[plot], r)
    return shifts, moved


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=150.0, help="wall-clock seconds of the run")
    parser.add_argument("up_flags", nargs="*", help="more `comets up` flags (after --), e.g. --set tms.min_interval_s=0")
    args = parser.parse_args()
    scenario = load_scenario(SCENARIO)
    alarms: dict[str, list[m.Alarm]] = {}
    truth: dict[int, m.TruthFire] = {}
    terrain = None
    with comets_up(SCENARIO, extra=args.up_flags) as system:
        with Blackboard(testing.client_settings(system.endpoint), component="bench") as board, \
                board.subscribe(keys.alarm("demo", "*"), m.Alarm, Fifo(4096)) as alarm_sub, \
                board.subscribe(keys.truth("demo", "fire"), m.TruthFire, Fifo(4096)) as truths, \
                board.subscribe(keys.terrain_map("demo"), m.TerrainMap, Fifo(4)) as maps:
            deadline = time.monotonic() + args.seconds
            while time.monotonic() < deadline:
                if (entry := alarm_sub.recv(timeout=0.5)) is not None:
                    alarms.setdefault(entry.message.alarm_id, []).append(entry.message)
                while (t := truths.recv(timeout=0)) is not None:
                    truth[t.message.stamp_ns] = t.message
                while (t := maps.recv(timeout=0)) is not None:
                    terrain = t.message
            while (entry := alarm_sub.recv(timeout=0)) is not None:
                alarms.setdefault(entry.message.alarm_id, []).append(entry.message)
        if not alarms:
            print(system.log_tail(), file=sys.stderr)

    def truth_at(stamp_ns: int) -> m.TruthFire | None:
        return truth[min(truth, key=lambda s: abs(s - stamp_ns))] if truth else None

    start_ns = min(a[0].first_detected_ns for a in alarms.values()) if alarms else 0
    print("alarm | first detected s | state | confirmed after s | true fire within its reach when decided | reason")
    false_confirmed, missed, confirm_times = 0, 0, []
    for alarm_id, history in sorted(alarms.items(), key=lambda kv: kv[1][0].first_detected_ns):
        last = history[-1]
        after = (last.confirmed_ns - last.first_detected_ns) / 1e9 if last.confirmed_ns else None
        decided = next((a for a in history if a.state == last.state), last)
        fire_there = burnt_within(truth_at(decided.stamp_ns), np.asarray(decided.position_enu_m[:2]),
                                  decided.radius_m + 3 * float(np.sqrt(np.trace(decided.cov_m2))))
        if last.state == "confirmed":
            false_confirmed += not fire_there
            confirm_times.append(after)
        elif last.state == "rejected":
            missed += fire_there
        print(f"{alarm_id} | {(last.first_detected_ns - start_ns) / 1e9:6.1f} | {last.state.value} | "
              f"{'-' if after is None else f'{after:.1f}'} | {fire_there} | {last.reason}")
    print("\ndecoy | alarm | states with two cameras' locations | fused error mean m (1-sigma) | each camera's own")
    fused_errors, single_errors = [], []
    for decoy in scenario.decoys:
        for alarm_id, history in alarms.items():
            if np.linalg.norm(np.asarray(history[-1].position_enu_m[:2]) - decoy.enu_m) > decoy.radius_m + 8.0:
                continue
            fused, own, sigma = [], {}, []
            for alarm in history:                         # every published state in which two cameras placed it
                located = [e for e in alarm.evidence if e.enu_m is not None]
                if len(located) < 2:
                    continue
                fused.append(float(np.linalg.norm(np.asarray(alarm.position_enu_m[:2]) - decoy.enu_m)))
                sigma.append(float(np.sqrt(np.trace(alarm.cov_m2) / 2)))
                for e in located:
                    own.setdefault(f"{e.uav}/{e.camera}", []).append(float(np.linalg.norm(np.asarray(e.enu_m[:2])
                                                                                         - decoy.enu_m)))
            if not fused:
                print(f"{decoy.name} | {alarm_id} | 0 | one camera placed it: "
                      f"{np.linalg.norm(np.asarray(history[-1].position_enu_m[:2]) - decoy.enu_m):.2f} m")
                continue
            fused_errors.append(np.mean(fused))
            single_errors.append(np.mean([np.mean(v) for v in own.values()]))
            print(f"{decoy.name} | {alarm_id} | {len(fused)} | {np.mean(fused):.2f} ({np.mean(sigma):.2f}) | "
                  + ", ".join(f"{k} {np.mean(v):.2f}" for k, v in sorted(own.items())))
    print(f"\n{len(alarms)} alarms, {sum(h[-1].state == 'confirmed' for h in alarms.values())} confirmed, "
          f"{false_confirmed} of them false; {sum(h[-1].state == 'rejected' for h in alarms.values())} rejected, "
          f"{missed} of them where true fire was")
    if confirm_times:
        print(f"time from first detection to confirmation: {min(confirm_times):.1f}-{max(confirm_times):.1f} s "
              f"(scenario's bound {scenario.alarm_confirm_within_s:g} s)")
    if fused_errors:
        print(f"decoy alarms: fused error mean {np.mean(fused_errors):.2f} m against the cameras' own "
              f"{np.mean(single_errors):.2f} m (ratio {np.mean(fused_errors) / np.mean(single_errors):.2f})")
    if terrain is not None:
        shifts, moved = map_alignment(terrain, truth_at(terrain.stamp_ns))
        d, dm = np.linalg.norm(shifts, axis=1), np.linalg.norm(moved, axis=1)
        print(f"terrain map at {(terrain.stamp_ns - start_ns) / 1e9:.0f} s, {terrain.frames} frames: alignment over the "
              f"plot, {len(d)} tiles of 16 m: median {np.median(d):.2f} m, mean {d.mean():.2f} m, p95 "
              f"{np.percentile(d, 95):.2f} m; the same map moved 1 m east measures {np.median(dm):.2f} m")
    return 0 if alarms else 1


if __name__ == "__main__":
    raise SystemExit(main())
