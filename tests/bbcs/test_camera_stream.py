"""A camera's frames and their headers (`bbcs.camera_stream`): each header is its frame without the pixels,
put before it, on a real router."""

from __future__ import annotations

import threading

import cv2
import numpy as np

from bbcs import codec, keys, messages as m, testing
from bbcs.board import Blackboard
from bbcs.camera_stream import CameraStream
from bbcs.delivery import Callback


def _frame(seq: int, rng: np.random.Generator, channel: str = "visual") -> m.Frame:
    if channel == "visual":
        data = testing.jpeg_header(640, 480) + rng.integers(0, 256, int(rng.integers(1000, 5000)), np.uint8).tobytes()
    else:
        data = cv2.imencode(".png", rng.integers(2900, 3100, (480, 640), np.uint16))[1].tobytes()
    return m.Frame(stamp_ns=1_000 + seq, uav="karma", camera=channel, channel=channel, seq=seq, width_px=640,
                   height_px=480, encoding="jpeg" if channel == "visual" else "png", data=data,
                   pan_deg=float(seq), tilt_deg=-30.0 - seq, ir_scale_k_per_count=0.05, ir_offset_k=1.0 * seq)


def test_a_header_is_its_frame_without_the_pixels():
    frame = _frame(7, np.random.default_rng(1), "ir")
    header = frame.header()
    assert set(m.FrameHeader.model_fields) == (set(m.Frame.model_fields) - {"data"}) | {"data_bytes"}
    assert header.data_bytes == len(frame.data)
    assert {k: v for k, v in codec.unpack(codec.encode(header)).items() if k not in ("_schema", "_v", "data_bytes")} \
        == {k: v for k, v in codec.unpack(codec.encode(frame)).items() if k not in ("_schema", "_v", "data")}
    assert keys.parse(keys.frame_header("demo", "karma", "ir")).schema == "FrameHeader"


def test_every_frame_comes_after_its_header(endpoint):
    """Frames put one at a time (each waited for: no burst for the may-drop delivery to drop)."""
    rng = np.random.default_rng(2)
    frames = [_frame(seq, rng) for seq in range(30)]
    arrivals: list[tuple[str, m.Frame | m.FrameHeader]] = []
    frame_arrived = threading.Semaphore(0)

    def take_header(entry) -> None:
        arrivals.append(("header", entry.message))

    def take_frame(entry) -> None:
        arrivals.append(("frame", entry.message))
        frame_arrived.release()

    settings = testing.client_settings(endpoint)
    with Blackboard(settings, component="reader") as reader, Blackboard(settings, component="agent") as agent:
        reader.subscribe(keys.frame_header("demo", "karma", "visual"), m.FrameHeader, Callback(take_header, direct=True))
        reader.subscribe(keys.frame("demo", "karma", "visual"), m.Frame, Callback(take_frame, direct=True))
        stream = CameraStream(agent, "karma", "visual")
        assert agent.wait_for_subscribers(keys.frame("demo", "karma", "visual"))
        assert agent.wait_for_subscribers(keys.frame_header("demo", "karma", "visual"))
        for frame in frames:
            stream.put(frame)
            assert frame_arrived.acquire(timeout=10), f"frame {frame.seq} did not arrive"
    assert stream.sent == len(frames)
    assert [kind for kind, _ in arrivals] == ["header", "frame"] * len(frames)
    for (_, header), (_, frame), sent in zip(arrivals[::2], arrivals[1::2], frames):
        assert frame == sent and header == sent.header()
