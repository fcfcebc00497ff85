"""Who may use the dashboard: the page's own origin, and with a token beyond loopback.

A web page open in the operator's browser can send requests to ``http://127.0.0.1:8080`` (and, after DNS
rebinding, under a name of its own): without these checks it could fly the UAVs. So, for every HTTP
request and WebSocket handshake:

- the ``Host`` header must name this dashboard (``allowed_hosts``: the address it listens on; for
  loopback, ``127.0.0.1``, ``localhost`` and ``[::1]``; beyond it, this machine's names too, and any
  given with ``--allow-host``), else 421;
- an ``Origin`` header, when the browser sends one, must be ``http(s)://`` one of those hosts, else 403;
- a request body (a command) has a ``Content-Length`` of at most :data:`MAX_BODY_BYTES`, else 411 or 413;
- when the dashboard is served beyond loopback, ``POST /api/command`` also needs the dashboard's token
  (``X-Comets-Token``; the page takes it from the address ``comets dashboard`` prints, ``#token=...``),
  else 401.

Refusals are counted under ``errors/dashboard`` (kind ``refused_request``).
"""

from __future__ import annotations

import ipaddress
import json
import secrets
import socket
from collections.abc import Callable, Iterable

LOOPBACK_NAMES = ("127.0.0.1", "localhost", "::1")
TOKEN_HEADER = b"x-comets-token"
MAX_BODY_BYTES = 256 * 1024


def is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def allowed_hosts(host: str, port: int, extra: Iterable[str] = ()) -> frozenset[str]:
    """The ``Host`` header values (``name:port``, lower case) that reach this dashboard on ``host:port``."""
    names = set(LOOPBACK_NAMES) | {host}
    if not is_loopback(host):
        names |= {socket.gethostname(), socket.getfqdn()}
    names |= set(extra)
    return frozenset(f"[{n}]:{port}".lower() if ":" in n else f"{n}:{port}".lower() for n in names if n
                     and n not in ("0.0.0.0", "::"))


class Guard:
    """ASGI middleware: checks Host, Origin and (``token`` given) the command token; ``refused(reason)`` is
    called for each refusal."""

    def __init__(self, app, *, hosts: frozenset[str], token: str | None,
                 refused: Callable[[str], None] = lambda reason: None) -> None:
        self.app = app
        self.hosts = hosts
        self.origins = frozenset(f"{scheme}://{h}" for h in hosts for scheme in ("http", "https"))
        self.token = token
        self.refused = refused

    async def __call__(self, scope, receive, send) -> None:
        if scope["type"] not in ("http", "websocket"):
            return await self.app(scope, receive, send)
        headers = {name: value for name, value in scope["headers"]}
        host = headers.get(b"host", b"").decode("latin-1").lower()
        origin = headers.get(b"origin", b"").decode("latin-1").lower()
        status, reason = 0, ""
        if host not in self.hosts:
            status, reason = 421, f"Host {host[:80]!r} is not this dashboard's"
        elif origin and origin not in self.origins:
            status, reason = 403, f"Origin {origin[:80]!r} may not use this dashboard"
        elif scope["type"] == "http" and scope["method"] not in ("GET", "HEAD"):
            status, reason = self._check_body(headers)
            if not status and self.token is not None and \
                    not secrets.compare_digest(headers.get(TOKEN_HEADER, b""), self.token.encode()):
                status, reason = 401, "commands need the dashboard's token (X-Comets-Token)"
        if not status:
            return await self.app(scope, receive, send)
        self.refused(reason)
        if scope["type"] == "websocket":
            await send({"type": "websocket.close", "code": 1008})   # before accepting: the handshake gets 403
            return
        body = json.dumps({"detail": reason}).encode()
        await send({"type": "http.response.start", "status": status,
                    "headers": [(b"content-type", b"application/json"), (b"content-length", str(len(body)).encode())]})
        await send({"type": "http.response.body", "body": body})

    @staticmethod
    def _check_body(headers: dict[bytes, bytes]) -> tuple[int, str]:
        length = headers.get(b"content-length")
        if length is None:
            return (411, "a request body needs a Content-Length") if b"transfer-encoding" in headers else (0, "")
        if not length.isdigit() or int(length) > MAX_BODY_BYTES:
            return 413, f"request bodies are at most {MAX_BODY_BYTES} bytes"
        return 0, ""
