"""The station's view of the fleet on the blackboard: telemetry, states, frame stamps and presence into a
:class:`.core.fleet.FleetMonitor`, and the presence of every service; ``comets status`` prints them, and
``comets up`` too in a terminal (entry point ``comets.status``)."""

from __future__ import annotations

import threading
import time

from bbcs import keys, messages as m
from bbcs.board import Blackboard
from bbcs.delivery import Callback
from ground_segment.core.fleet import FleetMonitor, FleetParams, UavStatus, services_line, status_table


class FleetWatch:
    """Feeds a FleetMonitor from the blackboard until closed (``with FleetWatch(board) as watch: ...``).

    It follows the frames by their headers (``uav/*/camera/*/header``: their stamps without their pixels).
    ``frames=False`` / ``telemetry=False``: it does not subscribe to those itself; whoever reads them hands
    each one to :meth:`frame_seen` / :meth:`telemetry_seen` (the dashboard, which reads both anyway:
    each sample decoded once)."""

    def __init__(self, board: Blackboard, params: FleetParams = FleetParams(), *, frames: bool = True,
                 telemetry: bool = True) -> None:
        self.board = board
        self.monitor = FleetMonitor(params)
        self._lock = threading.Lock()
        mission = board.mission
        self._subscriptions = [board.subscribe(keys.state(mission, "*"), m.UavState, Callback(self._on_state))]
        if telemetry:
            self._subscriptions.append(board.subscribe(keys.telemetry(mission, "*"), m.Telemetry,
                                                       Callback(lambda e: self.telemetry_seen(e.message))))
        if frames:
            self._subscriptions.append(
                board.subscribe(keys.frame_header(mission, "*", "*"), m.FrameHeader,
                                Callback(lambda e: self.frame_seen(e.message))))
        self.participants: dict[tuple[str, str], bool] = {}       # (role, name): present now
        self._presence = board.watch_presence(self._on_presence)

    def telemetry_seen(self, sample: m.Telemetry) -> None:
        """A telemetry sample arrived now."""
        with self._lock:
            self.monitor.telemetry(sample, time.time_ns())

    def _on_state(self, entry) -> None:
        with self._lock:
            self.monitor.state(entry.message)

    def frame_seen(self, frame: m.Frame | m.FrameHeader) -> None:
        """A frame (or its header) arrived now (its rate and latency)."""
        with self._lock:
            self.monitor.frame(frame.uav, frame.camera, frame.stamp_ns, time.time_ns())

    def _on_presence(self, role: str, name: str, alive: bool) -> None:
        with self._lock:
            self.participants[(role, name)] = alive
            if role == "agent":
                self.monitor.presence(name, alive)

    def services(self) -> dict[tuple[str, str], bool]:
        """Every participant heard of but the agents, (role, name): whether it is present now."""
        with self._lock:
            return {who: alive for who, alive in sorted(self.participants.items()) if who[0] != "agent"}

    def status(self) -> list[UavStatus]:
        with self._lock:
            return self.monitor.status(time.time_ns())

    def table(self) -> str:
        """The fleet's status table and the services line, as ``comets status`` and ``comets up`` print them."""
        return status_table(self.status()) + "\n" + services_line(self.services())

    def close(self) -> None:
        for subscription in self._subscriptions:
            subscription.close()
        self._presence.undeclare()

    def __enter__(self) -> FleetWatch:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
