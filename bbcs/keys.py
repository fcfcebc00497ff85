"""The COMETS key space: building, parsing and validating keys.

Every key is ``comets/<mission>/<rest>``; every segment is lower-case
``[a-z0-9_-]+`` of at most :data:`MAX_SEGMENT_CHARS` characters, every key at most
:data:`MAX_KEY_CHARS` and a selector's parameters at most :data:`MAX_PARAMETERS_CHARS`
(Zenoh panics on keys of about 64 kB; these limits keep every key far below it, and they are
part of the key space's contract, the same for every participant, so not per-process settings).
This module is the only place that formats key strings.
Builders take a ``"*"`` wildcard in any variable segment and then return a
key expression for ``get``/``subscribe``; :func:`parse` only accepts concrete
keys. Each pattern names the message schema expected under it, so readers can
refuse a payload of the wrong schema.

>>> telemetry("demo", "karma")
'comets/demo/uav/karma/telemetry'
>>> parse("comets/demo/aiip/marvin/ir/motion").camera
'ir'
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from enum import StrEnum

from bbcs.errors import InvalidKeyError

ROOT = "comets"
SEGMENT_RE = re.compile(r"[a-z0-9_-]+")
MAX_SEGMENT_CHARS = 64
MAX_KEY_CHARS = 512
MAX_PARAMETERS_CHARS = 2048
WILDCARDS = frozenset({"*", "**"})


class KeyKind(StrEnum):
    """Which entry of the key space a key belongs to."""

    TELEMETRY = "telemetry"
    STATE = "state"
    CAMERA_INFO = "camera_info"
    FRAME = "frame"
    FRAME_HEADER = "frame_header"
    COMMAND = "command"
    ACK = "ack"
    MOTION = "motion"
    STABILISED = "stabilised"
    TRACKS = "tracks"
    GEOREF = "georef"
    FIRE = "fire"
    GEOLOCATE = "geolocate"
    ALARM = "alarm"
    FRONT = "front"
    TERRAIN_MAP = "terrain_map"
    PLAN = "plan"
    LANDMARKS = "landmarks"
    TERRAIN = "terrain"
    ORIGIN = "origin"
    STATUS = "status"
    TRUTH = "truth"
    ERRORS = "errors"
    ALIVE = "alive"
    WORKER = "worker"
    BEAT = "beat"
    STORE_STATS = "store_stats"
    DURABLE = "durable"
    EXT = "ext"


@dataclass(frozen=True)
class KeyPattern:
    """One row of the key-space table.

    ``tokens`` are literal segments or ``{name}`` variables after
    ``comets/<mission>/``; ``schema`` is the message schema name expected
    under the key (None: no payload, or any schema for ``truth``).
    """

    kind: KeyKind
    tokens: tuple[str, ...]
    schema: str | None
    open_tail: bool = False  # truth/..., ext/<plugin>/...: one or more free segments follow


PATTERNS: tuple[KeyPattern, ...] = (
    KeyPattern(KeyKind.TELEMETRY, ("uav", "{uav}", "telemetry"), "Telemetry"),
    KeyPattern(KeyKind.STATE, ("uav", "{uav}", "state"), "UavState"),
    KeyPattern(KeyKind.CAMERA_INFO, ("uav", "{uav}", "camera", "{camera}", "info"), "CameraInfo"),
    KeyPattern(KeyKind.FRAME, ("uav", "{uav}", "camera", "{camera}", "frame"), "Frame"),
    KeyPattern(KeyKind.FRAME_HEADER, ("uav", "{uav}", "camera", "{camera}", "header"), "FrameHeader"),
    KeyPattern(KeyKind.COMMAND, ("uav", "{uav}", "cmd", "{verb}"), "Command"),
    KeyPattern(KeyKind.ACK, ("uav", "{uav}", "ack"), "CommandAck"),
    KeyPattern(KeyKind.MOTION, ("aiip", "{uav}", "{camera}", "motion"), "FrameMotion"),
    KeyPattern(KeyKind.STABILISED, ("aiip", "{uav}", "{camera}", "stabilised"), "StabilisedFrame"),
    KeyPattern(KeyKind.TRACKS, ("aiip", "{uav}", "{camera}", "tracks"), "TrackSet"),
    KeyPattern(KeyKind.GEOREF, ("aiip", "{uav}", "{camera}", "georef"), "GeoReference"),
    KeyPattern(KeyKind.FIRE, ("aiip", "{uav}", "{camera}", "fire"), "FireObservation"),
    KeyPattern(KeyKind.GEOLOCATE, ("aiip", "{uav}", "{camera}", "geolocate"), "GeoPoint"),   # queryable only
    KeyPattern(KeyKind.ALARM, ("dacle", "alarm", "{alarm}"), "Alarm"),
    KeyPattern(KeyKind.FRONT, ("ems", "front"), "FireFront"),
    KeyPattern(KeyKind.TERRAIN_MAP, ("tms", "map"), "TerrainMap"),
    KeyPattern(KeyKind.PLAN, ("mission", "plan"), "MissionPlan"),
    KeyPattern(KeyKind.LANDMARKS, ("mission", "landmarks"), "Landmarks"),
    KeyPattern(KeyKind.TERRAIN, ("mission", "terrain"), "TerrainModel"),
    KeyPattern(KeyKind.ORIGIN, ("mission", "origin"), "MissionOrigin"),
    KeyPattern(KeyKind.STATUS, ("mission", "status"), "MissionStatus"),
    KeyPattern(KeyKind.TRUTH, ("truth",), None, open_tail=True),
    KeyPattern(KeyKind.ERRORS, ("errors", "{component}"), "ErrorReport"),
    KeyPattern(KeyKind.ALIVE, ("alive", "{role}", "{name}"), None),
    KeyPattern(KeyKind.WORKER, ("alive", "{role}", "{name}", "{instance}"), None),   # one instance of a service
    KeyPattern(KeyKind.BEAT, ("workers", "{role}", "{name}", "{instance}"), "WorkerBeat"),   # that it is at work
    KeyPattern(KeyKind.STORE_STATS, ("store", "{name}", "stats"), "StoreStats"),
    KeyPattern(KeyKind.DURABLE, ("store", "{name}", "durable"), "DurableReceipt"),
    KeyPattern(KeyKind.EXT, ("ext", "{plugin}"), None, open_tail=True),   # schemas the plug-in declares
)


@dataclass(frozen=True)
class Key:
    """A parsed concrete key: its mission, kind and variable segments."""

    mission: str
    kind: KeyKind
    parts: dict[str, str] = field(default_factory=dict)
    tail: tuple[str, ...] = ()

    @property
    def pattern(self) -> KeyPattern:
        return _BY_KIND[self.kind]

    @property
    def schema(self) -> str | None:
        """Schema name expected under this key (None: any, or no payload)."""
        return self.pattern.schema

    @property
    def uav(self) -> str | None:
        return self.parts.get("uav")

    @property
    def camera(self) -> str | None:
        return self.parts.get("camera")

    @property
    def verb(self) -> str | None:
        return self.parts.get("verb")

    def __str__(self) -> str:
        return _format(_BY_KIND[self.kind], self.mission, self.parts, self.tail)


_BY_KIND = {p.kind: p for p in PATTERNS}


def validate_segment(value: str, *, what: str = "segment", wildcard: bool = False) -> str:
    """Return ``value`` if it is a valid key segment, else raise InvalidKeyError.

    With ``wildcard=True``, ``"*"`` and ``"**"`` are accepted too.
    """
    if not isinstance(value, str):
        raise InvalidKeyError(repr(value), f"{what} must be a string, not {type(value).__name__}")
    if wildcard and value in WILDCARDS:
        return value
    if len(value) > MAX_SEGMENT_CHARS:
        raise InvalidKeyError(value[:MAX_SEGMENT_CHARS + 8] + "...", f"{what} is {len(value)} characters long; "
                              f"segments are at most {MAX_SEGMENT_CHARS}", MAX_SEGMENT_CHARS, 8)
    if not SEGMENT_RE.fullmatch(value):
        bad = next((i for i, ch in enumerate(value) if not SEGMENT_RE.fullmatch(ch)), 0)
        reason = (
            f"{what} is empty" if not value
            else f"{what} {value!r} has {value[bad]!r}; segments are lower-case [a-z0-9_-]+"
        )
        raise InvalidKeyError(value, reason, bad, 1)
    return value


def _format(pattern: KeyPattern, mission: str, parts: dict[str, str], tail: tuple[str, ...]) -> str:
    segments = [ROOT, mission]
    for token in pattern.tokens:
        segments.append(parts[token[1:-1]] if token.startswith("{") else token)
    segments.extend(tail)
    return "/".join(segments)


def _build(kind: KeyKind, mission: str, tail: tuple[str, ...] = (), **parts: str) -> str:
    """Validate every segment and format the key (or key expression)."""
    validate_segment(mission, what="mission", wildcard=True)
    for name, value in parts.items():
        validate_segment(value, what=name, wildcard=True)
    for value in tail:
        validate_segment(value, what=f"{kind.value} path segment", wildcard=True)
    return _check_length(_format(_BY_KIND[kind], mission, parts, tail))


def _check_length(key: str) -> str:
    if len(key) > MAX_KEY_CHARS:
        raise InvalidKeyError(key[:MAX_KEY_CHARS] + "...", f"the key is {len(key)} characters long; keys are at "
                              f"most {MAX_KEY_CHARS}", MAX_KEY_CHARS, 3)
    return key


# -- builders: one per row of the key-space table ----------------------------

def telemetry(mission: str, uav: str) -> str:
    return _build(KeyKind.TELEMETRY, mission, uav=uav)


def state(mission: str, uav: str) -> str:
    return _build(KeyKind.STATE, mission, uav=uav)


def camera_info(mission: str, uav: str, camera: str) -> str:
    return _build(KeyKind.CAMERA_INFO, mission, uav=uav, camera=camera)


def frame(mission: str, uav: str, camera: str) -> str:
    return _build(KeyKind.FRAME, mission, uav=uav, camera=camera)


def frame_header(mission: str, uav: str, camera: str) -> str:
    """Where each frame's header goes, beside the frame (``FrameHeader``: the frame without its pixels)."""
    return _build(KeyKind.FRAME_HEADER, mission, uav=uav, camera=camera)


