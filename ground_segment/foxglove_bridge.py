"""The mission live in Foxglove: `comets foxglove` serves the blackboard over Foxglove's WebSocket protocol
(:mod:`.foxglove_server`, bounded per client), in Foxglove's own schemas, protobuf-encoded
(:mod:`bbcs.foxglove_schemas`):

| topic | schema | from |
|---|---|---|
| ``/<uav>/<camera>/frame``, ``/<uav>/<camera>/stabilised`` | ``foxglove.CompressedImage`` | every camera's frames, stabilised frames |
| ``/<uav>/fix`` | ``foxglove.LocationFix`` | telemetry (the Map panel) |
| ``/tf`` | ``foxglove.FrameTransform`` | telemetry: each UAV's pose in the mission frame (ENU; the UAV's frame x forward, y left, z up) |
| ``/<uav>/trail`` | ``foxglove.PosesInFrame`` | the last ``TRAIL`` positions, once a second (the 3-D panel) |
| ``/ems/front`` | ``foxglove.GeoJSON`` | the fire front, burnt area and spot fires (the Map panel) |
| ``/<uav>/telemetry``, ``/dacle/alarms``, ``/aiip/<uav>/<camera>/tracks`` | the blackboard's own (``Telemetry``, ``Alarm``, ``TrackSet``), JSON | for plots and the raw messages panel |

The server only sends: it offers no client publishing, services or parameters, and listens on
127.0.0.1 unless told otherwise. ``docs/foxglove-layout.json`` opens it all at once. A message is made
only for a channel some client takes.
"""

from __future__ import annotations

import functools
import json
import logging
import threading
from collections import deque

import foxglove.messages as fox

from bbcs import keys, messages as m
from bbcs.delivery import Callback, Ring
from bbcs.foxglove_schemas import MISSION_FRAME, foxglove_of, pose_of, schema_of, stamp
from ground_segment.foxglove_server import FoxgloveServer

log = logging.getLogger(__name__)
TRAIL = 300
"""Positions kept in each UAV's trail."""


class FoxgloveBridge:
    """Serves the blackboard's mission (``board``) to Foxglove on ``host``:``port`` until :meth:`stop`
    (``server_options``: :class:`~.foxglove_server.FoxgloveServer`'s bounds)."""

    def __init__(self, board, *, host: str = "127.0.0.1", port: int = 8765, **server_options) -> None:
        self.board = board
        self.server = FoxgloveServer(name=f"COMETS-Z {board.mission}", host=host, port=port, **server_options)
        self.sent = 0
        self._channels: dict[str, int | None] = {}
        self._trails: dict[str, deque] = {}
        self._lock = threading.Lock()
        self._stop = threading.Event()

    @property
    def port(self) -> int:
        return self.server.port

    def _channel(self, topic: str, encoding: str, schema: tuple[str, str, bytes]) -> int | None:
        with self._lock:
            if topic not in self._channels:
                name, schema_encoding, data = schema
                self._channels[topic] = self.server.add_channel(topic, encoding, name, data, schema_encoding)
            return self._channels[topic]

    def _send(self, topic: str, encoding: str, schema: tuple[str, str, bytes], make, stamp_ns: int) -> None:
        """Send ``make()`` (the message's bytes) on ``topic``, if a client takes it."""
        channel = self._channel(topic, encoding, schema)
        if channel is not None and self.server.subscribed(channel):
            self.server.publish(channel, stamp_ns, make())
            self.sent += 1

    def _on_entry(self, entry) -> None:
        message = entry.message
        stamp_ns = getattr(message, "stamp_ns", 0) or entry.time_ns
        try:
            for topic, made in foxglove_of(message):
                self._send(topic, "protobuf", schema_of(type(made)), made.encode, stamp_ns)
            if isinstance(message, m.Telemetry):
                self._raw(f"/{message.uav}/telemetry", message)
                self._trail(message)
            elif isinstance(message, m.Alarm):
                self._raw("/dacle/alarms", message)
            elif isinstance(message, m.TrackSet):
                self._raw(f"/aiip/{message.uav}/{message.camera}/tracks", message)
        except Exception:                                  # one message's failure never ends the bridge
            log.exception("foxglove: %s could not be sent", entry.key)

    def _raw(self, topic: str, message) -> None:
        schema = (message.schema_name, "jsonschema", _json_schema(type(message)))
        self._send(topic, "json", schema, lambda: message.model_dump_json().encode(), message.stamp_ns)

    def _trail(self, telemetry: m.Telemetry) -> None:
        with self._lock:
            trail = self._trails.setdefault(telemetry.uav, deque(maxlen=TRAIL))
            due = not trail or telemetry.stamp_ns - trail[-1][0] >= 1e9
            if due:
                trail.append((telemetry.stamp_ns, pose_of(telemetry)))
                poses = [p for _, p in trail]
        if due:
            self._send(f"/{telemetry.uav}/trail", "protobuf", schema_of(fox.PosesInFrame),
                       lambda: fox.PosesInFrame(timestamp=stamp(telemetry.stamp_ns), frame_id=MISSION_FRAME,
                                                poses=poses).encode(), telemetry.stamp_ns)

    def run(self) -> None:
        self.server.start()
        mission = self.board.mission
        rings = [self.board.subscribe(s, None, Ring(8)) for s in (keys.frame(mission, "*", "*"),
                                                                   keys.stabilised(mission, "*", "*"))]
        for selector in (keys.telemetry(mission, "*"), keys.front(mission), keys.alarm(mission, "*"),
                         keys.tracks(mission, "*", "*")):
            self.board.subscribe(selector, None, Callback(self._on_entry))
        threads = [threading.Thread(target=self._drain, args=(ring,), daemon=True, name="foxglove-images")
                   for ring in rings]
        for thread in threads:
            thread.start()
        log.info("foxglove: serving mission %s on ws://%s:%d", mission, self.server.host, self.server.port)
        self._stop.wait()
        for ring in rings:
            ring.close()
        for thread in threads:
            thread.join(5)
        self.server.stop()
        log.info("foxglove: %d messages sent, %d clients refused, %d closed for not reading", self.sent,
                 self.server.refused, self.server.closed_slow)

    def _drain(self, ring) -> None:
        """Images from a ring (the newest kept when Foxglove's client is slower than the cameras)."""
        while (entry := ring.recv()) is not None:
            self._on_entry(entry)

    def stop(self) -> None:
        self._stop.set()


@functools.cache
def _json_schema(model: type) -> bytes:
    """A model's JSON schema (its JSON form), built once per model."""
    return json.dumps(model.model_json_schema(mode="serialization")).encode()
