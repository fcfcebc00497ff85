"""Acknowledged writes: records that must not be lost (alarms, fronts, plans) go on the blackboard and are
confirmed on a store's disk.

A record is put like any sample (subscribers get it at once), then the stores are asked
(``store/*/durable``) whether that sample, by its key and Zenoh timestamp, is committed to their disk.
A store answers as soon as the record is on disk, or after the wait; without enough confirmations the
record is put again, with the same timestamp (a store the first put did not reach takes it then; a
store or subscriber that had it recognises it by its key and timestamp), and the stores are asked
again. The record always travels as a put, never inside the query: the router checks every put
against the writer's rights, and a store never writes on behalf of whoever asks.

- :func:`put_durable` blocks until enough stores have the record on disk, or raises :class:`NotDurable`.
- :func:`put_confirmed` puts once and says which stores have it on disk (commands: they must go at once,
  stored if a store runs, and their addressee acknowledges them).
- :class:`Outbox` does the same in the background, in order, for a writer that must not block
  (a consumer's loop); it retries until each record is confirmed, reports under ``errors/<component>``
  (kind ``not_durable``) while one waits longer than ``warn_s``, and ``flush`` waits for them all.

The promise is in ``docs/durability.md``.
"""

from __future__ import annotations

import logging
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

import zenoh

from bbcs import keys
from bbcs.board import Blackboard
from bbcs.errors import BlackboardError
from bbcs.messages import DurableReceipt, Message

log = logging.getLogger(__name__)
RESEND_S = 2.0
"""How long a store is given to confirm before the record is re-sent."""


class NotDurable(BlackboardError):
    """No store (or too few) confirmed the record on disk in time."""


@dataclass
class Record:
    key: str
    message: Message
    timestamp: zenoh.Timestamp | None = None
    sent: int = 0                           # puts (the first, then one after each ask that fell short)
    asked: int = 0                          # the stores asked
    first_sent: float = 0.0                 # time.monotonic()
    stores: tuple[str, ...] = ()
    warned: bool = False


def confirming_stores(board: Blackboard, record: Record, wait_s: float) -> tuple[str, ...]:
    """The stores that have the record (put under its key at its timestamp) on disk, each given ``wait_s``."""
    key, timestamp = record.key, record.timestamp
    time_ns = timestamp.get_time_as_ntp64().as_nanos()
    selector = (f"{keys.durable(board.mission, '*')}?key={key};t={time_ns};id={bytes(timestamp.get_id()).hex()};"
                f"wait={wait_s:g}")
    found = set()
    replies = board.session.get(selector, timeout=wait_s + 2.0)
    for reply in replies:
        if reply.ok is None:
            log.warning("a store refused a durability query: %s", reply.err.payload.to_string())
            continue
        receipt = board.decode_payload(str(reply.ok.key_expr), reply.ok.payload.to_bytes(), DurableReceipt)
        if receipt is not None and receipt.durable and receipt.key == key and receipt.time_ns == time_ns:
            found.add(receipt.name)
    return tuple(sorted(found))


def _send_and_confirm(board: Blackboard, record: Record, stores: int, wait_s: float,
                      pause: Callable[[float], object] = time.sleep) -> bool:
    """Put the record (again, with its first timestamp, after an attempt that fell short), ask the stores;
    True once ``stores`` confirm. An attempt that falls short takes ``wait_s`` in all (with no store to
    wait, the answer comes at once)."""
    started = time.monotonic()
    if record.timestamp is None:
        record.timestamp = board.put(record.key, record.message)
        record.first_sent = started
        record.sent += 1
    elif record.asked > 0:
        board.put(record.key, record.message, timestamp=record.timestamp)
        record.sent += 1
    record.asked += 1
    record.stores = confirming_stores(board, record, wait_s)
    if len(record.stores) >= stores:
        return True
    pause(max(0.0, wait_s - (time.monotonic() - started)))        # pacing the re-sends
    return False


