"""The store as users run it: `comets store` processes on a real router."""

import zenoh

from bbcs import keys, messages as m, testing

MISSION = "demo"


def wait_durable(board, name, count):
    return testing.wait_durable(board, name, count)


def put_series(board, n, uav="karma", start_ns=1_000_000_000):
    key = keys.telemetry(MISSION, uav)
    for i in range(n):
        board.put(key, testing.telemetry(uav, stamp_ns=start_ns + i, east_m=float(i)))
    return key


def test_latest_history_and_time_ranges(board, store_factory):
    store_factory(board)
    key = put_series(board, 30)
    wait_durable(board, "store", 30)
    latest = board.latest(key, m.Telemetry)
    assert latest.message.position_enu_m[0] == 29.0
    history = board.get(f"{key}?_time=[..]", m.Telemetry)
    assert [e.message.position_enu_m[0] for e in history] == [float(i) for i in range(30)]
    # a time range on the writers' timestamps: the middle ten samples
    t = [e.time_ns for e in history]
    start, end = _rfc3339(t[10]), _rfc3339(t[19])
    window = board.get(f"{key}?_time=[{start}..{end}]", m.Telemetry)
    assert [e.message.position_enu_m[0] for e in window] == [float(i) for i in range(10, 20)]
    assert [e.time_ns for e in window] == t[10:20]        # the original timestamps come back


def _rfc3339(t_ns):
    from datetime import datetime, timezone
    seconds, nanos = divmod(t_ns, 1_000_000_000)
    base = datetime.fromtimestamp(seconds, tz=timezone.utc).strftime("%Y-%m-%dT%H:%M:%S")
    return f"{base}.{nanos:09d}Z"


def test_wildcards_return_one_latest_per_key(board, store_factory):
    store_factory(board)
    put_series(board, 5, "karma")
    put_series(board, 3, "marvin")
    wait_durable(board, "store", 8)
    found = board.get(keys.telemetry(MISSION, "*"), m.Telemetry)
    assert {e.key: e.message.position_enu_m[0] for e in found} == {
        keys.telemetry(MISSION, "karma"): 4.0, keys.telemetry(MISSION, "marvin"): 2.0}


def test_history_is_bounded_per_key_and_frames_separately(board, store_factory):
    store_factory(board, "store", None, "--history", "20", "--frame-history", "5", "--frame-interval", "0")
    key = put_series(board, 60)
    frame_key = keys.frame(MISSION, "karma", "visual")
    for seq in range(30):
        board.put(frame_key, testing.frame(seq=seq))
    wait_durable(board, "store", 90)
    history = board.get(f"{key}?_time=[..]", m.Telemetry)
    assert 20 <= len(history) <= 22                       # trimmed once 10 % over the bound
    assert history[-1].message.position_enu_m[0] == 59.0  # the newest are kept
    frames = board.get(f"{frame_key}?_time=[..]", m.Frame)
    assert 5 <= len(frames) <= 6 and frames[-1].message.seq == 29


def test_a_camera_stream_goes_to_disk_at_its_frame_interval_and_its_latest_frame_is_the_newest(board, store_factory):
    store_factory(board, "store", None, "--frame-interval", "3600")    # an hour: one frame of the burst on disk
    frame_key = keys.frame(MISSION, "karma", "visual")
    key = put_series(board, 10)
    for seq in range(30):
        board.put(frame_key, testing.frame(seq=seq))
    stats = wait_durable(board, "store", 40)
    assert stats.thinned == 29 and stats.durable == 11             # telemetry is never thinned
    assert [e.message.seq for e in board.get(f"{frame_key}?_time=[..]", m.Frame)] == [0]
    assert board.latest(frame_key, m.Frame).message.seq == 29       # the latest value: the newest frame
    assert len(board.get(f"{key}?_time=[..]", m.Telemetry)) == 10


def test_restart_and_kill9_recovery(board, store_factory, tmp_path):
    store = store_factory(board, "store", tmp_path / "db")
    key = put_series(board, 100)
    wait_durable(board, "store", 100)
    store.kill9()
    assert board.latest(key, m.Telemetry, timeout=2) is None          # nobody answers now
    store_factory(board, "store", tmp_path / "db")
    history = board.get(f"{key}?_time=[..]", m.Telemetry)
    assert [e.message.position_enu_m[0] for e in history] == [float(i) for i in range(100)]
    assert board.latest(key, m.Telemetry).message.position_enu_m[0] == 99.0


def test_graceful_restart_keeps_everything(board, store_factory, tmp_path):
    store = store_factory(board, "store", tmp_path / "db")
    key = put_series(board, 10)
    wait_durable(board, "store", 10)
    assert store.stop() == 0
    store_factory(board, "store", tmp_path / "db")
    assert len(board.get(f"{key}?_time=[..]", m.Telemetry)) == 10


def test_two_stores_answer_once_per_key(board, store_factory):
    store_factory(board, "store-a")
    second = store_factory(board, "store-b")
    key = put_series(board, 12)
    wait_durable(board, "store-a", 12)
    wait_durable(board, "store-b", 12)
    assert len(board.get(key, m.Telemetry)) == 1
    history = board.get(f"{key}?_time=[..]", m.Telemetry)
    assert [e.message.position_enu_m[0] for e in history] == [float(i) for i in range(12)]
    second.kill9()                                       # the other one still answers
    assert board.latest(key, m.Telemetry).message.position_enu_m[0] == 11.0


def test_bad_payloads_never_kill_the_store_nor_cost_what_it_had(board, store_factory, board_factory):
    store = store_factory(board)
    key = put_series(board, 5)
    wait_durable(board, "store", 5)
    watcher = board_factory("watcher")
    from bbcs.delivery import Fifo
    with watcher.subscribe(keys.errors(MISSION, "store"), m.ErrorReport, Fifo(16)) as reports:
        board.session.put(key, b"\xc1 not msgpack")
        board.session.put("comets/demo/uav/karma/nonsense", board.encode_checked(key, testing.telemetry()))
        board.session.put(key, b"\xff" * (17 * 1024 * 1024),     # over the 16 MiB default limit; blocking, so
                          congestion_control=zenoh.CongestionControl.BLOCK)   # a busy link does not drop it
        got = {reports.recv(timeout=20).message.kind for _ in range(3)}
    assert got == {"malformed", "invalid_key", "too_large"}
    assert store.process.poll() is None
    stats = wait_durable(board, "store", 5)
    assert stats.rejected >= 3
    assert board.latest(key, m.Telemetry).message.position_enu_m[0] == 4.0


def test_bad_time_range_gets_an_error_reply(board, store_factory):
    store_factory(board)
    put_series(board, 1)
    wait_durable(board, "store", 1)
    assert board.get(keys.telemetry(MISSION, "karma") + "?_time=[yesterday..]") == []
