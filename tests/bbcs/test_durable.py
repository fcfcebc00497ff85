"""Acknowledged writes against real stores: confirmed on disk, refused without a store, re-sent until
confirmed and stored once, and none lost when the store is killed under load."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from bbcs import keys, messages as m, testing
from bbcs.delivery import Fifo
from bbcs.durable import NotDurable, Outbox, put_durable


def alarm(k: int) -> m.Alarm:
    return m.Alarm(stamp_ns=time.time_ns(), alarm_id=f"a{k}", state=m.AlarmState.DETECTED,
                   position_enu_m=(float(k), 0.0, 0.0), lat_deg=40.2, lon_deg=-8.4, cov_m2=np.eye(2),
                   first_detected_ns=1)


def stored_history(board, key: str) -> list[m.Alarm]:
    return [e.message for e in board.get(f"{key}?_time=[..]", m.Alarm, timeout=10)]


def test_an_acknowledged_write_returns_once_the_store_has_it_on_disk(board_factory, store_factory):
    writer = board_factory("writer")
    store = store_factory(writer)
    key = keys.alarm("demo", "a1")
    assert put_durable(writer, key, alarm(1), timeout=20) == ("store",)
    store.kill9()                                       # on disk, not only in the store's memory
    store_factory(writer, "store", store.argv[store.argv.index("--data") + 1])
    assert [a.alarm_id for a in stored_history(writer, key)] == ["a1"]


def test_without_a_store_it_is_refused_in_time(board):
    started = time.monotonic()
    with pytest.raises(NotDurable, match=r"a1: 1 store\(s\) should have it on disk within 1 s, none did"):
        put_durable(board, keys.alarm("demo", "a1"), alarm(1), timeout=1.0, resend_s=0.5)
    assert time.monotonic() - started < 10


def test_the_outbox_resends_until_a_store_confirms_and_it_is_stored_once(board_factory, store_factory):
    writer, reader = board_factory("writer"), board_factory("reader")
    errors = reader.subscribe(keys.errors("demo", "writer"), m.ErrorReport, Fifo(16))
    outbox = Outbox(writer, resend_s=0.3, warn_s=0.5)
    key = keys.alarm("demo", "a7")
    outbox.put(key, alarm(7))
    report = errors.recv(timeout=20)                     # nobody has it on disk: said, and kept
    assert report is not None and report.message.kind == "not_durable" and outbox.pending == 1
    store = store_factory(reader)
    assert outbox.flush(30) and outbox.confirmed == 1 and outbox.pending == 0
    assert [a.alarm_id for a in stored_history(reader, key)] == ["a7"]      # re-sent, stored once
    stats = testing.wait_durable(reader, "store", 1)
    assert stats.accepted == 1
    outbox.close()
    store.stop()


def test_no_acknowledged_write_is_lost_when_the_store_is_killed_under_load(board_factory, store_factory, tmp_path):
    """Alarms written acknowledged, telemetry streamed at full speed beside them; the store is killed
    with SIGKILL halfway and restarted. Every alarm whose write returned is in the store afterwards."""
    writer, streamer, reader = board_factory("writer"), board_factory("streamer"), board_factory("reader")
    store = store_factory(reader, "store", tmp_path / "db")
    acknowledged: list[int] = []
    refused: list[int] = []
    stop = threading.Event()
    streamed = 0

    def stream() -> None:
        nonlocal streamed
        while not stop.is_set():
            streamer.put(keys.telemetry("demo", "karma"), testing.telemetry("karma", east_m=float(streamed)))
            streamed += 1

    def write(count: int) -> None:
        for k in range(count):
            try:
                put_durable(writer, keys.alarm("demo", f"a{k}"), alarm(k), timeout=3.0, resend_s=0.5)
                acknowledged.append(k)
            except NotDurable:
                refused.append(k)

    streaming = threading.Thread(target=stream, daemon=True)
    streaming.start()
    writing = threading.Thread(target=write, args=(60,))
    writing.start()
    while len(acknowledged) < 20:                       # a third of the writes through, then the crash
        assert writing.is_alive()
        time.sleep(0.01)
    store.kill9()
    killed_after = len(acknowledged)
    while writing.is_alive() and len(refused) < 2:     # writes refused while no store runs
        time.sleep(0.01)
    store = store_factory(reader, "store", tmp_path / "db")
    writing.join(120)
    stop.set()
    streaming.join(10)
    on_disk = {a.alarm_id for k in range(60) for a in stored_history(reader, keys.alarm("demo", f"a{k}"))}
    lost = [k for k in acknowledged if f"a{k}" not in on_disk]
    print(f"acknowledged {len(acknowledged)} (20 before the kill: {killed_after}), refused {len(refused)}, "
          f"telemetry streamed {streamed}; acknowledged and lost: {len(lost)}")
    assert lost == []
    assert len(acknowledged) + len(refused) == 60 and refused and len(acknowledged) > killed_after
