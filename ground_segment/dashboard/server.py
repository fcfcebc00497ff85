"""The dashboard as a station process: a LiveView on the blackboard served by uvicorn until stopped.

Present on the blackboard as ``station/dashboard`` once it listens.
"""

from __future__ import annotations

import errno
import logging
import socket

import uvicorn

from bbcs.board import Blackboard
from ground_segment.dashboard.app import create_app
from ground_segment.dashboard.live import LiveView

log = logging.getLogger(__name__)


class PortInUse(OSError):
    """The dashboard's address is taken by another program."""


def check_port(host: str, port: int) -> None:
    """Raise PortInUse, with what to do, when ``host:port`` cannot be listened on."""
    with socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET) as probe:
        try:
            probe.bind((host, port))
        except OSError as exc:
            if exc.errno == errno.EADDRINUSE:
                raise PortInUse(f"port {port} on {host} is in use: choose another with --dashboard-port "
                                f"(comets up) or --port (comets dashboard)") from None
            raise PortInUse(f"cannot listen on {host}:{port}: {exc.strerror}") from None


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
    """Serves the dashboard of ``board`` on ``host:port``; :meth:`run` blocks until :meth:`stop`."""

    def __init__(self, board: Blackboard, host: str = "127.0.0.1", port: int = 8080) -> None:
        check_port(host, port)
        self.board = board
        self.view = LiveView(board)
        config = uvicorn.Config(create_app(self.view), host=host, port=port, log_level="warning",
                                lifespan="off", ws_max_size=1 << 16)
        self.server = _Server(config, board)
        self.url = f"http://{host}:{port}/"

    def run(self) -> None:
        try:
            self.server.run()
        finally:
            self.view.close()

    def stop(self) -> None:
        self.server.should_exit = True
