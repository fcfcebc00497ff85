"""`comets aiip homography` as a user runs it."""

import json
import subprocess
import sys

import cv2
import numpy as np
import pytest

from aiip_core.homography import corner_error_px
from tests.aiip_core.test_homography import textured
from tests.conftest import SHARED_DATA

GRAF = SHARED_DATA / "graf"


def comets(*args):
    return subprocess.run([sys.executable, "-m", "bbcs", *args], capture_output=True, text=True, timeout=120)


@pytest.mark.skipif(not GRAF.exists(), reason=f"real test data not present at {GRAF}")
def test_homography_json_on_graf():
    done = comets("aiip", "homography", str(GRAF / "img1.png"), str(GRAF / "img2.png"), "--json")
    assert done.returncode == 0, done.stderr
    out = json.loads(done.stdout)
    assert set(out) >= {"H_b_from_a", "inliers", "matches", "ms"}
    assert out["inliers"] <= out["matches"] and out["inliers"] >= 50 and out["ms"] > 0
    assert corner_error_px(np.array(out["H_b_from_a"]), np.loadtxt(GRAF / "H1to2p"), 800, 640) < 1.5


def test_no_homography_exits_1_with_the_reason(tmp_path):
    cv2.imwrite(str(tmp_path / "a.png"), textured(4))
    cv2.imwrite(str(tmp_path / "blank.png"), np.zeros((480, 640), np.uint8))
    done = comets("aiip", "homography", str(tmp_path / "blank.png"), str(tmp_path / "a.png"), "--json")
    assert done.returncode == 1 and done.stdout == "" and "too few stable blocks" in done.stderr
    (tmp_path / "bad.png").write_bytes(b"not an image")
    done = comets("aiip", "homography", str(tmp_path / "bad.png"), str(tmp_path / "a.png"))
    assert done.returncode == 2 and "cannot read" in done.stderr


def test_stabilise_a_folder_writes_frames_and_homographies(tmp_path):
    base = textured(6, (600, 800))
    folder = tmp_path / "in"
    folder.mkdir()
    shifts = [(0, 0), (12, -5), (25, 4), (8, 9)]
    for i, (dx, dy) in enumerate(shifts):
        M = np.float32([[1, 0, dx], [0, 1, dy]])
        cv2.imwrite(str(folder / f"f{i:02d}.png"), cv2.warpAffine(base, M, (800, 600))[60:540, 80:720])
    cv2.imwrite(str(folder / "f99.png"), np.zeros((480, 640), np.uint8))        # a blank frame at the end
    done = comets("aiip", "stabilise", str(folder), "--out", str(tmp_path / "out"))
    assert done.returncode == 0, done.stderr
    records = json.loads((tmp_path / "out" / "homographies.json").read_text())
    assert [r["file"] for r in records] == ["f00.png", "f01.png", "f02.png", "f03.png", "f99.png"]
    assert [r["status"] == "ok" for r in records] == [True, True, True, True, False]
    for r, (dx, dy) in zip(records[:4], shifts):
        H = np.array(r["H_first_from_cur"])
        assert H[0, 2] == pytest.approx(-dx, abs=0.5) and H[1, 2] == pytest.approx(-dy, abs=0.5)
        assert r["ref"] == "f00.png"
    assert all(r["inliers"] > 30 for r in records[1:4])
    assert sorted(p.name for p in (tmp_path / "out").glob("*.png")) == ["f00.png", "f01.png", "f02.png", "f03.png"]
    assert "4 of 5 frames stabilised" in done.stderr


FLAME3 = SHARED_DATA / "flame3_wilamette"


