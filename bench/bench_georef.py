"""Geo-location error of tracked points: telemetry alone against the refined filter, per vehicle.

On ``gestosa_g520`` with its stated noise (GPS Gauss-Markov bias and white noise,
attitude noise, marvin's camera vibration), each UAV's visual camera is rendered,
stabilised, and every tracked point (the stabiliser's inliers) located on the
ground three ways in the same run: from the frame's telemetry alone (the
baseline), refined by tracking, and refined by tracking and the plot's
ground-control markers. Errors against the simulator's true homographies; NEES
is the mean normalised estimation error squared of the points (2 when the stated
covariance is honest); cost is the filter's per-frame time (without and with the
marker search).

Run: ``.venv/bin/python bench/bench_georef.py [--seconds 60]``
"""

from __future__ import annotations

import argparse
import time

import cv2
import numpy as np

from aiip_core import landmarks as markers
from aiip_core.geofilter import GeoFilter, telemetry_only
from aiip_core.georef import PoseSample, locate
from geometry.camera import CameraModel
from aiip_core.stabilisation import Stabiliser
from uav_agents.scenario import load_scenario
from uav_agents.world import World

METHODS = ("telemetry", "tracking", "tracking+landmarks")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=60.0)
    args = parser.parse_args()
    cv2.setNumThreads(1)
    world = World(load_scenario("gestosa_g520"))
    centres = np.array([lm.enu_m for lm in world.scenario.landmarks])
    sides = np.array([lm.side_m for lm in world.scenario.landmarks])
    uavs = ("karma", "marvin", "heron")
    runs = {u: {"stabiliser": Stabiliser(), "filters": {}, "next": 0.0, "seq": 0,
                "errors": {k: [] for k in METHODS}, "nees": {k: [] for k in METHODS}, "ms": {k: [] for k in METHODS}}
            for u in uavs}
    t, dt = 0.0, 0.05
    while t < args.seconds:
        world.step(dt)
        t += dt
        for uav in uavs:
            run = runs[uav]
            telemetry = world.telemetry(uav, dt, int(t * 1e9))
            if t + 1e-9 < run["next"]:
                continue
            run["next"] += 1 / world.camera_spec(uav, "visual").frame_hz
            rendered = world.render(uav, "visual", run["seq"], int(t * 1e9))
            run["seq"] += 1
            gray = cv2.imdecode(np.frombuffer(rendered.frame.data, np.uint8), cv2.IMREAD_GRAYSCALE)
            step = run["stabiliser"].step(gray)
            camera = CameraModel(world.intrinsics[(uav, "visual")], 640, 480, rendered.frame.pan_deg, rendered.frame.tilt_deg)
            pose = PoseSample.from_telemetry(telemetry)
            estimates = {}
            start = time.perf_counter()
            estimates["telemetry"] = telemetry_only(pose, camera, ground=world.ground)
            run["ms"]["telemetry"].append((time.perf_counter() - start) * 1e3)
            for method in METHODS[1:]:
                start = time.perf_counter()
                filt = run["filters"].get(method)
                if filt is None or step.H_prev_from_cur is None:
                    filt = run["filters"][method] = GeoFilter(camera, ground=world.ground)
                else:
                    filt.camera = camera
                    filt.predict(step.H_prev_from_cur, pose.stamp_ns,
                                 2 * step.residual_px * np.sqrt(8 / max(step.inliers, 8)))
                filt.update_telemetry(pose)
                if method == "tracking+landmarks":
                    found = markers.find(gray, filt.H_ground_from_image, centres, sides, markers.search_radii(filt, centres))
                    if found:
                        filt.update_landmarks(np.array([s.pixel for s in found]), centres[[s.index for s in found]])
                run["ms"][method].append((time.perf_counter() - start) * 1e3)
                estimates[method] = (filt.control_px, filt.x, filt.cov_x)
            points = step.inliers_px
            if len(points) == 0:
                continue
            truth = cv2.perspectiveTransform(points.reshape(-1, 1, 2).astype(np.float64),
                                             np.linalg.inv(rendered.H_image_from_ground)).reshape(-1, 2)
            for method, (control_px, x, cov_x) in estimates.items():
                ground, cov, valid = locate(x, cov_x, points, control_px, 0.5)
                error = ground[valid] - truth[valid]
                run["errors"][method].extend(np.linalg.norm(error, axis=1))
                run["nees"][method].extend(np.einsum("ni,nij,nj->n", error, np.linalg.inv(cov[valid]), error))
    print(f"gestosa_g520, {args.seconds:.0f} s; per method: median / p95 ground error (m), mean NEES, median ms a frame")
    for uav in uavs:
        run = runs[uav]
        base = np.median(run["errors"]["telemetry"])
        cells = []
        for method in METHODS:
            e = np.array(run["errors"][method])
            cells.append(f"{method} {np.median(e):5.2f} / {np.quantile(e, 0.95):5.2f} m, NEES {np.mean(run['nees'][method]):4.2f}, "
                         f"{np.median(run['ms'][method]):5.2f} ms")
        ratios = " ".join(f"{np.median(run['errors'][m]) / base:.2f}" for m in METHODS[1:])
        print(f"{uav:7s} ({run['seq']} frames) | " + " | ".join(cells) + f" | refined/telemetry median {ratios}")


if __name__ == "__main__":
    main()
