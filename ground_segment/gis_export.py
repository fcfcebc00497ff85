"""The terrain map as GIS files: a GeoTIFF (RGBA, alpha where the ground was seen) or a PNG with its
world file (``.pgw``) and projection (``.prj``), in the UTM zone of the mission's origin (WGS84).

The mosaic lies on the mission's local ENU plane; over a few hundred metres that plane and UTM differ
by a rotation (the grid convergence) and a scale, so the map's affine transform into UTM is fitted by
least squares over a grid of its pixels, each taken ENU → WGS84 (pymap3d) → UTM (pyproj). The largest
residual of the fit is reported (millimetres over a 400 m map).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import pymap3d
import pyproj

from bbcs import messages as m


@dataclass(frozen=True)
class Georeferenced:
    """An RGBA raster (H, W, 4) uint8 with its affine (a, b, c, d, e, f): x = a·col + b·row + c,
    y = d·col + e·row + f for pixel corners, in the CRS of ``epsg``; ``fit_error_m`` the largest residual."""

    rgba: np.ndarray
    affine: tuple[float, float, float, float, float, float]
    epsg: int
    fit_error_m: float


def utm_epsg(lat_deg: float, lon_deg: float) -> int:
    """The EPSG code of the WGS84 UTM zone holding a point."""
    zone = int((lon_deg + 180) // 6) % 60 + 1
    return (32600 if lat_deg >= 0 else 32700) + zone


def decode_map(terrain: m.TerrainMap) -> np.ndarray:
    """The map as RGBA (H, W, 4) uint8: alpha 255 where the ground was seen."""
    bgr = cv2.imdecode(np.frombuffer(terrain.data, np.uint8), cv2.IMREAD_COLOR)
    if bgr is None or bgr.shape[:2] != (terrain.height_px, terrain.width_px):
        raise ValueError("the terrain map's image does not decode to its stated size")
    alpha = np.full(bgr.shape[:2], 255, np.uint8)
    if terrain.coverage_png is not None:
        coverage = cv2.imdecode(np.frombuffer(terrain.coverage_png, np.uint8), cv2.IMREAD_GRAYSCALE)
        if coverage is None or coverage.shape != bgr.shape[:2]:
            raise ValueError("the terrain map's coverage does not decode to the map's size")
        alpha = np.where(coverage > 0, 255, 0).astype(np.uint8)
    return np.dstack([cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), alpha])


def georeference(terrain: m.TerrainMap, samples: int = 9) -> Georeferenced:
    """The map in UTM: its RGBA raster and the affine fitted over ``samples``² pixel corners."""
    epsg = utm_epsg(terrain.origin_lat_deg, terrain.origin_lon_deg)
    to_utm = pyproj.Transformer.from_crs(4326, epsg, always_xy=True)
    cols, rows = np.meshgrid(np.linspace(0, terrain.width_px, samples), np.linspace(0, terrain.height_px, samples))
    cols, rows = cols.ravel(), rows.ravel()
    r = terrain.resolution_m_per_px
    north_max = terrain.north_min_m + terrain.height_px * r
    east, north = terrain.east_min_m + cols * r, north_max - rows * r
    lat, lon, _ = pymap3d.enu2geodetic(east, north, np.zeros_like(east), terrain.origin_lat_deg,
                                       terrain.origin_lon_deg, terrain.origin_alt_m)
    x, y = to_utm.transform(lon, lat)
    A = np.column_stack([cols, rows, np.ones_like(cols)])
    (a, b, c), *_ = np.linalg.lstsq(A, x, rcond=None)
    (d, e, f), *_ = np.linalg.lstsq(A, y, rcond=None)
    error = float(np.hypot(A @ (a, b, c) - x, A @ (d, e, f) - y).max())
    return Georeferenced(decode_map(terrain), (a, b, c, d, e, f), epsg, error)


def write_geotiff(terrain: m.TerrainMap, path: Path) -> Georeferenced:
    """Write the map as a deflate-compressed RGBA GeoTIFF in UTM."""
    import rasterio
    from rasterio.transform import Affine

    geo = georeference(terrain)
    a, b, c, d, e, f = geo.affine
    with rasterio.open(path, "w", driver="GTiff", width=terrain.width_px, height=terrain.height_px, count=4,
                       dtype="uint8", crs=f"EPSG:{geo.epsg}", transform=Affine(a, b, c, d, e, f),
                       photometric="RGB", compress="deflate") as out:
        out.write(np.moveaxis(geo.rgba, 2, 0))
        out.colorinterp = [rasterio.enums.ColorInterp.red, rasterio.enums.ColorInterp.green,
                           rasterio.enums.ColorInterp.blue, rasterio.enums.ColorInterp.alpha]
    return geo


def write_png_world(terrain: m.TerrainMap, path: Path) -> Georeferenced:
    """Write the map as an RGBA PNG with its world file (``.pgw``: the affine of pixel centres) and
    ``.prj`` (the CRS as ESRI WKT) beside it."""
    geo = georeference(terrain)
    a, b, c, d, e, f = geo.affine
    if not cv2.imwrite(str(path), cv2.cvtColor(geo.rgba, cv2.COLOR_RGBA2BGRA)):
        raise OSError(f"could not write {path}")
    centre_x, centre_y = c + 0.5 * a + 0.5 * b, f + 0.5 * d + 0.5 * e
    path.with_suffix(".pgw").write_text("\n".join(f"{v:.6f}" for v in (a, d, b, e, centre_x, centre_y)) + "\n")
    path.with_suffix(".prj").write_text(pyproj.CRS.from_epsg(geo.epsg).to_wkt("WKT1_ESRI"))
    return geo


WRITERS = {".tif": write_geotiff, ".tiff": write_geotiff, ".png": write_png_world}


def export(terrain: m.TerrainMap, path: Path) -> Georeferenced:
    """Write the map to ``path``: GeoTIFF for .tif/.tiff, PNG with world file for .png."""
    writer = WRITERS.get(path.suffix.lower())
    if writer is None:
        raise ValueError(f"cannot write {path.name}: the map is exported as .tif (GeoTIFF) or .png (with a world file)")
    return writer(terrain, path)
