"""The store: the blackboard's memory.

It subscribes to ``comets/**``, validates every sample like any reader,
keeps the latest value of every key in memory and a bounded history per key
on disk (:mod:`bbcs.database`), and answers ``get`` for any selector: the
latest value per key, or with ``?_time=[a..b]`` the history in that range,
always with the writers' original timestamps. It comes back after a restart,
``kill -9`` included, from what it had committed. The durability promise is
in ``docs/durability.md``.

It takes samples only from puts, which the router has checked against their writer's rights: a
durability query that carries a record is answered, never stored from (it is reported, kind
``refused_write``). It bounds what a writer can make it keep: at most ``max_keys`` keys per mission and
``max_missions`` missions, at most ``max_error_keys`` keys under ``errors/`` (each with ``error_history``
samples) and ``max_cameras_per_uav`` camera streams per UAV (:mod:`bbcs.streams`).

Of a camera's streams (frames, stabilised frames: :data:`bbcs.qos.IMAGE_STREAM`) it writes to disk at most one
sample a key every ``frame_interval_s`` of the samples' timestamps (a frame a second by default: the history a
user browses, not every frame at 10 Hz); the others update the key's latest value in memory only and are
counted (``thinned``). ``frame_interval_s=0`` writes every frame.

Its disk may fail (full, read-only): the writer then keeps the batch in hand and tries it again every few
seconds until it goes in, reports the failure under ``errors/<name>`` (kind ``disk_full`` or
``write_failed``) and in its stats, and acknowledges nothing as durable that is not on disk. Samples
accepted meanwhile wait in a queue bounded by count and bytes (:mod:`bbcs.write_queue`); once it is full
they are kept in memory only (the latest value of their key), counted as ``unwritten`` and reported
(kind ``not_stored``): the store never stalls the blackboard's writers behind its disk.

Samples are checked and accepted on a thread of the store's own (``intake``), in arrival order: Zenoh's
receiving thread only hands each over (into a queue of at most :data:`INTAKE_CAPACITY` samples and
:data:`INTAKE_BYTES`; when it is full, that thread waits for room), so that a query that arrives behind a
flood of puts is answered at once rather than after the flood has been checked. A query still sees what
was put before it: it waits (at most :data:`SETTLE_WAIT_S`) for the samples of its keys received before it,
and only for those.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections import OrderedDict
from dataclasses import dataclass
from pathlib import Path

import zenoh

from bbcs import codec, keys, qos
from bbcs.board import Blackboard, now_ns
from bbcs.database import Database, StoredSample
from bbcs.errors import InvalidKeyError, StoreError, StoreFull
from bbcs.messages import DurableReceipt, StoreStats
from bbcs.timerange import TimeRangeError, parse_time_range, time_parameter
from bbcs.write_queue import WriteQueue

log = logging.getLogger(__name__)

QUEUE_CAPACITY = 10_000
"""Accepted samples that may wait for the disk."""
QUEUE_BYTES = 256 * 1024 * 1024
"""Bytes of accepted samples that may wait for the disk (its memory bound while the disk fails)."""
ACCEPT_WAIT_S = 1.0
"""How long a sample waits for room in a full queue while the disk works (back-pressure for a moment);
while the disk fails, none."""
RETRY_S = (0.5, 5.0)
"""A failed write is tried again after the first delay, doubling up to the second."""
BATCH = 1000
"""Samples written in one transaction at most."""
COMMIT_INTERVAL_S = 0.25
"""The least time between two transactions: what arrives meanwhile goes into the next one (a transaction as
soon as a sample came wrote every page it touched again, many times a second: the default mission's store
wrote 6.3 MB/s to disk for about 0.7 MB/s of samples; 3.8 MB/s grouped)."""


FRAME_INTERVAL_S = 1.0
"""Of a camera's stream, one sample a key a second goes to disk by default."""
INTAKE_CAPACITY = 20_000
INTAKE_BYTES = 64 * 1024 * 1024
"""Samples received and not yet checked: at most this many, and this many bytes."""
SETTLE_WAIT_S = 5.0
"""How long a query waits for the samples of its keys that arrived before it to be taken."""
RECENT_COMMITTED = 100_000
"""Identities of the latest committed samples kept in memory, to answer durability queries and recognise
re-sent samples without the disk; older ones are looked up on disk."""
MAX_WAIT_S = 30.0
MAX_AWAITING = 10_000
"""Durability queries that may wait at once for their sample; more are refused at once."""

Identity = tuple[str, int, bytes]       # key, Zenoh time (ns), Zenoh timestamp id


