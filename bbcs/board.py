"""The blackboard client: typed put, get and subscribe over a Zenoh session.

>>> with Blackboard(load_settings(), component="viewer") as board:      # doctest: +SKIP
...     board.put(keys.telemetry("demo", "karma"), telemetry)
...     latest = board.get(keys.telemetry("demo", "*"), Telemetry)
...     with board.subscribe(keys.frame("demo", "*", "*"), Frame, Ring(4)) as frames:
...         entry = frames.recv(timeout=1.0)

Writers are checked before anything is sent (key in the key space, schema
expected under the key, size limit); readers decode every sample into its
model and count, log and report under ``errors/<component>`` whatever they
refuse, then keep going.
"""

from __future__ import annotations

import json
import logging
import threading
import time
from collections import OrderedDict
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Generic, TypeVar

import zenoh

from bbcs import access, codec, extensions, keys, qos
from bbcs.delivery import Buffer, Callback, Delivery, Fifo, Ring
from bbcs.endpoints import why_refused
from bbcs.errors import AccessDenied, BlackboardError, CodecError, InvalidKeyError, SchemaMismatch, SessionError
from bbcs.messages import BY_SCHEMA, ErrorReport, Message
from bbcs.rejections import Rejections
from bbcs.settings import Mode, Settings, load_settings
from bbcs.streams import StreamBudget

log = logging.getLogger(__name__)
M = TypeVar("M", bound=Message)
QUERY_PRIORITY = zenoh.Priority.REAL_TIME
"""Queries (a get, an ask) travel ahead of every stream: a flood of telemetry (which has precedence over
frames and results) must not hold an operator's question back until it ends."""


@dataclass(frozen=True)
class Entry(Generic[M]):
    """A message read from the blackboard, with its key and Zenoh timestamp."""

    key: str
    message: M
    time_ns: int
    """Zenoh timestamp of the sample (set by its writer), UTC ns; 0 if none."""
    writer: str = ""
    """The id of the Zenoh session that wrote it (its timestamp's id, as ``str(session.zid())``); "" if none.
    Who wrote it, for tracing (which instance of a service): not proof of identity."""


def now_ns() -> int:
    return time.time_ns()


def timestamp_ns(sample: zenoh.Sample) -> int:
    ts = sample.timestamp
    return ts.get_time_as_ntp64().as_nanos() if ts is not None else 0


def writer_of(sample: zenoh.Sample) -> str:
    ts = sample.timestamp
    return str(ts.get_id()) if ts is not None else ""


def expected_model(key: keys.Key, what: str) -> type[Message] | None:
    """The model expected under ``key`` (None: any, under ``truth/``; a plug-in's own under ``ext/``)."""
    if key.kind in (keys.KeyKind.ALIVE, keys.KeyKind.WORKER):
        raise InvalidKeyError(str(key), f"no messages are {what} under {key.kind.value} keys")
    return BY_SCHEMA[key.schema] if key.schema else None


