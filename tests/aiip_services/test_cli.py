"""`comets aiip homography` as a user runs it."""

import json
import subprocess
import sys

import cv2
import numpy as np
import pytest

from aiip_services.core.homography import corner_error_px
from tests.aiip_services.test_homography import textured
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