def write_dem(path, world, resolution_m: float = 2.0) -> str:
    """The world's ground over its terrain as a GeoTIFF in UTM zone 29N, ellipsoidal heights."""
    import pymap3d
    import rasterio
    from pyproj import Transformer
    from rasterio.transform import from_origin

    to_utm = Transformer.from_crs("EPSG:4326", "EPSG:32629", always_xy=True)
    x0, y0 = to_utm.transform(world.frame.lon_deg, world.frame.lat_deg)
    left, top, cells = x0 - 200.0, y0 + 300.0, int(500 / resolution_m)
    x = left + (np.arange(cells) + 0.5) * resolution_m
    y = top - (np.arange(cells) + 0.5) * resolution_m
    X, Y = np.meshgrid(x, y)
    lon, lat = Transformer.from_crs("EPSG:32629", "EPSG:4326", always_xy=True).transform(X, Y)
    e, n, _ = pymap3d.geodetic2enu(lat, lon, world.frame.alt_m, world.frame.lat_deg, world.frame.lon_deg,
                                   world.frame.alt_m)
    up = world.ground.height_at(np.stack([e.ravel(), n.ravel()], axis=1)).reshape(e.shape)
    _, _, height = pymap3d.enu2geodetic(e, n, up, world.frame.lat_deg, world.frame.lon_deg, world.frame.alt_m)
    with rasterio.open(path, "w", driver="GTiff", width=cells, height=cells, count=1, dtype="float32",
                       crs="EPSG:32629", transform=from_origin(left, top, resolution_m, resolution_m)) as out:
        out.write(np.asarray(height, np.float32), 1)
    return str(path)


def test_geolocate_from_camera_and_pose_files(tmp_path):
    from bbcs import messages as m
    from uav_agents.scenario import load_scenario
    from uav_agents.world import World

    world = World(load_scenario("gestosa_g520"))
    world.step(0.05)
    rendered = world.render("heron", "visual", 0, 0)
    s = world.vehicles["heron"].state
    lat, lon, alt = world.frame.to_geodetic(s.position_enu_m)
    pose = m.Telemetry(stamp_ns=1, uav="heron", position_enu_m=tuple(s.position_enu_m), lat_deg=lat, lon_deg=lon,
                       alt_m=alt, roll_deg=s.roll_deg, pitch_deg=s.pitch_deg, yaw_deg=s.yaw_deg,
                       velocity_enu_mps=(0.0, 0.0, 0.0), pose_cov_m_deg=np.diag([4.0, 4.0, 9.0, 0.1, 0.1, 1.0]),
                       velocity_cov_mps=np.eye(3) * 0.01)
    info = m.CameraInfo(stamp_ns=1, uav="heron", camera="visual", channel="visual", width_px=640, height_px=480,
                        camera_matrix_px=world.intrinsics[("heron", "visual")], pan_deg=rendered.frame.pan_deg,
                        tilt_deg=rendered.frame.tilt_deg, has_pan_tilt=True)
    (tmp_path / "pose.json").write_text(pose.model_dump_json())
    (tmp_path / "camera.json").write_text(info.model_dump_json())
    hillside = write_dem(tmp_path / "hillside.tif", world)           # the scenario's slope as a UTM GeoTIFF
    files = ["--camera", str(tmp_path / "camera.json"), "--pose", str(tmp_path / "pose.json"), "--dem", hillside]
    done = comets("aiip", "geolocate", *files, "--pixel", "320,400", "--json")
    assert done.returncode == 0, done.stderr
    out = json.loads(done.stdout)
    truth = cv2.perspectiveTransform(np.array([[[320.0, 400.0]]]), np.linalg.inv(rendered.H_image_from_ground))[0, 0]
    assert np.linalg.norm(np.array(out["enu_m"][:2]) - truth) < 0.01          # the pose given is the true one
    true_lat, true_lon, _ = world.frame.to_geodetic((*truth, world.ground.height_at(truth)[0]))
    assert out["lat_deg"] == pytest.approx(true_lat, abs=1e-7) and out["lon_deg"] == pytest.approx(true_lon, abs=1e-7)
    assert out["ellipse_m"]["semi_major"] >= out["ellipse_m"]["semi_minor"] > 0.5   # metres of uncertainty
    flat = comets("aiip", "geolocate", *files[:4], "--pixel", "320,400", "--json")     # no --dem: the plane up = 0
    assert np.linalg.norm(np.array(json.loads(flat.stdout)["enu_m"][:2]) - truth) > 1.0
    outside = comets("aiip", "geolocate", *files, "--pixel", "320,-3000")
    assert outside.returncode == 1 and "outside the 640 x 480 image" in outside.stderr
    level = info.model_copy(update={"tilt_deg": 10.0})                 # looking up: the top row sees the sky
    (tmp_path / "level.json").write_text(level.model_dump_json())
    sky = comets("aiip", "geolocate", "--camera", str(tmp_path / "level.json"), "--pose", str(tmp_path / "pose.json"),
                 "--pixel", "320,0")
    assert sky.returncode == 1 and "has no ground point: it looks at or above the horizon" in sky.stderr
    bad = comets("aiip", "geolocate", *files, "--pixel", "320")
    assert bad.returncode == 2 and "2 comma-separated numbers" in bad.stderr


