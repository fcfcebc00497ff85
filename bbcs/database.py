"""The store's on-disk memory: an SQLite database in WAL mode.

One table of samples (key, Zenoh timestamp, encoding, payload), indexed by
key and time; a sample is identified by its key and timestamp, so one re-sent
is stored once. Writes arrive in batches, one transaction each. With
``synchronous=NORMAL`` a committed batch survives the death of the process
(``kill -9``); with ``fsync=True`` (``synchronous=FULL``) it also survives
a power loss. History is bounded per key, with a separate bound for bulky
payloads (images).
"""

from __future__ import annotations

import logging
import sqlite3
import threading
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

from bbcs.errors import StoreError, StoreFull

log = logging.getLogger(__name__)

SCHEMA_VERSION = 1


@dataclass(frozen=True)
class StoredSample:
    key: str
    time_ns: int
    ts_id: bytes
    encoding: str
    payload: bytes
    bulky: bool = False
    deleted: bool = False
    history: int | None = None
    """This key's own bound on its history (not stored; e.g. error reports'), else the database's."""

    def __len__(self) -> int:
        """Roughly the bytes it holds in memory (what the store's write queue is bounded by)."""
        return len(self.payload) + len(self.key) + 100


_COLUMNS = "key, time_ns, ts_id, encoding, payload, bulky, deleted"


def _row(row: tuple) -> StoredSample:
    key, time_ns, ts_id, encoding, payload, bulky, deleted = row
    return StoredSample(key, time_ns, bytes(ts_id), encoding, bytes(payload), bool(bulky), bool(deleted))


