"""Errors of the UAV agents.

    AgentError
    ├── ScenarioError   a scenario file or field that cannot be used (names both)
    └── ReplayError     a recorded frame or folder that cannot be replayed (also a
                        geometry.errors.RecordingError, as what geometry.recorded cannot read)
"""

from __future__ import annotations

from geometry.errors import RecordingError


class AgentError(Exception):
    """Base of the agents' errors."""


class ScenarioError(AgentError, ValueError):
    """A scenario that cannot be used: ``where`` names the file and/or field."""

    def __init__(self, where: str, reason: str) -> None:
        self.where = where
        self.reason = reason
        super().__init__(f"{where}: {reason}")


class ReplayError(AgentError, RecordingError):
    """A recorded frame that cannot be replayed (unreadable, no pose, ...)."""
