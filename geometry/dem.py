"""Elevation files read into the mission's ground (:class:`geometry.ground.Elevation`): a GeoTIFF digital
elevation model (rasterio) or a point cloud (LAS/LAZ, laspy), in any coordinate system they declare.

The file's heights are taken for ellipsoidal (WGS84) heights, as GPS gives them; a model in another
vertical datum (a geoid: SRTM, most national DEMs) needs ``vertical_offset_m``, the geoid's height above
the ellipsoid there (e.g. +50 m in much of Portugal), which is added to every height. Cells are sampled
on a north-up grid of the mission's ENU frame: a GeoTIFF bilinearly, a point cloud by the median height
of its points in each cell, holes of up to two cells filled from their neighbours; the rest is no data.

Every problem is an :class:`ElevationFileError` that names the file and what is wrong with it.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pymap3d

from geometry.errors import ElevationFileError
from geometry.geodesy import LocalFrame
from geometry.ground import Elevation

MAX_CELLS = 4_000_000
"""The largest grid read (2000 × 2000 cells): a coarser resolution is chosen for larger areas."""
MAX_POINTS = 50_000_000


def read_elevation(path: Path, frame: LocalFrame, *, extent_m: tuple[float, float, float, float] | None = None,
                   within_m: tuple[float, float, float, float] | None = None, resolution_m: float | None = None,
                   vertical_offset_m: float = 0.0) -> Elevation:
    """The ground of an elevation file in the mission frame about ``frame``: over ``extent_m`` (east_min,
    north_min, east_max, north_max; default: the file's own footprint, clipped to ``within_m`` when given)
    at ``resolution_m`` (default: the file's, or 1 m for a point cloud), at most :data:`MAX_CELLS` cells."""
    path = Path(path)
    if not path.is_file():
        raise ElevationFileError(f"{path}: no such file")
    suffix = path.suffix.lower()
    if suffix in (".las", ".laz"):
        return _point_cloud(path, frame, extent_m, within_m, resolution_m, vertical_offset_m)
    if suffix in (".tif", ".tiff", ".dem", ".img", ".vrt"):
        return _raster(path, frame, extent_m, within_m, resolution_m, vertical_offset_m)
    raise ElevationFileError(f"{path}: not an elevation file this program reads (GeoTIFF .tif, or LAS/LAZ)")


def _grid(extent_m, resolution_m: float) -> tuple[np.ndarray, np.ndarray, float]:
    """Cell centres (east (W,), north (H,), north first row highest) of the extent, and the resolution used."""
    e0, n0, e1, n1 = extent_m
    if not (e1 > e0 and n1 > n0):
        raise ValueError("the extent must have east_max > east_min and north_max > north_min")
    cells = (e1 - e0) * (n1 - n0) / resolution_m ** 2
    if cells > MAX_CELLS:
        resolution_m *= float(np.sqrt(cells / MAX_CELLS))
    east = e0 + (np.arange(max(2, int(np.ceil((e1 - e0) / resolution_m)))) + 0.5) * resolution_m
    north = n1 - (np.arange(max(2, int(np.ceil((n1 - n0) / resolution_m)))) + 0.5) * resolution_m
    return east, north, resolution_m


def _to_enu_up(frame: LocalFrame, lat: np.ndarray, lon: np.ndarray, height: np.ndarray) -> np.ndarray:
    """The mission frame's up (m) of geodetic points (lat, lon deg, ellipsoidal height m)."""
    _, _, up = pymap3d.geodetic2enu(lat, lon, height, frame.lat_deg, frame.lon_deg, frame.alt_m)
    return np.asarray(up, np.float64)


def _clipped(extent_m, within_m, path: Path):
    if within_m is None:
        return extent_m
    e0, n0, e1, n1 = max(extent_m[0], within_m[0]), max(extent_m[1], within_m[1]), \
        min(extent_m[2], within_m[2]), min(extent_m[3], within_m[3])
    if e1 <= e0 or n1 <= n0:
        raise ElevationFileError(f"{path}: covers nothing within the range of the camera")
    return e0, n0, e1, n1


def _raster(path: Path, frame: LocalFrame, extent_m, within_m, resolution_m, offset_m: float) -> Elevation:
    import rasterio
    from pyproj import Transformer

    try:
        with rasterio.open(path) as dataset:
            if dataset.crs is None:
                raise ElevationFileError(f"{path}: declares no coordinate system: its heights cannot be placed")
            band = dataset.read(1, masked=True).astype(np.float64)
            heights = np.where(np.ma.getmaskarray(band), np.nan, np.ma.getdata(band))
            transform, crs, bounds = dataset.transform, dataset.crs, dataset.bounds
            pixel_m = abs(transform.a) * (1.0 if crs.is_projected else 111_000.0)
    except ElevationFileError:
        raise
    except Exception as exc:                       # rasterio's own errors: not a raster, truncated...
        raise ElevationFileError(f"{path}: not a readable GeoTIFF ({str(exc)[:200]})") from None
    to_file = Transformer.from_crs("EPSG:4326", crs, always_xy=True)
    if extent_m is None:                           # the file's footprint, in the mission frame
        corners_lon, corners_lat = Transformer.from_crs(crs, "EPSG:4326", always_xy=True).transform(
            [bounds.left, bounds.right, bounds.right, bounds.left], [bounds.bottom, bounds.bottom, bounds.top, bounds.top])
        en = np.array([frame.to_enu(la, lo, frame.alt_m)[:2] for la, lo in zip(corners_lat, corners_lon)])
        extent_m = _clipped((en[:, 0].min(), en[:, 1].min(), en[:, 0].max(), en[:, 1].max()), within_m, path)
    east, north, resolution_m = _grid(extent_m, resolution_m or max(pixel_m, 0.1))
    E, N = np.meshgrid(east, north)
    lat, lon, _ = pymap3d.enu2geodetic(E, N, np.zeros_like(E), frame.lat_deg, frame.lon_deg, frame.alt_m)
    x, y = to_file.transform(lon, lat)
    x, y, inverse = np.asarray(x), np.asarray(y), ~transform
    col, row = inverse.a * x + inverse.b * y + inverse.c, inverse.d * x + inverse.e * y + inverse.f
    sampled = _bilinear(heights, np.asarray(row) - 0.5, np.asarray(col) - 0.5)
    if not np.isfinite(sampled).any():
        raise ElevationFileError(f"{path}: does not cover the mission area ({', '.join(f'{v:.0f}' for v in extent_m)} "
                                 "m east, north) with data")
    up = _to_enu_up(frame, lat, lon, sampled + offset_m)
    return Elevation(up.astype(np.float32), float(east[0] - resolution_m / 2), float(north[0] + resolution_m / 2),
                     resolution_m, str(path))


def _bilinear(grid: np.ndarray, row: np.ndarray, col: np.ndarray) -> np.ndarray:
    h, w = grid.shape
    inside = (row >= 0) & (row <= h - 1) & (col >= 0) & (col <= w - 1)
    r0 = np.clip(np.floor(row), 0, h - 2).astype(int)
    c0 = np.clip(np.floor(col), 0, w - 2).astype(int)
    fr, fc = np.clip(row - r0, 0, 1), np.clip(col - c0, 0, 1)
    value = ((1 - fr) * ((1 - fc) * grid[r0, c0] + fc * grid[r0, c0 + 1])
             + fr * ((1 - fc) * grid[r0 + 1, c0] + fc * grid[r0 + 1, c0 + 1]))
    return np.where(inside, value, np.nan)


def _point_cloud(path: Path, frame: LocalFrame, extent_m, within_m, resolution_m, offset_m: float) -> Elevation:
    import laspy
    from pyproj import Transformer

    try:
        with laspy.open(path) as reader:
            header = reader.header
            if header.point_count > MAX_POINTS:
                raise ElevationFileError(f"{path}: {header.point_count} points, over the {MAX_POINTS} this reads")
            crs = header.parse_crs()
            cloud = reader.read()
    except ElevationFileError:
        raise
    except Exception as exc:                       # laspy's errors: not LAS, truncated, no LAZ backend...
        raise ElevationFileError(f"{path}: not a readable LAS/LAZ point cloud ({str(exc)[:200]})") from None
    if crs is None:
        raise ElevationFileError(f"{path}: declares no coordinate system: its points cannot be placed")
    if len(cloud.x) == 0:
        raise ElevationFileError(f"{path}: holds no points")
    lon, lat = Transformer.from_crs(crs, "EPSG:4326", always_xy=True).transform(np.asarray(cloud.x), np.asarray(cloud.y))
    e, n, up = pymap3d.geodetic2enu(lat, lon, np.asarray(cloud.z) + offset_m, frame.lat_deg, frame.lon_deg,
                                    frame.alt_m)
    e, n, up = (np.asarray(v, np.float64) for v in (e, n, up))
    if extent_m is None:
        extent_m = _clipped((float(e.min()), float(n.min()), float(e.max()), float(n.max())), within_m, path)
    east, north, resolution_m = _grid(extent_m, resolution_m or 1.0)
    col = np.floor((e - (east[0] - resolution_m / 2)) / resolution_m).astype(np.int64)
    row = np.floor(((north[0] + resolution_m / 2) - n) / resolution_m).astype(np.int64)
    inside = (col >= 0) & (col < len(east)) & (row >= 0) & (row < len(north))
    if not inside.any():
        raise ElevationFileError(f"{path}: no point in the mission area ({', '.join(f'{v:.0f}' for v in extent_m)} "
                                 "m east, north)")
    cell = row[inside] * len(east) + col[inside]
    order = np.lexsort((up[inside], cell))
    cell, heights = cell[order], up[inside][order]
    starts = np.r_[0, np.flatnonzero(np.diff(cell)) + 1]
    counts = np.diff(np.r_[starts, len(cell)])
    grid = np.full(len(east) * len(north), np.nan)
    grid[cell[starts]] = heights[starts + counts // 2]           # each cell's median height
    return Elevation(_fill_holes(grid.reshape(len(north), len(east))).astype(np.float32),
                     float(east[0] - resolution_m / 2), float(north[0] + resolution_m / 2), resolution_m, str(path))


def _fill_holes(grid: np.ndarray, reach: int = 2) -> np.ndarray:
    """Cells without data within ``reach`` cells of data: the mean of their neighbours with data."""
    import cv2

    filled = grid.copy()
    for _ in range(reach):
        known = np.isfinite(filled)
        if known.all():
            break
        sums = cv2.blur(np.where(known, filled, 0.0), (3, 3), borderType=cv2.BORDER_CONSTANT)
        weights = cv2.blur(known.astype(np.float64), (3, 3), borderType=cv2.BORDER_CONSTANT)
        with np.errstate(invalid="ignore", divide="ignore"):
            mean = sums / weights
        filled = np.where(~known & (weights > 0), mean, filled)
    return filled
