"""False fire in the EMS's fronts: evidence weighed (issue 23) against every detection fused (before), on
the same frames in the same run.

`gestosa_g520_decoys` (a red fire engine, a sun-heated rock and sun glint on a pond) and `gestosa_g520`,
simulated for ``--until`` seconds (default 300) with every camera at its frame rate; each frame goes
through the fire service's observation with its true geo-reference into DACLE (whose second looks steer
the cameras, as live) and into four EMS cores: one fusing every detection as before
(``visual_quorum=1, veto_s=0``), one with the evidence rule of docs/fire.md without growth (fire to the
eye alone needs two UAVs agreeing and no infrared camera seeing it cold within 30 s), one with it
(``MonitorParams()``: a voted cell touching fire the evidence carries is carried), and one that also
takes DACLE's alarms as DACLE publishes them (a rejected alarm's ground held out). Every
20 s from 40 s on: the vertices of the front lines and of the burnt polygons within 5 m of a decoy, the
burnt area within 5 m of one (m²), each counted while the true fire is more than 10 m from that decoy
(later it burns there for real), the front's mean distance to the true front, and the regions withheld.

Run: ``.venv/bin/python bench/bench_ems_decoys.py [--until S] [--scenario NAME]``
"""

from __future__ import annotations

import argparse
import sys

import cv2
import numpy as np

from ground_segment.core.event_monitor import EventMonitor, MonitorParams
from ground_segment.core.fire_map import GroundGrid
from evaluation.dacle_loop import closed_loop
from uav_agents.scenario import load_scenario
from uav_agents.world import World

CAMERAS = [("marvin", "ir"), ("marvin", "visual"), ("heron", "visual"), ("karma", "visual")]
RULES = {"every detection": MonitorParams(visual_quorum=1, veto_s=0.0),
         "evidence, no growth": MonitorParams(grow_from_evidence=False),
         "evidence": MonitorParams(), "evidence + DACLE": MonitorParams()}
TAKES_VERDICTS = "evidence + DACLE"
NEAR_M = 5.0


def run(scenario_name: str, until_s: float, progress=print) -> dict[str, list[dict]]:
    """Per rule, a row every 20 s: vertices and burnt area near a decoy, the front's distance to the truth."""
    scenario = load_scenario(scenario_name)
    world = World(scenario)
    monitors = {name: EventMonitor(GroundGrid(-20, -20, 120, 120, 0.25), params) for name, params in RULES.items()}
    decoys = np.array([d.enu_m for d in scenario.decoys]).reshape(-1, 2)
    rows: dict[str, list[dict]] = {name: [] for name in RULES}

    def beside_dacle(step, loop) -> None:
        for observation in step.observations:
            for monitor in monitors.values():
                monitor.add(observation)
        for alarm in loop.book.due(step.stamp_ns):
            monitors[TAKES_VERDICTS].rule(alarm.to_message(world.frame), world.frame)
        if world.t_s >= 40 - 1e-9 and abs((world.t_s + 1e-9) % 20) < 0.05 - 2e-9:
            truth = world.fire.active_front(world.t_s, 10.0)
            away = decoys[[world.fire.distance_to_burnt(d, world.t_s) > 2 * NEAR_M for d in decoys]]
            for name, monitor in monitors.items():
                t_s = monitor.seconds(step.stamp_ns)
                vertices = np.vstack([np.zeros((0, 2)), *monitor.map.front_lines(t_s), *monitor.map.burnt_rings(t_s)])
                near = [int((np.linalg.norm(vertices - d, axis=1) < NEAR_M).sum()) for d in away]
                burnt = monitor.map.burnt(t_s)
                cells = monitor.grid.to_ground(np.argwhere(burnt)) if burnt.any() else np.zeros((0, 2))
                area = [float((np.linalg.norm(cells - d, axis=1) < NEAR_M).sum()) * monitor.grid.resolution_m ** 2
                        for d in away]
                front = monitor.map.front_enu_m(t_s)
                distance = (float(np.linalg.norm(front[:, None] - truth[None], axis=2).min(axis=1).mean())
                            if len(front) and len(truth) else float("nan"))
                withheld = monitor.map.withheld(t_s)
                rows[name].append(dict(t=world.t_s, near=sum(near), area=sum(area), distance=distance,
                                       unconfirmed=sum(r.status == "unconfirmed" for r in withheld),
                                       rejected=sum(r.status == "rejected" for r in withheld),
                                       by_dacle=sum(r.alarm_id is not None for r in withheld)))
            progress(f"{world.t_s:5.0f} s | " + " | ".join(
                f"{name}: {rows[name][-1]['near']} vertices, {rows[name][-1]['area']:.1f} m² near decoys, "
                f"front {rows[name][-1]['distance']:.2f} m" for name in RULES))
    dacle = closed_loop(world, CAMERAS, until_s, georef="truth", each_step=beside_dacle)
    progress("DACLE: " + ", ".join(f"{t:.0f} s {alarm} {state.value}" for t, alarm, state, _ in dacle.changes))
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
            print(f"{rule:19s}: vertices within {NEAR_M:g} m of a decoy {sum(r['near'] for r in values)}, "
                  f"burnt area there at most {max(r['area'] for r in values):.1f} m², front mean distance "
                  f"{np.nanmean([r['distance'] for r in values]):.2f} m; withheld regions per front: "
                  f"{np.mean([r['unconfirmed'] for r in values]):.1f} unconfirmed, "
                  f"{np.mean([r['rejected'] for r in values]):.1f} rejected "
                  f"({np.mean([r['by_dacle'] for r in values]):.1f} by DACLE)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
