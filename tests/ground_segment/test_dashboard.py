"""The dashboard's model and web application on a real blackboard (and a real store where it reads one), served by
uvicorn on a fresh port."""

from __future__ import annotations

import json
import socket
import threading
import time
import urllib.error
import urllib.request

import cv2
import msgpack
import numpy as np
import pytest
from websockets.sync.client import connect as ws_connect

from bbcs import keys, messages as m, testing
from bbcs.camera_stream import CameraStream
from bbcs.delivery import Fifo
from bbcs.extensions import ExtensionMessage
from geometry.geodesy import LocalFrame, origin_from
from ground_segment.core.display import UndisplayableImage, infrared_jpeg, map_png
from ground_segment.dashboard.live import FRONT_HISTORY, LiveView, lonlat_to_en
from bbcs.endpoints import PortInUse
from ground_segment.dashboard.server import DashboardServer
from ground_segment.dashboard.watched import WatchedImages
from ground_segment.errors import NotWatchable, TooManyWatched
from uav_agents.agent import Agent
from uav_agents.scenario import load_scenario


def wait_until(condition, timeout: float = 20.0) -> bool:
    """Poll ``condition`` until it holds or ``timeout`` s pass (for messages crossing the blackboard)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(0.05)
    return bool(condition())


def lonlat(origin: LocalFrame, en) -> np.ndarray:
    return np.array([origin.to_geodetic((e, n, 0.0))[1::-1] for e, n in en])


def jpeg(image: np.ndarray) -> bytes:
    return cv2.imencode(".jpg", image)[1].tobytes()


def ir_png(shape=(48, 64), hot=(10, 20)) -> bytes:
    counts = np.full(shape, 3000, np.uint16) + np.random.default_rng(1).integers(0, 50, shape).astype(np.uint16)
    counts[hot[0]:hot[0] + 4, hot[1]:hot[1] + 4] = 8000
    return cv2.imencode(".png", counts)[1].tobytes()


def terrain(origin: LocalFrame) -> m.TerrainMap:
    image = np.zeros((40, 80, 3), np.uint8)
    image[:, :40] = (0, 160, 0)
    coverage = np.zeros((40, 80), np.uint8)
    coverage[:, :40] = 255
    return m.TerrainMap(stamp_ns=time.time_ns(), width_px=80, height_px=40, encoding=m.ImageEncoding.JPEG,
                        data=jpeg(image), east_min_m=-20.0, north_min_m=-10.0, resolution_m_per_px=0.5,
                        origin_lat_deg=origin.lat_deg, origin_lon_deg=origin.lon_deg,
                        coverage_png=cv2.imencode(".png", coverage)[1].tobytes(), frames=3)


# -- the images as the browser gets them ----------------------------------------------------------------

def test_infrared_shows_the_hot_spot_at_the_bright_end():
    shown = cv2.imdecode(np.frombuffer(infrared_jpeg(ir_png()), np.uint8), cv2.IMREAD_COLOR)
    assert shown.shape == (48, 64, 3)
    brightness = shown.astype(float).sum(axis=2)
    assert brightness[11:13, 21:23].mean() > 600            # INFERNO's bright end is near white-yellow
    assert brightness[30:, 40:].mean() < brightness[11:13, 21:23].mean() / 2


def test_map_png_is_transparent_where_nothing_was_seen_and_shrunk_to_its_limit():
    origin = LocalFrame(40.2, -8.4, 400.0)
    t = terrain(origin)
    rgba = cv2.imdecode(np.frombuffer(map_png(t.data, t.coverage_png), np.uint8), cv2.IMREAD_UNCHANGED)
    assert rgba.shape == (40, 80, 4)
    assert rgba[:, :38, 3].min() == 255 and rgba[:, 42:, 3].max() == 0
    assert abs(int(rgba[20, 10, 1]) - 160) < 10
    small = cv2.imdecode(np.frombuffer(map_png(t.data, t.coverage_png, max_side_px=40), np.uint8),
                         cv2.IMREAD_UNCHANGED)
    assert small.shape == (20, 40, 4)
    with pytest.raises(UndisplayableImage, match="does not decode"):
        map_png(b"\xff\xd8 not a jpeg", None)


# -- the model ------------------------------------------------------------------------------------------

def test_the_live_view_puts_everything_on_the_mission_ground(board_factory):
    writer = board_factory("writer")
    with LiveView(board_factory("dashboard")) as view:
        sample = testing.telemetry("karma", east_m=12.0)
        origin = origin_from(sample)
        outline_en = [(40.0, 50.0), (46.0, 50.0), (43.0, 56.0)]
        front_en = [(0.0, 0.0), (5.0, 2.0), (10.0, 0.0)]
        writer.put(keys.telemetry("demo", "karma"), sample)
        assert wait_until(lambda: view.origin is not None)
        alarm = m.Alarm(stamp_ns=time.time_ns(), alarm_id="karma-visual-1-0", state=m.AlarmState.CONFIRMED,
                        position_enu_m=(43.0, 52.0, 0.0), lat_deg=40.2, lon_deg=-8.4, cov_m2=np.eye(2),
                        outline_lonlat_deg=lonlat(origin, outline_en), radius_m=4.0, uavs=["karma", "heron"],
                        first_detected_ns=1, reason="fire seen by two UAVs")
        writer.put(keys.alarm("demo", alarm.alarm_id), alarm)
        for k in range(3):
            writer.put(keys.front("demo"), m.FireFront(
                stamp_ns=time.time_ns() + k, front_lonlat_deg=[lonlat(origin, [(e, n + k) for e, n in front_en])],
                burnt_lonlat_deg=lonlat(origin, [(0, 0), (10, 0), (5, -5)]),
                other_burnt_lonlat_deg=[lonlat(origin, [(20, 0), (22, 0), (21, 2)])],
                withheld=[m.WithheldRegion(status="rejected", reason="DACLE rejected alarm a1: not fire-hot",
                                           alarm_id="a1", outline_lonlat_deg=lonlat(origin, outline_en), area_m2=18.0)],
                rate_of_spread_mps=m.Estimate(value=0.12, sigma=0.03), uavs=["karma"]))
        writer.put(keys.terrain_map("demo"), terrain(origin))
        writer.put(keys.tracks("demo", "heron", "visual"), m.TrackSet(
            stamp_ns=time.time_ns(), uav="heron", camera="visual", seq=4, tracks=[m.Track(
                track_id=7, box_px=(1, 2, 10, 12), centre_px=(5, 7), score=0.9, state=m.TrackState.FOUND,
                ground_enu_m=(-31.25, 8.0, 0.0))]))
        camera = CameraStream(writer, "karma", "visual")
        for seq in range(5):
            camera.put(testing.frame("karma", seq=seq))

        seen: dict[str, int] = {}
        got: dict = {}

        def complete() -> bool:
            got.update(view.changes(seen))
            front = got.get("front", {}).get("data")
            return (bool(got.get("alarms", {}).get("data")) and front is not None and len(front["history"]) == 2
                    and got.get("map", {}).get("data") is not None and bool(got.get("tracks", {}).get("data"))
                    and (got.get("latency", {}).get("data", {}).get("frame") or {}).get("samples") == 5)
        assert wait_until(complete), got.keys()

        shown = got["alarms"]["data"][0]
        assert shown["state"] == "confirmed" and shown["uavs"] == ["karma", "heron"]
        assert np.allclose(shown["outline"], outline_en, atol=0.1)
        front = got["front"]["data"]
        assert np.allclose(front["lines"][0], [(e, n + 2) for e, n in front_en], atol=0.1)
        assert np.allclose(front["history"][0]["lines"][0], front_en, atol=0.1)
        assert front["rate_of_spread_mps"] == [0.12, 0.03]
        assert len(front["burnt"]) == 2 and np.allclose(front["burnt"][1], [(20, 0), (22, 0), (21, 2)], atol=0.1)
        (held,) = front["withheld"]
        assert (held["status"], held["alarm_id"], held["reason"]) == ("rejected", "a1",
                                                                      "DACLE rejected alarm a1: not fire-hot")
        assert np.allclose(held["outline"], outline_en, atol=0.1)
        assert got["map"]["data"]["east_max"] == 20.0 and got["map"]["data"]["north_max"] == 10.0
        assert got["tracks"]["data"] == [{"uav": "heron", "camera": "visual", "track_id": 7, "state": "found",
                                          "enu": [-31.2, 8.0]}]
        assert got["cameras"]["data"] == [{"uav": "karma", "camera": "visual", "channel": "visual",
                                           "stabilised": False}]
        assert view.images.received == 0                  # nobody watched its pixels: none came
        pixels = writer.publisher(keys.frame("demo", "karma", "visual"), m.Frame)
        headers = writer.publisher(keys.frame_header("demo", "karma", "visual"), m.FrameHeader)
        assert wait_until(lambda: headers.has_subscribers)      # the dashboard's subscriptions are known here,
        assert not pixels.has_subscribers                        # and none of them takes the pixels
        karma = got["fleet"]["data"]["uavs"][0]
        assert karma["uav"] == "karma" and karma["enu"][0] == 12.0 and karma["trail"] == [[12.0, 20.0]]
        assert set(view.changes(seen)) == {"fleet"}         # nothing new since: only the fleet, which ages


def test_the_front_history_thins_to_span_the_whole_fire(board_factory):
    writer = board_factory("writer")
    with LiveView(board_factory("dashboard")) as view:
        sample = testing.telemetry("karma")
        origin = origin_from(sample)
        writer.put(keys.telemetry("demo", "karma"), sample)
        assert wait_until(lambda: view.origin is not None)
        fronts = FRONT_HISTORY + 5
        for k in range(fronts):
            writer.put(keys.front("demo"), m.FireFront(stamp_ns=1000 + k, front_lonlat_deg=[lonlat(origin, [(0, k), (5, k)])],
                                                      burnt_lonlat_deg=np.zeros((0, 2))))
        got = {}
        assert wait_until(lambda: (got.update(view.changes({})) or (got["front"]["data"] or {}).get("stamp_ns") == 1000 + fronts - 1))
        stamps = [past["stamp_ns"] for past in got["front"]["data"]["history"]]
        assert len(stamps) <= FRONT_HISTORY and stamps == sorted(stamps)
        assert stamps[0] <= 1002 and stamps[-1] == 1000 + fronts - 2      # from the start to the one before now
    assert lonlat_to_en(origin, np.zeros((0, 2))) == []


# -- the web application --------------------------------------------------------------------------------

@pytest.fixture
def dashboard(board_factory):
    port = testing.free_port()
    watcher = board_factory("watcher")
    server = DashboardServer(board_factory("dashboard"), port=port)
    thread = threading.Thread(target=server.run)
    thread.start()
    try:
        assert watcher.wait_for_presence("station", "dashboard", 20)
        yield f"http://127.0.0.1:{port}", server
    finally:
        server.stop()
        thread.join(20)
    assert not thread.is_alive()


def http(url: str, body: dict | None = None) -> tuple[int, bytes, dict]:
    request = urllib.request.Request(url, data=None if body is None else json.dumps(body).encode(),
                                     headers={"Content-Type": "application/json"})
    try:
        with urllib.request.urlopen(request, timeout=30) as answer:
            return answer.status, answer.read(), dict(answer.headers)
    except urllib.error.HTTPError as error:
        return error.code, error.read(), dict(error.headers)


class Haze(ExtensionMessage):
    plugin = "haze"
    level: float


def test_the_live_view_lists_the_plugins_result_streams_and_takes_the_mission_frame_from_the_blackboard(board_factory):
    writer = board_factory("writer")
    with LiveView(board_factory("dashboard")) as view:
        assert writer.wait_for_subscribers(keys.origin("demo"))
        writer.put(keys.origin("demo"), m.MissionOrigin(stamp_ns=1, lat_deg=40.2, lon_deg=-8.4, alt_m=300.0))
        assert wait_until(lambda: view.origin is not None)
        assert (view.origin.lat_deg, view.origin.lon_deg, view.origin.alt_m) == (40.2, -8.4, 300.0)
        for level in (0.1, 0.2, 0.3):
            writer.put(keys.ext("demo", "haze", "karma", "level"), Haze(stamp_ns=5, level=level))
        undeclared = msgpack.packb({"_schema": "smoke.Plume", "_v": 2, "stamp_ns": 9, "height_m": 40.0})
        writer.session.put(keys.ext("demo", "smoke", "heron", "plume"), undeclared)
        writer.session.put(keys.ext("demo", "smoke", "heron", "bad"), msgpack.packb({"_schema": "haze.Haze", "_v": 1,
                                                                                      "stamp_ns": 9, "level": 1.0}))
        seen: dict[str, int] = {}
        got: dict = {}

        def complete() -> bool:
            got.update(view.changes(seen))
            listed = got.get("extensions", {}).get("data", [])
            return len(listed) == 2 and listed[0]["count"] == 3
        assert wait_until(complete), got.get("extensions")
    assert got["extensions"]["data"] == [      # another plug-in's schema under smoke's keys is refused, not listed
        {"key": "comets/demo/ext/haze/karma/level", "count": 3, "stamp_ns": 5, "installed": True, "schema": "haze.Haze"},
        {"key": "comets/demo/ext/smoke/heron/plume", "count": 1, "stamp_ns": 9, "installed": False,
         "schema": "smoke.Plume"}]


def test_the_page_and_its_assets_are_served_locally(dashboard):
    url, _ = dashboard
    status, page, _ = http(url + "/")
    assert status == 200 and b'src="/static/dashboard.js"' in page
    for asset in ("/static/dashboard.js", "/static/dashboard.css"):
        assert http(url + asset)[0] == 200
    assert b"http://" not in page and b"https://" not in page          # no CDN
    assert http(url + "/static/missing.js")[0] == 404


def test_frames_and_map_are_served_as_the_browser_shows_them(dashboard, board_factory):
    url, server = dashboard
    writer = board_factory("writer")
    status, said, _ = http(url + "/api/frame/marvin/ir/raw.jpg")
    assert status == 404 and b"no camera marvin/ir has announced a frame" in said
    camera = CameraStream(writer, "marvin", "ir")

    def frame(seq: int) -> m.Frame:
        return m.Frame(stamp_ns=time.time_ns(), uav="marvin", camera="ir", channel=m.Channel.IR, seq=seq,
                       width_px=64, height_px=48, encoding=m.ImageEncoding.PNG, data=ir_png())
    camera.put(frame(8))
    assert wait_until(lambda: server.view.has_camera("marvin", "ir"))
    status, said, _ = http(url + "/api/frame/marvin/ir/raw.jpg")     # watched from now; no store kept frame 8
    assert status == 404 and b"no raw frame of marvin/ir yet" in said
    assert writer.wait_for_subscribers(keys.frame("demo", "marvin", "ir"), 10.0)
    camera.put(frame(9))
    assert wait_until(lambda: http(url + "/api/frame/marvin/ir/raw.jpg")[0] == 200)
    status, data, headers = http(url + "/api/frame/marvin/ir/raw.jpg")
    assert status == 200 and headers["content-type"] == "image/jpeg" and headers["x-seq"] == "9"
    shown = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
    assert shown.shape == (48, 64, 3) and shown[11:13, 21:23].sum(axis=2).mean() > 600
    assert http(url + "/api/frame/marvin/ir/other.jpg")[0] == 422     # neither raw nor stabilised

    assert http(url + "/api/map.png")[0] == 404
    sample = testing.telemetry("karma")
    writer.put(keys.terrain_map("demo"), terrain(origin_from(sample)))
    assert wait_until(lambda: server.view.terrain is not None)
    status, data, headers = http(url + "/api/map.png")
    rgba = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    assert status == 200 and rgba.shape == (40, 80, 4) and rgba[5, 70, 3] == 0 and rgba[5, 5, 3] == 255


def test_the_websocket_pushes_the_mission_then_the_sections(dashboard, board_factory):
    url, _ = dashboard
    writer = board_factory("writer")
    writer.declare_presence("agent", "heron")
    writer.put(keys.telemetry("demo", "heron"), testing.telemetry("heron", east_m=-7.0))
    with ws_connect(url.replace("http", "ws") + "/ws", open_timeout=20) as socket:
        assert json.loads(socket.recv(timeout=20)) == {"mission": "demo"}
        deadline = time.monotonic() + 20
        heron = None
        while heron is None and time.monotonic() < deadline:
            pushed = json.loads(socket.recv(timeout=20))
            assert "fleet" in pushed
            heron = next((u for u in pushed["fleet"]["data"]["uavs"] if u["uav"] == "heron" and u["enu"]), None)
        assert heron is not None and heron["enu"][0] == -7.0 and heron["present"] and heron["link"] in ("ok", "late", "lost")


def test_commands_from_the_page_are_acknowledged_refused_or_reported(dashboard, board_factory):
    url, server = dashboard
    status, body, _ = http(url + "/api/command", {"uav": "kite", "verb": "hold", "wait_s": 2})
    assert status == 503 and "nobody listens on comets/demo/uav/kite/cmd/hold" in json.loads(body)["detail"]

    errors = board_factory("watcher").subscribe(keys.errors("demo", "dashboard"), m.ErrorReport, Fifo(8))
    assert server.board.wait_for_subscribers(keys.errors("demo", "dashboard"), 20)    # the dashboard knows of it
    status, body, _ = http(url + "/api/command", {"uav": "heron", "verb": "gimbal", "pan_deg": 10})
    assert status == 422 and "command 'gimbal' needs tilt_deg" in json.loads(body)["detail"]
    report = errors.recv(timeout=20)
    assert report is not None and report.message.kind == "invalid_command"
    assert http(url + "/api/command", {"verb": "hold"})[0] == 422              # no UAV at all

    agent = Agent(board_factory("agent-heron"), load_scenario("gestosa_g520"), "heron", speed=1.0, duration_s=120.0,
                  start_ns=time.time_ns())
    thread = threading.Thread(target=agent.run, daemon=True)
    thread.start()
    try:
        assert board_factory("checker").wait_for_subscribers(keys.command("demo", "heron", "look_at"), 30)
        status, body, _ = http(url + "/api/command", {"uav": "heron", "verb": "look_at",
                                                      "target_enu_m": [50, 50, 0], "dwell_s": 5})
        answer = json.loads(body)
        assert status == 200 and answer["status"] == "applied" and "visual to pan" in answer["reason"]
        assert answer["stored_in"] == []                                        # no store runs here
        status, body, _ = http(url + "/api/command", {"uav": "heron", "verb": "gimbal", "camera": "ir",
                                                      "pan_deg": 0, "tilt_deg": -30})
        assert status == 200 and json.loads(body)["status"] == "rejected"
        acks = server.view.changes({})["acks"]["data"]
        assert [a["status"] for a in acks if a["issuer"] == "dashboard"] == ["applied", "rejected"]
    finally:
        agent.stop()
        thread.join(30)


def test_a_taken_port_is_a_clear_error(board):
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        with pytest.raises(PortInUse, match=f"port {port} on 127.0.0.1 is in use"):
            DashboardServer(board, port=port)


# -- the camera images, received only while a page watches them --------------------------------------

class Clock:
    """A clock the test moves (the lease is judged on it, never on the wall's time)."""

    def __init__(self) -> None:
        self.now = 1000.0

    def __call__(self) -> float:
        return self.now


def stored_seq(board, key: str) -> int | None:
    got = board.latest(key, m.Frame)
    return None if got is None else got.message.seq


def test_a_watched_stream_starts_from_the_stores_image_follows_the_camera_and_is_let_go_unasked(
        board_factory, store_factory):
    writer = board_factory("writer")
    store_factory(writer)
    key = keys.frame("demo", "karma", "visual")
    frames = writer.publisher(key, m.Frame)
    frames.put(testing.frame("karma", seq=5))
    assert wait_until(lambda: stored_seq(writer, key) == 5)

    clock = Clock()
    images = WatchedImages(board_factory("dashboard"), known=lambda uav, camera: uav == "karma",
                           max_streams=2, clock=clock)
    try:
        first = images.latest("karma", "visual", "raw")
        assert first is not None and first.seq == 5                  # the store's, without waiting for a frame
        assert images.watched == {("karma", "visual", "raw")} and images.received == 0
        assert writer.wait_for_subscribers(key, 10.0)
        frames.put(testing.frame("karma", seq=6))
        assert wait_until(lambda: images.latest("karma", "visual", "raw").seq == 6)
        assert images.received == 1

        with pytest.raises(NotWatchable, match="no camera heron/visual"):
            images.latest("heron", "visual", "raw")                   # never announced
        with pytest.raises(NotWatchable, match="no image kind 'depth'"):
            images.latest("karma", "visual", "depth")
        assert images.latest("karma", "ir", "stabilised") is None      # nothing of it yet: watched, empty
        with pytest.raises(TooManyWatched, match="2 image streams are watched already"):
            images.latest("karma", "thermal", "raw")

        clock.now += images.lease_s / 2
        images.latest("karma", "visual", "raw")                         # asked again: its lease renewed
        clock.now += images.lease_s * 0.75
        assert images.let_go_unwatched() == 1                          # the other, unasked for longer
        assert images.watched == {("karma", "visual", "raw")}
        clock.now += images.lease_s + 0.1
        assert images.let_go_unwatched() == 1 and images.watched == set()
        frames.put(testing.frame("karma", seq=8))                      # to nobody watching: the store alone
        assert wait_until(lambda: stored_seq(writer, key) == 8)
        assert images.received == 1
        assert images.latest("karma", "visual", "raw").seq == 8          # watched anew: the store's latest
    finally:
        images.close()
