import threading

import msgpack
import pytest

from bbcs import codec, keys, messages as m, qos, testing
from bbcs.delivery import Callback, Fifo, Ring
from bbcs.errors import InvalidKeyError, PayloadTooLarge, SchemaMismatch

EXAMPLES = testing.one_of_each()


def raw_put(board, key, payload):
    """Put bytes with telemetry's quality, so they stay in order with typed telemetry puts."""
    board.session.put(key, payload, priority=qos.TELEMETRY.priority, congestion_control=qos.TELEMETRY.congestion,
                      express=True)


def test_every_message_type_crosses_a_real_session(board_factory):
    writer, reader = board_factory("writer"), board_factory("reader")
    with reader.subscribe("comets/demo/**", delivery=Fifo(100)) as sub:
        assert writer.wait_for_subscribers(EXAMPLES[-1][0])
        for key, message in EXAMPLES:
            writer.put(key, message)
        got = {}
        for _ in EXAMPLES:
            entry = sub.recv(timeout=10)
            assert entry is not None, f"only {len(got)} of {len(EXAMPLES)} arrived"
            got[entry.key] = entry
    for key, message in EXAMPLES:
        assert got[key].message.model_dump(mode="json") == message.model_dump(mode="json")
        assert got[key].time_ns > 0
    assert sub.rejected == 0


def test_writer_refuses_wrong_schema_bad_key_and_oversize(board_factory):
    board = board_factory(max_payload_bytes=2000)
    with pytest.raises(SchemaMismatch, match="takes Telemetry messages, not Frame"):
        board.put(keys.telemetry("demo", "karma"), testing.frame())
    with pytest.raises(InvalidKeyError):
        board.put("comets/demo/uav/KARMA/telemetry", testing.telemetry())
    with pytest.raises(InvalidKeyError, match="no messages"):
        board.put(keys.alive("demo", "agent", "x"), testing.telemetry())
    with pytest.raises(PayloadTooLarge, match="over the 2000-byte limit"):
        board.put(keys.frame("demo", "karma", "visual"), testing.frame(data=testing.JPEG_HEADER + b"\0" * 5000))


def test_fifo_subscriber_loses_nothing_even_when_slow(board_factory):
    writer, reader = board_factory("writer"), board_factory("reader")
    key = keys.telemetry("demo", "karma")
    n = 500
    with reader.subscribe(key, m.Telemetry, Fifo(8)) as sub:
        assert writer.wait_for_subscribers(key)
        publisher = writer.publisher(key, m.Telemetry)
        sender = threading.Thread(target=lambda: [publisher.put(testing.telemetry(east_m=i)) for i in range(n)])
        sender.start()
        easts = [sub.recv(timeout=20).message.position_enu_m[0] for _ in range(n)]
        sender.join()
    assert easts == [float(i) for i in range(n)]
    assert sub.dropped == 0


def test_ring_subscriber_keeps_the_newest_and_counts_drops(board_factory):
    writer, reader = board_factory("writer"), board_factory("reader")
    key = keys.frame("demo", "karma", "visual")
    n = 200
    with reader.subscribe(key, m.Frame, Ring(4)) as frames:
        assert writer.wait_for_subscribers(key)
        for seq in range(n):    # blocking puts, so every frame reaches the reader's ring
            raw_put(writer, key, codec.encode(testing.frame(seq=seq)))
        assert frames.wait_arrived(n, timeout=20)
        seqs = []
        while (entry := frames.recv(timeout=0)) is not None:
            seqs.append(entry.message.seq)
    assert seqs == list(range(n - 4, n))          # only the newest four are kept
    assert frames.dropped == n - 4                # every other one is counted as dropped


def test_bad_payloads_are_counted_reported_and_skipped(board_factory):
    writer, reader = board_factory("writer"), board_factory("reader")
    watcher = board_factory("watcher")
    key = keys.telemetry("demo", "karma")
    with reader.subscribe(key, m.Telemetry, Fifo(16)) as sub, \
            watcher.subscribe(keys.errors("demo", "reader"), m.ErrorReport, Fifo(16)) as reports:
        assert writer.wait_for_subscribers(key) and reader.wait_for_subscribers(keys.errors("demo", "reader"))
        raw_put(writer, key, b"\x93\x01\x02")                                          # a msgpack list
        raw_put(writer, key, codec.encode(testing.frame()))                            # another schema
        body = msgpack.unpackb(codec.encode(testing.telemetry()), raw=False)
        body["position_enu_m"][0] = float("nan")
        raw_put(writer, key, msgpack.packb(body))                                    # NaN position
        raw_put(writer, key, msgpack.packb(body | {"_v": 7}))                          # unknown version
        writer.put(key, testing.telemetry(east_m=42.0))                        # then a good one
        entry = sub.recv(timeout=10)
        assert entry.message.position_enu_m[0] == 42.0
        assert sub.rejected == 4
        assert reader.rejections.by_kind == {"malformed": 1, "wrong_schema": 1, "invalid": 1,
                                             "unsupported_version": 1}
        kinds = {reports.recv(timeout=10).message.kind for _ in range(4)}
    assert kinds == {"malformed", "wrong_schema", "invalid", "unsupported_version"}


def test_a_flood_of_bad_input_is_summarised(board_factory):
    writer, reader = board_factory("writer"), board_factory("reader", error_report_interval_s=3600)
    key = keys.telemetry("demo", "karma")
    with reader.subscribe(key, m.Telemetry, Fifo(16)) as sub:
        assert writer.wait_for_subscribers(key)
        for _ in range(50):
            raw_put(writer, key, b"garbage")
        writer.put(key, testing.telemetry())
        assert sub.recv(timeout=10) is not None
    assert reader.rejections.by_kind["malformed"] == 50


def test_a_raising_callback_does_not_end_the_subscription(board_factory):
    writer, reader = board_factory("writer"), board_factory("reader")
    key = keys.status("demo")
    seen, second = [], threading.Event()

    def callback(entry):
        seen.append(entry.message.message)
        if len(seen) == 1:
            raise RuntimeError("consumer bug")
        second.set()
    reader.subscribe(key, m.MissionStatus, Callback(callback))
    assert writer.wait_for_subscribers(key)
    for text in ("one", "two"):
        writer.put(key, m.MissionStatus(stamp_ns=1, mission="demo", state="running", message=text))
    assert second.wait(10)
    assert seen == ["one", "two"]


def test_presence_shows_who_is_alive_and_who_left(board_factory):
    observer, agent = board_factory("observer"), board_factory("agent")
    departures = threading.Event()
    observer.watch_presence(lambda role, name, alive: (not alive and name == "karma") and departures.set())
    agent.declare_presence("agent", "karma")
    assert observer.wait_for_presence("agent", "karma", timeout=10)
    assert ("agent", "karma") in observer.presence(timeout=10)
    agent.close()
    assert departures.wait(10)
    assert ("agent", "karma") not in observer.presence(timeout=10)