def put_confirmed(board: Blackboard, key: str, message: Message, *, wait_s: float = RESEND_S) -> tuple[str, ...]:
    """Put ``message`` under ``key`` once and return the stores that have it on disk within ``wait_s`` (none
    when no store runs): for a record that must reach its addressee now and should be kept (a command)."""
    record = Record(key, message)
    _send_and_confirm(board, record, 1, wait_s, pause=lambda _: None)
    return record.stores


def put_durable(board: Blackboard, key: str, message: Message, *, timeout: float = 10.0, stores: int = 1,
                resend_s: float = RESEND_S) -> tuple[str, ...]:
    """Put ``message`` under ``key`` and return once ``stores`` stores have it on disk: their names.

    Raises :class:`NotDurable` after ``timeout`` s (the record went out; it may be on disk or not).
    """
    record = Record(key, message)
    deadline = time.monotonic() + timeout
    while True:
        left = deadline - time.monotonic()
        if _send_and_confirm(board, record, stores, max(0.1, min(resend_s, left))):
            return record.stores
        if deadline - time.monotonic() <= 0:
            have = f"only {', '.join(record.stores)}" if record.stores else "none"
            raise NotDurable(f"{key}: {stores} store(s) should have it on disk within {timeout:g} s, {have} did "
                             f"(asked {record.asked} times): is a store running?")


class Outbox:
    """Acknowledged writes that do not block the writer: :meth:`put` sends at once, a thread confirms.

    ``confirmed`` counts the records on disk, ``pending`` those waiting (the oldest first).
    """

    def __init__(self, board: Blackboard, *, stores: int = 1, resend_s: float = RESEND_S,
                 warn_s: float = 10.0) -> None:
        self.board = board
        self.stores, self.resend_s, self.warn_s = stores, resend_s, warn_s
        self.confirmed = 0
        self._waiting: deque[Record] = deque()
        self._changed = threading.Condition()
        self._closed = False
        self._thread = threading.Thread(target=self._confirm_loop, name=f"outbox-{board.component}", daemon=True)
        self._thread.start()

    @property
    def pending(self) -> int:
        with self._changed:
            return len(self._waiting)

    def put(self, key: str, message: Message) -> None:
        """Put ``message`` under ``key`` now (bad input raises here, as for ``board.put``); confirm it later."""
        record = Record(key, message)
        record.timestamp = self.board.put(key, message)
        record.first_sent, record.sent = time.monotonic(), 1
        with self._changed:
            self._waiting.append(record)
            self._changed.notify_all()

    def _confirm_loop(self) -> None:
        while True:
            with self._changed:
                self._changed.wait_for(lambda: self._waiting or self._closed)
                if not self._waiting:
                    return
                record = self._waiting[0]
            try:
                done = _send_and_confirm(self.board, record, self.stores, self.resend_s, self._pause)
            except Exception:                       # a closed session, say: the record stays pending
                log.exception("confirming %s failed", record.key)
                done = False
                if self._closed:
                    return
            if not done and not record.warned and time.monotonic() - record.first_sent > self.warn_s:
                record.warned = True
                self.board.report_problem(record.key, "not_durable", f"no store has confirmed it on disk in "
                                          f"{time.monotonic() - record.first_sent:.0f} s (asked {record.asked} times)")
            with self._changed:
                if done and self._waiting and self._waiting[0] is record:
                    self._waiting.popleft()
                    self.confirmed += 1
                    self._changed.notify_all()

    def _pause(self, seconds: float) -> None:
        with self._changed:
            self._changed.wait_for(lambda: self._closed, seconds)

    def flush(self, timeout: float = 10.0) -> bool:
        """Wait until every record put so far is confirmed on disk; False after ``timeout``."""
        with self._changed:
            return self._changed.wait_for(lambda: not self._waiting, timeout)

    def close(self, timeout: float = 10.0) -> bool:
        """Flush (up to ``timeout``), then stop; whether nothing was left unconfirmed (those left are logged)."""
        flushed = self.flush(timeout)
        with self._changed:
            left = len(self._waiting)
            self._closed = True
            self._waiting.clear()
            self._changed.notify_all()
        if left:
            log.error("%s: %d records put but not confirmed on disk by a store", self.board.component, left)
        self._thread.join(timeout=self.resend_s + 5.0)
        return flushed
