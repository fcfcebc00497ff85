"""Replay of the real FLAME 3 sample (../shared/data) as a UAV on the blackboard."""

import shutil
import subprocess
import sys
import threading
import time

import cv2
import numpy as np
import pytest

from bbcs import keys, messages as m
from bbcs.delivery import Fifo
from tests.conftest import SHARED_DATA
from uav_agents.errors import ReplayError
from geometry.recorded import read_frame
from uav_agents.replay import Replayer

FLAME3 = SHARED_DATA / "flame3_wilamette"
pytestmark = pytest.mark.skipif(not FLAME3.exists(), reason=f"real test data not present at {FLAME3}")


def test_metadata_of_a_flame3_frame():
    frame = read_frame(FLAME3 / "rgb" / "00001.jpg", "visual")
    assert frame.pose.lat_deg == pytest.approx(44 + 1 / 60 + 56.586 / 3600, abs=1e-6)
    assert frame.pose.lon_deg == pytest.approx(-(123 + 10 / 60 + 29.4321 / 3600), abs=1e-6)
    assert frame.pose.alt_m == pytest.approx(245.685)
    assert (frame.pose.yaw_deg, frame.pose.pitch_deg) == (162.3, -37.3)      # from the DJI maker note
    assert frame.camera_matrix_px[0, 0] == pytest.approx(24 / 36 * 640)     # 24 mm equivalent
    thermal = read_frame(FLAME3 / "thermal" / "00001.jpg", "ir")
    assert thermal.temperature_c.shape == (512, 640) and thermal.temperature_c.max() > 100


def run_replay(board, folder):
    replayer = Replayer(board, folder, uav="flame3", rate_hz=50.0, start_ns=time.time_ns(), height_agl_m=40.0)
    worker = threading.Thread(target=replayer.run, daemon=True)
    return replayer, worker


def test_replay_publishes_frames_with_pose_and_temperatures(board_factory):
    reader = board_factory("reader")
    replayer, worker = run_replay(board_factory("agent-flame3"), FLAME3)
    with reader.subscribe(keys.frame("demo", "flame3", "*"), m.Frame, Fifo(100)) as frames, \
            reader.subscribe(keys.telemetry("demo", "flame3"), m.Telemetry, Fifo(100)) as telemetry:
        assert replayer.board.wait_for_subscribers(keys.frame("demo", "flame3", "ir"))
        assert replayer.board.wait_for_subscribers(keys.telemetry("demo", "flame3"))
        worker.start()
        worker.join(120)
        got = [frames.recv(timeout=10).message for _ in range(replayer.published)]
        poses = [telemetry.recv(timeout=10).message for _ in range(replayer.published)]
    assert replayer.published == 10 and replayer.skipped == 0
    ir = sorted((f for f in got if f.channel == "ir"), key=lambda f: f.seq)
    visual = sorted((f for f in got if f.channel == "visual"), key=lambda f: f.seq)
    assert [f.seq for f in ir] == [f.seq for f in visual] == [0, 1, 2, 3, 4]
    assert [f.stamp_ns for f in ir] == [f.stamp_ns for f in visual]
    for frame in ir:
        counts = cv2.imdecode(np.frombuffer(frame.data, np.uint8), cv2.IMREAD_UNCHANGED)
        tiff = cv2.imread(str(FLAME3 / "tiff" / f"{frame.seq + 1:05d}.tiff"), cv2.IMREAD_UNCHANGED)
        np.testing.assert_allclose(counts * 0.1 - 273.15, tiff, atol=0.06)
    first = read_frame(FLAME3 / "rgb" / "00001.jpg", "visual")
    assert poses[0].lat_deg == pytest.approx(first.pose.lat_deg)
    assert abs(poses[0].position_enu_m[0]) < 1.0 and abs(poses[0].position_enu_m[1]) < 1.0


def test_a_corrupt_frame_is_skipped_and_reported(board_factory, tmp_path):
    folder = tmp_path / "rec"
    shutil.copytree(FLAME3, folder, ignore=shutil.ignore_patterns("labels", "LICENSE"))
    (folder / "rgb" / "00003.jpg").write_bytes(b"\xff\xd8\xff\xe0 truncated")
    watcher = board_factory("watcher")
    replayer, worker = run_replay(board_factory("agent-flame3"), folder)
    with watcher.subscribe(keys.errors("demo", "agent-flame3"), m.ErrorReport, Fifo(10)) as reports:
        assert replayer.board.wait_for_subscribers(keys.errors("demo", "agent-flame3"))
        worker.start()
        worker.join(120)
        report = reports.recv(timeout=10).message
    assert replayer.skipped == 1 and replayer.published == 9
    assert "00003.jpg" in report.key and report.kind == "replay"


def test_cli_refuses_a_folder_without_images(tmp_path, endpoint):
    done = subprocess.run([sys.executable, "-m", "bbcs", "agent", "--replay", str(tmp_path), "-e", endpoint],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 2 and "no images" in done.stderr


def test_a_recording_without_a_height_above_the_ground_is_refused_at_once(board_factory):
    replayer = Replayer(board_factory("agent-flame3"), FLAME3, uav="flame3", rate_hz=50.0, start_ns=time.time_ns())
    with pytest.raises(ReplayError, match="records no height above the ground"):
        replayer.run()
    assert replayer.published == 0
