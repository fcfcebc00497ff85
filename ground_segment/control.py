"""Commanding a UAV from the station: put a Command on its key and wait for its CommandAck.

``comets command`` and the dashboard both go through :func:`send_command`.
"""

from __future__ import annotations

import time

from bbcs import keys, messages as m
from bbcs.board import Blackboard
from bbcs.delivery import Fifo


class NobodyListens(RuntimeError):
    """No agent subscribes to the command's key: the UAV's agent is not running."""


def send_command(board: Blackboard, message: m.Command, wait_s: float = 10.0) -> m.CommandAck | None:
    """Put ``message`` for its UAV and return the agent's acknowledgement, or None after ``wait_s`` s.

    Raises :class:`NobodyListens` when no agent subscribes to the command's key within min(wait_s, 5) s.
    """
    key = keys.command(board.mission, message.uav, message.verb.value)
    with board.subscribe(keys.ack(board.mission, message.uav), m.CommandAck, Fifo(64)) as acks:
        if not board.wait_for_subscribers(key, timeout=min(wait_s, 5.0)):
            raise NobodyListens(f"nobody listens on {key}: is {message.uav}'s agent running?")
        board.put(key, message)
        deadline = time.monotonic() + wait_s
        while (left := deadline - time.monotonic()) > 0:
            entry = acks.recv(timeout=left)
            if entry is not None and entry.message.command_id == message.command_id:
                return entry.message
    return None
