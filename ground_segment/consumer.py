"""What the ground segment's consumers share: handing each entry of a subscription to the consumer
until it is told to stop."""

from __future__ import annotations

import threading
from collections.abc import Callable


def handle_until(subscription, handle: Callable[[str, object], object], stop: threading.Event,
                 poll_s: float = 0.5) -> None:
    """Call ``handle(key, message)`` on every entry of ``subscription`` (a FIFO: none is dropped) until
    ``stop`` is set; it is checked at least every ``poll_s`` seconds."""
    while not stop.is_set():
        entry = subscription.recv(timeout=poll_s)
        if entry is not None:
            handle(entry.key, entry.message)
