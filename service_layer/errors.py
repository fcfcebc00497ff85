"""Errors of the service layer.

    ServiceError (ValueError)
    └── FrameRefused   a frame whose image cannot be used (counted and reported by the service that got it)
"""

from __future__ import annotations


class ServiceError(ValueError):
    """Base of the service layer's errors."""


class FrameRefused(ServiceError):
    """A frame whose image cannot be used; the message says why."""
