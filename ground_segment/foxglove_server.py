"""A server of Foxglove's WebSocket protocol (``foxglove.websocket.v1``, send-only), bounded in all it holds.

Foxglove's own server (foxglove-sdk) keeps up to 1024 messages per client and does not bound its clients:
five clients that never read grew it to 2 GB in 20 s (images of 1 MB at 10 Hz), and connections aborted
in numbers left it growing and refusing handshakes. The protocol is small (a JSON ``serverInfo`` and
``advertise``, ``subscribe``/``unsubscribe`` from the client, binary message frames: opcode 1, the
subscription id, a timestamp, the payload), so it is served here on the ``websockets`` library, with:

- at most ``max_clients`` clients (more get HTTP 503), each a queue of at most ``client_bytes`` bytes:
  when a message does not fit, the oldest data messages are dropped (counted), never the protocol's own;
- a client that takes nothing for ``stall_s`` while messages wait for it is closed (a reader that stopped
  reading, a connection gone without a word), as is one that does not answer pings (``ping_s``), or does
  not finish its handshake within ``open_timeout_s``;
- only the Origins given (browsers' pages; a native client sends none) and small client messages (64 KiB);
  no client publishing, services or parameters, no compression.

:meth:`publish` may be called from any thread; the server runs its own event loop on a thread of its own.
"""

from __future__ import annotations

import asyncio
import base64
import json
import logging
import struct
import threading
import time
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field
from http import HTTPStatus

from websockets.asyncio.server import Server, ServerConnection, serve
from websockets.exceptions import ConnectionClosed

log = logging.getLogger(__name__)
SUBPROTOCOL = "foxglove.websocket.v1"
MESSAGE_DATA = 0x01
MAX_CHANNELS = 1024
"""Channels the server advertises at most (topics come from UAV and camera names: bounded)."""
FOXGLOVE_ORIGINS = ("https://app.foxglove.dev", "https://studio.foxglove.dev")
"""The pages of Foxglove's web app, which connect from a browser."""


@dataclass
class Advertised:
    id: int
    topic: str
    encoding: str
    schema_name: str
    schema: str
    schema_encoding: str

    def as_json(self) -> dict:
        return {"id": self.id, "topic": self.topic, "encoding": self.encoding, "schemaName": self.schema_name,
                "schema": self.schema, "schemaEncoding": self.schema_encoding}


@dataclass(eq=False)
class Client:
    """One connection: its subscriptions and what waits to be sent to it (bounded by bytes)."""

    connection: ServerConnection
    name: str
    subscriptions: dict[int, int] = field(default_factory=dict)
    """channel id -> the client's subscription id."""
    queue: deque = field(default_factory=deque)
    """(is_data, frame, size): a frame is a str (JSON) or a tuple of bytes (one binary message)."""
    queued_bytes: int = 0
    dropped: int = 0
    sent: int = 0
    waiting_since: float | None = None
    """When it last had nothing waiting or took something (monotonic); None while nothing waits."""
    wake: asyncio.Event = field(default_factory=asyncio.Event)


