"""Ground control: landmarks of surveyed position, and what their markers look like.

A landmark is a flat square marker on the ground: a white square ``side_m``
across with a black square half as wide at its centre, so that its centre can be
located to a fraction of a pixel from any direction. The simulator paints them;
the geo-location finds them. Landmark files are YAML (or JSON) with a list under
``landmarks``, each with ``name`` and either ``enu_m: [east, north]`` (metres in
the mission's local frame) or ``lat_deg`` and ``lon_deg``; a scenario file is one.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from pydantic import ValidationError

from bbcs.files import read_document
from bbcs.messages import Landmark


def load_landmarks(path: Path) -> list[Landmark]:
    """The landmarks of a YAML or JSON file (a list under ``landmarks``); ValueError with the reason."""
    data = read_document(path)              # FileRefused is a ValueError with the reason
    items = (data or {}).get("landmarks") if isinstance(data, dict) else None
    if not isinstance(items, list):
        raise ValueError(f"{path}: no list under 'landmarks'")
    try:
        return [Landmark.model_validate(item) for item in items]
    except ValidationError as exc:
        raise ValueError(f"{path}: {exc.errors()[0]['msg']} (at {exc.errors()[0]['loc']})") from None


def marker_pattern(side_m: float, resolution_m: float) -> np.ndarray:
    """The marker's reflectance (N, N) float32 in [0, 1] at ``resolution_m`` per pixel, centred."""
    n = max(3, int(round(side_m / resolution_m)))
    coords = (np.arange(n) + 0.5) * side_m / n - side_m / 2
    inner = np.maximum(np.abs(coords)[:, None], np.abs(coords)[None, :]) < side_m / 4
    return np.where(inner, 0.05, 0.95).astype(np.float32)
