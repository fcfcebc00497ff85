"""The video path's latency, from a packet leaving the camera to its Frame at a client of the blackboard,
against the simulator agent's frames in the same run.

A camera streamed by PyAV in this process (H.264 in MPEG-TS over UDP loopback, 640x480 at 25 frames/s, no
B-frames, ``zerolatency``) paints each frame's number in a strip of black and white blocks and notes the
wall-clock time it sent it; :class:`uav_agents.video.VideoSource` on the same machine puts 5 of them a
second on the blackboard; a client reads each Frame's number back from its pixels. The baseline:
`comets agent --uav karma` (gestosa_g520, the simulator rendering its 640x480 camera) on the same router
at the same time, its frames timed from their stamp (the instant they show, released at that wall-clock
time) to their arrival.

Run: ``.venv/bin/python bench/bench_video.py [--seconds 30]``
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import threading
import time

import av
import cv2
import numpy as np

from latency_table import print_against  # noqa: E402
from bbcs import keys, messages as m, testing
from bbcs.board import Blackboard
from bbcs.delivery import Callback
from uav_agents.video import VideoSource

BITS, BLOCK = 16, 40
"""The frame number's bits, painted as BLOCK-px squares along the top (16 x 40 = 640 px)."""


def paint(number: int) -> np.ndarray:
    image = np.full((480, 640, 3), 90, np.uint8)
    image[60:, :] = cv2.resize(np.random.default_rng(number % 7).integers(0, 255, (21, 32, 3), dtype=np.uint8),
                               (640, 420), interpolation=cv2.INTER_NEAREST)
    for bit in range(BITS):
        image[:BLOCK, bit * BLOCK:(bit + 1) * BLOCK] = 255 if number >> bit & 1 else 0
    return image


def read_number(image: np.ndarray) -> int:
    centres = image[BLOCK // 2, BLOCK // 2::BLOCK][:BITS].mean(axis=1)
    return sum(1 << bit for bit, value in enumerate(centres) if value > 127)


def camera(url: str, sent: dict[int, int], stop: threading.Event) -> None:
    with av.open(url, "w", format="mpegts") as container:
        video = container.add_stream("libx264", rate=25, options={"preset": "ultrafast", "tune": "zerolatency",
                                                                  "g": "25", "bf": "0"})
        video.width, video.height, video.pix_fmt = 640, 480, "yuv420p"
        start, i = time.monotonic(), 0
        while not stop.is_set():
            packets = video.encode(av.VideoFrame.from_ndarray(paint(i), format="bgr24"))
            sent[i] = time.time_ns()
            for packet in packets:
                container.mux(packet)
            i += 1
            stop.wait(max(0.0, start + i / 25 - time.monotonic()))    # the camera's own rate


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=30.0)
    args = parser.parse_args()
    port = testing.free_port()
    sent: dict[int, int] = {}
    video_ms: list[float] = []
    simulator_ms: list[float] = []
    stop = threading.Event()

    def on_frame(entry) -> None:
        now = time.time_ns()
        if entry.message.uav == "drone":
            image = cv2.imdecode(np.frombuffer(entry.message.data, np.uint8), cv2.IMREAD_COLOR)
            number = read_number(image)
            if number in sent:
                video_ms.append((now - sent[number]) / 1e6)
        else:
            simulator_ms.append((now - entry.message.stamp_ns) / 1e6)

    with testing.local_router() as endpoint, Blackboard(testing.client_settings(endpoint), component="bench") as board:
        board.subscribe(keys.frame("demo", "*", "visual"), m.Frame, Callback(on_frame, direct=True))
        simulator = subprocess.Popen([sys.executable, "-m", "bbcs", "agent", "--uav", "karma", "--scenario",
                                      "gestosa_g520", "--mission", "demo", "-e", endpoint], stderr=subprocess.DEVNULL)
        with Blackboard(testing.client_settings(endpoint), component="agent-drone") as drone:
            source = VideoSource(drone, f"udp://127.0.0.1:{port}", "drone", "visual", rate_hz=5.0).start()
            threading.Thread(target=camera, args=(f"udp://127.0.0.1:{port}?pkt_size=1316", sent, stop),
                             daemon=True).start()
            try:
                if not board.wait_for_presence("agent", "karma", 60) or not source.connected.wait(30):
                    raise RuntimeError("the simulator or the video did not start")
                time.sleep(3.0)                                        # pacing: past the start
                video_ms.clear()
                simulator_ms.clear()
                time.sleep(args.seconds)
            finally:
                stop.set()
                source.stop()
                simulator.send_signal(2)
                simulator.wait(20)
    print(f"{args.seconds:g} s; a 640x480 H.264 camera at 25 frames/s over UDP MPEG-TS, 5 a second put on the "
          "blackboard; the simulator's karma (2 frames/s) beside it")
    print_against("path", [("video: packet sent -> Frame at a client", video_ms),
                           ("simulator: stamp -> Frame at a client", simulator_ms)])
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
