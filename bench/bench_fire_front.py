"""The fire front, rate of spread and flame size of the EMS against the simulator's truth, and the fire
service's time per frame against OpenCV's Otsu segmentation of the same frames.

`gestosa_g520` is simulated in simulated time for ``--until`` seconds (default 300) with every camera
at its frame rate (marvin's infrared and visual at 5 frames/s, heron's visual at 4, karma's at 2). Each
frame goes through the fire service's observation (:meth:`FireService.observe`: segmentation, flame
tips and bases, bases on the ground) with its true geo-reference (the camera's true pose: perception
alone, without the geo-location's error), and into the EMS core (:class:`EventMonitor`); every 20 s
the EMS's front is compared with the truth:

- front: mean distance from the EMS's front points to the true active front (the burnt area's outline
  where the fire arrived within the last 10 s, the same rule the EMS applies to what it saw);
- rate of spread: against the true front's advance over the same 40 s window, at the true front
  points nearest the EMS's (and, for reference, the engine's instantaneous median rate of spread);
- flame height and length: against the fire's over the same period (the median of Byram's length and
  its height with the wind's tilt, each second of the period: the flames the EMS fused);
- fire base width: against the burning band's depth (rate of spread × 40 s residence).

Time: the fire service's work per frame (decoding the image, the observation, its PNG mask), median
and 95th percentile, one core; the baseline decodes the same frame and takes a grey-level Otsu
threshold and its contours.

Run: ``.venv/bin/python bench/bench_fire_front.py [--until S]``
"""

from __future__ import annotations

import argparse
import time

import cv2
import numpy as np

from bbcs import messages as m
from geometry.geodesy import LocalFrame
from aiip_services.fire_service import FireService
from service_layer.pictures import Picture
from evaluation.fire_chain import true_georef
from ground_segment.core.event_monitor import EventMonitor, MonitorParams
from ground_segment.core.fire_map import GroundGrid
from uav_agents.fire import RESIDENCE_S
from uav_agents.scenario import load_scenario
from uav_agents.world import World

CAMERAS = (("marvin", "ir"), ("marvin", "visual"), ("heron", "visual"), ("karma", "visual"))
STEP_S = 0.05


def nearest(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distance (N,) from each point of a (N, 2) to the nearest of b (M, 2), and its index."""
    d = np.linalg.norm(a[:, None, :] - b[None, :, :], axis=2)
    index = d.argmin(axis=1)
    return d[np.arange(len(a)), index], index


def otsu_contours(image: np.ndarray) -> list:
    grey = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    grey = cv2.normalize(grey, None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8)
    mask = cv2.threshold(grey, 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)[1]
    return cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)[0]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--until", type=float, default=300.0, help="seconds of simulated time")
    args = parser.parse_args()
    cv2.setNumThreads(1)
    scenario = load_scenario("gestosa_g520")
    world = World(scenario)
    origin = LocalFrame(scenario.origin.lat_deg, scenario.origin.lon_deg, scenario.origin.alt_m)
    service = FireService(board=None)
    params = MonitorParams()
    monitor = EventMonitor(GroundGrid(-20, -20, 120, 120, 0.25), params)
    ours_ms, otsu_ms, report_ms, rows = [], [], [], []
    next_report = scenario.fire.report_period_s
    print("t s | front mean / median m | ROS ours / true advance / engine m/s | flame height ours / true m | "
          "length ours / true m | base width ours / band m | UAVs")
    for stamp, frames in world.frames_at_rates(CAMERAS, args.until, step_s=STEP_S, epoch_ns=10**12):
        for uav, camera, rendered in frames:
            georef = true_georef(rendered, uav, camera, rendered.frame.stamp_ns, world.ground)
            start = time.perf_counter()
            image = cv2.imdecode(np.frombuffer(rendered.frame.data, np.uint8), cv2.IMREAD_UNCHANGED)
            observation = service.observe(Picture(rendered.frame, image), world.intrinsics[(uav, camera)], georef)
            ours_ms.append((time.perf_counter() - start) * 1e3)
            start = time.perf_counter()
            otsu_contours(cv2.imdecode(np.frombuffer(rendered.frame.data, np.uint8), cv2.IMREAD_UNCHANGED))
            otsu_ms.append((time.perf_counter() - start) * 1e3)
            monitor.add(observation)
        if world.t_s + 1e-9 < next_report:
            continue
        next_report += scenario.fire.report_period_s
        start = time.perf_counter()
        front = monitor.front(stamp, origin)
        report_ms.append((time.perf_counter() - start) * 1e3)
        truth = world.fire.metrics(world.t_s)
        period = [world.fire.metrics(t) for t in np.arange(world.t_s - scenario.fire.report_period_s, world.t_s, 1.0)]
        period = [p for p in period if p is not None]
        if front is None or truth is None or not period:
            print(f"{world.t_s:5.0f} | no front yet")
            continue
        ours = monitor.map.front_enu_m(monitor.seconds(stamp))
        true_front = world.fire.active_front(world.t_s, params.active_s)
        distance, index = nearest(ours, true_front)
        advance = world.fire.advance(true_front[index], world.t_s, params.ros_window_s) / params.ros_window_s
        row = dict(t=world.t_s, mean=distance.mean(), median=np.median(distance),
                   ros=front.rate_of_spread_mps.value if front.rate_of_spread_mps else np.nan,
                   true_ros=float(np.median(advance)), engine_ros=truth.rate_of_spread_mps,
                   height=front.flame_height_m.value if front.flame_height_m else np.nan,
                   true_height=float(np.median([p.flame_height_m for p in period])),
                   length=front.flame_length_m.value if front.flame_length_m else np.nan,
                   true_length=float(np.median([p.flame_length_m for p in period])),
                   width=front.base_width_m.value if front.base_width_m else np.nan,
                   band=truth.rate_of_spread_mps * RESIDENCE_S)
        rows.append(row)
        print(f"{row['t']:5.0f} | {row['mean']:.2f} / {row['median']:.2f} | {row['ros']:.3f} / {row['true_ros']:.3f} / "
              f"{row['engine_ros']:.3f} | {row['height']:.2f} / {row['true_height']:.2f} | {row['length']:.2f} / "
              f"{row['true_length']:.2f} | {row['width']:.1f} / {row['band']:.1f} | {' '.join(front.uavs)}", flush=True)
    late = [r for r in rows if r["t"] >= 60 - 1e-6]
    if late:
        error = {k: np.array([r[k] / r[f"true_{k}"] - 1 for r in late]) for k in ("ros", "height", "length")}
        print(f"\nfrom 60 s ({len(late)} fronts): front mean distance {min(r['mean'] for r in late):.2f}-"
              f"{max(r['mean'] for r in late):.2f} m (target <= 1); rate of spread error "
              f"{np.nanmin(error['ros']):+.0%} to {np.nanmax(error['ros']):+.0%} (target within 10 %); flame height "
              f"{np.nanmin(error['height']):+.0%} to {np.nanmax(error['height']):+.0%} (target within 20 %); "
              f"flame length {np.nanmin(error['length']):+.0%} to {np.nanmax(error['length']):+.0%}")
    print(f"fire service, decode and observation: median {np.median(ours_ms):.1f} ms, p95 {np.percentile(ours_ms, 95):.1f} ms a "
          f"frame ({len(ours_ms)} frames; target < 20 ms); decode + Otsu + contours {np.median(otsu_ms):.2f} ms; ratio "
          f"{np.median(ours_ms) / np.median(otsu_ms):.1f}; EMS front {np.median(report_ms):.0f} ms a report")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
