"""A service's own pace, in mission time (the exposure stamps, UTC ns): what it takes of a stream, and when it
reports. EMS adds a camera's observation to its map at most every ``min_interval_s`` and reports the front
every ``period_s``; TMS does the same with frames and the terrain map.
"""

from __future__ import annotations

from collections.abc import Hashable


class Thinning:
    """At most one item per stream every ``min_interval_s`` of the stream's own time: the same view again too
    soon adds nothing. ``thinned`` counts those passed over."""

    def __init__(self, min_interval_s: float) -> None:
        self.min_interval_ns = int(min_interval_s * 1e9)
        self.last_ns: dict[Hashable, int] = {}
        self.thinned = 0

    def due(self, stream: Hashable, stamp_ns: int) -> bool:
        """Whether an item of ``stream`` stamped ``stamp_ns`` is to be taken (not whether it was: :meth:`took`)."""
        last = self.last_ns.get(stream)
        if last is not None and 0 <= stamp_ns - last < self.min_interval_ns:
            self.thinned += 1
            return False
        return True

    def took(self, stream: Hashable, stamp_ns: int) -> None:
        self.last_ns[stream] = stamp_ns

    def release(self, uav: str) -> None:
        """Forget ``uav``'s streams ((uav, camera) keys)."""
        for stream in [s for s in self.last_ns if isinstance(s, tuple) and s[0] == uav]:
            del self.last_ns[stream]


class Periods:
    """Periods of ``period_s`` of mission time. ``aligned``: they end at multiples of the period (EMS's fronts
    at 20, 40, 60 s); else the first ends a period after the first stamp seen (TMS's maps)."""

    def __init__(self, period_s: float, *, aligned: bool = True) -> None:
        if not period_s > 0:
            raise ValueError("a period must be positive")
        self.period_ns = int(period_s * 1e9)
        self.aligned = aligned
        self.next_ns: int | None = None

    def ended(self, stamp_ns: int) -> list[int]:
        """The ends of the periods that a stamp has passed, oldest first (and the next period begins)."""
        if self.next_ns is None:
            self.next_ns = ((stamp_ns // self.period_ns + 1) * self.period_ns if self.aligned
                            else stamp_ns + self.period_ns)
            return []
        ended = []
        while stamp_ns > self.next_ns:
            ended.append(self.next_ns)
            self.next_ns += self.period_ns
        return ended
