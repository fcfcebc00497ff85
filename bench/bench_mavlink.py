"""The MAVLink agent's telemetry latency, from the autopilot's message to a client of the blackboard, against
the simulator agent's in the same run.

A scripted autopilot (pymavlink) sends ATTITUDE then GLOBAL_POSITION_INT at ``--rate`` Hz over UDP loopback
to `comets agent --mavlink`; each position carries its number in its latitude, so that each telemetry
sample arriving at a client of the router is matched to the wall-clock time its MAVLink message was sent.
The baseline: `comets agent --uav karma` (the simulator, gestosa_g520) on the same router at the same
time, its telemetry timed from its stamp (the simulated instant it describes, released at that wall-clock
time) to its arrival.

Run: ``.venv/bin/python bench/bench_mavlink.py [--seconds 30] [--rate 10]``
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import threading
import time


os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

from latency_table import print_against  # noqa: E402
from bbcs import keys, messages as m, testing  # noqa: E402
from bbcs.board import Blackboard  # noqa: E402
from bbcs.delivery import Callback  # noqa: E402

M = mavutil.mavlink
LAT, LON = 40.1160, -8.2470
STEP_DEG = 1e-6
"""The latitude step that numbers the positions (0.11 m)."""


def autopilot(port: int, rate: float, sent: dict[int, int], stop: threading.Event) -> None:
    link = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=1, source_component=1)
    start, i = time.monotonic(), 0
    while not stop.is_set():
        boot_ms = int((time.monotonic() - start) * 1000) + 1000
        if i % int(rate) == 0:
            link.mav.heartbeat_send(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4, M.MAV_MODE_FLAG_SAFETY_ARMED, 0, 4)
        link.mav.attitude_send(boot_ms, 0.0, 0.0, 0.0, 0, 0, 0)
        sent[i] = time.time_ns()
        link.mav.global_position_int_send(boot_ms, int(round((LAT + i * STEP_DEG) * 1e7)), int(LON * 1e7), 500_000,
                                          50_000, 0, 0, 0, 0)
        i += 1
        stop.wait(max(0.0, start + i / rate - time.monotonic()))      # pacing the autopilot, not synchronising
    link.close()


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=30.0)
    parser.add_argument("--rate", type=float, default=10.0, help="positions per second")
    args = parser.parse_args()
    port = testing.free_port()
    sent: dict[int, int] = {}
    mavlink_ms: list[float] = []
    simulator_ms: list[float] = []
    stop = threading.Event()

    def on_telemetry(entry) -> None:
        now = time.time_ns()
        if entry.message.uav == "drone":
            i = round((entry.message.lat_deg - LAT) / STEP_DEG)
            if i in sent:
                mavlink_ms.append((now - sent[i]) / 1e6)
        else:
            simulator_ms.append((now - entry.message.stamp_ns) / 1e6)

    with testing.local_router() as endpoint, Blackboard(testing.client_settings(endpoint), component="bench") as board:
        board.subscribe(keys.telemetry("demo", "*"), m.Telemetry, Callback(on_telemetry, direct=True))
        agents = [subprocess.Popen([sys.executable, "-m", "bbcs", "agent", *argv, "--mission", "demo", "-e", endpoint],
                                   stderr=subprocess.DEVNULL)
                  for argv in (["--mavlink", f"udpin:127.0.0.1:{port}", "--uav", "drone"],
                               ["--uav", "karma", "--scenario", "gestosa_g520"])]
        try:
            for uav in ("drone", "karma"):
                if uav == "drone":
                    threading.Thread(target=autopilot, args=(port, args.rate, sent, stop), daemon=True).start()
                if not board.wait_for_presence("agent", uav, 60):
                    raise RuntimeError(f"agent {uav} did not come up")
            time.sleep(3.0)                                         # pacing: past the start
            mavlink_ms.clear()
            simulator_ms.clear()
            time.sleep(args.seconds)
        finally:
            stop.set()
            for agent in agents:
                agent.send_signal(2)
            for agent in agents:
                agent.wait(20)
    print(f"{args.seconds:g} s, positions at {args.rate:g} Hz over UDP loopback; the simulator's karma beside it")
    print_against("agent", [("mavlink (autopilot message -> client)", mavlink_ms),
                            ("simulator (stamp -> client)", simulator_ms)])
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
