"""The store: the blackboard's memory.

It subscribes to ``comets/**``, validates every sample like any reader,
keeps the latest value of every key in memory and a bounded history per key
on disk (:mod:`bbcs.database`), and answers ``get`` for any selector: the
latest value per key, or with ``?_time=[a..b]`` the history in that range,
always with the writers' original timestamps. It comes back after a restart,
``kill -9`` included, from what it had committed. The durability promise is
in ``docs/durability.md``.
"""

from __future__ import annotations

import logging
import queue
import threading
from pathlib import Path

import zenoh

from bbcs import codec, keys, qos
from bbcs.board import Blackboard, now_ns
from bbcs.database import Database, StoredSample
from bbcs.errors import StoreError
from bbcs.messages import StoreStats
from bbcs.timerange import TimeRangeError, parse_time_range

log = logging.getLogger(__name__)

QUEUE_CAPACITY = 10_000
"""Accepted samples waiting for the disk; when full, the store's subscriber
waits (back-pressure) rather than dropping."""


def _timestamp(sample: StoredSample) -> zenoh.Timestamp:
    seconds, nanos = divmod(sample.time_ns, 1_000_000_000)
    return zenoh.Timestamp(zenoh.NTP64(seconds, nanos), zenoh.TimestampId(sample.ts_id))


class Store:
    """A store service on an open :class:`Blackboard` (start/stop, or ``with``)."""

    def __init__(
        self,
        board: Blackboard,
        data_dir: Path,
        *,
        name: str = "store",
        history: int = 1000,
        bulky_history: int = 50,
        fsync: bool = False,
    ) -> None:
        self.board = board
        self.name = keys.validate_segment(name, what="store name")
        self.db = Database(Path(data_dir) / "store.sqlite3", history=history,
                           bulky_history=bulky_history, fsync=fsync)
        self.accepted = 0
        self.durable = 0
        self._latest: dict[str, StoredSample] = {}
        self._latest_lock = threading.Lock()
        self._pending: queue.Queue[StoredSample | None] = queue.Queue(QUEUE_CAPACITY)
        self._durable_cond = threading.Condition()
        self._writer: threading.Thread | None = None
        self._declared: list = []
        self._ke_cache: dict[str, zenoh.KeyExpr] = {}

    # -- lifecycle ------------------------------------------------------------

    def start(self) -> Store:
        self.db.open()
        self._latest = self.db.latest()
        self.durable = self.accepted = 0
        self._writer = threading.Thread(target=self._write_loop, name=f"store-{self.name}-writer", daemon=True)
        self._writer.start()
        session = self.board.session
        self._declared = [
            session.declare_subscriber(f"{keys.ROOT}/**", self._on_sample),
            # Not "complete": Zenoh would then route each query to one complete queryable only,
            # hiding the other stores and every other queryable under comets/**.
            session.declare_queryable(f"{keys.ROOT}/**", self._on_query, complete=False),
            session.declare_queryable(keys.store_stats(self.board.mission, self.name), self._on_stats_query),
        ]
        self._declared.append(self.board.declare_presence("store", self.name))
        log.info("store %s ready: %d keys from %s", self.name, len(self._latest), self.db.path)
        return self

    def stop(self) -> None:
        for item in reversed(self._declared):
            try:
                item.undeclare()
            except Exception:
                log.debug("undeclare failed", exc_info=True)
        self._declared = []
        if self._writer is not None:
            self._pending.put(None)
            self._writer.join()
            self._writer = None
        self.db.close()

    def __enter__(self) -> Store:
        return self.start()

    def __exit__(self, *exc_info: object) -> None:
        self.stop()

    # -- accepting ------------------------------------------------------------

    def _on_sample(self, sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)
        ts = sample.timestamp or self.board.session.new_timestamp()
        time_ns, ts_id = ts.get_time_as_ntp64().as_nanos(), bytes(ts.get_id())
        if sample.kind == zenoh.SampleKind.DELETE:
            stored = StoredSample(key, time_ns, ts_id, "", b"", deleted=True)
        else:
            payload = sample.payload.to_bytes()
            message = self.board.decode_payload(key, payload)
            if message is None:
                return
            stored = StoredSample(key, time_ns, ts_id, str(sample.encoding) or codec.encoding_of(type(message)),
                                  payload, bulky=qos.for_schema(message.schema_name).bulky)
        with self._latest_lock:
            current = self._latest.get(key)
            if current is None or time_ns >= current.time_ns:
                if stored.deleted:
                    self._latest.pop(key, None)
                else:
                    self._latest[key] = stored
            self.accepted += 1
        self._pending.put(stored)

    def _write_loop(self) -> None:
        stopping = False
        while not stopping:
            batch = [self._pending.get()]
            while len(batch) < 1000:
                try:
                    batch.append(self._pending.get_nowait())
                except queue.Empty:
                    break
            stopping = None in batch
            batch = [s for s in batch if s is not None]
            try:
                written = self.db.append(batch)
            except StoreError:
                log.exception("store %s could not write %d samples; retrying them", self.name, len(batch))
                for s in batch:
                    self._pending.put(s)
                continue
            with self._durable_cond:
                self.durable += written
                self._durable_cond.notify_all()

    def flush(self, timeout: float = 10.0) -> bool:
        """Wait until every sample accepted so far is committed to disk."""
        target = self.accepted
        with self._durable_cond:
            return self._durable_cond.wait_for(lambda: self.durable >= target, timeout)

    # -- answering ------------------------------------------------------------

    def _key_expr(self, key: str) -> zenoh.KeyExpr:
        ke = self._ke_cache.get(key)
        if ke is None:
            ke = self._ke_cache[key] = zenoh.KeyExpr(key)
        return ke

    def _matching(self, selector: zenoh.KeyExpr, candidates) -> list[str]:
        text = str(selector)
        if keys.is_concrete(text):
            return [text] if text in candidates else []
        return [k for k in candidates if selector.intersects(self._key_expr(k))]

    def _on_query(self, query: zenoh.Query) -> None:
        try:
            time_param = query.parameters.get("_time")
            if time_param:
                window = parse_time_range(time_param)
                self.flush()
                names = self._matching(query.key_expr, list(self.db.known_keys()))
                samples = self.db.history_of(names, *window.bounds_ns())
            else:
                with self._latest_lock:
                    names = self._matching(query.key_expr, self._latest)
                    samples = [self._latest[k] for k in names]
            for s in samples:
                query.reply(s.key, s.payload, encoding=s.encoding, timestamp=_timestamp(s))
        except TimeRangeError as exc:
            query.reply_err(str(exc))
        except Exception:
            log.exception("store %s failed to answer %s", self.name, query.selector)
            query.reply_err("the store failed to answer; see its log")
        finally:
            query.drop()

    def stats(self) -> StoreStats:
        return StoreStats(stamp_ns=now_ns(), name=self.name, keys=len(self._latest), accepted=self.accepted,
                          durable=self.durable, rejected=self.board.rejections.total,
                          samples_on_disk=self.db.count())

    def _on_stats_query(self, query: zenoh.Query) -> None:
        try:
            key = keys.store_stats(self.board.mission, self.name)
            stats = self.stats()
            query.reply(key, codec.encode(stats), encoding=codec.encoding_of(StoreStats),
                        timestamp=self.board.session.new_timestamp())
        finally:
            query.drop()