class Database:
    """Samples on disk, safe to use from several threads."""

    def __init__(self, path: Path, *, history: int = 1000, bulky_history: int = 50, fsync: bool = False) -> None:
        if history < 1 or bulky_history < 1:
            raise ValueError("history bounds must be at least 1")
        self.path = Path(path)
        self.history = history
        self.bulky_history = bulky_history
        self.fsync = fsync
        self._conn: sqlite3.Connection | None = None
        self._counts: dict[str, int] = {}
        self._lock = threading.Lock()

    def open(self) -> Database:
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            conn = sqlite3.connect(self.path, check_same_thread=False, isolation_level=None)
            conn.execute("PRAGMA journal_mode=WAL")
            conn.execute(f"PRAGMA synchronous={'FULL' if self.fsync else 'NORMAL'}")
            conn.execute(
                "CREATE TABLE IF NOT EXISTS samples (seq INTEGER PRIMARY KEY AUTOINCREMENT,"
                " key TEXT NOT NULL, time_ns INTEGER NOT NULL, ts_id BLOB NOT NULL,"
                " encoding TEXT NOT NULL, payload BLOB NOT NULL,"
                " bulky INTEGER NOT NULL DEFAULT 0, deleted INTEGER NOT NULL DEFAULT 0)")
            conn.execute("CREATE INDEX IF NOT EXISTS samples_key_time ON samples (key, time_ns)")
            try:                 # a sample re-sent (same key and timestamp) is stored once
                conn.execute("CREATE UNIQUE INDEX IF NOT EXISTS samples_identity ON samples (key, time_ns, ts_id)")
            except sqlite3.IntegrityError:
                log.warning("%s holds duplicate samples from before re-sent samples were recognised: "
                            "a re-sent one may be stored twice", self.path)
            conn.execute("CREATE TABLE IF NOT EXISTS meta (name TEXT PRIMARY KEY, value TEXT NOT NULL)")
            conn.execute("INSERT OR IGNORE INTO meta VALUES ('schema_version', ?)", (str(SCHEMA_VERSION),))
            version = int(conn.execute("SELECT value FROM meta WHERE name='schema_version'").fetchone()[0])
            if version != SCHEMA_VERSION:
                raise StoreError(f"{self.path}: database schema {version}, this store reads {SCHEMA_VERSION}")
            self._counts = dict(conn.execute("SELECT key, count(*) FROM samples GROUP BY key"))
        except sqlite3.Error as exc:
            raise StoreError(f"cannot open the store database {self.path}: {exc}") from exc
        self._conn = conn
        return self

    def close(self) -> None:
        with self._lock:
            if self._conn is not None:
                self._conn.close()
                self._conn = None

    def __enter__(self) -> Database:
        return self.open()

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    @property
    def conn(self) -> sqlite3.Connection:
        if self._conn is None:
            raise StoreError("the store database is closed")
        return self._conn

    def append(self, samples: Iterable[StoredSample]) -> int:
        """Write samples in one transaction, then trim histories; return how many. A failed write leaves the
        database as it was and raises StoreError (StoreFull when the disk has no room): never SQLite's own."""
        samples = list(samples)
        rows = [(s.key, s.time_ns, s.ts_id, s.encoding, s.payload, int(s.bulky), int(s.deleted)) for s in samples]
        if not rows:
            return 0
        with self._lock:
            conn = self.conn
            counts = dict(self._counts)
            try:
                conn.execute("BEGIN")
                conn.executemany(f"INSERT OR IGNORE INTO samples ({_COLUMNS}) VALUES (?, ?, ?, ?, ?, ?, ?)", rows)
                touched: dict[str, int] = {}
                for sample in samples:
                    counts[sample.key] = counts.get(sample.key, 0) + 1
                    touched[sample.key] = sample.history or (self.bulky_history if sample.bulky else self.history)
                for key, bound in touched.items():
                    self._trim(conn, counts, key, bound)
                conn.execute("COMMIT")
            except sqlite3.Error as exc:
                self._roll_back(conn)
                error = StoreFull if getattr(exc, "sqlite_errorcode", None) == sqlite3.SQLITE_FULL else StoreError
                raise error(f"cannot write to {self.path}: {exc}") from exc
            self._counts = counts
        return len(rows)

    def _roll_back(self, conn: sqlite3.Connection) -> None:
        """Undo a failed transaction. SQLite may have rolled it back itself (a full disk does): a second
        ROLLBACK would raise "no transaction is active", so only an open one is rolled back."""
        if not conn.in_transaction:
            return
        try:
            conn.execute("ROLLBACK")
        except sqlite3.Error:
            log.exception("rolling back a failed write to %s failed", self.path)

    def _trim(self, conn: sqlite3.Connection, counts: dict[str, int], key: str, bound: int) -> None:
        """Delete the oldest samples of a key once it is 10 % over its bound (``counts``: samples per key,
        updated)."""
        count = counts[key]
        if count <= bound + max(1, bound // 10):
            return
        excess = count - bound
        conn.execute(
            "DELETE FROM samples WHERE seq IN"
            " (SELECT seq FROM samples WHERE key = ? ORDER BY time_ns, seq LIMIT ?)", (key, excess))
        counts[key] = bound

    def latest(self) -> dict[str, StoredSample]:
        """The newest sample of every key that is not deleted."""
        with self._lock:
            rows = self.conn.execute(
                f"SELECT {_COLUMNS} FROM (SELECT *, ROW_NUMBER() OVER"
                " (PARTITION BY key ORDER BY time_ns DESC, seq DESC) AS rank FROM samples) WHERE rank = 1").fetchall()
        return {s.key: s for s in map(_row, rows) if not s.deleted}

    def history_of(self, keys: Iterable[str], low_ns: int, high_ns: int) -> list[StoredSample]:
        """Samples of the given keys with low_ns <= time <= high_ns, oldest first."""
        out: list[StoredSample] = []
        with self._lock:
            for key in keys:
                rows = self.conn.execute(
                    f"SELECT {_COLUMNS} FROM samples WHERE key = ? AND time_ns BETWEEN ? AND ? AND deleted = 0"
                    " ORDER BY time_ns, seq", (key, low_ns, high_ns)).fetchall()
                out.extend(map(_row, rows))
        return out

    def has(self, key: str, time_ns: int, ts_id: bytes) -> bool:
        """Whether the sample put under ``key`` with that Zenoh timestamp is on disk."""
        with self._lock:
            return self.conn.execute("SELECT 1 FROM samples WHERE key = ? AND time_ns = ? AND ts_id = ?",
                                     (key, time_ns, ts_id)).fetchone() is not None

    def known_keys(self) -> list[str]:
        """Every key with samples on disk (deleted ones included)."""
        with self._lock:
            return list(self._counts)

    def count(self) -> int:
        return sum(self._counts.values())
