"""Delivery policies of a subscription, chosen explicitly by the reader.

- :class:`Callback`: each message is decoded and handed to a function, on a
  Python thread fed by Zenoh (or, ``direct=True``, on Zenoh's own thread).
  Exceptions the function raises are logged and counted, never propagated.
- :class:`Fifo`: a bounded first-in first-out queue. When it is full the
  producer waits (back-pressure up to the writer): nothing is lost. For
  telemetry, commands and results.
- :class:`Ring`: keeps the newest ``capacity`` samples; older ones are dropped
  and counted. For frame streams, so a slow reader never stalls the session.

Queued samples stay encoded until the reader takes them, so dropped frames
cost no decoding.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Generic, TypeVar

T = TypeVar("T")


@dataclass(frozen=True)
class Callback:
    fn: Callable[[Any], None]
    direct: bool = False
    """Run ``fn`` on Zenoh's own thread: no hand-off queue, but ``fn`` must return quickly
    (a slow one holds back the whole session)."""


@dataclass(frozen=True)
class Fifo:
    capacity: int = 1024

    def __post_init__(self) -> None:
        if self.capacity < 1:
            raise ValueError("Fifo capacity must be at least 1")


@dataclass(frozen=True)
class Ring:
    capacity: int = 4

    def __post_init__(self) -> None:
        if self.capacity < 1:
            raise ValueError("Ring capacity must be at least 1")


Delivery = Callback | Fifo | Ring


class Buffer(Generic[T]):
    """A bounded, thread-safe queue that either drops the oldest or blocks.

    ``dropped`` counts what a ring discarded; ``close()`` wakes every waiter.
    """

    def __init__(self, capacity: int, *, drop_oldest: bool) -> None:
        self.capacity = capacity
        self.drop_oldest = drop_oldest
        self.dropped = 0
        self.pushed = 0
        self._items: deque[T] = deque()
        self._closed = False
        self._cond = threading.Condition()

    def push(self, item: T) -> None:
        with self._cond:
            if self.drop_oldest:
                if len(self._items) >= self.capacity:
                    self._items.popleft()
                    self.dropped += 1
            else:
                while len(self._items) >= self.capacity and not self._closed:
                    self._cond.wait()
            if self._closed:
                return
            self.pushed += 1
            self._items.append(item)
            self._cond.notify_all()

    def pop(self, timeout: float | None = None) -> T | None:
        """The oldest queued item, waiting up to ``timeout`` s (None: forever)."""
        deadline = None if timeout is None else time.monotonic() + timeout
        with self._cond:
            while not self._items:
                if self._closed:
                    return None
                remaining = None if deadline is None else deadline - time.monotonic()
                if remaining is not None and remaining <= 0:
                    return None
                self._cond.wait(remaining)
            item = self._items.popleft()
            self._cond.notify_all()
            return item

    def wait_pushed(self, count: int, timeout: float | None = None) -> bool:
        """Block until ``count`` items have arrived in total (kept or dropped)."""
        with self._cond:
            return self._cond.wait_for(lambda: self.pushed >= count or self._closed, timeout) and self.pushed >= count

    def __len__(self) -> int:
        return len(self._items)

    @property
    def closed(self) -> bool:
        return self._closed

    def close(self) -> None:
        with self._cond:
            self._closed = True
            self._cond.notify_all()
