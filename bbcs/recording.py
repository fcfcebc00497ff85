"""Missions as MCAP files: :class:`Recorder` writes what the blackboard carries, :class:`Replayer` puts it back.

The file has one channel per key: its topic is the key, its message encoding ``msgpack`` and its schema
the message's (named as the blackboard names it, ``Frame``, ``Telemetry``, a plug-in's ``smoke.Smoke``,
with the JSON schema of its payloads as they are, :func:`bbcs.codec.payload_schema`: a standard
validator accepts every message), and each message the blackboard's own payload (the message validated on
arrival and packed again). Beside them, so that Foxglove opens the file as it is, channels in Foxglove's
own schemas, protobuf-encoded (:mod:`bbcs.foxglove_schemas`): each camera's frames and stabilised frames
(``/<uav>/<camera>/frame``, ``.../stabilised``), each UAV's position (``/<uav>/fix``) and pose (``/tf``)
and the fire front (``/ems/front``).

A recording starts with the mission's state: the stores' latest value of every key it records (the
mission's origin, terrain and landmarks, each camera's info, put once before the recorder started),
then everything live. A message's log time is its arrival at the recorder (UTC ns), its publish time the
writer's Zenoh timestamp. The replay puts each COMETS channel's messages back under their keys (in the mission it
replays into) in the file's order, at their original spacing (divided by ``speed``): by default only what
the mission's sources wrote (:data:`SOURCES`: telemetry, states, camera info, frames, truth, the mission's
origin, terrain and landmarks), never commands, acknowledgements, plans or status (they would act on
today's UAVs), so that the AIIP and the ground segment compute the rest again.

A file that is not MCAP is refused; one cut short (a recorder killed) is replayed up to where it ends,
and said so; channels of another tool (ROS, protobuf) are passed over and counted; a payload that does not
decode is refused, counted and reported as any other. What a file can make the reader hold or do is
bounded (:class:`Reading`): a record's size, a chunk's size once decompressed (checked before, and while,
decompressing), and records of kinds it does not read.
"""

from __future__ import annotations

import functools
import io
import json
import logging
import threading
import time
from collections import Counter
from struct import error as struct_error
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import lz4.frame
import zstandard
from mcap.data_stream import ReadDataStream
from mcap.exceptions import EndOfFile, McapError
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, Message as McapMessage, Schema
from mcap.writer import CompressionType, Writer

from bbcs import codec, keys, messages as m
from bbcs.delivery import Callback
from bbcs.errors import BlackboardError, InvalidKeyError
from bbcs.foxglove_schemas import foxglove_of, schema_of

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
SOURCES = frozenset({keys.KeyKind.TELEMETRY, keys.KeyKind.STATE, keys.KeyKind.CAMERA_INFO, keys.KeyKind.FRAME,
                     keys.KeyKind.FRAME_HEADER,
                     keys.KeyKind.TRUTH, keys.KeyKind.ORIGIN, keys.KeyKind.TERRAIN, keys.KeyKind.LANDMARKS})
"""What :class:`Replayer` puts back by default: the kinds of key the mission's sources write."""
RECORD_LIMIT = 256 * 1024 * 1024
"""The largest record (a message, a compressed chunk) a recording may hold."""
CHUNK_LIMIT = 64 * 1024 * 1024
"""The largest chunk once decompressed (this recorder's are 256 KiB; other tools' a few MiB)."""
UNKNOWN_LIMIT = 100_000
"""Records of kinds this reader does not read (indexes, statistics, another tool's) a file may hold."""


class RecordingFileError(BlackboardError):
    """An MCAP file that cannot be read as a COMETS recording (what and why)."""


# -- recording --------------------------------------------------------------------------

