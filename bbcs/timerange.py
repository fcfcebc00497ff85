"""Time ranges of selectors, in Zenoh's ``_time`` syntax.

``_time=[a..b]`` (bounds included), ``]a..b[`` (excluded), either bound may
be empty; ``[a;duration]`` spans a duration from ``a``. A time is RFC 3339
(``2026-12-14T10:00:00Z``), ``now()`` or ``now(-5m)``; durations are a number
with ``ns``, ``us``, ``ms``, ``s``, ``m``, ``h``, ``d`` or ``w``.

A selector's parameters are split at ``;``, which would cut ``[a;duration]`` in two:
:func:`time_parameter` reads the ``_time`` value from the raw parameters up to its closing
bracket. Any range is answered: bounds before 1970 or past 2262 (what a 64-bit count of
nanoseconds holds) are clamped to those.
"""

from __future__ import annotations

import re
import time
from dataclasses import dataclass
from datetime import datetime
from decimal import Decimal, InvalidOperation

from bbcs.errors import BlackboardError

_UNITS_NS = {"ns": 1, "us": 1_000, "u": 1_000, "ms": 1_000_000, "s": 1_000_000_000,
             "m": 60_000_000_000, "h": 3_600_000_000_000, "d": 86_400_000_000_000,
             "w": 604_800_000_000_000}
_DURATION = re.compile(r"^\s*([+-]?\d{1,30}(?:\.\d{1,30})?)\s*(ns|us|u|ms|s|m|h|d|w)\s*$")
MAX_NS = 2**63 - 1
"""The latest time a store keeps (a signed 64-bit count of nanoseconds: 2262-04-11)."""
_MAX_TEXT = 200
_NOW = re.compile(r"^now\(\s*(.*?)\s*\)$")
_RFC3339 = re.compile(r"^(\d{4}-\d\d-\d\d[Tt ]\d\d:\d\d:\d\d)(?:\.(\d{1,9}))?(Z|z|[+-]\d\d:\d\d)$")


class TimeRangeError(BlackboardError, ValueError):
    """A ``_time`` parameter that cannot be read."""


@dataclass(frozen=True)
class TimeRange:
    """Closed or open interval of UTC nanoseconds; None bounds are unbounded."""

    start_ns: int | None = None
    end_ns: int | None = None
    start_inclusive: bool = True
    end_inclusive: bool = True

    def contains(self, t_ns: int) -> bool:
        if self.start_ns is not None and (t_ns < self.start_ns or (t_ns == self.start_ns and not self.start_inclusive)):
            return False
        if self.end_ns is not None and (t_ns > self.end_ns or (t_ns == self.end_ns and not self.end_inclusive)):
            return False
        return True

    def bounds_ns(self) -> tuple[int, int]:
        """Inclusive (low, high) integer bounds within [-1, MAX_NS], for a database query."""
        low = -1 if self.start_ns is None else self.start_ns + (0 if self.start_inclusive else 1)
        high = MAX_NS if self.end_ns is None else self.end_ns - (0 if self.end_inclusive else 1)
        return min(max(low, -1), MAX_NS), min(max(high, -1), MAX_NS)


def time_parameter(parameters: str) -> str | None:
    """The value of ``_time`` in a selector's raw parameters (``a=1;_time=[now(-1h);2h];b=2``), its
    ``;`` included; None without one."""
    for match in re.finditer(r"(?:^|;)_time=", parameters):
        rest = parameters[match.end():]
        if rest[:1] in ("[", "]"):
            close = next((i for i, ch in enumerate(rest[1:], 1) if ch in "[]"), None)
            if close is not None:
                return rest[:close + 1]
        return rest.split(";", 1)[0]
    return None


def duration_ns(text: str) -> int:
    match = _DURATION.match(text)
    if not match:
        raise TimeRangeError(f"cannot read duration {text[:40]!r} (e.g. 10s, 500ms, 2h)")
    try:
        return int(Decimal(match.group(1)) * _UNITS_NS[match.group(2)])
    except InvalidOperation:
        raise TimeRangeError(f"cannot read duration {text[:40]!r}") from None


def time_ns(text: str, *, now_ns: int | None = None) -> int:
    text = text.strip()
    match = _NOW.match(text)
    if match:
        now = time.time_ns() if now_ns is None else now_ns
        return now + (duration_ns(match.group(1)) if match.group(1) else 0)
    match = _RFC3339.match(text)
    if not match:
        raise TimeRangeError(f"cannot read time {text[:40]!r} (RFC 3339 with a zone, e.g. ...T10:00:00.5Z, or "
                             "now(-5m))")
    whole, fraction, zone = match.groups()
    try:
        moment = datetime.fromisoformat(whole + ("+00:00" if zone in ("Z", "z") else zone))
        seconds = int(moment.timestamp())
    except (ValueError, OverflowError):
        raise TimeRangeError(f"cannot read time {text!r}") from None
    nanos = int((fraction or "0").ljust(9, "0")[:9])
    return seconds * 1_000_000_000 + nanos


def parse_time_range(text: str, *, now_ns: int | None = None) -> TimeRange:
    """Parse the value of a ``_time`` parameter."""
    text = text.strip()
    if len(text) > _MAX_TEXT:
        raise TimeRangeError(f"time range of {len(text)} characters; at most {_MAX_TEXT}")
    if len(text) < 2 or text[0] not in "[]" or text[-1] not in "[]":
        raise TimeRangeError(f"time range {text!r} must be like [a..b] or [a;duration]")
    start_inclusive, end_inclusive = text[0] == "[", text[-1] == "]"
    inner = text[1:-1]
    if ".." in inner:
        a, b = inner.split("..", 1)
        start = time_ns(a, now_ns=now_ns) if a.strip() else None
        end = time_ns(b, now_ns=now_ns) if b.strip() else None
    elif ";" in inner:
        a, d = inner.split(";", 1)
        start = time_ns(a, now_ns=now_ns)
        end = start + duration_ns(d)
    else:
        raise TimeRangeError(f"time range {text!r} needs '..' or ';'")
    return TimeRange(start, end, start_inclusive, end_inclusive)
