"""Errors of the ground segment.

    GroundError
    ├── PlanError            a mission that cannot be planned, and why (a ValueError)
    ├── NobodyListens        a command no agent subscribes to: that UAV's agent is not running (a RuntimeError)
    ├── UndisplayableImage   bytes that are not an image OpenCV can decode (a ValueError)
    └── NotWatchable         an image stream the dashboard will not watch: no such kind or camera (a ValueError)
        └── TooManyWatched   it watches as many image streams as it may already
"""

from __future__ import annotations


class GroundError(Exception):
    """Base of the ground segment's errors."""


class PlanError(GroundError, ValueError):
    """A mission that cannot be planned, and why."""


class NobodyListens(GroundError, RuntimeError):
    """No agent subscribes to the command's key: the UAV's agent is not running."""


class UndisplayableImage(GroundError, ValueError):
    """The bytes are not an image OpenCV can decode."""


class NotWatchable(GroundError, ValueError):
    """An image stream the dashboard will not watch: an unknown kind or camera."""


class TooManyWatched(NotWatchable):
    """The dashboard watches as many image streams as it may already."""