@functools.cache
def _json_schema(model: type) -> bytes:
    """A model's payload schema as the recording's schema record carries it (built once per model)."""
    return json.dumps(codec.payload_schema(model)).encode()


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

    def _schema(self, name: str, encoding: str, data: bytes) -> int:
        if name not in self._schemas:
            self._schemas[name] = self._writer.register_schema(name, encoding, data)
        return self._schemas[name]

    def _channel(self, topic: str, encoding: str, schema: tuple[str, str, bytes]) -> int:
        if topic not in self._channels:
            self._channels[topic] = self._writer.register_channel(topic, encoding, self._schema(*schema))
        return self._channels[topic]

    def _write(self, entry) -> None:
        message = entry.message
        arrival = time.time_ns()
        with self._lock:
            if self._writer is None:
                return
            schema = (message.schema_name, "jsonschema", _json_schema(type(message)))
            channel = self._channel(entry.key, ENCODING, schema)
            self._writer.add_message(channel, arrival, codec.encode(message), entry.time_ns or arrival)
            self.written[message.schema_name] += 1
            if self.foxglove:
                for topic, fox in foxglove_of(message):
                    fox_channel = self._channel(topic, "protobuf", schema_of(type(fox)))
                    self._writer.add_message(fox_channel, arrival, fox.encode(), entry.time_ns or arrival)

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
    was cut short. RecordingFileError for a file that is not MCAP, or that holds more than this reader takes
    (:data:`RECORD_LIMIT`, :data:`CHUNK_LIMIT`, :data:`UNKNOWN_LIMIT`)."""

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        with open(self.path, "rb") as f:
            if f.read(len(MAGIC)) != MAGIC:
                raise RecordingFileError(f"{self.path}: not an MCAP file (it does not start with MCAP's magic)")
        self.passed: Counter[str] = Counter()
        self.truncated = False
        self.unknown = 0

    def messages(self) -> Iterator[Recorded]:
        schemas: dict[int, Schema] = {}
        channels: dict[int, Channel] = {}
        try:
            with open(self.path, "rb") as f:
                for record in self._records(ReadDataStream(f), top=True):
                    if isinstance(record, Schema):
                        schemas[record.id] = record
                    elif isinstance(record, Channel):
                        channels[record.id] = record
                    else:
                        channel = channels.get(record.channel_id)
                        if channel is None or channel.message_encoding != ENCODING:
                            self.passed[channel.message_encoding if channel else "no channel"] += 1
                            continue
                        schema = schemas.get(channel.schema_id)
                        yield Recorded(record.log_time, channel.topic, schema.name if schema else "", record.data)
        except (McapError, EOFError, ValueError, struct_error) as exc:
            self.truncated = True
            log.warning("%s ends early (%s): replayed up to there", self.path, exc)

    def _records(self, stream: ReadDataStream, *, top: bool, end: int | None = None):
        """The schemas, channels and messages of a record stream: the file (``top``), or a chunk's ``end``
        bytes; chunks are opened, every other kind of record skipped and counted. EndOfFile where the file
        stops inside a record (it was cut short)."""
        if top:
            stream.read(len(MAGIC))
        while end is None or stream.count < end:
            opcode, length = stream.read1(), stream.read8()
            if length > RECORD_LIMIT:
                raise RecordingFileError(f"{self.path}: a record of {length} bytes, over the {RECORD_LIMIT}-byte limit")
            body = stream.read(length)
            if len(body) < length:
                if top:
                    raise EndOfFile()
                raise RecordingFileError(f"{self.path}: a chunk ends inside a record (opcode {opcode:#x})")
            record = ReadDataStream(io.BytesIO(body))
            if opcode == Opcode.SCHEMA:
                yield Schema.read(record)
            elif opcode == Opcode.CHANNEL:
                yield Channel.read(record)
            elif opcode == Opcode.MESSAGE:
                yield McapMessage.read(record, length)
            elif opcode == Opcode.CHUNK and top:
                data = self._decompressed(Chunk.read(record))
                yield from self._records(ReadDataStream(io.BytesIO(data)), top=False, end=len(data))
            elif opcode == Opcode.FOOTER and top:
                return
            else:
                self.unknown += 1
                if self.unknown > UNKNOWN_LIMIT:
                    raise RecordingFileError(f"{self.path}: over {UNKNOWN_LIMIT} records of kinds a COMETS recording "
                                             f"does not hold (opcode {opcode:#x}): not read further")

    def _decompressed(self, chunk: Chunk) -> bytes:
        """A chunk's records, decompressed no further than :data:`CHUNK_LIMIT` and than the size it declares."""
        declared = chunk.uncompressed_size
        if declared > CHUNK_LIMIT:
            raise RecordingFileError(f"{self.path}: a chunk of {declared} bytes once decompressed, over the "
                                     f"{CHUNK_LIMIT}-byte limit")
        if chunk.compression == "lz4":
            data = lz4.frame.LZ4FrameDecompressor().decompress(chunk.data, max_length=declared + 1)
        elif chunk.compression == "zstd":
            data = zstandard.ZstdDecompressor().stream_reader(io.BytesIO(chunk.data)).read(declared + 1)
        elif chunk.compression == "":
            data = chunk.data
        else:
            raise RecordingFileError(f"{self.path}: a chunk compressed with {chunk.compression!r}, which this "
                                     "reader does not read (lz4, zstd or none)")
        if len(data) != declared:
            raise RecordingFileError(f"{self.path}: a chunk declares {declared} bytes and holds "
                                     f"{'more' if len(data) > declared else len(data)}")
        return data


class Replayer:
    """Puts a recording's messages back on ``board`` at their original spacing over ``speed``; only keys of
    the ``kinds`` given (None: every key). ``put`` counts what went, ``refused`` what did not decode,
    ``withheld`` what was not to be put back."""

    def __init__(self, board, recording: Path | Reading, *, speed: float = 1.0,
                 kinds: frozenset[keys.KeyKind] | None = SOURCES) -> None:
        if not speed > 0:
            raise ValueError("speed must be positive")
        self.board = board
        self.reading = recording if isinstance(recording, Reading) else Reading(recording)
        self.speed = speed
        self.kinds = kinds
        self.put = 0
        self.refused = 0
        self.withheld: Counter[str] = Counter()
        self._stop = threading.Event()

    def _key(self, recorded: str) -> str | None:
        """The recorded key under this board's mission (a recording replays into any mission), or None when
        it is not one to put back."""
        parts = recorded.split("/", 2)
        if len(parts) < 3 or parts[0] != keys.ROOT:
            return None
        key = f"{keys.ROOT}/{self.board.mission}/{parts[2]}"
        try:
            kind = self.board.parse_key(key).kind
        except InvalidKeyError:
            return key                          # refused, counted and reported by the decoding
        if self.kinds is not None and kind not in self.kinds:
            self.withheld[kind.value] += 1
            return None
        return key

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
        log.log(logging.WARNING if worth_saying else logging.INFO,
                "replayed %d messages of %s (%d refused, not put back: %s, other channels passed over: %s%s)",
                self.put, self.reading.path, self.refused, dict(self.withheld) or "none", passed or "none",
                "; the file ends early" if self.reading.truncated else "")

    def stop(self) -> None:
        self._stop.set()
