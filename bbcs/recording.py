"""Missions as MCAP files: :class:`Recorder` writes what the blackboard carries, :class:`Replayer` puts it back.

The file has one channel per key: its topic is the key, its message encoding ``msgpack`` and its schema
the message's (named as the blackboard names it, ``Frame``, ``Telemetry``, a plug-in's ``smoke.Smoke``,
with the model's JSON schema), and each message the blackboard's own payload (the message validated on
arrival and packed again). Beside them, so that Foxglove opens the file as it is, channels in Foxglove's
own schemas (JSON): each camera's frames and stabilised frames as ``foxglove.CompressedImage``
(``/<uav>/<camera>/frame``, ``.../stabilised``), each UAV's position as ``foxglove.LocationFix``
(``/<uav>/fix``) and the fire front and burnt area as ``foxglove.GeoJSON`` (``/ems/front``).

A recording starts with the mission's state: the stores' latest value of every key it records (the
mission's origin, terrain and landmarks, each camera's info, put once before the recorder started),
then everything live. A message's log time is its arrival at the recorder (UTC ns), its publish time the
writer's Zenoh timestamp. The replay puts each COMETS channel's messages back under their keys (in the mission it
replays into) in the file's order, at their original spacing (divided by ``speed``): by default only what
a mission's sources wrote (``uav/``, ``mission/``, ``truth/``), so that the AIIP and the ground segment
compute the rest again.

A file that is not MCAP is refused; one cut short (a recorder killed) is replayed up to where it ends,
and said so; channels of another tool (ROS, protobuf) are passed over and counted; a payload that does not
decode is refused, counted and reported as any other.
"""

from __future__ import annotations

import base64
import functools
import json
import logging
import threading
import time
from collections import Counter
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

from mcap.exceptions import McapError
from mcap.records import Channel, Message as McapMessage, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

from bbcs import codec, keys, messages as m
from bbcs.delivery import Callback
from bbcs.errors import BlackboardError

log = logging.getLogger(__name__)
MAGIC = b"\x89MCAP0\r\n"
ENCODING = "msgpack"
CHUNK_BYTES = 256 * 1024
"""MCAP chunk size: a recorder killed outright loses at most the chunk it was filling (a fraction of a second
of a mission's frames). Chunks are LZ4-compressed: fast, and the images in them (JPEG, PNG) do not
compress further anyway."""
STATE_TIMEOUT_S = 30.0
"""How long the recorder waits for the stores' latest values when it starts (a store busy taking every camera's
frames answers late: 10 s was once too short in a full test run)."""
SOURCES = ("uav/", "mission/", "truth/")
"""What :class:`Replayer` puts back by default (relative to the mission's root): the sources' own keys."""


class RecordingFileError(BlackboardError):
    """An MCAP file that cannot be read as a COMETS recording (what and why)."""


# -- Foxglove's schemas ---------------------------------------------------------------