class Blackboard:
    """A context manager around one Zenoh session joined to the key space.

    ``component`` names this process in error reports and presence.
    """

    def __init__(
        self,
        settings: Settings | None = None,
        *,
        component: str = "client",
        default_mode: Mode = "client",
    ) -> None:
        self.settings = settings or load_settings()
        self.mission = self.settings.mission
        self.component = keys.validate_segment(component, what="component")
        self.rejections = Rejections(self.settings.error_report_interval_s)
        self.streams = StreamBudget(self.settings.max_cameras_per_uav)
        self._default_mode = default_mode
        self._session: zenoh.Session | None = None
        self._key_cache: dict[str, keys.Key] = {}
        self._write_rights: dict[str, bool] = {}
        self._closables: list = []
        self._lock = threading.Lock()

    # -- lifecycle ----------------------------------------------------------

    def open(self) -> Blackboard:
        config = self.settings.zenoh.to_config(default_mode=self._default_mode)
        try:
            self._session = zenoh.open(config)
        except Exception as exc:  # zenoh.ZError
            raise SessionError(f"cannot join the key space: {self._why_not_joined(config, exc)}") from exc
        return self

    def _why_not_joined(self, config: zenoh.Config, exc: Exception) -> str:
        """Zenoh's reason, or for a client that could not connect, whether nobody listens or the router
        refused it (:func:`bbcs.endpoints.why_refused`)."""
        zenoh_settings = self.settings.zenoh
        mode = json.loads(config.get_json("mode") or "null")
        endpoints = json.loads(config.get_json("connect/endpoints") or "[]")
        if mode != "client" or not endpoints or "connect" not in str(exc).lower():
            return str(exc)
        return why_refused(endpoints, user=zenoh_settings.user, tls=zenoh_settings.tls is not None)

    def close(self) -> None:
        with self._lock:
            closables, self._closables = self._closables, []
        for item in reversed(closables):
            try:
                item.close() if hasattr(item, "close") else item.undeclare()
            except Exception:  # a half-closed session must still close
                log.debug("closing %r failed", item, exc_info=True)
        if self._session is not None:
            self._session.close()
            self._session = None

    def __enter__(self) -> Blackboard:
        return self.open() if self._session is None else self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    @property
    def session(self) -> zenoh.Session:
        if self._session is None:
            raise SessionError("the blackboard is not open (use it as a context manager)")
        return self._session

    def own(self, item):
        """Close or undeclare ``item`` when this blackboard closes; returns it."""
        with self._lock:
            self._closables.append(item)
        return item

    def disown(self, item) -> None:
        """Close or undeclare ``item`` (one :meth:`own` took) now."""
        with self._lock:
            if item in self._closables:
                self._closables.remove(item)
        item.close() if hasattr(item, "close") else item.undeclare()

    # -- keys -----------------------------------------------------------------

    def parse_key(self, key: str) -> keys.Key:
        """Parse a key, caching results (keys repeat on every sample)."""
        parsed = self._key_cache.get(key)
        if parsed is None:
            parsed = keys.parse(key)
            if len(self._key_cache) > 4096:
                self._key_cache.clear()
            self._key_cache[key] = parsed
        return parsed

    def _check_write(self, key: str, model: type[Message]) -> keys.Key:
        parsed = self.parse_key(key)
        expected = expected_model(parsed, "written")
        if parsed.kind is keys.KeyKind.EXT:
            extensions.check_write(parsed, model)
        elif expected is not None and expected is not model:
            raise SchemaMismatch(f"{key} takes {expected.schema_name} messages, not {model.schema_name}")
        if self.settings.zenoh.user is not None:
            self._check_rights(key)
        return parsed

    def _check_rights(self, key: str) -> None:
        """Raise AccessDenied for a key the user this process joined as may not write (``bbcs.access``)."""
        allowed = self._write_rights.get(key)
        if allowed is None:
            allowed = access.may_write(self.settings.zenoh.user, self.mission, key) is not False
            if len(self._write_rights) > 4096:
                self._write_rights.clear()
            self._write_rights[key] = allowed
        if not allowed:
            user = self.settings.zenoh.user
            rights = ", ".join(expr.split("/", 2)[2] for expr in access.writable(user, self.mission))
            raise AccessDenied(f"user {user!r} may not write {key}: the router would drop it (it may write "
                               f"{rights})")

    # -- writing ------------------------------------------------------------

    def encode_checked(self, key: str, message: Message) -> bytes:
        """Check ``message`` may go under ``key`` and encode it within the size limit."""
        self._check_write(key, type(message))
        return self._encode_within_limit(key, message)

    def _encode_within_limit(self, key: str, message: Message) -> bytes:
        payload = codec.encode(message)
        if len(payload) > self.settings.max_payload_bytes:
            raise codec.PayloadTooLarge(
                f"{message.schema_name} for {key} is {len(payload)} bytes, "
                f"over the {self.settings.max_payload_bytes}-byte limit")
        return payload

    def put(self, key: str, message: Message, *, timestamp: zenoh.Timestamp | None = None) -> zenoh.Timestamp:
        """Write one message under ``key`` with its schema's delivery quality; the Zenoh timestamp it went
        with (``timestamp``, to re-send the same sample, else a new one)."""
        payload = self.encode_checked(key, message)
        quality = qos.for_schema(message.schema_name)
        timestamp = timestamp or self.session.new_timestamp()
        self.session.put(
            key, payload,
            encoding=codec.encoding_of(type(message)),
            priority=quality.priority,
            congestion_control=quality.congestion,
            express=quality.express,
            timestamp=timestamp,
        )
        return timestamp

    def wait_for_subscribers(self, key: str, timeout: float = 10.0) -> bool:
        """Block until some subscriber anywhere matches ``key``; False on timeout.

        Zenoh declarations travel asynchronously: a writer that must not
        publish into the void waits on this (a matching listener, no polling).
        """
        matched = threading.Event()
        probe = self.session.declare_publisher(key)
        listener = probe.declare_matching_listener(lambda status: status.matching and matched.set())
        try:
            return probe.matching_status.matching or matched.wait(timeout)
        finally:
            listener.undeclare()
            probe.undeclare()

    def publisher(self, key: str, model: type[M], *, quality: qos.Qos | None = None) -> Publication[M]:
        """A declared publisher for a stream of ``model`` messages under ``key``.

        ``quality`` overrides the schema's delivery quality (:mod:`bbcs.qos`).
        """
        return self.own(Publication(self, key, model, quality or qos.for_schema(model.schema_name)))

    # -- reading ------------------------------------------------------------

    def decode_payload(self, key: str, payload: bytes, model: type[M] | None = None) -> M | None:
        """Decode a payload read under ``key``, or count and report it and return None."""
        try:
            parsed = self.parse_key(key)
            if parsed.kind is keys.KeyKind.EXT:
                return extensions.decode(parsed, payload, model, max_bytes=self.settings.max_payload_bytes,
                                         max_image_pixels=self.settings.max_image_pixels)
            expected = expected_model(parsed, "read")
            if model is not None and expected is not None and expected is not model:
                raise SchemaMismatch(f"{key} carries {expected.schema_name}, not {model.schema_name}")
            return codec.decode(payload, model or expected, max_bytes=self.settings.max_payload_bytes,
                                max_image_pixels=self.settings.max_image_pixels)
        except (CodecError, InvalidKeyError) as exc:
            self.reject(key, exc)
            return None

    def decode_sample(self, sample: zenoh.Sample, model: type[M] | None = None) -> Entry[M] | None:
        """Decode a sample into an Entry, or count and report it and return None."""
        key = str(sample.key_expr)
        message = self.decode_payload(key, sample.payload.to_bytes(), model)
        return None if message is None else Entry(key, message, timestamp_ns(sample), writer_of(sample))

    def get(self, selector: str, model: type[M] | None = None, *, timeout: float = 5.0,
            errors: list[str] | None = None) -> list[Entry[M]]:
        """Messages matching a selector: the latest per key, or a time range.

        ``selector`` is a key expression, optionally with ``?_time=[a..b]``
        (Zenoh time-range syntax) to read a store's history, or parameters for
        a queryable (``geolocate?x=..;y=..``). One entry per (key, timestamp)
        even when several stores answer; sorted by time. Repliers' refusals are
        logged, and appended to ``errors`` when given.
        """
        keys.validate_selector(selector)
        history = "_time=" in selector.partition("?")[2]
        consolidation = zenoh.ConsolidationMode.NONE if history else zenoh.ConsolidationMode.LATEST
        seen: dict[tuple[str, int], Entry[M]] = {}
        replies = self.session.get(selector, target=zenoh.QueryTarget.ALL, consolidation=consolidation,
                                   timeout=timeout, priority=QUERY_PRIORITY)
        for reply in replies:
            if reply.ok is None:
                log.warning("get %s: a replier failed: %s", selector, reply.err.payload.to_string())
                if errors is not None:
                    errors.append(reply.err.payload.to_string())
                continue
            entry = self.decode_sample(reply.ok, model)
            if entry is None:
                continue
            previous = seen.get((entry.key, entry.time_ns))
            if previous is None:
                seen[(entry.key, entry.time_ns)] = entry
        entries = list(seen.values())
        if not history:  # one answer per key: the newest
            newest: dict[str, Entry[M]] = {}
            for entry in entries:
                if entry.key not in newest or entry.time_ns > newest[entry.key].time_ns:
                    newest[entry.key] = entry
            entries = list(newest.values())
        return sorted(entries, key=lambda e: (e.time_ns, e.key))

    def answer(self, key: str, model: type[M], handler: Callable[[dict[str, str]], M]) -> zenoh.Queryable:
        """Answer queries on the concrete ``key`` with ``handler(parameters)``, a message of ``model``.

        A ValueError from the handler is the reply's error (the asker sees its text); any other
        exception is logged and answered with a generic error. A wildcard listing without parameters
        (``comets bb ls``) gets no answer (:func:`keys.is_listing`). Closed with the blackboard.
        """
        self.parse_key(key)

        def on_query(query: zenoh.Query) -> None:
            if keys.is_listing(str(query.key_expr), dict(query.parameters), key):
                return
            try:
                message = handler(dict(query.parameters))
                query.reply(key, codec.encode(message), encoding=codec.encoding_of(model),
                            timestamp=self.session.new_timestamp())
            except ValueError as exc:
                query.reply_err(str(exc))
            except Exception:
                log.exception("answering %s failed", key)
                query.reply_err(f"{self.component} failed to answer; see its log")

        return self.own(self.session.declare_queryable(key, on_query, complete=True))

    def ask(self, selector: str, model: type[M], *, timeout: float = 5.0) -> Entry[M]:
        """The one answer to a query (e.g. ``aiip/marvin/visual/geolocate?x=320;y=240``); a
        BlackboardError with the answerer's reason when it refused, or when nobody answered."""
        keys.validate_selector(selector)
        errors = []
        for reply in self.session.get(selector, target=zenoh.QueryTarget.ALL, timeout=timeout,
                                      priority=QUERY_PRIORITY):
            if reply.ok is None:
                errors.append(reply.err.payload.to_string())
                continue
            entry = self.decode_sample(reply.ok, model)
            if entry is not None:
                return entry
        raise BlackboardError(errors[0] if errors else f"nobody answered {selector} within {timeout:g} s")

    def latest(self, key: str, model: type[M] | None = None, *, timeout: float = 5.0) -> Entry[M] | None:
        """The newest stored message under one concrete key, or None."""
        found = self.get(key, model, timeout=timeout)
        return found[-1] if found else None

    def subscribe(
        self,
        selector: str,
        model: type[M] | None = None,
        delivery: Delivery | None = None,
        *,
        admit: Callable[[str], bool] | None = None,
    ) -> Subscription[M]:
        """Subscribe to a key expression with an explicit delivery policy.

        Default: :class:`Fifo` (nothing lost). Use :class:`Ring` for frames. ``admit(key)``: whether a
        sample is wanted, asked before it is decoded or queued (those passed over are counted in
        ``passed``: another instance's streams, :mod:`service_layer.sharing`).
        """
        keys.validate_selector(selector)
        return self.own(Subscription(self, selector, model, delivery or Fifo(), admit))

    # -- rejections -------------------------------------------------------------

    def reject(self, key: str, error: CodecError | InvalidKeyError) -> None:
        """Count, log and report refused input under ``errors/<component>``."""
        self.report_problem(key, getattr(error, "kind", "invalid_key"), str(error).splitlines()[0])

    def report_problem(self, source: str, kind: str, reason: str) -> None:
        """Count, log and report any refused input (a payload, a file) under ``errors/<component>``."""
        verdict = self.rejections.record(kind)
        if not verdict.report:               # a flood is summarised: one line and one report per kind and interval
            log.debug("%s refused input %s: %s", self.component, source, reason)
            return
        log.warning("%s refused input %s: %s%s", self.component, source, reason,
                    f" ({verdict.suppressed} more of this kind since the last report)" if verdict.suppressed else "")
        if self._session is None:
            return
        report = ErrorReport(
            stamp_ns=now_ns(), component=self.component, key=source[:512], kind=kind,
            reason=reason[:1024], count=verdict.count, suppressed=verdict.suppressed,
        )
        try:
            self.put(keys.errors(self.mission, self.component), report)
        except Exception:  # reporting must never take the reader down
            log.exception("could not report a rejection")

    def admit_stream(self, uav: str, camera: str) -> bool:
        """Whether this process may take on the camera stream (at most ``max_cameras_per_uav`` per UAV,
        :mod:`bbcs.streams`); a refusal is counted and reported."""
        if self.streams.admit(uav, camera):
            return True
        self.report_problem(keys.frame(self.mission, uav, camera), "too_many_streams",
                            self.streams.reason(uav, camera))
        return False

    # -- presence -------------------------------------------------------------

    def declare_presence(self, role: str, name: str) -> zenoh.LivelinessToken:
        """Announce this process as ``alive/<role>/<name>`` until it closes or dies."""
        token = self.session.liveliness().declare_token(keys.alive(self.mission, role, name))
        return self.own(token)

    def presence(self, role: str = "*", *, timeout: float = 2.0) -> list[tuple[str, str]]:
        """(role, name) of every live participant of this mission."""
        found = set()
        for reply in self.session.liveliness().get(keys.alive(self.mission, role, "*"), timeout=timeout):
            if reply.ok is not None:
                parsed = keys.parse(str(reply.ok.key_expr))
                found.add((parsed.parts["role"], parsed.parts["name"]))
        return sorted(found)

    def watch_presence(self, callback: Callable[[str, str, bool], None], role: str = "*"):
        """Call ``callback(role, name, alive)`` for every arrival and departure
        (current participants are reported at once)."""
        def on_change(sample: zenoh.Sample) -> None:
            parsed = keys.parse(str(sample.key_expr))
            callback(parsed.parts["role"], parsed.parts["name"], sample.kind == zenoh.SampleKind.PUT)
        return self.own(self.session.liveliness().declare_subscriber(
            keys.alive(self.mission, role, "*"), on_change, history=True))

    def wait_for_presence(self, role: str, name: str, timeout: float = 10.0) -> bool:
        """Block until ``alive/<role>/<name>`` appears; False on timeout."""
        arrived = threading.Event()

        def on_change(r: str, n: str, alive: bool) -> None:
            if alive and r == role and n == name:
                arrived.set()
        watcher = self.watch_presence(on_change, role)
        try:
            return arrived.wait(timeout)
        finally:
            self.disown(watcher)


