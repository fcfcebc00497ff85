"""Frames between sessions of one host through shared memory (``ZenohSettings.shared_memory``), and the
same frames over the link when it is off: every frame delivered and decoded either way."""

from __future__ import annotations

import threading

import numpy as np
import pytest

from bbcs import keys, messages as m, testing
from bbcs.board import Blackboard
from bbcs.delivery import Callback
from bbcs.router import Router
from bbcs.settings import Settings, ZenohSettings

FRAMES = 200


def _frame(seq: int, data: bytes) -> m.Frame:
    return m.Frame(stamp_ns=seq + 1, uav="karma", camera="visual", channel="visual", seq=seq, width_px=640,
                   height_px=480, encoding="jpeg", data=data)


def _send(shared_memory: bool | None, stop_at_first_shared: bool) -> tuple[list[bool], list[m.Frame], list[m.Frame]]:
    """Frames put one at a time (each waited for) from one client to another through a router, all three
    with ``shared_memory``: whether each arrived in shared memory, the frames sent, the frames decoded."""
    endpoint = f"tcp/127.0.0.1:{testing.free_port()}"
    router_settings = Settings(zenoh=ZenohSettings(mode="router", listen=[endpoint], shared_memory=shared_memory))
    client = ZenohSettings(mode="client", connect=[endpoint], shared_memory=shared_memory)
    rng = np.random.default_rng(3)
    data = testing.jpeg_header(640, 480) + rng.integers(0, 256, 50_000, dtype=np.uint8).tobytes()
    key = keys.frame("demo", "karma", "visual")
    in_shm: list[bool] = []
    decoded: list[m.Frame] = []
    arrived = threading.Semaphore(0)

    def raw(sample) -> None:
        in_shm.append(sample.payload.as_shm() is not None)

    def typed(entry) -> None:
        decoded.append(entry.message)
        arrived.release()

    sent = []
    with Router(router_settings), \
            Blackboard(Settings(zenoh=client), component="writer") as writer, \
            Blackboard(Settings(zenoh=client), component="reader") as reader:
        reader.own(reader.session.declare_subscriber(key, raw))
        reader.subscribe(key, m.Frame, Callback(typed, direct=True))
        publisher = writer.publisher(key, m.Frame)
        assert writer.wait_for_subscribers(key)
        for seq in range(FRAMES):
            sent.append(_frame(seq, data))
            publisher.put(sent[-1])
            assert arrived.acquire(timeout=10), f"frame {seq} did not arrive"
            if stop_at_first_shared and any(in_shm):
                break
    return in_shm, sent, decoded


def test_frames_travel_through_shared_memory_on_one_host_and_decode_the_same():
    in_shm, sent, decoded = _send(True, stop_at_first_shared=True)
    assert any(in_shm), f"none of {len(in_shm)} frames came through shared memory"
    assert [f.seq for f in decoded] == [f.seq for f in sent]
    assert decoded[-1].data == sent[-1].data and decoded[-1] == sent[-1]


def test_frames_go_over_the_link_when_shared_memory_is_off():
    in_shm, sent, decoded = _send(False, stop_at_first_shared=False)
    assert len(in_shm) == FRAMES and not any(in_shm)
    assert decoded == sent


@pytest.mark.parametrize("value", [True, False])
def test_the_setting_reaches_the_zenoh_config(value):
    config = ZenohSettings(mode="client", connect=["tcp/127.0.0.1:7447"], shared_memory=value).to_config()
    assert config.get_json("transport/shared_memory/enabled") == ("true" if value else "false")
