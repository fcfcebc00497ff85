"""Does the tracking service keep up with three cameras, each following the helicopter, in real time?

The `tracking` scenario with two more observers: three airships at 150 m (karma, and two copies of
it 40 m west and 30 m south), each with a pan-tilt visual camera at 5 frames/s, and marvin flying
its square below them. Agents run in real time as processes on a real router, with the
stabilisation and tracking services in their own processes; each camera gets a track command with a
patch of its first view around marvin. Over the run we count frames, motions and track sets per
camera, the latency from a frame's exposure stamp to its track set's arrival, and each camera's
recall, precision and median centre error against the simulator's truth boxes, and how much of the
time the helicopter is in view and how far from the image centre. The baseline of keeping up is the
frame rate (track sets / frames = 1); that of steering, the same run with the cameras fixed at nadir.

Run: ``.venv/bin/python bench/bench_track_service.py [--seconds 30]``
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from collections import Counter
from pathlib import Path

import numpy as np
import yaml

from bbcs import keys, messages as m, testing
from bbcs.board import Blackboard
from bbcs.delivery import Callback
from aiip_core.tracker import TrackFix, score
from uav_agents.scenario import load_scenario, scenario_path
from uav_agents.world import World

OBSERVERS = {"karma": (0.0, 0.0), "kite": (-40.0, 0.0), "lark": (0.0, -30.0)}     # airships: (east, north) m


def three_observers() -> Path:
    data = yaml.safe_load(scenario_path("tracking").read_text())
    karma = next(v for v in data["vehicles"] if v["name"] == "karma")
    marvin = next(v for v in data["vehicles"] if v["name"] == "marvin")
    marvin["cameras"] = [dict(marvin["cameras"][0], frame_hz=0.2)]       # its own camera is not watched
    data["vehicles"] = [dict(karma, name=name, start_enu_m=[*at, 150]) for name, at in OBSERVERS.items()]
    data["vehicles"].append(marvin)
    data["name"] = "three_observers"
    path = Path(tempfile.mkdtemp(prefix="comets-bench-")) / "three_observers.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def run(scenario: Path, templates: dict[str, bytes], seconds: float, steer: bool) -> None:
    """One real-time run of agents and services; prints its figures."""
    frames, sets, latency_ms = Counter(), Counter(), []
    fixes: dict[tuple[str, int], TrackFix] = {}
    truth: dict[tuple[str, int], tuple[float, float, float, float] | None] = {}
    lock = threading.Lock()

    def on_frame(entry):
        with lock:
            frames[entry.message.uav] += 1

    def on_tracks(entry):
        with lock:
            sets[entry.message.uav] += 1
            for t in entry.message.tracks[:1]:
                fixes[(entry.message.uav, entry.message.seq)] = TrackFix(t.state, t.centre_px, t.box_px, t.score)
            latency_ms.append((time.time_ns() - entry.message.stamp_ns) / 1e6)

    def on_truth(entry):
        with lock:
            box = next((b.box_px for b in entry.message.boxes if b.name == "marvin"), None)
            truth[(entry.message.uav, entry.message.seq)] = box

    with testing.local_router(mission="bench") as endpoint:
        common = ["--mission", "bench", "-e", endpoint]
        with Blackboard(testing.client_settings(endpoint, mission="bench"), component="bench") as board:
            board.subscribe(keys.frame("bench", "*", "visual"), m.Frame, Callback(on_frame))
            board.subscribe(keys.tracks("bench", "*", "*"), m.TrackSet, Callback(on_tracks))
            board.subscribe(keys.truth("bench", "uav", "*", "camera", "visual", "frame"), m.TruthFrame,
                            Callback(on_truth))
            roles = (["stabilise-service"], ["track-service", "--steer" if steer else "--no-steer"])
            services = [subprocess.Popen([sys.executable, "-m", "bbcs", "aiip", *role, *common],
                                         stderr=subprocess.DEVNULL) for role in roles]
            for name in ("stabiliser", "tracker"):
                board.wait_for_presence("aiip", name, 60)
            epoch = time.time_ns() + 5_000_000_000
            for name, png in templates.items():
                board.put(keys.command("bench", name, "track"), m.Command(
                    stamp_ns=time.time_ns(), uav=name, verb=m.CommandVerb.TRACK, camera="visual",
                    command_id=f"marvin-{name}", issuer="bench", template_png=png))
            agents = [subprocess.Popen([sys.executable, "-m", "bbcs", "agent", "--scenario", str(scenario), "--uav",
                                        uav, "--duration", str(seconds), "--epoch-ns", str(epoch), *common],
                                       stderr=subprocess.DEVNULL) for uav in (*OBSERVERS, "marvin")]
            for agent in agents:
                agent.wait(3600)
            time.sleep(2.0)   # let the last track sets arrive: a fixed drain, this is a measurement, not a test
            for service in services:
                service.send_signal(2)
                service.wait(30)
    with lock:
        total_frames, total_sets = sum(frames[n] for n in OBSERVERS), sum(sets.values())
        p50 = statistics.median(latency_ms) if latency_ms else float("nan")
        p95 = statistics.quantiles(latency_ms, n=20)[18] if len(latency_ms) >= 20 else float("nan")
        cells = []
        for n in OBSERVERS:
            boxes = [box for key, box in truth.items() if key[0] == n]
            offsets = [np.hypot(x + w / 2 - 320, y + h / 2 - 240) for x, y, w, h in filter(None, boxes)]
            recall, precision, error = score([(fix, truth[key]) for key, fix in fixes.items()
                                              if key[0] == n and key in truth])
            cells.append(f"{n}: {sets[n]}/{frames[n]}, in view {len(offsets) / max(len(boxes), 1):.2f}, "
                         f"offset {np.median(offsets) if offsets else np.nan:.0f} px, recall {recall:.2f}, "
                         f"precision {precision:.2f}, error {error:.2f} px")
    print(f"{'steered' if steer else 'fixed nadir'}: track sets / frames {total_sets}/{total_frames} = "
          f"{total_sets / max(total_frames, 1):.2f}; exposure-to-tracks latency median {p50:.0f} ms, p95 {p95:.0f} ms")
    print("  per camera (track sets/frames; helicopter in view, its median distance from the image centre; "
          "against the truth boxes): " + " | ".join(cells), flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=30.0)
    args = parser.parse_args()
    scenario = three_observers()
    world = World(load_scenario(str(scenario)))
    templates = {name: world.template(name, "visual", "marvin") for name in OBSERVERS}
    for steer in (False, True):
        run(scenario, templates, args.seconds, steer)


if __name__ == "__main__":
    main()
