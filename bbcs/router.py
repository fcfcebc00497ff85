"""The embedded Zenoh router: the default hub of the key space on one machine.

A Python Zenoh session in router mode, listening where it is told
(``tcp/127.0.0.1:7447`` by default). Other processes connect to it as
clients or peers.
"""

from __future__ import annotations

import json
import logging

import zenoh

from bbcs import keys
from bbcs.errors import SessionError
from bbcs.settings import Settings

log = logging.getLogger(__name__)


class Router:
    """Context manager holding a router-mode session and its presence token."""

    def __init__(self, settings: Settings, *, name: str = "router") -> None:
        self.settings = settings
        self.name = keys.validate_segment(name, what="router name")
        self._session: zenoh.Session | None = None
        self._token = None

    @property
    def endpoints(self) -> list[str]:
        config = self.settings.zenoh.to_config(default_mode="router")
        return json.loads(config.get_json("listen/endpoints"))

    def start(self) -> Router:
        config = self.settings.zenoh.to_config(default_mode="router")
        try:
            self._session = zenoh.open(config)
        except Exception as exc:  # zenoh.ZError: the port is taken, a bad endpoint...
            raise SessionError(f"cannot start the router on {self.endpoints}: {exc}") from exc
        self._token = self._session.liveliness().declare_token(keys.alive(self.settings.mission, "router", self.name))
        log.info("router %s listening on %s", self.name, ", ".join(self.endpoints))
        return self

    def stop(self) -> None:
        if self._token is not None:
            self._token.undeclare()
            self._token = None
        if self._session is not None:
            self._session.close()
            self._session = None

    def __enter__(self) -> Router:
        return self.start()

    def __exit__(self, *exc_info: object) -> None:
        self.stop()