class Publication(Generic[M]):
    """A declared Zenoh publisher for one key and one message model."""

    def __init__(self, board: Blackboard, key: str, model: type[M], quality: qos.Qos) -> None:
        board._check_write(key, model)
        self.key = key
        self.model = model
        self.quality = quality
        self._board = board
        self._publisher = board.session.declare_publisher(
            key, encoding=codec.encoding_of(model), priority=quality.priority,
            congestion_control=quality.congestion, express=quality.express)
        self.sent = 0

    def put(self, message: M) -> None:
        if type(message) is not self.model:
            raise SchemaMismatch(f"this publisher sends {self.model.schema_name}, not {message.schema_name}")
        payload = self._board._encode_within_limit(self.key, message)
        self._publisher.put(payload, timestamp=self._board.session.new_timestamp())
        self.sent += 1

    @property
    def has_subscribers(self) -> bool:
        return self._publisher.matching_status.matching

    def close(self) -> None:
        if self._publisher is not None:
            self._publisher.undeclare()
            self._publisher = None


RECENT_SAMPLES = 1024
"""Samples a subscription remembers (key and Zenoh timestamp) to recognise one that is put again."""


class Subscription(Generic[M]):
    """Messages arriving under a key expression, delivered by a chosen policy.

    ``received`` counts decoded messages, ``rejected`` refused ones, ``repeated`` samples put again with
    the same timestamp (an acknowledged write re-sent, :mod:`bbcs.durable`: delivered once),
    ``dropped`` what a :class:`Ring` discarded unread and ``passed`` what ``admit`` did not want.
    """

    def __init__(self, board: Blackboard, selector: str, model: type[M] | None, delivery: Delivery,
                 admit: Callable[[str], bool] | None = None) -> None:
        self.selector = selector
        self.model = model
        self.delivery = delivery
        self.received = 0
        self.rejected = 0
        self.repeated = 0
        self.passed = 0
        self._admit = admit
        self._recent: OrderedDict[tuple[str, int, bytes], None] = OrderedDict()
        self._recent_lock = threading.Lock()
        self._board = board
        self._buffer: Buffer[zenoh.Sample] | None = None
        if isinstance(delivery, Callback):
            handler = zenoh.handlers.Callback(self._on_sample_callback, indirect=not delivery.direct)
        else:
            ring = isinstance(delivery, Ring)
            self._buffer = Buffer(delivery.capacity, drop_oldest=ring)
            # A ring is filled on Zenoh's own thread (it never blocks), so it drops the moment it is
            # full rather than after samples queued in the hand-off to a Python thread; a FIFO keeps
            # the hand-off, so that its blocking push never holds up the rest of the session.
            push = self._buffer.push if admit is None else self._push_admitted
            handler = zenoh.handlers.Callback(push, indirect=not ring)
        self._subscriber = board.session.declare_subscriber(selector, handler)

    @property
    def dropped(self) -> int:
        return self._buffer.dropped if self._buffer is not None else 0

    @property
    def arrived(self) -> int:
        """Samples that reached this subscription so far (queued, read or dropped)."""
        return self._buffer.pushed if self._buffer is not None else self.received + self.rejected

    def wait_arrived(self, count: int, timeout: float | None = None) -> bool:
        """Block until ``count`` samples have arrived in total; False on timeout."""
        if self._buffer is None:
            raise TypeError("wait_arrived() needs a Fifo or Ring delivery")
        return self._buffer.wait_pushed(count, timeout)

    def _seen_before(self, sample: zenoh.Sample) -> bool:
        ts = sample.timestamp
        if ts is None:
            return False
        identity = (str(sample.key_expr), ts.get_time_as_ntp64().as_nanos(), bytes(ts.get_id()))
        with self._recent_lock:
            if identity in self._recent:
                self.repeated += 1
                return True
            self._recent[identity] = None
            if len(self._recent) > RECENT_SAMPLES:
                self._recent.popitem(last=False)
        return False

    def _admitted(self, sample: zenoh.Sample) -> bool:
        if self._admit is None or self._admit(str(sample.key_expr)):
            return True
        self.passed += 1
        return False

    def _push_admitted(self, sample: zenoh.Sample) -> None:
        if self._admitted(sample):
            self._buffer.push(sample)

    def _decode(self, sample: zenoh.Sample) -> Entry[M] | None:
        if self._seen_before(sample):
            return None
        entry = self._board.decode_sample(sample, self.model)
        if entry is None:
            self.rejected += 1
        else:
            self.received += 1
        return entry

    def _on_sample_callback(self, sample: zenoh.Sample) -> None:
        entry = self._decode(sample) if self._admitted(sample) else None
        if entry is not None:
            try:
                self.delivery.fn(entry)
            except Exception:
                log.exception("subscriber callback for %s raised; the subscription goes on", self.selector)

    def recv(self, timeout: float | None = None) -> Entry[M] | None:
        """The next valid message, waiting up to ``timeout`` s; None on timeout or close."""
        if self._buffer is None:
            raise TypeError("recv() needs a Fifo or Ring delivery, not a Callback")
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            remaining = None if deadline is None else max(0.0, deadline - time.monotonic())
            sample = self._buffer.pop(remaining)
            if sample is None:
                return None
            entry = self._decode(sample)
            if entry is not None:
                return entry

    def __iter__(self) -> Iterator[Entry[M]]:
        while (entry := self.recv()) is not None:
            yield entry

    def close(self) -> None:
        if self._subscriber is None:
            return
        if self._buffer is not None:
            self._buffer.close()
        self._subscriber.undeclare()
        self._subscriber = None

    def __enter__(self) -> Subscription[M]:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()
