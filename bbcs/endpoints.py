"""Network addresses: Zenoh endpoints (``tcp/127.0.0.1:7447``, ``tls/host:7447``) and local ports.

Zenoh says "Unable to connect" both when nothing listens and when the router refuses the client (a
wrong password, a certificate it does not trust). :func:`why_refused` tells the two apart by trying a
plain TCP connection first, so the user is told what to fix.
"""

from __future__ import annotations

import errno
import socket


class PortInUse(OSError):
    """An address this program should listen on is taken, or cannot be listened on."""


def host_port(endpoint: str) -> tuple[str, int] | None:
    """(host, port) of a ``tcp/``, ``tls/`` or ``quic/`` endpoint (its ``#``/``?`` options dropped); None
    for other kinds or a malformed one."""
    kind, sep, address = endpoint.partition("/")
    if not sep or kind not in ("tcp", "tls", "quic", "udp"):
        return None
    address = address.split("#", 1)[0].split("?", 1)[0]
    host, sep, port = address.rpartition(":")
    if not sep or not port.isdigit():
        return None
    return host.strip("[]"), int(port)


def reachable(endpoint: str, timeout_s: float = 1.0) -> bool | None:
    """Whether something accepts a TCP connection at ``endpoint`` (None: not a TCP endpoint)."""
    address = host_port(endpoint)
    if address is None or endpoint.startswith(("udp/", "quic/")):
        return None
    try:
        with socket.create_connection(address, timeout=timeout_s):
            return True
    except OSError:
        return False


def why_refused(endpoints: list[str], *, user: str | None, tls: bool) -> str:
    """What most likely kept a client from joining routers at ``endpoints``: nothing listens there, or
    the router refused it (credentials, certificates)."""
    answered = [e for e in endpoints if reachable(e)]
    if not answered:
        return (f"no router answers at {', '.join(endpoints)} (nothing accepts connections there): is it "
                "running? (`comets router`, or `comets up`)")
    causes = ([f"a wrong user name or password for user {user!r}"] if user else
              ["no user and password (COMETS_ZENOH__USER, COMETS_ZENOH__PASSWORD) where it requires them"])
    causes.append("a certificate it does not trust, or the wrong ca.pem (COMETS_ZENOH__TLS)" if tls else
                  "TLS it requires (a tls/ endpoint and COMETS_ZENOH__TLS)")
    return f"the router at {answered[0]} refused this client: {' or '.join(causes)}?"


def check_listen(host: str, port: int, *, flag: str = "--port") -> None:
    """Raise :class:`PortInUse`, saying what to do, when ``host:port`` cannot be listened on now."""
    with socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET) as probe:
        try:
            probe.bind((host, port))
        except OSError as exc:
            if exc.errno == errno.EADDRINUSE:
                raise PortInUse(f"port {port} on {host} is in use: choose another with {flag}") from None
            raise PortInUse(f"cannot listen on {host}:{port}: {exc.strerror}") from None
