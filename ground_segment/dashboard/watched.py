"""The images a page is watching: a camera's latest raw or stabilised image, received only while asked for.

The dashboard takes in no camera's pixels of its own accord: the frames' headers and the stabiliser's
motions tell it which cameras there are and how late their results run (:mod:`.live`). When a page asks
for a stream's image (``GET /api/frame/{uav}/{camera}/{raw|stabilised}.jpg``, twice a second per tile),
:class:`WatchedImages` subscribes to that one stream, takes the store's latest image of it first (so that
the first answer need not wait for the next frame), and keeps its newest image. A stream nobody has asked
for in ``lease_s`` is let go: its subscription closed, its image dropped. Only cameras the blackboard has
announced can be watched (``known``), at most ``max_streams`` at once.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from bbcs import keys, messages as m
from bbcs.board import Blackboard, Entry, Subscription
from bbcs.delivery import Callback
from ground_segment.errors import NotWatchable, TooManyWatched

Image = m.Frame | m.StabilisedFrame
KINDS: dict[str, tuple[Callable[[str, str, str], str], type[Image]]] = {
    "raw": (keys.frame, m.Frame), "stabilised": (keys.stabilised, m.StabilisedFrame)}
"""What a page may watch: the kind's key and model."""
WATCH_LEASE_S = 5.0
"""A stream nobody asked for in this long is let go (a page asks each of its tiles twice a second)."""
FIRST_IMAGE_WAIT_S = 1.0
"""How long the first ask for a stream waits for the store's latest image of it."""
MAX_WATCHED = 32
"""Streams watched at once (a page watching every camera of 8 UAVs with 2 cameras each needs 32)."""


@dataclass
class _Stream:
    asked: float
    """When a page last asked for it (the clock's seconds)."""
    image: Image | None = None
    subscription: Subscription | None = None
    started: threading.Event = field(default_factory=threading.Event)


class WatchedImages:
    """The newest image of each stream a page is watching; closed with :meth:`close`."""

    def __init__(self, board: Blackboard, known: Callable[[str, str], bool], *, lease_s: float = WATCH_LEASE_S,
                 first_wait_s: float = FIRST_IMAGE_WAIT_S, max_streams: int = MAX_WATCHED,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.board = board
        self._known = known
        self.lease_s, self.first_wait_s, self.max_streams = lease_s, first_wait_s, max_streams
        self._clock = clock
        self._lock = threading.Lock()
        self._streams: dict[tuple[str, str, str], _Stream] = {}
        self.received = 0
        """Images that arrived by subscription (what watching has cost)."""
        self._closed = threading.Event()
        self._reaper = threading.Thread(target=self._let_go_loop, daemon=True, name="dashboard-watched")
        self._reaper.start()

    @property
    def watched(self) -> set[tuple[str, str, str]]:
        """(uav, camera, kind) of the streams being received."""
        with self._lock:
            return set(self._streams)

    def latest(self, uav: str, camera: str, kind: str) -> Image | None:
        """The newest image of a stream (None before its first), watching it from now for ``lease_s``.

        NotWatchable when the kind is not one of :data:`KINDS` or the camera was never announced;
        TooManyWatched when ``max_streams`` others are watched already."""
        if kind not in KINDS:
            raise NotWatchable(f"no image kind {kind!r} (raw or stabilised)")
        name, now = (uav, camera, kind), self._clock()
        with self._lock:
            stream = self._streams.get(name)
            new = stream is None
            if new:
                if not self._known(uav, camera):
                    raise NotWatchable(f"no camera {uav}/{camera} has announced a frame")
                if len(self._streams) >= self.max_streams:
                    raise TooManyWatched(f"{self.max_streams} image streams are watched already")
                stream = self._streams[name] = _Stream(asked=now)
            stream.asked = now
        if new:
            self._start(name, stream)
        else:
            stream.started.wait(self.first_wait_s)      # another ask is starting it
        return stream.image

    def _start(self, name: tuple[str, str, str], stream: _Stream) -> None:
        uav, camera, kind = name
        key_of, model = KINDS[kind]
        key = key_of(self.board.mission, uav, camera)
        try:
            stream.subscription = self.board.subscribe(key, model, Callback(lambda e: self._arrived(stream, e)))
            stored = self.board.latest(key, model, timeout=self.first_wait_s)
            if stored is not None:
                self._keep(stream, stored.message)
        except Exception:                    # not watched after all: the next ask starts it again
            with self._lock:
                if self._streams.get(name) is stream:
                    del self._streams[name]
            self._close([stream])
            raise
        finally:
            stream.started.set()

    def _arrived(self, stream: _Stream, entry: Entry[Image]) -> None:
        image = entry.message
        if self.board.admit_stream(image.uav, image.camera):
            self._keep(stream, image, arrived=True)

    def _keep(self, stream: _Stream, image: Image, *, arrived: bool = False) -> None:
        with self._lock:
            self.received += arrived
            if stream.image is None or image.stamp_ns >= stream.image.stamp_ns:
                stream.image = image

    def let_go_unwatched(self) -> int:
        """Close the streams nobody asked for in ``lease_s``; how many were let go."""
        now = self._clock()
        with self._lock:
            old = [name for name, s in self._streams.items() if now - s.asked > self.lease_s and s.started.is_set()]
            gone = [self._streams.pop(name) for name in old]
        self._close(gone)
        return len(gone)

    def _let_go_loop(self) -> None:
        while not self._closed.wait(self.lease_s / 2):
            self.let_go_unwatched()

    def close(self) -> None:
        self._closed.set()
        self._reaper.join(timeout=5.0)
        with self._lock:
            gone, self._streams = list(self._streams.values()), {}
        self._close(gone)

    def _close(self, streams: list[_Stream]) -> None:
        for stream in streams:
            if stream.subscription is not None:
                self.board.disown(stream.subscription)
