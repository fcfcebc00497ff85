"""A client of Foxglove's WebSocket protocol as the Foxglove app is one (no project code): it subscribes to
topics by name and decodes protobuf messages with the schemas the server advertises."""

from __future__ import annotations

import base64
import json
import struct
import time

from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from websockets.sync.client import connect

SUBPROTOCOL = "foxglove.websocket.v1"


def protobuf_class(name: str, file_descriptor_set: bytes):
    """The protobuf message class of a schema as MCAP and Foxglove carry it (a FileDescriptorSet)."""
    pool = descriptor_pool.DescriptorPool()
    for file in descriptor_pb2.FileDescriptorSet.FromString(file_descriptor_set).file:
        pool.Add(file)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(name))


def connected(port: int, timeout: float = 30.0, **options):
    """A protocol connection to the server on ``port``, retried while the server is starting."""
    deadline = time.monotonic() + timeout
    while True:
        try:
            return connect(f"ws://127.0.0.1:{port}", subprotocols=[SUBPROTOCOL], open_timeout=5, **options)
        except OSError:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.2)                               # polling a server that is starting


def first_messages(ws, wanted: set[str], timeout: float = 30.0) -> dict[str, object]:
    """The first message of each ``wanted`` topic, decoded (protobuf by its schema, JSON as JSON)."""
    channels: dict[int, dict] = {}
    by_subscription: dict[int, dict] = {}
    got: dict[str, object] = {}
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and len(got) < len(wanted):
        frame = ws.recv(timeout=max(0.1, deadline - time.monotonic()))
        if isinstance(frame, str):
            message = json.loads(frame)
            if message["op"] == "advertise":
                for channel in message["channels"]:
                    if channel["topic"] in wanted and channel["id"] not in channels:
                        channels[channel["id"]] = channel
                        subscription = len(by_subscription) + 1
                        by_subscription[subscription] = channel
                        ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                            {"id": subscription, "channelId": channel["id"]}]}))
        elif frame[0] == 1:                               # message data: op, subscription, log time, payload
            subscription, _ = struct.unpack_from("<IQ", frame, 1)
            channel = by_subscription[subscription]
            if channel["topic"] in got:
                continue
            if channel["encoding"] == "protobuf":
                kind = protobuf_class(channel["schemaName"], base64.b64decode(channel["schema"]))
                got[channel["topic"]] = kind.FromString(frame[13:])
            else:
                got[channel["topic"]] = json.loads(frame[13:])
    return got