def command(mission: str, uav: str, verb: str) -> str:
    return _build(KeyKind.COMMAND, mission, uav=uav, verb=verb)


def ack(mission: str, uav: str) -> str:
    return _build(KeyKind.ACK, mission, uav=uav)


def motion(mission: str, uav: str, camera: str) -> str:
    return _build(KeyKind.MOTION, mission, uav=uav, camera=camera)


def stabilised(mission: str, uav: str, camera: str) -> str:
    return _build(KeyKind.STABILISED, mission, uav=uav, camera=camera)


def tracks(mission: str, uav: str, camera: str) -> str:
    return _build(KeyKind.TRACKS, mission, uav=uav, camera=camera)


def georef(mission: str, uav: str, camera: str) -> str:
    return _build(KeyKind.GEOREF, mission, uav=uav, camera=camera)


def fire(mission: str, uav: str, camera: str) -> str:
    return _build(KeyKind.FIRE, mission, uav=uav, camera=camera)


def geolocate(mission: str, uav: str, camera: str) -> str:
    return _build(KeyKind.GEOLOCATE, mission, uav=uav, camera=camera)


def alarm(mission: str, alarm_id: str) -> str:
    return _build(KeyKind.ALARM, mission, alarm=alarm_id)


def front(mission: str) -> str:
    return _build(KeyKind.FRONT, mission)