_TIME = {"type": "object", "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}}}
FOXGLOVE_SCHEMAS = {
    "foxglove.CompressedImage": {"type": "object", "properties": {
        "timestamp": _TIME, "frame_id": {"type": "string"},
        "data": {"type": "string", "contentEncoding": "base64"}, "format": {"type": "string"}}},
    "foxglove.LocationFix": {"type": "object", "properties": {
        "timestamp": _TIME, "frame_id": {"type": "string"}, "latitude": {"type": "number"},
        "longitude": {"type": "number"}, "altitude": {"type": "number"},
        "position_covariance": {"type": "array", "items": {"type": "number"}, "minItems": 9, "maxItems": 9},
        "position_covariance_type": {"type": "integer"}}},
    "foxglove.GeoJSON": {"type": "object", "properties": {"geojson": {"type": "string"}}},
}
"""The JSON schemas of Foxglove's message types used here (the fields this module fills)."""


def foxglove_time(stamp_ns: int) -> dict:
    """Foxglove's timestamp (sec, nsec) of UTC ns."""
    return {"sec": stamp_ns // 1_000_000_000, "nsec": stamp_ns % 1_000_000_000}


def front_geojson(front: m.FireFront) -> dict:
    """A FireFront as a GeoJSON FeatureCollection: the front's lines, the burnt area and the spot fires."""
    features = [{"type": "Feature", "properties": {"what": "front"},
                 "geometry": {"type": "MultiLineString", "coordinates": [line.tolist() for line in front.front_lonlat_deg]}}]
    for ring, what in [(front.burnt_lonlat_deg, "burnt")] + [(r, "spot") for r in front.other_burnt_lonlat_deg]:
        if len(ring) >= 3:
            closed = ring.tolist() + [ring[0].tolist()]
            features.append({"type": "Feature", "properties": {"what": what},
                             "geometry": {"type": "Polygon", "coordinates": [closed]}})
    return {"type": "FeatureCollection", "features": features}


@functools.cache
def json_schema(model: type) -> dict:
    """A message model's JSON schema (pydantic builds it anew on each call: once per model here)."""
    return model.model_json_schema()


def foxglove_of(message) -> list[tuple[str, str, dict]]:
    """The Foxglove messages of a blackboard message: (topic, schema name, JSON body) each."""
    if isinstance(message, (m.Frame, m.StabilisedFrame)):
        what = "frame" if isinstance(message, m.Frame) else "stabilised"
        return [(f"/{message.uav}/{message.camera}/{what}", "foxglove.CompressedImage", {
            "timestamp": foxglove_time(message.stamp_ns), "frame_id": f"{message.uav}/{message.camera}",
            "data": base64.b64encode(message.data).decode("ascii"), "format": message.encoding.value})]
    if isinstance(message, m.Telemetry):
        cov = [[float(message.pose_cov_m_deg[i][j]) for j in range(3)] for i in range(3)]
        return [(f"/{message.uav}/fix", "foxglove.LocationFix", {
            "timestamp": foxglove_time(message.stamp_ns), "frame_id": message.uav, "latitude": message.lat_deg,
            "longitude": message.lon_deg, "altitude": message.alt_m,
            "position_covariance": [v for row in cov for v in row], "position_covariance_type": 3})]
    if isinstance(message, m.FireFront):
        return [("/ems/front", "foxglove.GeoJSON", {"geojson": json.dumps(front_geojson(message))})]
    return []


# -- recording --------------------------------------------------------------------------

class Recorder:
    """Writes every sample under ``selectors`` to the MCAP file ``path`` until :meth:`stop` (or
    ``duration_s``); counts what it wrote per schema (``written``)."""

    def __init__(self, board, path: Path, selectors: list[str], *, duration_s: float | None = None,
                 foxglove: bool = True) -> None:
        self.board = board
        self.path = Path(path)
        self.selectors = [keys.validate_selector(s) for s in selectors]
        self.duration_s = duration_s
        self.foxglove = foxglove
        self.written: Counter[str] = Counter()
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._file = None
        self._writer: Writer | None = None

    def _schema(self, name: str, schema: dict) -> int:
        if name not in self._schemas:
            self._schemas[name] = self._writer.register_schema(name, "jsonschema", json.dumps(schema).encode())
        return self._schemas[name]

    def _channel(self, topic: str, encoding: str, schema_name: str, schema: dict) -> int:
        if topic not in self._channels:
            self._channels[topic] = self._writer.register_channel(topic, encoding, self._schema(schema_name, schema))
        return self._channels[topic]

    def _write(self, entry) -> None:
        message = entry.message
        arrival = time.time_ns()
        with self._lock:
            if self._writer is None:
                return
            channel = self._channel(entry.key, ENCODING, message.schema_name, json_schema(type(message)))
            self._writer.add_message(channel, arrival, codec.encode(message), entry.time_ns or arrival)
            self.written[message.schema_name] += 1
            if self.foxglove:
                for topic, schema_name, body in foxglove_of(message):
                    fox = self._channel(topic, "json", schema_name, FOXGLOVE_SCHEMAS[schema_name])
                    self._writer.add_message(fox, arrival, json.dumps(body).encode(), entry.time_ns or arrival)

    def run(self) -> None:
        self._file = open(self.path, "wb")
        self._writer = Writer(self._file, chunk_size=CHUNK_BYTES, compression=CompressionType.LZ4)
        self._writer.start(profile="", library="comets-z")
        for selector in self.selectors:
            self.board.subscribe(selector, None, Callback(self._write))
        for selector in self.selectors:          # what was put before it started: the stores' latest
            for entry in self.board.get(selector, timeout=STATE_TIMEOUT_S):
                self._write(entry)
        self._stop.wait(self.duration_s)
        with self._lock:
            self._writer.finish()
            self._writer = None
        self._file.close()
        log.info("recorded %d messages to %s: %s", sum(self.written.values()), self.path, dict(self.written))

    def stop(self) -> None:
        self._stop.set()


# -- reading and replaying ----------------------------------------------------------------

@dataclass(frozen=True)
class Recorded:
    """One COMETS message of a recording: its log time (ns), key, schema name and payload."""

    log_time_ns: int
    key: str
    schema: str
    payload: bytes


class Reading:
    """The COMETS messages of an MCAP file, in the file's order (:meth:`messages`); after the iteration,
    ``passed`` counts the messages of other channels by encoding and ``truncated`` says whether the file
    was cut short."""

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        with open(self.path, "rb") as f:
            if f.read(len(MAGIC)) != MAGIC:
                raise RecordingFileError(f"{self.path}: not an MCAP file (it does not start with MCAP's magic)")
        self.passed: Counter[str] = Counter()
        self.truncated = False

    def messages(self) -> Iterator[Recorded]:
        schemas: dict[int, Schema] = {}
        channels: dict[int, Channel] = {}
        try:
            with open(self.path, "rb") as f:
                for record in StreamReader(f, record_size_limit=256 * 1024 * 1024).records:
                    if isinstance(record, Schema):
                        schemas[record.id] = record
                    elif isinstance(record, Channel):
                        channels[record.id] = record
                    elif isinstance(record, McapMessage):
                        channel = channels.get(record.channel_id)
                        if channel is None or channel.message_encoding != ENCODING:
                            self.passed[channel.message_encoding if channel else "no channel"] += 1
                            continue
                        schema = schemas.get(channel.schema_id)
                        yield Recorded(record.log_time, channel.topic, schema.name if schema else "", record.data)
        except (McapError, EOFError, ValueError) as exc:
            self.truncated = True
            log.warning("%s ends early (%s): replayed up to there", self.path, exc)


class Replayer:
    """Puts a recording's messages back on ``board`` at their original spacing over ``speed``; only keys
    under ``prefixes`` (relative to the mission's root; None: every key). ``put`` counts what went,
    ``refused`` what did not decode."""

    def __init__(self, board, path: Path, *, speed: float = 1.0, prefixes: tuple[str, ...] | None = SOURCES) -> None:
        if not speed > 0:
            raise ValueError("speed must be positive")
        self.board = board
        self.reading = Reading(path)
        self.speed = speed
        self.prefixes = prefixes
        self.put = 0
        self.refused = 0
        self._stop = threading.Event()

    def _key(self, recorded: str) -> str | None:
        """The recorded key under this board's mission (a recording replays into any mission), or None when
        it is not one to put back."""
        parts = recorded.split("/", 2)
        if len(parts) < 3 or parts[0] != keys.ROOT:
            return None
        if self.prefixes is not None and not parts[2].startswith(self.prefixes):
            return None
        return f"{keys.ROOT}/{self.board.mission}/{parts[2]}"

    def run(self) -> None:
        first_log = start = None
        for recorded in self.reading.messages():
            if self._stop.is_set():
                break
            key = self._key(recorded.key)
            if key is None:
                continue
            message = self.board.decode_payload(key, recorded.payload)
            if message is None:
                self.refused += 1
                continue
            if first_log is None:
                first_log, start = recorded.log_time_ns, time.monotonic()
            due = start + (recorded.log_time_ns - first_log) / 1e9 / self.speed
            if self._stop.wait(max(0.0, due - time.monotonic())):     # the original spacing
                break
            self.board.put(key, message)
            self.put += 1
        passed = dict(self.reading.passed)
        worth_saying = passed or self.refused or self.reading.truncated
        log.log(logging.WARNING if worth_saying else logging.INFO, "replayed %d messages of %s (%d refused, other channels passed over: %s%s)",
                 self.put, self.reading.path, self.refused, passed or "none",
                 "; the file ends early" if self.reading.truncated else "")

    def stop(self) -> None:
        self._stop.set()
