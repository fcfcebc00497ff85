"""The TMS consumer on a real blackboard and the map's export: frames with their geo-references in,
``tms/map`` out, and ``comets tms export`` writing a GeoTIFF (read back with GDAL, through rasterio) and a
PNG with its world file that put each pixel where it is in UTM."""

import subprocess
import sys
import threading

import cv2
import numpy as np
import pymap3d
import pyproj
import pytest
import rasterio

from bbcs import keys, messages as m, testing
from bbcs.delivery import Fifo
from geometry.geodesy import origin_from
from ground_segment.gis_export import utm_epsg
from ground_segment.tms import TmsConsumer

T0 = 10**12


def frame_and_georef(seq: int, east_min: float, colour) -> tuple[m.Frame, m.GeoReference]:
    image = np.zeros((100, 160, 3), np.uint8)
    image[:] = colour
    image[40:60, 70:90] = (255, 255, 255)                 # a white 2 m square centred 8 m east, 5 m south of the corner
    stamp = T0 + seq * 10**9
    frame = m.Frame(stamp_ns=stamp, uav="karma", camera="visual", channel="visual", seq=seq, width_px=160,
                    height_px=100, encoding="jpeg", data=cv2.imencode(".jpg", image)[1].tobytes())
    H = np.array([[0.1, 0, east_min + 0.05], [0, -0.1, 29.95], [0, 0, 1]])     # 16 m x 10 m, pixel centres
    georef = m.GeoReference(stamp_ns=stamp, uav="karma", camera="visual", seq=seq, H_ground_from_image=H,
                            h_cov=np.eye(9) * 1e-12)
    return frame, georef


@pytest.fixture
def stored_map(board_factory, store_factory):
    writer = board_factory("writer")
    store_factory(writer)
    tms = TmsConsumer(board_factory("tms"), extent_m=(0, 0, 40, 40), resolution_m=0.25, period_s=2.0)
    worker = threading.Thread(target=tms.run, daemon=True)
    telemetry = testing.telemetry("karma")
    with writer.subscribe(keys.terrain_map("demo"), m.TerrainMap, Fifo(8)) as maps:
        worker.start()
        assert writer.wait_for_presence("ground", "tms", 20)
        writer.put(keys.telemetry("demo", "karma"), telemetry)
        assert writer.wait_for_subscribers(keys.georef("demo", "karma", "visual"))
        got = None
        for seq in range(12):                               # until the first map: the telemetry may come late
            frame, georef = frame_and_georef(seq, 10.0, (0, 120, 0))
            writer.put(keys.frame("demo", "karma", "visual"), frame)
            writer.put(keys.georef("demo", "karma", "visual"), georef)
            got = got or maps.recv(timeout=0.5)
        got = got or maps.recv(timeout=10)
    tms.stop()
    worker.join(10)
    assert got is not None
    testing.wait_durable(writer, "store", 3)
    return got.message, origin_from(telemetry)


def utm_of(origin, east, north):
    lat, lon, _ = pymap3d.enu2geodetic(east, north, 0.0, origin.lat_deg, origin.lon_deg, origin.alt_m)
    return pyproj.Transformer.from_crs(4326, utm_epsg(origin.lat_deg, origin.lon_deg), always_xy=True).transform(lon, lat)


def export(out, endpoint) -> subprocess.CompletedProcess:
    """``comets tms export --out out`` from the blackboard at ``endpoint``; it must succeed."""
    done = subprocess.run([sys.executable, "-m", "bbcs", "tms", "export", "--out", str(out), "-e", endpoint,
                           "--mode", "client"], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    return done


def test_the_map_holds_the_frames_where_their_geo_references_put_them(stored_map):
    terrain, origin = stored_map
    assert (terrain.width_px, terrain.height_px, terrain.east_min_m, terrain.north_min_m) == (160, 160, 0.0, 0.0)
    assert (terrain.origin_lat_deg, terrain.origin_lon_deg) == pytest.approx((origin.lat_deg, origin.lon_deg))
    image = cv2.imdecode(np.frombuffer(terrain.data, np.uint8), cv2.IMREAD_COLOR)
    seen = cv2.imdecode(np.frombuffer(terrain.coverage_png, np.uint8), cv2.IMREAD_GRAYSCALE) > 0
    rows, cols = np.nonzero(seen)
    assert (cols.min(), cols.max(), rows.min(), rows.max()) == (40, 103, 40, 79)     # east 10-26 m, north 20-30 m
    white = np.argwhere(image.min(axis=2) > 200)
    assert white.mean(axis=0) == pytest.approx([59.5, 71.5], abs=0.5)     # (18 m east, 25 m north): cells 71.5, 59.5


def test_the_geotiff_puts_every_pixel_where_it_is_in_utm(stored_map, endpoint, tmp_path):
    terrain, origin = stored_map
    out = tmp_path / "map.tif"
    done = export(out, endpoint)
    assert f"EPSG:{utm_epsg(origin.lat_deg, origin.lon_deg)}" in done.stdout
    with rasterio.open(out) as tif:
        assert tif.crs.to_epsg() == 32629 and tif.count == 4 and (tif.width, tif.height) == (160, 160)
        for east, north in ((0.0, 40.0), (40.0, 0.0), (17.0, 15.0)):      # pixel corners of the map
            col, row = east / 0.25, (40.0 - north) / 0.25
            x, y = tif.transform @ (col, row)
            assert (x, y) == pytest.approx(utm_of(origin, east, north), abs=0.01)
        alpha = tif.read(4)
        red, green = tif.read(1), tif.read(2)
    assert alpha[60, 68] == 255 and alpha[10, 10] == 0 and alpha.astype(bool).sum() == 64 * 40
    assert green[45, 45] > 100 and red[45, 45] < 30                     # the frame's green where it lies


def test_the_png_comes_with_a_world_file_and_a_projection(stored_map, endpoint, tmp_path):
    terrain, origin = stored_map
    out = tmp_path / "map.png"
    export(out, endpoint)
    a, d, b, e, c, f = (float(v) for v in (tmp_path / "map.pgw").read_text().split())
    x, y = a * 68 + b * 60 + c, d * 68 + e * 60 + f                  # the centre of pixel (68, 60)
    assert (x, y) == pytest.approx(utm_of(origin, 17.125, 24.875), abs=0.01)
    assert "UTM_Zone_29N" in (tmp_path / "map.prj").read_text()
    assert cv2.imread(str(out), cv2.IMREAD_UNCHANGED).shape == (160, 160, 4)


def test_export_refuses_a_format_it_cannot_write(tmp_path):
    done = subprocess.run([sys.executable, "-m", "bbcs", "tms", "export", "--out", str(tmp_path / "map.jpg"),
                           "-e", "tcp/127.0.0.1:1"], capture_output=True, text=True, timeout=60)
    assert done.returncode == 2 and ".tif (GeoTIFF)" in " ".join(done.stderr.split())
