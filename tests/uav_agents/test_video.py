"""A drone's live video (uav_agents.video): H.264 in MPEG-TS over UDP, streamed by PyAV in the test, becomes
the blackboard's frames at the configured rate; a stream cut off and restored comes back; a URL that is
not video is reported and tried again."""

from __future__ import annotations

import threading
import time

import av
import cv2
import numpy as np

from bbcs import keys, messages as m, testing
from bbcs.board import Blackboard
from bbcs.delivery import Fifo
from uav_agents.video import VideoSource

STREAM_HZ, RATE_HZ = 25, 5


def stream(url: str, stop: threading.Event) -> None:
    """A 320x240 camera at STREAM_HZ: a bright square moving right over dark ground, H.264 (a key frame
    every 10), MPEG-TS over UDP."""
    with av.open(url, "w", format="mpegts") as container:
        video = container.add_stream("libx264", rate=STREAM_HZ, options={"preset": "ultrafast", "tune": "zerolatency",
                                                                         "g": "10"})
        video.width, video.height, video.pix_fmt = 320, 240, "yuv420p"
        start, i = time.monotonic(), 0
        while not stop.is_set():
            image = np.full((240, 320, 3), 40, np.uint8)
            x = (i * 4) % 260
            image[100:160, x:x + 60] = (0, 200, 255)
            for packet in video.encode(av.VideoFrame.from_ndarray(image, format="bgr24")):
                container.mux(packet)
            i += 1
            stop.wait(max(0.0, start + i / STREAM_HZ - time.monotonic()))   # the camera's own rate


def streaming(url: str) -> tuple[threading.Thread, threading.Event]:
    stop = threading.Event()
    thread = threading.Thread(target=stream, args=(url, stop), daemon=True)
    thread.start()
    return thread, stop


def test_a_udp_video_becomes_frames_at_the_camera_rate_and_comes_back_after_a_cut():
    port = testing.free_port()
    with testing.local_router() as endpoint, Blackboard(testing.client_settings(endpoint), component="agent-drone") as board:
        frames = board.subscribe(keys.frame("demo", "drone", "visual"), m.Frame, Fifo(256))
        source = VideoSource(board, f"udp://127.0.0.1:{port}", "drone", "visual", rate_hz=RATE_HZ, latency_s=0.05,
                             gimbal=lambda: (12.0, -35.0), timeout_s=1.0).start()
        try:
            thread, stop = streaming(f"udp://127.0.0.1:{port}?pkt_size=1316")
            first = frames.recv(timeout=20)
            assert first is not None
            t0, arrived = time.monotonic(), [first]
            while time.monotonic() - t0 < 4.0:
                if (entry := frames.recv(timeout=1)) is not None:
                    arrived.append(entry)
            rate = (len(arrived) - 1) / (time.monotonic() - t0)
            assert 0.7 * RATE_HZ <= rate <= 1.2 * RATE_HZ, rate          # the camera's rate, not the stream's 25
            frame = arrived[-1].message
            assert (frame.width_px, frame.height_px, frame.pan_deg, frame.tilt_deg) == (320, 240, 12.0, -35.0)
            image = cv2.imdecode(np.frombuffer(frame.data, np.uint8), cv2.IMREAD_COLOR)
            assert image[130, :, 2].max() > 200 and image[20, 20].max() < 80   # the square, on dark ground
            assert time.time_ns() - frame.stamp_ns > 0.05e9                  # arrival less the camera's latency
            assert [e.message.seq for e in arrived] == sorted({e.message.seq for e in arrived})

            stop.set()                                                   # the link drops
            thread.join(5)
            time.sleep(2.5)                                              # pacing: longer than the timeout
            while frames.recv(timeout=0.2) is not None:
                pass
            thread, stop = streaming(f"udp://127.0.0.1:{port}?pkt_size=1316")   # and comes back
            again = frames.recv(timeout=30)
            assert again is not None and again.message.seq > frame.seq
            assert source.reconnects >= 1
            stop.set()
            thread.join(5)
        finally:
            source.stop()


def test_a_url_that_is_not_video_is_reported_and_tried_again(tmp_path):
    text = tmp_path / "notes.ts"
    text.write_text("not a video at all\n" * 100)
    with testing.local_router() as endpoint, Blackboard(testing.client_settings(endpoint), component="agent-drone") as board:
        errors = board.subscribe(keys.errors("demo", "agent-drone"), m.ErrorReport, Fifo(16))
        source = VideoSource(board, str(text), "drone", "visual", timeout_s=1.0).start()
        try:
            report = errors.recv(timeout=20).message
            assert report.kind == "bad_video" and str(text) in report.reason
        finally:
            source.stop()
        assert source.published == 0
