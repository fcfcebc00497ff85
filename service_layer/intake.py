"""A process's subscriptions: one per key expression, whatever the number of its services that read it; each
sample decoded once (its message, and a frame's image through the host's
:class:`~service_layer.pictures.Pictures`) and handed to every service that reads it.

Reads that carry a UAV's frames or per-frame results, of services whose instances share the UAVs, are
subscribed per UAV this process serves (every UAV's while its instances are alone, so that a UAV that
declares no presence is served too): the other instances' frames never reach it. The UAVs' telemetry,
camera info and commands reach every instance. Camera info (rare) is routed on Zenoh's own thread, before
the frames it describes; the rest on the subscription's thread.
"""

from __future__ import annotations

import logging
import threading
from collections import defaultdict
from functools import partial

from bbcs.board import Entry
from bbcs.delivery import Callback

log = logging.getLogger(__name__)


class Intake:
    """The subscriptions of ``services`` (StreamService instances on one board) until :meth:`close`."""

    def __init__(self, board, services: list) -> None:
        self.board = board
        self.services = list(services)
        self.routes: dict[str, list] = defaultdict(list)
        """Key expression -> the services that read it (subscribed once)."""
        self.per_frame: dict[str, list] = defaultdict(list)
        """Read with its ``{uav}`` left (its camera given) -> the services that take it per UAV they serve."""
        for service in self.services:
            for read in service.reads:
                if service.shared and service.per_frame(read):
                    self.per_frame[read.format(uav="{uav}", camera=service.camera)].append(service)
                else:
                    self.routes[service.selector(read)].append(service)
        self.received = 0
        self._changed = threading.Event()
        self._closed = threading.Event()
        self._subscriptions: dict[str, list] = {}

    def start(self) -> None:
        for selector, services in self.routes.items():
            self.board.subscribe(selector, None, Callback(partial(self._route, services, False),
                                                          direct=selector.endswith("/info")))
        if self.per_frame:
            self._follow()
            threading.Thread(target=self._following, name="intake-share", daemon=True).start()

    def _route(self, services: list, per_frame: bool, entry: Entry) -> None:
        self.received += 1
        uav = entry.message.uav if per_frame else None
        for service in services:
            if service.stopping or (uav is not None and service.share is not None and not service.share.owns(uav)):
                continue
            try:
                service.route(entry)
            except Exception:                              # one service's failure is not the others'
                log.exception("%s: routing %s failed", service.name, entry.key)
                service.skipped["internal error (see the log)"] += 1

    # -- per-UAV subscriptions of shared services --------------------------------------

    def shares_changed(self) -> None:
        """The members or the UAVs present changed: follow what this process serves now."""
        self._changed.set()

    def _wanted(self) -> set[str]:
        shares = {s.share for services in self.per_frame.values() for s in services if s.share is not None}
        if not shares or all(share.members == {share.instance} for share in shares):
            return {"*"}
        return {uav for share in shares for uav in share.uavs if share.owns(uav)}

    def _follow(self) -> None:
        wanted = self._wanted()
        for uav in set(self._subscriptions) - wanted:
            for subscription in self._subscriptions.pop(uav):
                self.board.disown(subscription)
        for uav in wanted - set(self._subscriptions):
            self._subscriptions[uav] = [
                self.board.subscribe(services[0].selector(read, uav), None,
                                     Callback(partial(self._route, services, True)), admit=self._admit)
                for read, services in self.per_frame.items()]

    def _admit(self, key: str) -> bool:
        """Whether a per-frame sample is of a UAV one of the services serves (asked before it is decoded)."""
        return any(s.share is None or s.share.owns_key(key) for services in self.per_frame.values() for s in services)

    def _following(self) -> None:
        while not self._closed.is_set():
            self._changed.wait()
            self._changed.clear()
            if not self._closed.is_set():
                self._follow()

    def close(self) -> None:
        self._closed.set()
        self._changed.set()