@pytest.mark.skipif(not FLAME3.exists(), reason=f"real test data not present at {FLAME3}")
def test_geolocate_a_real_drone_image_from_its_metadata():
    image = str(FLAME3 / "rgb" / "00001.jpg")             # EXIF GPS 44.0324 N, 123.1748 W, 245.7 m; gimbal -37.3 deg
    done = comets("aiip", "geolocate", "--image", image, "--ground-alt", "140", "--pixel", "320,256", "--json")
    assert done.returncode == 0, done.stderr
    out = json.loads(done.stdout)
    # the centre ray, 105.7 m above the ground and 37.3 deg down, meets it about 139 m ahead, towards yaw 162 deg
    distance = np.hypot(*out["enu_m"][:2])
    assert distance == pytest.approx(105.7 / np.tan(np.radians(37.3)), rel=0.02)
    assert np.degrees(np.arctan2(out["enu_m"][0], out["enu_m"][1])) % 360 == pytest.approx(162.3, abs=0.5)
    missing = comets("aiip", "geolocate", "--image", image, "--pixel", "320,256")
    assert missing.returncode == 1 and "--ground-alt" in missing.stderr


def test_track_on_files_writes_detections_and_annotated_frames(tmp_path):
    from uav_agents.scenario import load_scenario
    from uav_agents.world import World

    world = World(load_scenario("tracking"))
    frames, truth = tmp_path / "frames", {}
    frames.mkdir()
    for seq in range(12):
        for _ in range(4):
            world.step(0.05)
        rendered = world.render("karma", "visual", seq, 0)
        image = cv2.imdecode(np.frombuffer(rendered.frame.data, np.uint8), cv2.IMREAD_COLOR)
        cv2.imwrite(str(frames / f"{seq:04d}.png"), image)
        x, y, w, h = rendered.boxes_px["marvin"]
        truth[f"{seq:04d}.png"] = (x + w / 2, y + h / 2)
        if seq == 0:
            cx, cy, half = int(round(x + w / 2)), int(round(y + h / 2)), int(round(w / 2))
            cv2.imwrite(str(tmp_path / "template.png"), image[cy - half:cy + half + 1, cx - half:cx + half + 1])
    (frames / "broken.png").write_bytes(b"not an image")
    done = comets("aiip", "track", str(frames), "--template", str(tmp_path / "template.png"), "--out",
                  str(tmp_path / "out"))
    assert done.returncode == 0, done.stderr
    records = json.loads((tmp_path / "out" / "detections.json").read_text())
    assert [r["file"] for r in records] == sorted(truth) + ["broken.png"] and records[-1]["state"] == "unreadable image"
    assert all(r["state"] == "found" for r in records[:-1])
    errors = [np.hypot(*(np.array(r["centre_px"]) - truth[r["file"]])) for r in records[:-1]]
    assert np.median(errors) < 1.0 and max(errors) < 10.0          # on the helicopter (19 px across) every time
    assert (tmp_path / "out" / "0005.png").exists()
    missing = comets("aiip", "track", str(frames), "--template", str(tmp_path / "nope.png"), "--out", str(tmp_path))
    assert missing.returncode == 2
