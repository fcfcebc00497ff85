"""False fire in the EMS's fronts: evidence weighed (issue 23) against every detection fused (before), on
the same frames in the same run.

`gestosa_g520_decoys` (a red fire engine, a sun-heated rock and sun glint on a pond) and `gestosa_g520`,
simulated for ``--until`` seconds (default 300) with every camera at its frame rate; each frame goes
through the fire service's observation with its true geo-reference and into two EMS cores: one with
the rule of docs/fire.md (fire to the eye alone needs two UAVs agreeing and no infrared camera seeing it
cold within 30 s; ``MonitorParams()``), one fusing every detection as before (``visual_quorum=1,
veto_s=0``). Every 20 s from 40 s on: the vertices of the front lines and of the burnt polygon within
5 m of a decoy, the burnt area within 5 m of one (m²), each counted while the true fire is more than
10 m from that decoy (later it burns there for real), and the front's mean distance to the true front.

Run: ``.venv/bin/python bench/bench_ems_decoys.py [--until S] [--scenario NAME]``
"""

from __future__ import annotations

import argparse
import sys

import cv2
import numpy as np

from aiip_services.offline import fire_chain
from ground_segment.core.event_monitor import EventMonitor, MonitorParams
from ground_segment.core.fire_map import GroundGrid
from uav_agents.scenario import load_scenario
from uav_agents.world import World

CAMERAS = (("marvin", "ir"), ("marvin", "visual"), ("heron", "visual"), ("karma", "visual"))
RULES = {"evidence": MonitorParams(), "every detection": MonitorParams(visual_quorum=1, veto_s=0.0)}
NEAR_M = 5.0


def run(scenario_name: str, until_s: float, progress=print) -> dict[str, list[dict]]:
    """Per rule, a row every 20 s: vertices and burnt area near a decoy, the front's distance to the truth."""
    scenario = load_scenario(scenario_name)
    world = World(scenario)
    monitors = {name: EventMonitor(GroundGrid(-20, -20, 120, 120, 0.25), params) for name, params in RULES.items()}
    decoys = np.array([d.enu_m for d in scenario.decoys]).reshape(-1, 2)
    rows: dict[str, list[dict]] = {name: [] for name in RULES}
    for step in fire_chain(world, list(CAMERAS), until_s, georef="truth"):
        for observation in step.observations:
            for monitor in monitors.values():
                monitor.add(observation)
        if world.t_s >= 40 - 1e-9 and abs((world.t_s + 1e-9) % 20) < 0.05 - 2e-9:
            truth = world.fire.active_front(world.t_s, 10.0)
            for name, monitor in monitors.items():
                t_s = monitor.seconds(step.stamp_ns)
                lines = monitor.map.front_lines(t_s)
                vertices = np.vstack([*lines, monitor.map.burnt_polygon(t_s)]) if lines else monitor.map.burnt_polygon(t_s)
                away = decoys[[world.fire.distance_to_burnt(d, world.t_s) > 2 * NEAR_M for d in decoys]]
                near = [int((np.linalg.norm(vertices - d, axis=1) < NEAR_M).sum()) for d in away] if len(vertices) else []
                burnt = monitor.map.burnt(t_s)
                cells = monitor.grid.to_ground(np.argwhere(burnt)) if burnt.any() else np.zeros((0, 2))
                area = [float((np.linalg.norm(cells - d, axis=1) < NEAR_M).sum()) * monitor.grid.resolution_m ** 2
                        for d in away]
                near, area = near or [0], area or [0.0]
                front = monitor.map.front_enu_m(t_s)
                distance = (float(np.linalg.norm(front[:, None] - truth[None], axis=2).min(axis=1).mean())
                            if len(front) and len(truth) else float("nan"))
                rows[name].append(dict(t=world.t_s, near=sum(near), area=sum(area), distance=distance))
            progress(f"{world.t_s:5.0f} s | " + " | ".join(
                f"{name}: {rows[name][-1]['near']} vertices, {rows[name][-1]['area']:.1f} m² near decoys, "
                f"front {rows[name][-1]['distance']:.2f} m" for name in RULES))
    return rows


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--until", type=float, default=300.0)
    parser.add_argument("--scenario", action="append", help="default: gestosa_g520_decoys and gestosa_g520")
    args = parser.parse_args()
    cv2.setNumThreads(1)
    for name in args.scenario or ["gestosa_g520_decoys", "gestosa_g520"]:
        print(f"== {name}, {args.until:.0f} s")
        rows = run(name, args.until)
        for rule, values in rows.items():
            print(f"{rule:16s}: vertices within {NEAR_M:g} m of a decoy {sum(r['near'] for r in values)}, "
                  f"burnt area there at most {max(r['area'] for r in values):.1f} m², front mean distance "
                  f"{np.nanmean([r['distance'] for r in values]):.2f} m")
    return 0


if __name__ == "__main__":
    sys.exit(main())
