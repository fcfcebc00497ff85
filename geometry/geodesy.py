"""The scenario's local ENU frame and WGS84, through pymap3d."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pymap3d


@dataclass(frozen=True)
class LocalFrame:
    """ENU metres about a geodetic origin (WGS84 ellipsoid, heights in metres)."""

    lat_deg: float
    lon_deg: float
    alt_m: float = 0.0

    def to_geodetic(self, enu_m) -> tuple[float, float, float]:
        """(lat_deg, lon_deg, alt_m) of an ENU point (3,)."""
        e, n, u = (float(v) for v in enu_m)
        lat, lon, alt = pymap3d.enu2geodetic(e, n, u, self.lat_deg, self.lon_deg, self.alt_m)
        return float(lat), float(lon), float(alt)

    def to_enu(self, lat_deg: float, lon_deg: float, alt_m: float) -> np.ndarray:
        e, n, u = pymap3d.geodetic2enu(lat_deg, lon_deg, alt_m, self.lat_deg, self.lon_deg, self.alt_m)
        return np.array([e, n, u], dtype=np.float64)

    def enu_m(self, lat_lon_alt) -> np.ndarray:
        """(N, 3) east, north, up metres of (N, 3) (lat deg, lon deg, alt m above the ellipsoid)."""
        points = np.asarray(lat_lon_alt, dtype=np.float64).reshape(-1, 3)
        e, n, u = pymap3d.geodetic2enu(points[:, 0], points[:, 1], points[:, 2], self.lat_deg, self.lon_deg, self.alt_m)
        return np.column_stack([e, n, u])

    def geodetic(self, points_enu_m) -> np.ndarray:
        """(N, 3) (lat deg, lon deg, alt m above the ellipsoid) of (N, 3) east, north, up metres."""
        points = np.asarray(points_enu_m, dtype=np.float64).reshape(-1, 3)
        lat, lon, alt = pymap3d.enu2geodetic(points[:, 0], points[:, 1], points[:, 2], self.lat_deg, self.lon_deg,
                                             self.alt_m)
        return np.column_stack([lat, lon, alt])

    def ground_enu_m(self, lonlat_deg) -> np.ndarray:
        """(N, 2) east, north metres of (N, 2) (lon, lat) degrees taken at the origin's height."""
        lonlat = np.asarray(lonlat_deg, dtype=np.float64).reshape(-1, 2)
        e, n, _ = pymap3d.geodetic2enu(lonlat[:, 1], lonlat[:, 0], np.full(len(lonlat), self.alt_m),
                                       self.lat_deg, self.lon_deg, self.alt_m)
        return np.column_stack([e, n])

    def ground_lonlat_deg(self, points_enu_m) -> np.ndarray:
        """(N, 2) (lon, lat) degrees (GeoJSON order) of (N, 2) east, north metres on the origin's plane."""
        points = np.asarray(points_enu_m, dtype=np.float64).reshape(-1, 2)
        lat, lon, _ = pymap3d.enu2geodetic(points[:, 0], points[:, 1], np.zeros(len(points)),
                                           self.lat_deg, self.lon_deg, self.alt_m)
        return np.column_stack([lon, lat])


def origin_from(telemetry) -> LocalFrame:
    """The mission frame's origin, from a telemetry sample that gives both ENU and WGS84 positions."""
    e, n, u = telemetry.position_enu_m
    lat, lon, alt = pymap3d.enu2geodetic(-e, -n, -u, telemetry.lat_deg, telemetry.lon_deg, telemetry.alt_m)
    frame = LocalFrame(float(lat), float(lon), float(alt))
    for _ in range(3):                       # enu2geodetic is not exactly its own inverse: move the origin by the error
        error = frame.to_enu(telemetry.lat_deg, telemetry.lon_deg, telemetry.alt_m) - np.array([e, n, u])
        lat, lon, alt = pymap3d.enu2geodetic(error[0], error[1], error[2], frame.lat_deg, frame.lon_deg, frame.alt_m)
        frame = LocalFrame(float(lat), float(lon), float(alt))
    return frame
