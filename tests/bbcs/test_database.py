"""The store's database on a disk that fills: SQLite's "database or disk is full" (here its own page bound,
``PRAGMA max_page_count``) becomes StoreFull, leaves the database as it was, and writing resumes when
there is room again."""

from __future__ import annotations

import pytest

from bbcs.database import Database, StoredSample
from bbcs.errors import StoreFull
from bbcs.write_queue import WriteQueue


def samples(n: int, *, start: int = 0, size: int = 20_000) -> list[StoredSample]:
    return [StoredSample(f"comets/demo/uav/karma/camera/visual/frame", start + i, b"id", "x", bytes(size), bulky=True)
            for i in range(n)]


def test_a_full_database_raises_store_full_keeps_what_it_had_and_takes_writes_again(tmp_path):
    with Database(tmp_path / "store.sqlite3", bulky_history=1000) as db:
        assert db.append(samples(10)) == 10
        pages = db.conn.execute("PRAGMA page_count").fetchone()[0]
        db.conn.execute(f"PRAGMA max_page_count = {pages + 2}")          # no room for 40 more
        for _ in range(3):                                               # again and again: never SQLite's own error
            with pytest.raises(StoreFull, match="full"):
                db.append(samples(40, start=100))
        assert db.count() == 10 and len(db.history_of(db.known_keys(), 0, 10**18)) == 10
        db.conn.execute("PRAGMA max_page_count = 1000000")               # room again
        assert db.append(samples(40, start=100)) == 40
        assert len(db.history_of(db.known_keys(), 0, 10**18)) == 50 == db.count()


def test_the_write_queue_is_bounded_by_bytes_and_by_count():
    queue: WriteQueue[bytes] = WriteQueue(capacity=3, max_bytes=100)
    assert queue.offer(bytes(60), 0) and not queue.offer(bytes(60), 0)   # 120 bytes: over
    assert queue.offer(bytes(30), 0) and queue.offer(bytes(10), 0) and not queue.offer(bytes(1), 0)   # 3 items
    assert [len(b) for b in queue.take(2, 0)] == [60, 30] and queue.bytes == 10
    assert queue.offer(bytes(90), 0) and queue.bytes == 100
    queue.close()
    assert not queue.offer(b"x", 0)
    assert [len(b) for b in queue.take(10, 0)] == [10, 90] and queue.take(10, 0) is None


def test_one_sample_larger_than_the_bound_still_goes_when_the_queue_is_empty():
    queue: WriteQueue[bytes] = WriteQueue(capacity=3, max_bytes=100)
    assert queue.offer(bytes(500), 0) and not queue.offer(bytes(1), 0)
