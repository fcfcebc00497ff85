import pytest

from bbcs.timerange import TimeRangeError, duration_ns, parse_time_range, time_ns

NOW = 1_800_000_000_000_000_000


def test_durations():
    assert duration_ns("10s") == 10_000_000_000
    assert duration_ns("1.5h") == 5_400_000_000_000
    assert duration_ns("-250ms") == -250_000_000


def test_times():
    assert time_ns("now()", now_ns=NOW) == NOW
    assert time_ns("now(-5m)", now_ns=NOW) == NOW - 300_000_000_000
    assert time_ns("1970-01-01T00:00:01.000000123Z") == 1_000_000_123
    assert time_ns("1970-01-01T01:00:00+01:00") == 0


def test_ranges_and_their_bounds():
    r = parse_time_range("[now(-1m)..now()]", now_ns=NOW)
    assert r.contains(NOW) and r.contains(NOW - 60 * 10**9) and not r.contains(NOW + 1)
    r = parse_time_range("]1970-01-01T00:00:01Z..1970-01-01T00:00:02Z[")
    assert not r.contains(10**9) and r.contains(10**9 + 1) and not r.contains(2 * 10**9)
    assert r.bounds_ns() == (10**9 + 1, 2 * 10**9 - 1)
    assert parse_time_range("[..]").bounds_ns() == (-1, 2**63 - 1)
    r = parse_time_range("[1970-01-01T00:00:10Z;5s]")
    assert (r.start_ns, r.end_ns) == (10 * 10**9, 15 * 10**9)


@pytest.mark.parametrize("bad", ["", "now()", "[a..b]", "[now(-1x)..]", "[2026-01-01T00:00:00..]", "[1;2;3]"])
def test_bad_ranges(bad):
    with pytest.raises(TimeRangeError):
        parse_time_range(bad)
