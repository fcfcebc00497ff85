"""The mission live in Foxglove: `comets foxglove` serves the blackboard over Foxglove's WebSocket protocol
(the foxglove-sdk server), in Foxglove's own schemas, JSON-encoded:

| topic | schema | from |
|---|---|---|
| ``/<uav>/<camera>/frame``, ``/<uav>/<camera>/stabilised`` | ``foxglove.CompressedImage`` | every camera's frames, stabilised frames |
| ``/<uav>/fix`` | ``foxglove.LocationFix`` | telemetry (the Map panel) |
| ``/tf`` | ``foxglove.FrameTransform`` | telemetry: each UAV's pose in the mission frame (ENU; the UAV's frame x forward, y left, z up) |
| ``/<uav>/trail`` | ``foxglove.PosesInFrame`` | the last ``TRAIL`` positions, once a second (the 3-D panel) |
| ``/ems/front`` | ``foxglove.GeoJSON`` | the fire front, burnt area and spot fires (the Map panel) |
| ``/<uav>/telemetry``, ``/dacle/alarms``, ``/aiip/<uav>/<camera>/tracks`` | the blackboard's own (``Telemetry``, ``Alarm``, ``TrackSet``) | for plots and the raw messages panel |

The server only sends: it offers no client publishing, services or parameters, and listens on
127.0.0.1 unless told otherwise. ``docs/foxglove-layout.json`` opens it all at once.
"""

from __future__ import annotations

import json
import logging
import math
import threading
from collections import deque

import foxglove

from bbcs import keys, messages as m
from bbcs.delivery import Callback, Ring
from bbcs.recording import FOXGLOVE_SCHEMAS, foxglove_of, foxglove_time, json_schema

log = logging.getLogger(__name__)
TRAIL = 300
"""Positions kept in each UAV's trail."""

_VECTOR = {"type": "object", "properties": {k: {"type": "number"} for k in "xyz"}}
_QUATERNION = {"type": "object", "properties": {k: {"type": "number"} for k in "xyzw"}}
_POSE = {"type": "object", "properties": {"position": _VECTOR, "orientation": _QUATERNION}}
LIVE_SCHEMAS = {
    **FOXGLOVE_SCHEMAS,
    "foxglove.FrameTransform": {"type": "object", "properties": {
        "timestamp": FOXGLOVE_SCHEMAS["foxglove.LocationFix"]["properties"]["timestamp"],
        "parent_frame_id": {"type": "string"}, "child_frame_id": {"type": "string"},
        "translation": _VECTOR, "rotation": _QUATERNION}},
    "foxglove.PosesInFrame": {"type": "object", "properties": {
        "timestamp": FOXGLOVE_SCHEMAS["foxglove.LocationFix"]["properties"]["timestamp"],
        "frame_id": {"type": "string"}, "poses": {"type": "array", "items": _POSE}}},
}
MISSION_FRAME = "mission"


def quaternion(telemetry: m.Telemetry) -> dict:
    """The UAV's attitude as a rotation of its x-forward, y-left, z-up frame in ENU (x, y, z, w): heading
    (clockwise from north) about up, then pitch (nose up) and roll (right wing down)."""
    yaw = math.radians(90.0 - telemetry.yaw_deg)
    pitch, roll = -math.radians(telemetry.pitch_deg), math.radians(telemetry.roll_deg)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    return {"w": cr * cp * cy + sr * sp * sy, "x": sr * cp * cy - cr * sp * sy,
            "y": cr * sp * cy + sr * cp * sy, "z": cr * cp * sy - sr * sp * cy}


def pose_of(telemetry: m.Telemetry) -> dict:
    e, n, u = telemetry.position_enu_m
    return {"position": {"x": e, "y": n, "z": u}, "orientation": quaternion(telemetry)}


class FoxgloveBridge:
    """Serves the blackboard's mission (``board``) to Foxglove on ``host``:``port`` until :meth:`stop`."""

    def __init__(self, board, *, host: str = "127.0.0.1", port: int = 8765) -> None:
        self.board = board
        self.host, self.port = host, port
        self.server = None
        self.sent = 0
        self._channels: dict[str, foxglove.Channel] = {}
        self._trails: dict[str, deque] = {}
        self._lock = threading.Lock()
        self._stop = threading.Event()

    def _channel(self, topic: str, schema_name: str, schema: dict) -> foxglove.Channel:
        with self._lock:
            channel = self._channels.get(topic)
            if channel is None:
                channel = self._channels[topic] = foxglove.Channel(
                    topic, schema=foxglove.Schema(name=schema_name, encoding="jsonschema",
                                                  data=json.dumps(schema).encode()), message_encoding="json")
            return channel

    def _send(self, topic: str, schema_name: str, schema: dict, body: dict, stamp_ns: int) -> None:
        self._channel(topic, schema_name, schema).log(body, log_time=stamp_ns)
        self.sent += 1

    def _on_entry(self, entry) -> None:
        message = entry.message
        stamp = getattr(message, "stamp_ns", 0) or entry.time_ns
        try:
            for topic, schema_name, body in foxglove_of(message):
                self._send(topic, schema_name, LIVE_SCHEMAS[schema_name], body, stamp)
            if isinstance(message, m.Telemetry):
                self._telemetry(message)
            elif isinstance(message, m.Alarm):
                self._raw("/dacle/alarms", message)
            elif isinstance(message, m.TrackSet):
                self._raw(f"/aiip/{message.uav}/{message.camera}/tracks", message)
        except Exception:                                  # one message's failure never ends the bridge
            log.exception("foxglove: %s could not be sent", entry.key)

    def _raw(self, topic: str, message) -> None:
        self._send(topic, message.schema_name, json_schema(type(message)), message.model_dump(mode="json"),
                   message.stamp_ns)

    def _telemetry(self, telemetry: m.Telemetry) -> None:
        self._raw(f"/{telemetry.uav}/telemetry", telemetry)
        pose = pose_of(telemetry)
        self._send("/tf", "foxglove.FrameTransform", LIVE_SCHEMAS["foxglove.FrameTransform"], {
            "timestamp": foxglove_time(telemetry.stamp_ns), "parent_frame_id": MISSION_FRAME,
            "child_frame_id": telemetry.uav, "translation": pose["position"], "rotation": pose["orientation"]},
            telemetry.stamp_ns)
        with self._lock:
            trail = self._trails.setdefault(telemetry.uav, deque(maxlen=TRAIL))
            due = not trail or telemetry.stamp_ns - trail[-1][0] >= 1e9
            if due:
                trail.append((telemetry.stamp_ns, pose))
                poses = [p for _, p in trail]
        if due:
            self._send(f"/{telemetry.uav}/trail", "foxglove.PosesInFrame", LIVE_SCHEMAS["foxglove.PosesInFrame"], {
                "timestamp": foxglove_time(telemetry.stamp_ns), "frame_id": MISSION_FRAME, "poses": poses},
                telemetry.stamp_ns)

    def run(self) -> None:
        self.server = foxglove.start_server(name=f"COMETS-Z {self.board.mission}", host=self.host, port=self.port)
        self.port = self.server.port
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
        log.info("foxglove: serving mission %s on ws://%s:%d", mission, self.host, self.port)
        self._stop.wait()
        for ring in rings:
            ring.close()
        for thread in threads:
            thread.join(5)
        self.server.stop()
        log.info("foxglove: %d messages sent", self.sent)

    def _drain(self, ring) -> None:
        """Images from a ring (the newest kept when Foxglove's client is slower than the cameras)."""
        while (entry := ring.recv()) is not None:
            self._on_entry(entry)

    def stop(self) -> None:
        self._stop.set()
