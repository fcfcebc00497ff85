"""Elevation files read into the mission frame (geometry.dem), and geo-location on a real terrain: the
dji_brighton photos located on the OpenDroneMap point cloud of the place."""

import numpy as np
import pytest

from aiip_services import locating
from evaluation.overlap import agreement, correspondences
from geometry.dem import ElevationFileError, read_elevation
from geometry.geodesy import LocalFrame
from geometry.ground import Plane
from tests.conftest import SHARED_DATA

BRIGHTON = SHARED_DATA / "dji_brighton"
FRAME = LocalFrame(40.1160, -8.2470, 800.0)


def write_tif(path, heights, crs="EPSG:32629", left=None, top=None, resolution_m=5.0, nodata=None):
    import rasterio
    from pyproj import Transformer
    from rasterio.transform import from_origin

    if left is None:
        x0, y0 = Transformer.from_crs("EPSG:4326", crs, always_xy=True).transform(FRAME.lon_deg, FRAME.lat_deg)
        left, top = x0 - heights.shape[1] * resolution_m / 2, y0 + heights.shape[0] * resolution_m / 2
    with rasterio.open(path, "w", driver="GTiff", width=heights.shape[1], height=heights.shape[0], count=1,
                       dtype="float32", crs=crs, nodata=nodata,
                       transform=from_origin(left, top, resolution_m, resolution_m)) as out:
        out.write(heights.astype(np.float32), 1)
    return path


def test_a_geotiff_s_heights_come_into_the_mission_frame_with_its_holes_and_the_geoid(tmp_path):
    heights = np.full((40, 40), 812.0)
    heights[:5, :5] = -9999.0                                   # the file's no-data value
    path = write_tif(tmp_path / "dem.tif", heights, nodata=-9999.0)
    ground = read_elevation(path, FRAME)
    assert ground.height_at(np.array([[0.0, 0.0]]))[0] == pytest.approx(12.0, abs=0.05)   # 812 m, the origin 800 m
    assert np.isnan(ground.up_m).any() and np.nanmax(ground.up_m) < 12.1                  # no-data is a hole
    offset = read_elevation(path, FRAME, vertical_offset_m=55.0)                           # geoid 55 m above the ellipsoid
    assert offset.height_at(np.array([[0.0, 0.0]]))[0] == pytest.approx(67.0, abs=0.05)


@pytest.mark.parametrize("case, expected", [
    ("missing", "no such file"),
    ("text", "not an elevation file this program reads"),
    ("garbage tif", "not a readable GeoTIFF"),
    ("no crs", "declares no coordinate system"),
    ("elsewhere", "does not cover the mission area"),
    ("garbage laz", "not a readable LAS/LAZ point cloud"),
])
def test_a_bad_elevation_file_is_refused_with_its_name_and_the_reason(tmp_path, case, expected):
    import rasterio

    path = tmp_path / {"text": "dem.csv", "garbage laz": "cloud.laz"}.get(case, "dem.tif")
    if case == "text":
        path.write_text("east,north,up\n0,0,1\n")
    elif case in ("garbage tif", "garbage laz"):
        path.write_bytes(b"II*\x00" + b"\x00" * 64 if case == "garbage tif" else b"LASF" + b"\x01" * 64)
    elif case == "no crs":
        with rasterio.open(path, "w", driver="GTiff", width=4, height=4, count=1, dtype="float32") as out:
            out.write(np.zeros((4, 4), np.float32), 1)
    elif case == "elsewhere":
        write_tif(path, np.zeros((10, 10)), left=500_000.0, top=1_000_000.0)   # in UTM 29N, at 9 deg north
    with pytest.raises(ElevationFileError) as refused:
        read_elevation(path, FRAME)
    assert expected in str(refused.value) and str(path) in str(refused.value)


@pytest.mark.skipif(not (BRIGHTON / "model.laz").exists(), reason=f"real test data not present at {BRIGHTON}")
@pytest.mark.parametrize("first, second", [("DJI_0019.JPG", "DJI_0020.JPG"), ("DJI_0020.JPG", "DJI_0021.JPG")])
def test_two_overlapping_real_photos_locate_the_same_features_alike_on_the_point_cloud(first, second):
    """No surveyed points: the same feature, located from each photo's own GPS and attitude, lands in one
    place within the stated uncertainty; on the terrain nearer than on the take-off point's plane (whose
    error is the parallax of everything not at its height)."""
    a, b = BRIGHTON / "images" / first, BRIGHTON / "images" / second
    view_a = locating.from_photo(a, None, 3.0, 2.0)
    view_b = locating.from_photo(b, None, 3.0, 2.0, frame=view_a.frame)
    pa, pb = correspondences(a, b)
    terrain = read_elevation(BRIGHTON / "model.laz", view_a.frame)
    on_terrain, on_plane = agreement(view_a, view_b, pa, pb, terrain), agreement(view_a, view_b, pa, pb, Plane())
    assert on_terrain.features >= 80 and on_terrain.located >= 0.9 * on_terrain.features
    assert on_terrain.within_ellipses >= 0.95 and on_plane.within_ellipses >= 0.95
    assert np.median(on_terrain.distance_m) < np.median(on_plane.distance_m)
    assert np.median(on_terrain.distance_m) < 1.0
