"""Counting rejected input and deciding when to report it.

A reader that refuses a payload counts it by kind and reports it under
``errors/<component>``; a flood of bad input is summarised rather than
answered one report per payload: the first of each kind is reported at once,
then at most one report per kind per ``interval_s``, carrying how many were
suppressed in between.
"""

from __future__ import annotations

import threading
import time
from collections import Counter
from dataclasses import dataclass


@dataclass(frozen=True)
class Verdict:
    """Whether to report this rejection now, and what to say about the others."""

    report: bool
    count: int
    suppressed: int


class Rejections:
    def __init__(self, interval_s: float = 1.0) -> None:
        self.interval_s = interval_s
        self.by_kind: Counter[str] = Counter()
        self._last_report: dict[str, float] = {}
        self._unreported: Counter[str] = Counter()
        self._lock = threading.Lock()

    @property
    def total(self) -> int:
        return sum(self.by_kind.values())

    def record(self, kind: str) -> Verdict:
        now = time.monotonic()
        with self._lock:
            self.by_kind[kind] += 1
            last = self._last_report.get(kind)
            if last is not None and now - last < self.interval_s:
                self._unreported[kind] += 1
                return Verdict(False, self.by_kind[kind], 0)
            self._last_report[kind] = now
            suppressed = self._unreported.pop(kind, 0)
            return Verdict(True, self.by_kind[kind], suppressed)
