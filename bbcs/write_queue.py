"""The store's samples waiting for its disk: a queue bounded by count and by bytes.

The writer thread takes batches; the store's subscriber offers each accepted sample. When the queue is
full the offer waits at most ``wait_s`` (the disk is busy: back-pressure for a moment), and not at all
while the disk is failing (full, read-only, gone): a store must never stall the writers of the whole
blackboard behind its disk. An offer that finds no room is refused, and the store counts it.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from collections.abc import Sized
from typing import Generic, TypeVar

T = TypeVar("T", bound=Sized)


class WriteQueue(Generic[T]):
    """At most ``capacity`` items and ``max_bytes`` of them (``len(item)`` bytes each) waiting."""

    def __init__(self, capacity: int, max_bytes: int) -> None:
        if capacity < 1 or max_bytes < 1:
            raise ValueError("a write queue holds at least one item and one byte")
        self.capacity, self.max_bytes = capacity, max_bytes
        self.bytes = 0
        self._items: deque[T] = deque()
        self._closed = False
        self._cond = threading.Condition()

    def _room_for(self, size: int) -> bool:
        if not self._items:                   # one item always fits, however large (the size limit bounds it)
            return True
        return len(self._items) < self.capacity and self.bytes + size <= self.max_bytes

    def offer(self, item: T, wait_s: float) -> bool:
        """Queue ``item``, waiting up to ``wait_s`` s for room; whether it was queued."""
        size = len(item)
        deadline = time.monotonic() + wait_s
        with self._cond:
            while not self._room_for(size) and not self._closed:
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    return False
                self._cond.wait(remaining)
            if self._closed:
                return False
            self._items.append(item)
            self.bytes += size
            self._cond.notify_all()
            return True

    def take(self, most: int, timeout: float) -> list[T] | None:
        """Up to ``most`` items, oldest first, waiting up to ``timeout`` s for the first; [] on timeout,
        None once closed and empty."""
        with self._cond:
            if not self._cond.wait_for(lambda: self._items or self._closed, timeout):
                return []
            if not self._items:
                return None
            batch = [self._items.popleft() for _ in range(min(most, len(self._items)))]
            self.bytes -= sum(len(item) for item in batch)
            self._cond.notify_all()
            return batch

    def __len__(self) -> int:
        return len(self._items)

    @property
    def closed(self) -> bool:
        return self._closed

    def close(self) -> None:
        """No more offers; what is queued can still be taken."""
        with self._cond:
            self._closed = True
            self._cond.notify_all()
