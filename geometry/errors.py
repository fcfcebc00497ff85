"""Errors of the shared geometry.

    GeometryError (ValueError)
    ├── ElevationFileError   an elevation file (GeoTIFF, LAS/LAZ) that cannot be used (names it and why)
    └── RecordingError       a recorded image whose pixels, pose or camera cannot be read
"""

from __future__ import annotations

from bbcs.errors import BlackboardError


class GeometryError(ValueError):
    """Base of the geometry's errors."""


class ElevationFileError(GeometryError, BlackboardError):
    """An elevation file that cannot be used: ``str`` names the file and the problem (a BlackboardError too:
    a command that reads one fails cleanly with it)."""


class RecordingError(GeometryError):
    """A recorded image that cannot be read (unreadable, no pose, no camera)."""
