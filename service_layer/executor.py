"""The executor: every service's work in a process, on a pool of workers sized by the host's budget, picked
fairly across the streams, never started when it is too old to matter.

Work comes in **slots**, one per (service, stream): a camera's frames for the stabiliser, its frame and
geo-reference pairs for the fire service, a consumer's messages. A slot holds

- ``latest``: at most one waiting item; a newer one replaces it (the older is dropped, counted
  ``superseded``): a service that keeps up with the newest frame of each stream;
- ``fifo``: up to ``capacity`` items in order; when full, the oldest is dropped (``overflow``);
- ``ordered``: the same, but when full the caller waits for room and nothing is ever dropped for being
  late (a consumer's messages: records must not be lost).

A slot's items run one at a time and in order (a stream's state, its stabiliser or its filter, is never
stepped twice at once). Among the slots with an item waiting and none running, a free worker takes the
one whose item is the oldest (the earliest exposure, so downstream work on an older frame goes before
upstream work on a newer one), ties to the slot served longest ago: under overload every stream is
served in turn at a lower, even rate, and none starves because another's frames cost more. The order is the
items' age (``since_ns``, their frame's exposure): not their deadline, or a slow camera's frames, which
may wait longer, would always come last and be replaced before their turn. An item whose deadline has
passed when its turn comes is dropped before any work (``stale``): the time saved goes to the frames that
can still be on time. What each slot ran and dropped, and why, is counted.

Time is the wall clock in UTC ns (the frames' exposure stamps), given as ``clock_ns`` (a fake in tests).
"""

from __future__ import annotations

import logging
import threading
import time
from collections import Counter, deque
from collections.abc import Callable, Hashable
from dataclasses import dataclass, field

log = logging.getLogger(__name__)
NEVER = 2**63
"""The deadline of work that is never too old (a consumer's records)."""


@dataclass
class Work:
    """One piece of work: ``run()`` on a worker; ``since_ns`` (UTC ns: its frame's exposure) orders it, oldest
    first, and when ``droppable`` it is dropped once ``deadline_ns`` has passed (``on_drop(reason)`` is told)."""

    run: Callable[[], object]
    deadline_ns: int = NEVER
    droppable: bool = True
    on_drop: Callable[[str], None] | None = None
    since_ns: int | None = None
    """Its age's origin (default: its deadline's)."""

    def __post_init__(self) -> None:
        if self.since_ns is None:
            self.since_ns = self.deadline_ns


@dataclass
class Slot:
    key: Hashable
    mode: str
    capacity: int
    items: deque = field(default_factory=deque)
    running: bool = False
    served_at: float = 0.0
    counts: Counter = field(default_factory=Counter)