def terrain_map(mission: str) -> str:
    return _build(KeyKind.TERRAIN_MAP, mission)


def plan(mission: str) -> str:
    return _build(KeyKind.PLAN, mission)


def landmarks(mission: str) -> str:
    return _build(KeyKind.LANDMARKS, mission)


def terrain(mission: str) -> str:
    """Where the mission's ground model is (``TerrainModel``): cartography for the geo-location."""
    return _build(KeyKind.TERRAIN, mission)


def origin(mission: str) -> str:
    """Where the mission frame's origin is (``MissionOrigin``): the ENU origin in WGS84 and the height datum."""
    return _build(KeyKind.ORIGIN, mission)


def status(mission: str) -> str:
    return _build(KeyKind.STATUS, mission)


def truth(mission: str, *path: str) -> str:
    if not path:
        raise InvalidKeyError(f"{ROOT}/{mission}/truth", "truth keys need at least one segment after 'truth'")
    return _build(KeyKind.TRUTH, mission, tail=path)


def ext(mission: str, plugin: str, *path: str) -> str:
    """A key of plug-in ``plugin``'s own space, ``ext/<plugin>/<path...>``: it carries the schemas the
    plug-in declares (:mod:`bbcs.extensions`)."""
    if not path:
        raise InvalidKeyError(f"{ROOT}/{mission}/ext/{plugin}", "ext keys need at least one segment after the "
                              "plug-in's name")
    return _build(KeyKind.EXT, mission, tail=path, plugin=plugin)


def errors(mission: str, component: str) -> str:
    return _build(KeyKind.ERRORS, mission, component=component)


def alive(mission: str, role: str, name: str) -> str:
    return _build(KeyKind.ALIVE, mission, role=role, name=name)


def worker(mission: str, role: str, name: str, instance: str) -> str:
    """The liveliness token of one instance of service ``name`` (its Zenoh session's id): the instances of a
    service share its streams (:mod:`service_layer.sharing`)."""
    return _build(KeyKind.WORKER, mission, role=role, name=name, instance=instance)


def beat(mission: str, role: str, name: str, instance: str) -> str:
    """Where one instance of service ``name`` says, once a second, that it is at work and which UAVs it
    serves: only an instance heard there counts as one (:mod:`service_layer.sharing`)."""
    return _build(KeyKind.BEAT, mission, role=role, name=name, instance=instance)


def store_stats(mission: str, name: str) -> str:
    return _build(KeyKind.STORE_STATS, mission, name=name)


