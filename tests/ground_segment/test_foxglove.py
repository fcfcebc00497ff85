"""`comets foxglove`: a WebSocket client speaking Foxglove's protocol (as the Foxglove app does) subscribes to
a camera, the UAVs' poses and the fire front, and decodes an image, a pose and the front's GeoJSON."""

from __future__ import annotations

import json
import subprocess
import sys
import threading
import time

import cv2
import numpy as np
import pytest

from bbcs import keys, messages as m, testing
from bbcs.board import Blackboard
from bbcs.foxglove_schemas import quaternion
from tests.foxglove_client import connected, first_messages

WANTED = {"/karma/visual/frame", "/tf", "/ems/front"}


def a_front() -> m.FireFront:
    ring = np.array([[-8.247, 40.116], [-8.246, 40.116], [-8.246, 40.117]])
    return m.FireFront(stamp_ns=time.time_ns(), front_lonlat_deg=[ring[1:]], burnt_lonlat_deg=ring, uavs=["karma"])


def test_the_heading_becomes_a_rotation_about_up():
    north = testing.telemetry("karma")
    north = north.model_copy(update={"yaw_deg": 0.0, "roll_deg": 0.0, "pitch_deg": 0.0})
    q = quaternion(north)                                         # facing north: x forward is ENU's y
    assert (q["w"], q["z"]) == pytest.approx((np.cos(np.pi / 4), np.sin(np.pi / 4)))
    east = quaternion(north.model_copy(update={"yaw_deg": 90.0}))
    assert (east["w"], east["x"], east["y"], east["z"]) == pytest.approx((1.0, 0.0, 0.0, 0.0))


def test_a_foxglove_client_gets_an_image_a_pose_and_the_front():
    port = testing.free_port()
    jpeg = cv2.imencode(".jpg", np.full((48, 64, 3), 120, np.uint8))[1].tobytes()
    with testing.local_router() as endpoint, Blackboard(testing.client_settings(endpoint), component="uav") as board:
        bridge = subprocess.Popen([sys.executable, "-m", "bbcs", "foxglove", "--port", str(port), "--mission", "demo",
                                   "-e", endpoint], stderr=subprocess.PIPE, text=True)
        stop = threading.Event()
        try:
            assert "foxglove on ws://" in bridge.stderr.readline()
            telemetry = testing.telemetry("karma", east_m=12.5)

            def publish() -> None:                                # the mission goes on while the client joins
                seq = 0
                while not stop.is_set():
                    board.put(keys.frame("demo", "karma", "visual"), testing.frame("karma", data=jpeg, seq=seq))
                    board.put(keys.telemetry("demo", "karma"), telemetry)
                    board.put(keys.front("demo"), a_front())
                    seq += 1
                    stop.wait(0.2)                                # pacing the publisher, not synchronising
            threading.Thread(target=publish, daemon=True).start()
            with connected(port) as ws:
                got = first_messages(ws, WANTED | {"/karma/telemetry"})
            assert set(got) == WANTED | {"/karma/telemetry"}, got.keys()
            image = got["/karma/visual/frame"]
            assert image.data == jpeg and image.format == "jpeg"     # protobuf bytes: the JPEG as it is
            pose = got["/tf"]
            assert (pose.child_frame_id, pose.parent_frame_id) == ("karma", "mission")
            assert pose.translation.x == pytest.approx(telemetry.position_enu_m[0])
            front = json.loads(got["/ems/front"].geojson)
            assert front["features"][0]["geometry"]["type"] == "MultiLineString"
            assert got["/karma/telemetry"]["position_enu_m"][0] == pytest.approx(12.5)   # the raw message, JSON
        finally:
            stop.set()
            bridge.send_signal(2)
            assert bridge.wait(20) == 0, bridge.stderr.read()[-2000:]
