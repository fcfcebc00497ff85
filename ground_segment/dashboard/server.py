"""The dashboard as a station process: a LiveView on the blackboard served by uvicorn until stopped.

Present on the blackboard as ``station/dashboard`` once it listens.
"""

from __future__ import annotations

import logging
import secrets
import socket

import uvicorn

from bbcs.board import Blackboard
from bbcs.endpoints import PortInUse, check_listen
from ground_segment.dashboard.app import create_app
from ground_segment.dashboard.guard import allowed_hosts, is_loopback
from ground_segment.dashboard.live import LiveView

log = logging.getLogger(__name__)


class _Server(uvicorn.Server):
    """uvicorn's server, announcing itself on the blackboard once it listens."""

    def __init__(self, config: uvicorn.Config, board: Blackboard) -> None:
        super().__init__(config)
        self.board = board

    async def startup(self, sockets=None) -> None:
        await super().startup(sockets)
        if self.started:
            self.board.declare_presence("station", "dashboard")


class DashboardServer:
    """Serves the dashboard of ``board`` on ``host:port``; :meth:`run` blocks until :meth:`stop`.

    Beyond loopback, commands need ``token`` (a new random one when not given); ``url`` carries it
    (``#token=...``: the page reads it there, and it never travels to the server in the address)."""

    def __init__(self, board: Blackboard, host: str = "127.0.0.1", port: int = 8080, *,
                 allow_hosts: tuple[str, ...] = (), token: str | None = None) -> None:
        check_listen(host, port, flag="--dashboard-port (comets up) or --port (comets dashboard)")
        self.board = board
        self.view = LiveView(board)
        self.token = None if is_loopback(host) else (token or secrets.token_urlsafe(18))
        config = uvicorn.Config(create_app(self.view, hosts=allowed_hosts(host, port, allow_hosts), token=self.token),
                                host=host, port=port, log_level="warning", lifespan="off", ws_max_size=1 << 16,
                                limit_concurrency=64)
        self.server = _Server(config, board)
        shown = socket.getfqdn() if host in ("0.0.0.0", "::") else host
        self.url = f"http://{shown}:{port}/" + (f"#token={self.token}" if self.token else "")

    def run(self) -> None:
        try:
            self.server.run()
        finally:
            self.view.close()

    def stop(self) -> None:
        self.server.should_exit = True
