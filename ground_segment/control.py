"""Commanding a UAV from the station: put a Command on its key (confirmed on a store's disk when a store
runs) and wait for its CommandAck.

``comets command`` and the dashboard both go through :func:`send_command`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

from bbcs import keys, messages as m
from bbcs.board import Blackboard
from bbcs.delivery import Fifo
from bbcs.durable import put_confirmed
from ground_segment.errors import NobodyListens


@dataclass(frozen=True)
class Sent:
    """What became of a command: the agent's acknowledgement (None: none in time) and the stores that have
    the command on disk (none when no store runs)."""

    ack: m.CommandAck | None
    stored_in: tuple[str, ...]


def send_command(board: Blackboard, message: m.Command, wait_s: float = 10.0) -> Sent:
    """Put ``message`` for its UAV, then wait up to ``wait_s`` s for the agent's acknowledgement.

    Raises :class:`NobodyListens` when the UAV's agent is not present (a store subscribes to every key, so
    a subscriber alone says nothing) or does not subscribe to the key, within min(wait_s, 5) s.
    """
    key = keys.command(board.mission, message.uav, message.verb.value)
    with board.subscribe(keys.ack(board.mission, message.uav), m.CommandAck, Fifo(64)) as acks:
        if not (board.wait_for_presence("agent", message.uav, timeout=min(wait_s, 5.0))
                and board.wait_for_subscribers(key, timeout=min(wait_s, 5.0))):
            raise NobodyListens(f"nobody listens on {key}: is {message.uav}'s agent running?")
        stored_in = put_confirmed(board, key, message, wait_s=min(wait_s, 2.0))
        deadline = time.monotonic() + wait_s
        while (left := deadline - time.monotonic()) > 0:
            entry = acks.recv(timeout=left)
            if entry is not None and entry.message.command_id == message.command_id:
                return Sent(entry.message, stored_in)
    return Sent(None, stored_in)