class FoxgloveServer:
    """Serves channels to Foxglove clients on ``host``:``port`` (0: any free port) until :meth:`stop`."""

    def __init__(self, *, name: str, host: str = "127.0.0.1", port: int = 8765, max_clients: int = 16,
                 client_bytes: int = 8 * 2**20, stall_s: float = 10.0, ping_s: float = 10.0,
                 open_timeout_s: float = 10.0, origins: Sequence[str] = FOXGLOVE_ORIGINS) -> None:
        self.name, self.host, self.port = name, host, port
        self.max_clients, self.client_bytes, self.stall_s = max_clients, client_bytes, stall_s
        self.ping_s, self.open_timeout_s = ping_s, open_timeout_s
        self.origins = [None, *origins]
        self.refused = 0
        """Connections refused: too many clients."""
        self.closed_slow = 0
        """Clients closed for taking nothing while messages waited."""
        self._channels: dict[int, Advertised] = {}
        self._clients: set[Client] = set()
        self._lock = threading.Lock()
        self._loop: asyncio.AbstractEventLoop | None = None
        self._server: Server | None = None
        self._thread: threading.Thread | None = None
        self._started = threading.Event()
        self._failed: BaseException | None = None

    # -- lifecycle -----------------------------------------------------------------

    def start(self) -> FoxgloveServer:
        """Listen (the port chosen is then ``port``); OSError when it cannot."""
        self._thread = threading.Thread(target=self._run, name="foxglove-server", daemon=True)
        self._thread.start()
        self._started.wait()
        if self._failed is not None:
            raise self._failed
        return self

    def _run(self) -> None:
        self._loop = asyncio.new_event_loop()
        try:
            self._loop.run_until_complete(self._main())
        finally:
            self._started.set()
            self._loop.close()

    async def _main(self) -> None:
        try:
            self._server = await serve(
                self._serve, self.host, self.port, subprotocols=[SUBPROTOCOL], origins=self.origins,
                process_request=self._admit, compression=None, max_size=64 * 1024, max_queue=4,
                open_timeout=self.open_timeout_s, ping_interval=self.ping_s, ping_timeout=self.ping_s,
                close_timeout=2, write_limit=64 * 1024)
        except OSError as exc:
            self._failed = exc
            return
        self.port = self._server.sockets[0].getsockname()[1]
        self._started.set()
        watch = asyncio.create_task(self._watch())
        await self._server.wait_closed()
        watch.cancel()

    def stop(self) -> None:
        if self._loop is None or self._server is None:
            return
        self._loop.call_soon_threadsafe(self._server.close)
        self._thread.join(10)

    @property
    def clients(self) -> int:
        return len(self._clients)

    # -- channels --------------------------------------------------------------------

    def add_channel(self, topic: str, encoding: str, schema_name: str, schema: bytes | str,
                    schema_encoding: str) -> int | None:
        """A channel (advertised to every client at once), or None when MAX_CHANNELS exist. A binary
        ``schema`` (protobuf's FileDescriptorSet) is sent in base64, as the protocol has it."""
        if isinstance(schema, bytes):
            schema = base64.b64encode(schema).decode("ascii")
        with self._lock:
            if len(self._channels) >= MAX_CHANNELS:
                return None
            channel = Advertised(len(self._channels) + 1, topic, encoding, schema_name, schema, schema_encoding)
            self._channels[channel.id] = channel
            clients = list(self._clients)
        advertise = json.dumps({"op": "advertise", "channels": [channel.as_json()]})
        for client in clients:
            self._enqueue(client, advertise, data=False)
        return channel.id

    def subscribed(self, channel_id: int) -> bool:
        """Whether any client takes the channel now (a message for nobody need not be made)."""
        return any(channel_id in client.subscriptions for client in list(self._clients))

    def publish(self, channel_id: int, log_time_ns: int, payload: bytes) -> None:
        """Send one message of a channel to every client subscribed to it (from any thread)."""
        for client in list(self._clients):
            subscription = client.subscriptions.get(channel_id)
            if subscription is not None:
                header = struct.pack("<BIQ", MESSAGE_DATA, subscription, log_time_ns)
                self._enqueue(client, (header, payload), data=True)

    # -- each client ------------------------------------------------------------------

    def _enqueue(self, client: Client, frame, *, data: bool) -> None:
        size = len(frame) if isinstance(frame, str) else sum(len(part) for part in frame)
        with self._lock:
            while data and client.queued_bytes + size > self.client_bytes and self._drop_oldest_data(client):
                pass
            if data and client.queued_bytes + size > self.client_bytes:
                client.dropped += 1                        # larger than the whole queue: not sent
                return
            was_empty = not client.queue
            client.queue.append((data, frame, size))
            client.queued_bytes += size
            if was_empty:
                client.waiting_since = time.monotonic()
        if was_empty and self._loop is not None:
            self._loop.call_soon_threadsafe(client.wake.set)

    @staticmethod
    def _drop_oldest_data(client: Client) -> bool:
        for i, (data, _, size) in enumerate(client.queue):
            if data:
                del client.queue[i]
                client.queued_bytes -= size
                client.dropped += 1
                return True
        return False

    def _admit(self, connection: ServerConnection, request):
        """At most ``max_clients`` connections; the others get 503 before their handshake ends."""
        if len(self._clients) >= self.max_clients:
            self.refused += 1
            return connection.respond(HTTPStatus.SERVICE_UNAVAILABLE,
                                      f"this Foxglove server takes at most {self.max_clients} clients\n")
        return None

    async def _serve(self, connection: ServerConnection) -> None:
        if connection.subprotocol != SUBPROTOCOL:
            await connection.close(1002, f"this server speaks {SUBPROTOCOL} only")
            return
        client = Client(connection, f"{connection.remote_address}")
        with self._lock:
            if len(self._clients) >= self.max_clients:       # several finished their handshakes at once
                self.refused += 1
                refused = True
            else:
                self._clients.add(client)
                refused = False
                channels = [c.as_json() for c in self._channels.values()]
        if refused:
            await connection.close(1013, "too many clients")
            return
        self._enqueue(client, json.dumps({"op": "serverInfo", "name": self.name, "capabilities": [],
                                          "sessionId": str(time.time_ns())}), data=False)
        self._enqueue(client, json.dumps({"op": "advertise", "channels": channels}), data=False)
        writer = asyncio.create_task(self._write(client))
        log.info("foxglove: client %s connected (%d clients)", client.name, len(self._clients))
        try:
            async for text in connection:
                self._on_request(client, text)
        except ConnectionClosed:
            pass
        finally:
            with self._lock:
                self._clients.discard(client)
                client.queue.clear()
                client.queued_bytes = 0
            writer.cancel()
            log.info("foxglove: client %s gone (%d sent, %d dropped)", client.name, client.sent, client.dropped)

    def _on_request(self, client: Client, text) -> None:
        """A client's subscribe or unsubscribe (anything else: ignored, said in a status message)."""
        try:
            request = json.loads(text) if isinstance(text, str) else None
            op = request.get("op") if isinstance(request, dict) else None
            if op == "subscribe":
                for item in request["subscriptions"][:MAX_CHANNELS]:
                    if int(item["channelId"]) in self._channels:
                        client.subscriptions[int(item["channelId"])] = int(item["id"]) & 0xFFFFFFFF
            elif op == "unsubscribe":
                gone = {int(i) for i in request["subscriptionIds"][:MAX_CHANNELS]}
                client.subscriptions = {c: s for c, s in client.subscriptions.items() if s not in gone}
            else:
                raise ValueError(f"this server takes subscribe and unsubscribe only, not {op!r}")
        except (ValueError, KeyError, TypeError) as exc:
            self._enqueue(client, json.dumps({"op": "status", "level": 1, "message": str(exc)[:200]}), data=False)

    async def _write(self, client: Client) -> None:
        connection = client.connection
        try:
            while True:
                await client.wake.wait()
                with self._lock:
                    if not client.queue:
                        client.wake.clear()
                        client.waiting_since = None
                        continue
                    _, frame, size = client.queue.popleft()
                    client.queued_bytes -= size
                await connection.send(frame if isinstance(frame, str) else list(frame))
                client.sent += 1
                client.waiting_since = time.monotonic() if client.queue else None
        except ConnectionClosed:
            pass

    async def _watch(self) -> None:
        """Close the clients that take nothing while messages wait for them."""
        while True:
            await asyncio.sleep(min(1.0, self.stall_s / 4))
            now = time.monotonic()
            for client in list(self._clients):
                since = client.waiting_since
                if since is not None and now - since > self.stall_s:
                    self.closed_slow += 1
                    log.warning("foxglove: client %s took nothing for %.0f s: closed (%d messages dropped)",
                                client.name, self.stall_s, client.dropped)
                    with self._lock:
                        self._clients.discard(client)
                        client.queue.clear()
                        client.queued_bytes = 0
                    client.connection.transport.abort()
