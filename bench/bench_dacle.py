"""DACLE and TMS in simulated time against the simulator's truth, on gestosa_g520_decoys.

DACLE: every camera at its rate for ``--seconds`` (default 120) of simulated time, each frame
geo-referenced from its UAV's noisy telemetry alone (no markers, no tracking: the hardest case for
the location), DACLE in the loop with its second looks applied to the vehicles. Prints each alarm's
fate, the time from first detection to confirmation, the false alarms confirmed, and for the decoys the
fused location's error against the single looks' and each UAV's own estimate's (the baselines, from
the same run), with the fused covariance's consistency (NEES, 2 if exact). Speed: DACLE's time per
observation against the fire service's on the same frames (its input's cost).

TMS: the three visual cameras' first 8 s (before ignition) onto the 400 m map at 0.25 m, with true
geo-references (the mosaic alone) and with telemetry ones; alignment with the true terrain texture
over the plot. Speed: a frame onto the map against OpenCV warping it onto the whole map (the naive
way, the baseline).

Run: ``.venv/bin/python bench/bench_dacle.py [--seconds S]``
"""

from __future__ import annotations

import argparse
import time

import cv2
import numpy as np

from aiip_services.fire_service import FireService
from evaluation.fire_chain import telemetry_georef, true_georef
from ground_segment.core.mosaic import Mosaic, local_shifts_m
from evaluation.dacle_loop import closed_loop, paired_errors, snapshots_at
from ground_segment.tms import DEFAULT_EXTENT_M, placement_sigma_m
from uav_agents.scenario import load_scenario
from uav_agents.world import World

SCENARIO = "gestosa_g520_decoys"
CAMERAS = [("marvin", "ir"), ("marvin", "visual"), ("heron", "visual"), ("karma", "visual")]


def fire_distance_m(world: World, point: np.ndarray, t_s: float) -> float:
    cells = np.argwhere(world.fire.burnt(t_s))
    if len(cells) == 0:
        return np.inf
    return float(np.linalg.norm(world.fire.grid_to_ground(cells[:, ::-1].astype(float)) - point, axis=1).min())


def bench_dacle(seconds: float) -> None:
    scenario = load_scenario(SCENARIO)
    world = World(scenario)
    started = time.perf_counter()
    run = closed_loop(world, CAMERAS, seconds)
    elapsed = time.perf_counter() - started
    print(f"DACLE closed loop: {seconds:g} s simulated in {elapsed:.0f} s, {len(run.book.alarms)} alarms, "
          f"{len(run.requests)} second looks asked: " + ", ".join(f"{t:.1f} s {cam}" for t, _, cam in run.requests))
    print("alarm | detected s | state | confirmed after s | fire within reach then | reason")
    false_confirmed, delays = 0, []
    for alarm in sorted(run.book.alarms.values(), key=lambda a: a.first_ns):
        detected = (alarm.first_ns - 10**12) / 1e9
        after = fire_ok = None
        if alarm.confirmed_ns is not None:
            after = (alarm.confirmed_ns - alarm.first_ns) / 1e9
            t = (alarm.confirmed_ns - 10**12) / 1e9
            fire_ok = fire_distance_m(world, alarm.position_m, t) <= alarm.radius_m + 3 * np.sqrt(alarm.cov_m2.trace())
            false_confirmed += not fire_ok
            delays.append(after)
        print(f"{alarm.alarm_id} | {detected:.2f} | {alarm.state.value} | {'-' if after is None else f'{after:.2f}'} | "
              f"{fire_ok} | {alarm.reason}")
    print(f"confirmed {len(delays)}, false among them {false_confirmed}; time to confirmation "
          + (f"{min(delays):.2f}-{max(delays):.2f} s (bound {scenario.alarm_confirm_within_s:g} s)" if delays else "-"))
    print("decoy | seconds placed | fused error mean m | NEES mean / p95 | per UAV, over the instants it placed the alarm: fused / "
          "its own estimate / its single looks, mean error m")
    for decoy in scenario.decoys:
        truth = np.asarray(decoy.enu_m, float)
        snaps = snapshots_at(run, truth, decoy.radius_m + 8.0)
        if not snaps:
            print(f"{decoy.name} | no alarm")
            continue
        fused = np.mean([np.linalg.norm(s.position_m - truth) for s in snaps])
        nees = np.array([(s.position_m - truth) @ np.linalg.solve(s.cov_m2, s.position_m - truth) for s in snaps])
        parts = [f"{uav} ({len(e['fused'])}) {e['fused'].mean():.2f} / {e['own'].mean():.2f} / {e['single'].mean():.2f}"
                 for uav, e in sorted(paired_errors(snaps, truth).items())]
        print(f"{decoy.name} | {len(snaps)} | {fused:.2f} | {nees.mean():.2f} / {np.percentile(nees, 95):.2f} | " + ", ".join(parts))
    from service_layer.pictures import decode

    service = FireService(board=None)
    world = World(scenario)
    observe_s = []
    for stamp, frames in world.frames_at_rates(CAMERAS, 5.0, epoch_ns=10**12):
        for uav, cam, rendered in frames:
            picture = decode(rendered.frame)
            t0 = time.perf_counter()
            service.observe(picture, world.intrinsics[(uav, cam)],
                            true_georef(rendered, uav, cam, stamp, world.ground))
            observe_s.append(time.perf_counter() - t0)
    ours = np.median(run.seconds_per_observation)
    print(f"DACLE per observation: median {ours * 1e3:.2f} ms, p95 {np.percentile(run.seconds_per_observation, 95) * 1e3:.2f}"
          f" ms; the fire service's observation {np.median(observe_s) * 1e3:.1f} ms; ratio {ours / np.median(observe_s):.3f}")


