"""EMS at its pace: the front's accuracy and the EMS's work against the interval between a camera's
observations put on the map (``ems.min_interval_s``), every observation being the baseline, in one run.

`gestosa_g520` in simulated time (``--until``, default 160 s), every camera at its frame rate, each frame
through the fire service's observation with its true geo-reference (as ``bench_fire_front.py``); one EMS
core (:class:`EventMonitor`) per interval, each taking of every camera's observations one every interval
of exposure time (:class:`~service_layer.pace.Thinning`, as the EMS service does), all fed the same
observations. Every 20 s from 60 s: each one's front against the true active front (mean distance), its
rate of spread against the true front's advance, its flame height against the fire's; and the CPU time
each spent putting observations on its map, per simulated second (the service's share of a core).

Run: ``.venv/bin/python bench/bench_ems_pace.py [--until S] [--intervals 0,0.5,1,2]``
"""

from __future__ import annotations

import argparse
import time

import cv2
import numpy as np

from aiip_services.fire_service import FireService
from evaluation.fire_chain import true_georef
from geometry.geodesy import LocalFrame
from ground_segment.core.event_monitor import EventMonitor, MonitorParams
from ground_segment.core.fire_map import GroundGrid
from service_layer.pace import Thinning
from service_layer.pictures import Picture
from uav_agents.scenario import load_scenario
from uav_agents.world import World

from bench_fire_front import CAMERAS, STEP_S, nearest


def worst(errors: np.ndarray) -> float:
    """The error (N,) farthest from zero, signed; NaN when none is finite."""
    return float(errors[np.nanargmax(np.abs(errors))]) if np.isfinite(errors).any() else float("nan")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--until", type=float, default=160.0, help="seconds of simulated time")
    parser.add_argument("--intervals", default="0,0.5,1,2", help="min_interval_s values, comma-separated")
    args = parser.parse_args()
    intervals = [float(v) for v in args.intervals.split(",")]
    cv2.setNumThreads(1)
    scenario = load_scenario("gestosa_g520")
    world = World(scenario)
    origin = LocalFrame(scenario.origin.lat_deg, scenario.origin.lon_deg, scenario.origin.alt_m)
    service, params = FireService(board=None), MonitorParams()
    monitors = {k: EventMonitor(GroundGrid(-20, -20, 120, 120, 0.25), params) for k in intervals}
    thinning = {k: Thinning(k) for k in intervals}
    add_s = {k: 0.0 for k in intervals}
    observations = 0
    rows: dict[float, list[dict]] = {k: [] for k in intervals}
    next_report = scenario.fire.report_period_s
    for stamp, frames in world.frames_at_rates(CAMERAS, args.until, step_s=STEP_S, epoch_ns=10**12):
        for uav, camera, rendered in frames:
            georef = true_georef(rendered, uav, camera, rendered.frame.stamp_ns, world.ground)
            image = cv2.imdecode(np.frombuffer(rendered.frame.data, np.uint8), cv2.IMREAD_UNCHANGED)
            observation = service.observe(Picture(rendered.frame, image), world.intrinsics[(uav, camera)], georef)
            observations += 1
            for k, monitor in monitors.items():
                if not thinning[k].due((uav, camera), observation.stamp_ns):
                    continue
                start = time.process_time()
                monitor.add(observation)
                add_s[k] += time.process_time() - start
                thinning[k].took((uav, camera), observation.stamp_ns)
        if world.t_s + 1e-9 < next_report:
            continue
        next_report += scenario.fire.report_period_s
        if world.t_s < 60 - 1e-6:
            continue
        true_front = world.fire.active_front(world.t_s, params.active_s)
        period = [p for p in (world.fire.metrics(t) for t in np.arange(world.t_s - 20, world.t_s, 1.0)) if p]
        for k, monitor in monitors.items():
            front = monitor.front(stamp, origin)
            if front is None:
                continue
            distance, index = nearest(monitor.map.front_enu_m(monitor.seconds(stamp)), true_front)
            advance = world.fire.advance(true_front[index], world.t_s, params.ros_window_s) / params.ros_window_s
            rows[k].append(dict(
                t=world.t_s, distance=distance.mean(),
                ros=front.rate_of_spread_mps.value / float(np.median(advance)) - 1 if front.rate_of_spread_mps else np.nan,
                height=(front.flame_height_m.value / float(np.median([p.flame_height_m for p in period])) - 1
                        if front.flame_height_m and period else np.nan)))
    print(f"gestosa_g520, {args.until:.0f} simulated s, fronts every 20 s from 60 s; one EMS core per interval, "
          "the same observations")
    print("min_interval_s | observations on the map | front mean distance, mean (worst) m | rate of spread error "
          "(worst) | flame height error (worst) | CPU s per simulated s (share of a core) | / every observation's")
    base = add_s[intervals[0]]
    for k in intervals:
        r = rows[k]
        d, ros, height = (np.array([x[f] for x in r]) for f in ("distance", "ros", "height"))
        print(f"{k:14g} | {observations - thinning[k].thinned:5d} | {d.mean():.2f} ({d.max():.2f}) | {np.nanmean(np.abs(ros)):.1%} ({worst(ros):+.1%}) | "
              f"{np.nanmean(np.abs(height)):.1%} ({worst(height):+.1%}) | {add_s[k] / args.until:.3f} | "
              f"{add_s[k] / base:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