@dataclass(frozen=True)
class _Arrival:
    """A sample as Zenoh delivered it, waiting for the intake thread (``payload`` None: a deletion)."""

    identity: Identity
    payload: bytes | None
    encoding: str
    number: int
    """Its place in the order of arrival."""

    def __len__(self) -> int:
        return len(self.payload or b"") + len(self.identity[0]) + 100


@dataclass
class _Awaiting:
    """A durability query waiting for its sample to be committed."""

    identity: Identity
    query: zenoh.Query
    deadline: float                     # time.monotonic()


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
        max_error_keys: int = 256,
        error_history: int = 100,
        max_keys: int = 20_000,
        max_missions: int = 64,
        queue_bytes: int = QUEUE_BYTES,
        frame_interval_s: float = FRAME_INTERVAL_S,
    ) -> None:
        if not (frame_interval_s >= 0 and math.isfinite(frame_interval_s)):
            raise ValueError(f"frame_interval_s must be a finite number of seconds >= 0, not {frame_interval_s}")
        self.board = board
        self.name = keys.validate_segment(name, what="store name")
        self.db = Database(Path(data_dir) / "store.sqlite3", history=history,
                           bulky_history=bulky_history, fsync=fsync)
        self.max_error_keys, self.error_history = max_error_keys, error_history
        self.max_keys, self.max_missions = max_keys, max_missions
        self.frame_interval_ns = int(frame_interval_s * 1e9)
        self._written_ns: dict[str, int] = {}
        """A stream key's last sample sent to the disk (its Zenoh time, ns): what ``frame_interval_s`` thins by."""
        self.thinned = 0
        """Stream samples kept as their key's latest value only (``frame_interval_s``)."""
        self._error_keys: set[str] = set()
        self._keys_of: dict[str, set[str]] = {}
        """Every key kept, by mission (what ``max_keys`` and ``max_missions`` bound)."""
        self.accepted = 0
        self.durable = 0
        self.unwritten = 0
        """Samples accepted into memory that never reached the disk (no room in the queue, or the store
        stopped while its disk failed)."""
        self.disk_error = ""
        """Why the last write failed, while the disk fails ("" when it works)."""
        self._latest: dict[str, StoredSample] = {}
        self._latest_lock = threading.Lock()
        self._pending: WriteQueue[StoredSample] = WriteQueue(QUEUE_CAPACITY, queue_bytes)
        self._durable_cond = threading.Condition()
        self._writer: threading.Thread | None = None
        self._arrivals: WriteQueue[_Arrival] = WriteQueue(INTAKE_CAPACITY, INTAKE_BYTES)
        self._intake: threading.Thread | None = None
        self._received = self._taken = 0       # arrivals numbered in order; the last one the intake has taken
        self._unsettled: dict[str, int] = {}
        """Keys with a sample received and not yet taken: the number of the newest such arrival."""
        self._taken_cond = threading.Condition()
        self._stopping = threading.Event()
        self._committed: OrderedDict[Identity, None] = OrderedDict()
        self._queued: set[Identity] = set()
        self._awaiting: list[_Awaiting] = []
        self._identity_lock = threading.Lock()
        self.resent = 0
        self._declared: list = []
        self._ke_cache: dict[str, zenoh.KeyExpr] = {}

    # -- lifecycle ------------------------------------------------------------

    def start(self) -> Store:
        self.db.open()
        self._latest = self.db.latest()
        for key in self.db.known_keys():          # what it kept before counts against the bounds
            self._within_bounds(key)
        self.durable = self.accepted = 0
        self._writer = threading.Thread(target=self._write_loop, name=f"store-{self.name}-writer", daemon=True)
        self._writer.start()
        self._intake = threading.Thread(target=self._intake_loop, name=f"store-{self.name}-intake", daemon=True)
        self._intake.start()
        session = self.board.session
        self._declared = [
            session.declare_subscriber(f"{keys.ROOT}/**", self._on_sample),
            # Not "complete": Zenoh would then route each query to one complete queryable only,
            # hiding the other stores and every other queryable under comets/**.
            session.declare_queryable(f"{keys.ROOT}/**", self._on_query, complete=False),
            session.declare_queryable(keys.store_stats(self.board.mission, self.name), self._on_stats_query),
            session.declare_queryable(keys.durable(self.board.mission, self.name), self._on_durable_query),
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
        if self._intake is not None:             # what was received is still checked and accepted
            self._arrivals.close()
            self._intake.join()
            self._intake = None
        if self._writer is not None:
            self._stopping.set()
            self._pending.close()
            self._writer.join()
            self._writer = None
        self._answer_awaiting(everyone=True)
        self.db.close()

    def __enter__(self) -> Store:
        return self.start()

    def __exit__(self, *exc_info: object) -> None:
        self.stop()

    # -- accepting ------------------------------------------------------------

    def _on_sample(self, sample: zenoh.Sample) -> None:
        """On Zenoh's receiving thread: hand the sample to the intake, waiting while its queue is full."""
        ts = sample.timestamp or self.board.session.new_timestamp()
        deleted = sample.kind == zenoh.SampleKind.DELETE
        with self._taken_cond:
            self._received += 1
            number = self._received
            key = str(sample.key_expr)
            self._unsettled[key] = number
        arrival = _Arrival((key, ts.get_time_as_ntp64().as_nanos(), bytes(ts.get_id())),
                           None if deleted else sample.payload.to_bytes(), str(sample.encoding), number)
        while not self._arrivals.offer(arrival, 1.0):
            if self._arrivals.closed:
                self._settled(arrival)
                return

    def _settled(self, arrival: _Arrival) -> None:
        with self._taken_cond:
            if self._unsettled.get(arrival.identity[0]) == arrival.number:
                del self._unsettled[arrival.identity[0]]
            self._taken = max(self._taken, arrival.number)
            self._taken_cond.notify_all()

    def _settle(self, selector: zenoh.KeyExpr) -> None:
        """Wait (at most :data:`SETTLE_WAIT_S`) until the samples of the keys ``selector`` names that arrived
        before now have been taken: a query sees what was put before it, without waiting for other keys'."""
        text = str(selector)
        with self._taken_cond:
            if keys.is_concrete(text):
                numbers = [self._unsettled[text]] if text in self._unsettled else []
            else:                                  # not through the key cache: these keys may yet be refused
                numbers = [n for k, n in self._unsettled.items() if selector.intersects(zenoh.KeyExpr(k))]
            if numbers:
                target = max(numbers)
                self._taken_cond.wait_for(lambda: self._taken >= target, SETTLE_WAIT_S)

    def _intake_loop(self) -> None:
        while (arrivals := self._arrivals.take(BATCH, 0.25)) is not None:
            for arrival in arrivals:
                try:
                    self._accept(arrival.identity, arrival.payload, arrival.encoding)
                except Exception:                  # one sample must never end the intake
                    log.exception("store %s could not take a sample of %s", self.name, arrival.identity[0])
                finally:
                    self._settled(arrival)

    def _accept(self, identity: Identity, payload: bytes | None, encoding: str) -> bool:
        """Take one sample (``payload`` None: a deletion) for memory and disk unless it is already here or
        refused (counted and reported); whether the store now has it."""
        key, time_ns, ts_id = identity
        with self._identity_lock:
            if identity in self._queued or identity in self._committed:
                self.resent += 1                  # a writer re-sent it, not sure we had it: we do
                return True
            self._queued.add(identity)
        thinned = False
        if payload is None:
            stored = StoredSample(key, time_ns, ts_id, "", b"", deleted=True)
        else:
            message = self.board.decode_payload(key, payload)
            if message is None or not self._within_bounds(key):
                with self._identity_lock:
                    self._queued.discard(identity)
                return False
            error_key = self.board.parse_key(key).kind is keys.KeyKind.ERRORS
            delivery = qos.for_schema(message.schema_name)
            stored = StoredSample(key, time_ns, ts_id, encoding or codec.encoding_of(type(message)),
                                  payload, bulky=delivery.bulky, history=self.error_history if error_key else None)
            thinned = delivery.stream and self._thinned(key, time_ns)
        with self._latest_lock:
            current = self._latest.get(key)
            if current is None or time_ns >= current.time_ns:
                if stored.deleted:
                    self._latest.pop(key, None)
                else:
                    self._latest[key] = stored
            self.accepted += 1
            self.thinned += thinned
        if thinned:                                  # its key's latest value only: never queued for the disk
            with self._identity_lock:
                self._queued.discard(identity)
            return True
        if not self._pending.offer(stored, 0.0 if self.disk_error else ACCEPT_WAIT_S):
            self._not_written([stored], "no room in its queue for the disk "
                              + (f"(the disk fails: {self.disk_error})" if self.disk_error else
                                 f"({len(self._pending)} samples, {self._pending.bytes / 2**20:.0f} MiB wait)"))
        return True

    def _thinned(self, key: str, time_ns: int) -> bool:
        """Whether a stream's sample stays in memory only: its key's last one sent to disk is less than
        ``frame_interval_s`` older (else this one is the key's last sent now)."""
        with self._latest_lock:
            last = self._written_ns.get(key)
            if last is not None and 0 <= time_ns - last < self.frame_interval_ns:
                return True
            self._written_ns[key] = time_ns
            return False

    def _not_written(self, samples: list[StoredSample], why: str) -> None:
        """Samples accepted into memory that will not reach the disk: counted and reported."""
        with self._identity_lock:
            for s in samples:
                self._queued.discard((s.key, s.time_ns, s.ts_id))
        with self._durable_cond:
            self.unwritten += len(samples)
            self._durable_cond.notify_all()
        self.board.report_problem(samples[0].key, "not_stored", f"store {self.name} kept {len(samples)} sample(s) "
                                  f"in memory only (not on disk; {self.unwritten} so far): {why}")

    def _within_bounds(self, key: str) -> bool:
        """Whether a sample under ``key`` (a valid key) may be kept: a new key of a mission holding
        ``max_keys`` (or of a new mission while ``max_missions`` are kept), a new ``errors/`` key while
        ``max_error_keys`` exist, or a camera stream over its UAV's budget, may not (reported)."""
        try:
            parsed = self.board.parse_key(key)
        except InvalidKeyError:
            return False
        if parsed.uav is not None and parsed.camera is not None and not self.board.admit_stream(parsed.uav, parsed.camera):
            return False
        own_report = parsed.kind is keys.KeyKind.ERRORS and parsed.parts["component"] == self.board.component
        if parsed.kind is keys.KeyKind.ERRORS and key not in self._error_keys and not own_report:
            if len(self._error_keys) >= self.max_error_keys:
                self.board.report_problem(key, "too_many_keys", f"store {self.name} keeps error reports of at "
                                          f"most {self.max_error_keys} components (max_error_keys)")
                return False
            self._error_keys.add(key)
        return own_report or self._key_admitted(parsed.mission, key)

    def _key_admitted(self, mission: str, key: str) -> bool:
        """Whether ``key`` is kept already, or may be: its mission holds fewer than ``max_keys`` keys (and is
        one of ``max_missions``); a refusal is reported."""
        with self._identity_lock:
            kept = self._keys_of.get(mission)
            if kept is not None and key in kept:
                return True
            if kept is None and len(self._keys_of) < self.max_missions:
                kept = self._keys_of[mission] = set()
            if kept is not None and len(kept) < self.max_keys:
                kept.add(key)
                return True
        why = (f"mission {mission} has {self.max_keys} keys (max_keys)" if kept is not None
               else f"it keeps {self.max_missions} missions (max_missions)")
        self.board.report_problem(key, "too_many_keys", f"store {self.name} refuses a new key: {why}")
        return False

    def _write_loop(self) -> None:
        committed_at = 0.0
        while (batch := self._pending.take(BATCH, 0.25)) is not None:
            if batch:
                early = COMMIT_INTERVAL_S - (time.monotonic() - committed_at)
                if early > 0 and len(batch) < BATCH and not self._stopping.wait(early):
                    batch += self._pending.take(BATCH - len(batch), 0.0) or []   # grouped into one transaction
                self._write(batch)
                committed_at = time.monotonic()
            self._answer_awaiting()               # the committed ones, and the waits that ran out

    def _write(self, batch: list[StoredSample]) -> None:
        """Write ``batch`` to disk, trying again while the disk fails (reported) until it goes in or the
        store stops."""
        delay = RETRY_S[0]
        while True:
            try:
                written = self.db.append(batch)
                break
            except StoreError as exc:
                self._disk_failed(exc, len(batch))
            if self._stopping.wait(delay):
                self._not_written(batch, f"the store stopped while its disk failed: {self.disk_error}")
                return
            self._answer_awaiting()
            delay = min(2 * delay, RETRY_S[1])
        if self.disk_error:
            log.warning("store %s writes to %s again", self.name, self.db.path)
            self.disk_error = ""
        with self._identity_lock:
            for s in batch:
                identity = (s.key, s.time_ns, s.ts_id)
                self._queued.discard(identity)
                self._committed[identity] = None
            while len(self._committed) > RECENT_COMMITTED:
                self._committed.popitem(last=False)
        with self._durable_cond:
            self.durable += written
            self._durable_cond.notify_all()

    def _disk_failed(self, error: StoreError, samples: int) -> None:
        """A write failed: said in the stats, the log and under ``errors/<name>`` (rate-limited)."""
        self.disk_error = str(error)
        kind = "disk_full" if isinstance(error, StoreFull) else "write_failed"
        self.board.report_problem(str(self.db.path), kind, f"store {self.name} cannot write {samples} samples: {error}; "
                                  f"nothing more is durable until it can (it tries again)")

    def flush(self, timeout: float = 10.0) -> bool:
        """Wait until every sample accepted so far is committed to disk (or known never to be)."""
        target = self.accepted
        with self._durable_cond:
            return self._durable_cond.wait_for(lambda: self.durable + self.unwritten + self.thinned >= target, timeout)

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
            self._settle(query.key_expr)
            time_param = time_parameter(str(query.parameters))
            if time_param:
                window = parse_time_range(time_param)
                if not self.disk_error:           # what is on its way to the disk is in the answer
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

    # -- durability ---------------------------------------------------------

    def _on_durable_query(self, query: zenoh.Query) -> None:
        """``store/<name>/durable?key=K;t=NS;id=HEX;wait=S``: answer once the sample put under K with that
        timestamp is committed, or when the wait runs out. A record carried by the query is not taken
        (the store would write it on behalf of an asker who may not write K): reported, and ignored."""
        if keys.is_listing(str(query.key_expr), dict(query.parameters), keys.durable(self.board.mission, self.name)):
            query.drop()                                      # a wildcard listing: not a durability query
            return
        try:
            params = query.parameters
            identity = (keys.validate_selector(params.get("key") or ""), int(params.get("t") or ""),
                        bytes.fromhex(params.get("id") or ""))
            wait_s = float(params.get("wait") or 2.0)
            if not 0 <= identity[1] < 2**63 or not math.isfinite(wait_s):
                raise ValueError("t must be a 64-bit time in ns and wait a finite number of seconds")
            wait_s = min(max(wait_s, 0.0), MAX_WAIT_S)
        except (ValueError, TypeError) as exc:
            query.reply_err(f"a durability query needs key=K;t=TIME_NS;id=HEX[;wait=S]: {str(exc)[:200]}")
            query.drop()
            return
        with self._identity_lock:
            committed = identity in self._committed
            queued = identity in self._queued
            crowded = len(self._awaiting) >= MAX_AWAITING
        if not committed and not queued and self.db.has(*identity):   # committed before a restart, or long ago
            committed = True
        if not committed and crowded:
            query.reply_err(f"store {self.name} has {MAX_AWAITING} durability queries waiting; ask again later")
            query.drop()
            return
        if query.payload is not None:
            self.board.report_problem(identity[0], "refused_write", "a durability query carried a record: stores "
                                      "take records only from puts, which the router checks against the writer's "
                                      "rights; the record was not stored")
        if not committed:
            with self._identity_lock:
                self._awaiting.append(_Awaiting(identity, query, time.monotonic() + wait_s))
            self._answer_awaiting()                      # committed in between
            return
        self._reply_durable(query, identity, True)

    def _answer_awaiting(self, everyone: bool = False) -> None:
        """Answer the waiting queries whose sample is committed, whose wait ran out (or all)."""
        now = time.monotonic()
        done, still = [], []
        with self._identity_lock:
            for waiting in self._awaiting:
                durable = waiting.identity in self._committed
                (done if durable or everyone or waiting.deadline <= now else still).append((waiting, durable))
            self._awaiting = [waiting for waiting, _ in still]
        for waiting, durable in done:
            self._reply_durable(waiting.query, waiting.identity, durable)

    def _reply_durable(self, query: zenoh.Query, identity: Identity, durable: bool) -> None:
        key, time_ns, _ = identity
        receipt = DurableReceipt(stamp_ns=now_ns(), name=self.name, key=key, time_ns=time_ns, durable=durable,
                                 reason="" if durable else "not received (yet) within the wait")
        try:
            query.reply(keys.durable(self.board.mission, self.name), codec.encode(receipt),
                        encoding=codec.encoding_of(DurableReceipt), timestamp=self.board.session.new_timestamp())
        except Exception:
            log.exception("store %s could not answer a durability query", self.name)
        finally:
            query.drop()

    def stats(self) -> StoreStats:
        return StoreStats(stamp_ns=now_ns(), name=self.name, keys=len(self._latest), accepted=self.accepted,
                          durable=self.durable, rejected=self.board.rejections.total,
                          samples_on_disk=self.db.count(), unwritten=self.unwritten, waiting=len(self._pending),
                          disk_error=self.disk_error[:500], thinned=self.thinned)

    def _on_stats_query(self, query: zenoh.Query) -> None:
        try:
            key = keys.store_stats(self.board.mission, self.name)
            stats = self.stats()
            query.reply(key, codec.encode(stats), encoding=codec.encoding_of(StoreStats),
                        timestamp=self.board.session.new_timestamp())
        finally:
            query.drop()