def durable(mission: str, name: str) -> str:
    """Where store ``name`` answers whether it has a sample on disk (a queryable; ``*`` asks every store)."""
    return _build(KeyKind.DURABLE, mission, name=name)


def mission_root(mission: str) -> str:
    """Key expression of everything in one mission: ``comets/<mission>/**``."""
    validate_segment(mission, what="mission", wildcard=True)
    return f"{ROOT}/{mission}/**"


def is_listing(queried: str, parameters: dict[str, str], key: str) -> bool:
    """Whether a query for the key expression ``queried`` with ``parameters`` only sweeps over the
    queryable at ``key`` (a wildcard listing such as ``comets/demo/**``, at most with ``_time``): it is
    not a question for a queryable that needs parameters, which then keeps quiet."""
    return queried != key and not (set(parameters) - {"_time"})


# -- parsing ------------------------------------------------------------------

def _segment_offsets(key: str) -> list[tuple[str, int]]:
    offsets, start = [], 0
    for segment in key.split("/"):
        offsets.append((segment, start))
        start += len(segment) + 1
    return offsets


def _check_segments(key: str, segments: list[tuple[str, int]], *, wildcard: bool) -> None:
    for segment, start in segments:
        try:
            validate_segment(segment, wildcard=wildcard)
        except InvalidKeyError as exc:
            raise InvalidKeyError(key, exc.reason, start + exc.start, max(1, len(segment) - exc.start)) from None


def parse(key: str) -> Key:
    """Parse a concrete key into a :class:`Key`, or raise InvalidKeyError.

    The error names the bad segment and points a caret at it.
    """
    if not isinstance(key, str):
        raise InvalidKeyError(repr(key), f"a key must be a string, not {type(key).__name__}")
    _check_length(key)
    segments = _segment_offsets(key)
    if segments[0][0] != ROOT:
        raise InvalidKeyError(key, f"keys start with '{ROOT}/'", 0, len(segments[0][0]) or 1)
    if len(segments) < 3:
        raise InvalidKeyError(key, "a key is comets/<mission>/<...>", len(key), 1)
    _check_segments(key, segments[1:], wildcard=False)
    mission, rest = segments[1][0], segments[2:]
    best_depth, best_at = -1, len(key)
    for pattern in PATTERNS:
        parts, depth = _match(pattern, rest)
        if parts is not None:
            tail = tuple(s for s, _ in rest[len(pattern.tokens):])
            return Key(mission, pattern.kind, parts, tail)
        if depth > best_depth:
            best_depth = depth
            best_at = rest[depth][1] if depth < len(rest) else len(key)
    bad = key[best_at:].split("/")[0] if best_at < len(key) else ""
    reason = f"no key of the COMETS key space matches at {bad!r}" if bad else "the key is incomplete"
    raise InvalidKeyError(key, reason, best_at, len(bad) or 1)


def _match(pattern: KeyPattern, rest: list[tuple[str, int]]) -> tuple[dict[str, str] | None, int]:
    """Match ``rest`` against a pattern; return (parts or None, matched depth)."""
    parts: dict[str, str] = {}
    for depth, token in enumerate(pattern.tokens):
        if depth >= len(rest):
            return None, depth
        segment = rest[depth][0]
        if token.startswith("{"):
            parts[token[1:-1]] = segment
        elif segment != token:
            return None, depth
    n = len(pattern.tokens)
    if pattern.open_tail:
        return (parts, n) if len(rest) > n else (None, n)
    return (parts, n) if len(rest) == n else (None, n)


def validate_selector(selector: str) -> str:
    """Check a key expression (optionally with ``?parameters``) and return it.

    Every segment is a valid segment or a wildcard, and the expression stays
    under ``comets/``.
    """
    if not isinstance(selector, str) or not selector:
        raise InvalidKeyError(repr(selector)[:80], "a selector must be a non-empty string")
    expr, _, parameters = selector.partition("?")
    _check_length(expr)
    if len(parameters) > MAX_PARAMETERS_CHARS:
        raise InvalidKeyError(selector[:len(expr) + 40] + "...", f"the selector's parameters are {len(parameters)} "
                              f"characters long; at most {MAX_PARAMETERS_CHARS}", len(expr) + 1, 3)
    segments = _segment_offsets(expr)
    if segments[0][0] not in (ROOT, "**"):
        raise InvalidKeyError(selector, f"selectors start with '{ROOT}/'", 0, len(segments[0][0]) or 1)
    _check_segments(selector, segments[1:], wildcard=True)
    return selector


def is_concrete(expr: str) -> bool:
    """True when the key expression has no wildcard segment."""
    return not any(s in WILDCARDS for s in expr.split("?", 1)[0].split("/"))
