"""Delivery quality per message kind: priority, congestion control, size class.

The original BBCS guaranteed bandwidth to telemetry and commands; here Zenoh
priorities give them precedence over frames. Streams of images may be dropped
under congestion (readers keep the newest in a ring); telemetry, commands and
derived results block instead, so they are never dropped silently.
"""

from __future__ import annotations

from dataclasses import dataclass

import zenoh


@dataclass(frozen=True)
class Qos:
    priority: zenoh.Priority
    congestion: zenoh.CongestionControl
    express: bool = False
    bulky: bool = False
    """Bulky payloads (images) get their own, shorter history bound in the store."""
    stream: bool = False
    """A camera's stream at its frame rate: the store keeps on disk at most one sample of a key per its
    ``frame_interval_s`` (the latest value is always the newest)."""


COMMAND = Qos(zenoh.Priority.REAL_TIME, zenoh.CongestionControl.BLOCK, express=True)
TELEMETRY = Qos(zenoh.Priority.INTERACTIVE_HIGH, zenoh.CongestionControl.BLOCK, express=True)
RESULT = Qos(zenoh.Priority.DATA, zenoh.CongestionControl.BLOCK)
IMAGE_STREAM = Qos(zenoh.Priority.DATA_LOW, zenoh.CongestionControl.DROP, bulky=True, stream=True)
IMAGE_RESULT = Qos(zenoh.Priority.DATA_LOW, zenoh.CongestionControl.BLOCK, bulky=True)
HEADER_STREAM = Qos(zenoh.Priority.DATA, zenoh.CongestionControl.DROP, express=True, stream=True)
"""A frame's header: ahead of its frame (a higher priority, unbatched), thinned in the store as its frames."""

BY_SCHEMA: dict[str, Qos] = {
    "Command": COMMAND,
    "CommandAck": COMMAND,
    "Telemetry": TELEMETRY,
    "UavState": TELEMETRY,
    "WorkerBeat": TELEMETRY,
    "Frame": IMAGE_STREAM,
    "FrameHeader": HEADER_STREAM,
    "StabilisedFrame": IMAGE_STREAM,
    "TerrainMap": IMAGE_RESULT,
    "TerrainModel": IMAGE_RESULT,
}


def for_schema(schema_name: str) -> Qos:
    """The delivery quality of a schema (derived results by default)."""
    return BY_SCHEMA.get(schema_name, RESULT)
