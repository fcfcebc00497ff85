"""The live system on this machine's cores: `comets up` (the default mission, its dashboard on) as a new user
starts it, watched by a client that shares no code with the project (plain eclipse-zenoh and msgpack).

Over a steady window (``--seconds`` after ``--warm-up``), per camera: frames published against the rate
its scenario configures; per stream: the share of its frames that got a motion, a geo-reference and a fire
observation; from each frame's exposure stamp to its arrival here, the median and p95 of the raw frame
(the baseline: what publishing costs before any processing) and of each result; the CPU each role used
(from /proc, per process of `comets up`'s tree, % of one core) and what it wrote to disk, the load average, and the CPU time per
published frame of everything but the simulator (its agents and world). With ``--busy``, the same with a
busy loop taking one core beside it (the shared machine a user may have). With ``--watch``, a page's worth of
video watched: every camera's raw and stabilised image asked of the dashboard twice a second, as its page
does (the images served are counted).

Run: ``.venv/bin/python bench/bench_cpu_budget.py [--seconds 60] [--warm-up 30] [--scenario gestosa_g520]
[--busy] [--watch] [-- extra comets up flags]``
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import threading
import time
import urllib.error
import urllib.request
from collections import defaultdict
from pathlib import Path

import msgpack
import numpy as np
import zenoh

from bbcs.cli.launch import process_cpu_s
from live_system import comets_up
from uav_agents.scenario import load_scenario

def written_bytes(pid: int) -> int | None:
    """Bytes a process has caused to be written to storage (/proc/<pid>/io's write_bytes)."""
    try:
        for line in Path(f"/proc/{pid}/io").read_text().splitlines():
            if line.startswith("write_bytes:"):
                return int(line.split()[1])
    except (OSError, ValueError):
        return None
    return None


def tree(root: int) -> list[int]:
    """``root`` and every process under it (from /proc's parent ids)."""
    children: dict[int, list[int]] = defaultdict(list)
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                ppid = int(Path(entry, "stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            children[ppid].append(int(entry.name))
    found, todo = [], [root]
    while todo:
        pid = todo.pop()
        found.append(pid)
        todo.extend(children.get(pid, []))
    return found


def role_of(pid: int) -> str:
    """A process's role from its command line (``python -m bbcs <role> ...``)."""
    try:
        argv = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
    except OSError:
        return "?"
    words = [a.decode(errors="replace") for a in argv if a]
    if "bbcs" not in words:
        return "launcher" if any(w.endswith("comets") or w == "up" for w in words) else " ".join(words[:2])
    rest = words[words.index("bbcs") + 1:]
    if rest[:1] == ["up"]:
        return "launcher (comets up)"
    if rest[:1] == ["agent"]:
        return f"agent {rest[rest.index('--uav') + 1]}" if "--uav" in rest else "agent"
    return " ".join(w for w in rest[:2] if not w.startswith("-"))


class Watch:
    """Every frame and result of the mission, as a plain Zenoh client sees them."""

    KINDS = {"frame": "uav/*/camera/*/frame", "motion": "aiip/*/*/motion", "georef": "aiip/*/*/georef",
             "fire": "aiip/*/*/fire"}

    def __init__(self, endpoint: str, mission: str = "demo") -> None:
        config = zenoh.Config()
        config.insert_json5("mode", '"client"')
        config.insert_json5("connect/endpoints", f'["{endpoint}"]')
        config.insert_json5("scouting/multicast/enabled", "false")
        self.session = zenoh.open(config)
        self.measuring = False
        self.latency_ms: dict[str, list[float]] = defaultdict(list)
        self.seqs: dict[str, dict[tuple[str, str], set[int]]] = {k: defaultdict(set) for k in self.KINDS}
        self._lock = threading.Lock()
        self._subscribers = [self.session.declare_subscriber(f"comets/{mission}/{expr}", self._on(kind))
                             for kind, expr in self.KINDS.items()]

    def _on(self, kind: str):
        def on_sample(sample: zenoh.Sample) -> None:
            if not self.measuring:
                return
            arrival = time.time_ns()
            parts = str(sample.key_expr).split("/")
            uav, camera = (parts[3], parts[5]) if kind == "frame" else (parts[3], parts[4])
            body = msgpack.unpackb(sample.payload.to_bytes(), raw=False, strict_map_key=False)
            with self._lock:
                self.latency_ms[kind].append((arrival - body["stamp_ns"]) / 1e6)
                self.seqs[kind][(uav, camera)].add(body["seq"])
        return on_sample

    def close(self) -> None:
        self.session.close()


class Viewer:
    """What the dashboard's page asks: each camera's raw and stabilised image, every half second."""

    def __init__(self, url: str, cameras: list[tuple[str, str]]) -> None:
        self.urls = [f"{url}/api/frame/{uav}/{camera}/{kind}.jpg" for uav, camera in cameras
                     for kind in ("raw", "stabilised")]
        self.asked = self.served = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.wait(0.5):
            for url in self.urls:
                self.asked += 1
                try:
                    with urllib.request.urlopen(url, timeout=5) as answer:
                        self.served += answer.status == 200
                except (urllib.error.URLError, OSError):
                    pass

    def close(self) -> None:
        self._stop.set()
        self._thread.join(10)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=60.0)
    parser.add_argument("--warm-up", type=float, default=30.0)
    parser.add_argument("--scenario", default="gestosa_g520")
    parser.add_argument("--busy", action="store_true", help="with a busy loop taking one core")
    parser.add_argument("--watch", action="store_true",
                        help="ask the dashboard for every camera's images twice a second, as its page does")
    parser.add_argument("up_flags", nargs="*", help="more `comets up` flags (after --)")
    args = parser.parse_args()
    scenario = load_scenario(args.scenario)
    configured = {(v.name, c.name): c.frame_hz for v in scenario.vehicles for c in v.cameras}
    busy = subprocess.Popen([sys.executable, "-c", "while True: pass"]) if args.busy else None
    try:
        with comets_up(args.scenario, extra=args.up_flags) as system:
            watch = Watch(system.endpoint)
            viewer = Viewer(system.dashboard_url, sorted(configured)) if args.watch else None
            time.sleep(args.warm_up)                     # pacing the benchmark, not synchronising
            pids = tree(system.pid)
            roles = {pid: role_of(pid) for pid in pids}
            before = {pid: process_cpu_s(pid) for pid in pids}
            written_before = {pid: written_bytes(pid) for pid in pids}
            loads = []
            watch.measuring = True
            started = time.monotonic()
            while time.monotonic() - started < args.seconds:
                time.sleep(min(5.0, args.seconds - (time.monotonic() - started)))
                loads.append(float(Path("/proc/loadavg").read_text().split()[0]))
            watch.measuring = False
            elapsed = time.monotonic() - started
            after = {pid: process_cpu_s(pid) for pid in pids}
            written_after = {pid: written_bytes(pid) for pid in pids}
            watch.close()
            if viewer is not None:
                viewer.close()
    finally:
        if busy is not None:
            busy.kill()
    by_role: dict[str, float] = defaultdict(float)
    disk_by_role: dict[str, float] = defaultdict(float)
    for pid, role in roles.items():
        role = re.sub(r"^python3?(\.\d+)? -m$", "?", role)
        if before.get(pid) is not None and after.get(pid) is not None:
            by_role[role] += after[pid] - before[pid]
        if written_before.get(pid) is not None and written_after.get(pid) is not None:
            disk_by_role[role] += written_after[pid] - written_before[pid]
    total_cpu = sum(by_role.values())
    simulator = sum(v for r, v in by_role.items() if r.startswith(("agent", "world")))
    frames = {stream: seqs for stream, seqs in watch.seqs["frame"].items()}
    published = sum(len(s) for s in frames.values())
    print(f"{args.scenario}, comets up {' '.join(args.up_flags)} with its dashboard, {elapsed:.0f} s after "
          f"{args.warm_up:g} s{', a busy loop taking one core beside it' if args.busy else ''}")
    if viewer is not None:
        print(f"the dashboard watched: {viewer.served} images served of {viewer.asked} asked")
    print("camera | frames/s published | configured | share of the rate")
    for stream, hz in sorted(configured.items()):
        rate = len(frames.get(stream, ())) / elapsed
        print(f"{'/'.join(stream)} | {rate:.2f} | {hz:g} | {rate / hz:.2f}")
    print("stream | frames | with motion | with georef | with fire")
    worst = {}
    for stream in sorted(frames):
        seqs = frames[stream]
        shares = [len(watch.seqs[kind][stream] & seqs) / max(1, len(seqs)) for kind in ("motion", "georef", "fire")]
        worst[stream] = min(shares)
        print(f"{'/'.join(stream)} | {len(seqs)} | " + " | ".join(f"{s:.2f}" for s in shares))
    print("from exposure | count | median ms | p95 ms | p95 / the raw frame's")
    raw_p95 = np.percentile(watch.latency_ms["frame"], 95) if watch.latency_ms["frame"] else float("nan")
    for kind in Watch.KINDS:
        values = np.asarray(watch.latency_ms[kind])
        if values.size:
            p95 = np.percentile(values, 95)
            print(f"{kind} | {values.size} | {np.median(values):.0f} | {p95:.0f} | {p95 / raw_p95:.1f}")
        else:
            print(f"{kind} | 0 | - | - | -")
    print("role | CPU % of one core | written to disk, MB/s")
    for role, used in sorted(by_role.items(), key=lambda item: -item[1]):
        print(f"{role} | {100 * used / elapsed:.0f} | {disk_by_role.get(role, 0.0) / elapsed / 1e6:.2f}")
    print(f"all | {100 * total_cpu / elapsed:.0f}")
    print(f"load average (1 min) over the window: mean {np.mean(loads):.1f}, max {np.max(loads):.1f} "
          f"({os.cpu_count()} cores)")
    print(f"CPU-ms per published frame beyond the simulator: {1000 * (total_cpu - simulator) / max(1, published):.0f} "
          f"({published} frames; the simulator {1000 * simulator / max(1, published):.0f})")
    served = sorted(worst.values())
    if served:
        print(f"the worst stream's share {served[0]:.2f}, the best's {served[-1]:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