def bench_tms() -> None:
    cameras = [("karma", "visual"), ("marvin", "visual"), ("heron", "visual")]
    for georef in ("truth", "telemetry"):
        world = World(load_scenario(SCENARIO))
        mosaic = Mosaic(DEFAULT_EXTENT_M, 0.25)
        ours, naive = [], []
        for stamp, frames in world.frames_at_rates(cameras, 8.0, epoch_ns=10**12):
            telemetry = {uav: world.telemetry(uav, 0.05, stamp) for uav, _ in cameras}
            for uav, cam, rendered in frames:
                ref = (true_georef(rendered, uav, cam, stamp, world.ground) if georef == "truth" else
                       telemetry_georef(telemetry[uav], world.camera_info(uav, cam, stamp), rendered.frame,
                                        world.ground))
                image = cv2.imdecode(np.frombuffer(rendered.frame.data, np.uint8), cv2.IMREAD_COLOR)
                H = np.asarray(ref.H_ground_from_image)
                t0 = time.perf_counter()
                mosaic.add(image, H, placement_sigma_m(ref, rendered.frame.width_px, rendered.frame.height_px))
                t1 = time.perf_counter()
                cv2.warpPerspective(image, mosaic.G_grid_from_ground @ H, (mosaic.width, mosaic.height))
                ours.append(t1 - t0)
                naive.append(time.perf_counter() - t1)
        reference = cv2.warpPerspective(world.terrain.image_bgr, mosaic.G_grid_from_ground @ world.terrain.G_ground_from_texture,
                                        (mosaic.width, mosaic.height), flags=cv2.INTER_AREA)
        plot = (slice(int((mosaic.north_max - 100) / 0.25), int(mosaic.north_max / 0.25)),
                slice(int(-mosaic.east_min / 0.25), int((100 - mosaic.east_min) / 0.25)))
        d = np.linalg.norm(local_shifts_m(mosaic.image[plot], reference[plot], mosaic.seen[plot], 0.25), axis=1)
        print(f"TMS, {georef} geo-references: {mosaic.frames} frames, plot seen {mosaic.seen[plot].mean():.0%}, "
              f"alignment over {len(d)} tiles of 16 m: median {np.median(d):.2f} m, p95 {np.percentile(d, 95):.2f} m; "
              f"a frame onto the map {np.median(ours) * 1e3:.1f} ms, OpenCV onto the whole map "
              f"{np.median(naive) * 1e3:.1f} ms, ratio {np.median(ours) / np.median(naive):.2f}")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=120.0, help="simulated seconds of the DACLE loop")
    args = parser.parse_args()
    bench_dacle(args.seconds)
    bench_tms()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
