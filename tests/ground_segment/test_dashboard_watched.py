"""The dashboard's camera images: received only while a page watches them, on a real blackboard and store."""

from __future__ import annotations

import time

import pytest

from bbcs import keys, messages as m, testing
from ground_segment.dashboard.watched import WatchedImages
from ground_segment.errors import NotWatchable, TooManyWatched


class Clock:
    """A clock the test moves (the lease is judged on it, never on the wall's time)."""

    def __init__(self) -> None:
        self.now = 1000.0

    def __call__(self) -> float:
        return self.now


def wait_until(condition, timeout: float = 20.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(0.05)
    return bool(condition())


def stored_seq(board, key: str) -> int | None:
    got = board.latest(key, m.Frame)
    return None if got is None else got.message.seq


def test_a_watched_stream_starts_from_the_stores_image_follows_the_camera_and_is_let_go_unasked(
        board_factory, store_factory):
    writer = board_factory("writer")
    store_factory(writer)
    key = keys.frame("demo", "karma", "visual")
    frames = writer.publisher(key, m.Frame)
    frames.put(testing.frame("karma", seq=5))
    assert wait_until(lambda: stored_seq(writer, key) == 5)

    clock = Clock()
    images = WatchedImages(board_factory("dashboard"), known=lambda uav, camera: uav == "karma",
                           max_streams=2, clock=clock)
    try:
        first = images.latest("karma", "visual", "raw")
        assert first is not None and first.seq == 5                  # the store's, without waiting for a frame
        assert images.watched == {("karma", "visual", "raw")} and images.received == 0
        assert writer.wait_for_subscribers(key, 10.0)
        frames.put(testing.frame("karma", seq=6))
        assert wait_until(lambda: images.latest("karma", "visual", "raw").seq == 6)
        assert images.received == 1

        with pytest.raises(NotWatchable, match="no camera heron/visual"):
            images.latest("heron", "visual", "raw")                   # never announced
        with pytest.raises(NotWatchable, match="no image kind 'depth'"):
            images.latest("karma", "visual", "depth")
        assert images.latest("karma", "ir", "stabilised") is None      # nothing of it yet: watched, empty
        with pytest.raises(TooManyWatched, match="2 image streams are watched already"):
            images.latest("karma", "thermal", "raw")

        clock.now += images.lease_s / 2
        images.latest("karma", "visual", "raw")                         # asked again: its lease renewed
        clock.now += images.lease_s * 0.75
        assert images.let_go_unwatched() == 1                          # the other, unasked for longer
        assert images.watched == {("karma", "visual", "raw")}
        clock.now += images.lease_s + 0.1
        assert images.let_go_unwatched() == 1 and images.watched == set()
        frames.put(testing.frame("karma", seq=8))                      # to nobody watching: the store alone
        assert wait_until(lambda: stored_seq(writer, key) == 8)
        assert images.received == 1
        assert images.latest("karma", "visual", "raw").seq == 8          # watched anew: the store's latest
    finally:
        images.close()