class Executor:
    """``workers`` threads running the work of every slot (see the module's docstring) until :meth:`stop`."""

    def __init__(self, workers: int = 1, *, name: str = "work", clock_ns: Callable[[], int] = time.time_ns) -> None:
        if workers < 1:
            raise ValueError("an executor needs at least one worker")
        self.workers, self.name, self.clock_ns = workers, name, clock_ns
        self.slots: dict[Hashable, Slot] = {}
        self.counts: Counter[str] = Counter()
        """What happened to the work of every slot: ``done``, ``failed``, ``stale``, ``superseded``,
        ``overflow``, ``stopped``."""
        self._cond = threading.Condition()
        self._stopping = False
        self._threads: list[threading.Thread] = []

    def start(self) -> Executor:
        for i in range(self.workers):
            thread = threading.Thread(target=self._work, name=f"{self.name}-{i}", daemon=True)
            thread.start()
            self._threads.append(thread)
        return self

    # -- submitting ---------------------------------------------------------------

    def slot(self, key: Hashable, mode: str = "latest", capacity: int = 1) -> Slot:
        """The slot of ``key``, made on first use (``mode`` "latest", "fifo" or "ordered"; ``capacity`` for the
        last two)."""
        if mode not in ("latest", "fifo", "ordered"):
            raise ValueError(f"a slot is latest, fifo or ordered, not {mode!r}")
        with self._cond:
            slot = self.slots.get(key)
            if slot is None:
                slot = self.slots[key] = Slot(key, mode, 1 if mode == "latest" else max(1, capacity))
            return slot

    def submit(self, key: Hashable, work: Work, *, mode: str = "latest", capacity: int = 1) -> bool:
        """Queue ``work`` in the slot of ``key``; whether it was queued (not when stopping). An ordered slot
        waits for room; the others make it by dropping (the superseded item, or the oldest)."""
        slot = self.slot(key, mode, capacity)
        dropped: list[tuple[Work, str]] = []
        with self._cond:
            if slot.mode == "ordered":
                while len(slot.items) >= slot.capacity and not self._stopping:
                    self._cond.wait(0.5)
            if self._stopping:
                return False
            if slot.mode == "latest" and slot.items:
                dropped.append((slot.items.popleft(), "superseded"))
            elif slot.mode == "fifo" and len(slot.items) >= slot.capacity:
                dropped.append((slot.items.popleft(), "overflow"))
            slot.items.append(work)
            for _, reason in dropped:
                self._count(slot, reason)
            self._cond.notify()
        for item, reason in dropped:
            _tell(item, reason)
        return True

    def _count(self, slot: Slot, what: str) -> None:
        slot.counts[what] += 1
        self.counts[what] += 1

    # -- working ---------------------------------------------------------------------

    def _next(self, stale: list[Work]) -> tuple[Slot, Work] | None:
        """The next work to run (under the lock): the oldest among the slots ready; the stale ones met on the
        way are dropped into ``stale``. None when there is none."""
        while True:
            ready = [s for s in self.slots.values() if s.items and not s.running]
            if not ready:
                return None
            slot = min(ready, key=lambda s: (s.items[0].since_ns, s.served_at))
            work = slot.items.popleft()
            self._cond.notify_all()                          # an ordered slot's writer may go on
            if work.droppable and work.deadline_ns < self.clock_ns():
                self._count(slot, "stale")
                stale.append(work)
                continue
            slot.running = True
            slot.served_at = time.monotonic()
            return slot, work

    def _work(self) -> None:
        while True:
            stale: list[Work] = []
            with self._cond:
                picked = self._next(stale)
                while picked is None and not self._stopping:
                    self._cond.wait()
                    picked = self._next(stale)
            for work in stale:
                _tell(work, "stale")
            if picked is None:
                return
            slot, work = picked
            try:
                work.run()
                outcome = "done"
            except Exception:                              # one item's failure never ends the executor
                log.exception("%s: work of %s failed", self.name, slot.key)
                outcome = "failed"
            with self._cond:
                slot.running = False
                self._count(slot, outcome)
                self._cond.notify_all()

    def drop(self, predicate: Callable[[Hashable], bool]) -> None:
        """Drop the slots whose key ``predicate`` accepts (their waiting work told ``released``)."""
        with self._cond:
            gone = [self.slots.pop(key) for key in [k for k in self.slots if predicate(k)]]
            waiting = [(work, slot) for slot in gone for work in slot.items]
            for _, slot in waiting:
                self._count(slot, "released")
        for work, _ in waiting:
            _tell(work, "released")

    def idle(self, timeout: float | None = None) -> bool:
        """Wait until nothing waits or runs (tests and benchmarks); whether it came within ``timeout``."""
        with self._cond:
            return self._cond.wait_for(lambda: not any(s.items or s.running for s in self.slots.values()), timeout)

    def stop(self, timeout: float = 1.0) -> bool:
        """Take no more work, drop what waits (``stopped``), let each worker finish the item in hand; whether
        every worker had ended within ``timeout``."""
        with self._cond:
            self._stopping = True
            waiting = [(work, slot) for slot in self.slots.values() for work in slot.items]
            for slot in self.slots.values():
                slot.items.clear()
            for _, slot in waiting:
                self._count(slot, "stopped")
            self._cond.notify_all()
        for work, _ in waiting:
            _tell(work, "stopped")
        deadline = time.monotonic() + timeout
        for thread in self._threads:
            thread.join(max(0.0, deadline - time.monotonic()))
        return not any(thread.is_alive() for thread in self._threads)


def _tell(work: Work, reason: str) -> None:
    if work.on_drop is not None:
        try:
            work.on_drop(reason)
        except Exception:
            log.exception("telling a dropped item failed")
