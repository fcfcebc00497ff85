"""Bad input thrown at the running services: every process survives, every refusal is counted and reported,
and what the store had accepted is still there. Prints what it tried and what was reported."""

from __future__ import annotations

import subprocess
import sys
from collections import Counter

import cv2
import msgpack
import numpy as np
import pytest
import zenoh
from hypothesis import given, settings, strategies as st

from bbcs import codec, keys, messages as m, testing
from bbcs.delivery import Fifo
from bbcs.errors import InvalidKeyError
from aiip_services.fire_service import FireService
from service_layer.pictures import FrameRefused, decode

SERVICES = {**{name: ["services", "run", name] for name in ("stabiliser", "fire", "georef", "tracker")},
            **{name: ["station", "--consumer", name] for name in ("ems", "dacle", "tms")},
            "agent": ["agent", "--uav", "karma", "--scenario", "gestosa_g520", "--duration", "300"]}
PRESENCE = {"stabiliser": ("aiip", "stabiliser"), "fire": ("aiip", "fire"), "georef": ("aiip", "georef"),
            "tracker": ("aiip", "tracker"), "ems": ("ground", "ems"), "dacle": ("ground", "dacle"),
            "tms": ("ground", "tms"), "agent": ("agent", "karma")}


def body_of(message: m.Message) -> dict:
    return msgpack.unpackb(codec.encode(message), raw=False, strict_map_key=False,
                           ext_hook=lambda code, data: msgpack.ExtType(code, data))


def packed(body: dict) -> bytes:
    return msgpack.packb(body, use_bin_type=True)


def frame(uav: str, camera: str, seq: int, data: bytes, encoding=m.ImageEncoding.JPEG, size=(640, 480)) -> m.Frame:
    return m.Frame(stamp_ns=testing.telemetry().stamp_ns, uav=uav, camera=camera, channel=m.Channel.VISUAL, seq=seq,
                   width_px=size[0], height_px=size[1], encoding=encoding, data=data)


def bad_inputs(rng: np.random.Generator) -> list[tuple[str, str, bytes]]:
    """(family, key, payload): payloads every reader must refuse (not decodable as the key's schema)."""
    mission = "demo"
    telemetry_body = body_of(testing.telemetry("karma"))
    out = []
    for k in range(20):
        out.append(("random bytes", keys.frame(mission, "karma", "visual"), rng.bytes(int(rng.integers(1, 2000)))))
    out.append(("wrong schema", keys.frame(mission, "karma", "visual"), packed(telemetry_body)))
    out.append(("wrong schema", keys.fire(mission, "karma", "visual"), packed(telemetry_body)))
    for field, value in (("position_enu_m", [float("nan"), 0.0, 0.0]), ("yaw_deg", float("inf")),
                         ("lat_deg", 95.0), ("stamp_ns", -5)):
        out.append(("NaN, infinite or out of range", keys.telemetry(mission, "karma"),
                    packed({**telemetry_body, field: value})))
    out.append(("missing fields", keys.georef(mission, "karma", "visual"), packed({"_schema": "GeoReference", "_v": 1})))
    good = cv2.imencode(".jpg", rng.integers(0, 255, (480, 640, 3), dtype=np.uint8))[1].tobytes()
    frame_body = body_of(frame("karma", "visual", 1, good))
    out.append(("image of another size than declared", keys.frame(mission, "karma", "visual"),
                packed({**frame_body, "width_px": 320, "height_px": 240})))
    bomb = cv2.imencode(".png", np.zeros((6000, 6000), np.uint8))[1].tobytes()          # 36 MP in a few kB
    out.append(("decompression bomb", keys.frame(mission, "karma", "visual"),
                packed({**frame_body, "encoding": "png", "data": bomb, "width_px": 6000, "height_px": 6000})))
    out.append(("unknown schema", keys.motion(mission, "karma", "visual"), packed({"_schema": "Nope", "_v": 1})))
    out.append(("future version", keys.telemetry(mission, "karma"), packed({**telemetry_body, "_v": 99})))
    out.append(("huge", keys.frame(mission, "karma", "visual"), b"\xff" * (17 * 1024 * 1024)))
    for key in (keys.command(mission, "karma", "goto"), keys.plan(mission)):     # what the agent reads
        out.append(("random bytes", key, rng.bytes(300)))
        out.append(("wrong schema", key, packed(telemetry_body)))
    return out


def bad_images(rng: np.random.Generator) -> list[tuple[str, str, m.Frame]]:
    """(family, key, frame): valid Frame messages whose image is corrupt; services that decode it refuse it."""
    png = cv2.imencode(".png", rng.integers(0, 255, (480, 640), dtype=np.uint8))[1].tobytes()
    garbled = png[:100] + rng.bytes(len(png) - 100)              # its header intact, its pixels not
    return [(family, keys.frame("demo", "karma", camera), frame("karma", camera, 1, data, encoding, size))
            for family, camera, data, encoding, size in (     # one camera each: a stream keeps its newest frame
                ("JPEG header, junk after", "cam1", testing.jpeg_header(640, 480) + rng.bytes(5000), m.ImageEncoding.JPEG,
                 (640, 480)),
                ("truncated PNG", "cam2", png[:200], m.ImageEncoding.PNG, (640, 480)),
                ("PNG garbled after its header", "cam3", garbled, m.ImageEncoding.PNG, (640, 480)))]


def test_the_running_services_survive_bad_input_and_report_it(board_factory, endpoint, store_factory):
    board, watcher = board_factory("attacker"), board_factory("watcher")
    store = store_factory(watcher)
    reports = watcher.subscribe(keys.errors("demo", "*"), m.ErrorReport, Fifo(4096))
    processes = {name: subprocess.Popen([sys.executable, "-m", "bbcs", *argv, "-e", endpoint, "--mode", "client"],
                                        stderr=subprocess.DEVNULL) for name, argv in SERVICES.items()}
    try:
        for name, (role, who) in PRESENCE.items():
            assert watcher.wait_for_presence(role, who, 60), f"{name} did not come up"
        board.put(keys.telemetry("demo", "kite"), testing.telemetry("kite", east_m=7.0))         # accepted
        testing.wait_durable(watcher, "store", 1)
        rng = np.random.default_rng(7)
        payloads, images = bad_inputs(rng), bad_images(rng)
        for _, key, payload in payloads:
            board.session.put(key, payload, congestion_control=zenoh.CongestionControl.BLOCK)
        for bad_key in ("comets/demo/uav/KARMA/telemetry", "comets/demo/uav/karma/nonsense", "comets/demo/x"):
            board.session.put(bad_key, codec.encode(testing.telemetry("karma")))
        for _, key, message in images:
            board.put(key, message)
        # a geo-reference for each corrupt frame, so that the fire service and TMS try to use them
        for _, _, message in images:
            board.put(keys.camera_info("demo", "karma", message.camera), m.CameraInfo(
                stamp_ns=message.stamp_ns, uav="karma", camera=message.camera, channel="visual", width_px=640,
                height_px=480, camera_matrix_px=[[500, 0, 320], [0, 500, 240], [0, 0, 1]]))
            board.put(keys.georef("demo", "karma", message.camera), m.GeoReference(
                stamp_ns=message.stamp_ns, uav="karma", camera=message.camera, seq=message.seq,
                H_ground_from_image=np.diag([0.1, -0.1, 1.0]), h_cov=np.eye(9) * 1e-6))
        refused_by_store = len(payloads) + 3
        stats = testing.wait_durable(watcher, "store", 1 + 3 * 3)      # kite's telemetry, 3 frames, infos, georefs
        got: Counter = Counter()
        deadline_kinds = {("store", "too_large"), ("store", "malformed"), ("store", "invalid_key"),
                          ("stabiliser", "corrupt_image"), ("fire", "corrupt_image"), ("tms", "corrupt_image"),
                          ("agent-karma", "malformed"), ("agent-karma", "wrong_schema")}
        while not deadline_kinds <= set(got) and (entry := reports.recv(timeout=30)) is not None:
            which = (entry.message.component, entry.message.kind)
            got[which] = max(got[which], entry.message.count)       # reports of a kind are paced: the count grows
        assert deadline_kinds <= set(got), got
        for name, process in processes.items():
            assert process.poll() is None, f"{name} died"
        assert store.process.poll() is None
        stats = testing.wait_durable(watcher, "store", stats.durable)
        print(f"tried {refused_by_store} undecodable payloads ({', '.join(sorted({f for f, _, _ in payloads}))}, "
              f"bad keys) and {len(images)} corrupt images on {len(SERVICES)} services and the store: all alive; "
              f"the store refused {stats.rejected}; reports (component, kind: count so far) "
              f"{', '.join(f'{c} {k}: {n}' for (c, k), n in sorted(got.items()))}")
        assert stats.rejected == refused_by_store                # every one counted, none stored
        assert watcher.latest(keys.telemetry("demo", "kite"), m.Telemetry).message.position_enu_m[0] == 7.0
    finally:
        for process in processes.values():
            process.kill()
            process.wait(10)


@settings(max_examples=300, deadline=None)
@given(st.text(max_size=120))
def test_any_string_is_a_key_or_an_invalid_key_error(text):
    try:
        parsed = keys.parse(text)
    except InvalidKeyError:
        return
    assert parsed.mission and keys.parse(text) == parsed


def png_header(width: int, height: int) -> bytes:
    """The start of a PNG declaring ``width`` × ``height`` grey pixels (its IHDR chunk)."""
    import struct
    import zlib

    body = struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0)
    return m.PNG_MAGIC + struct.pack(">I", 13) + b"IHDR" + body + struct.pack(">I", zlib.crc32(b"IHDR" + body))


@settings(max_examples=200, deadline=None)
@given(st.binary(max_size=3000), st.sampled_from(["jpeg", "png"]))
def test_any_image_bytes_decode_or_are_refused_by_the_services(data, encoding):
    header = testing.jpeg_header(640, 480) if encoding == "jpeg" else png_header(640, 480)
    bad = frame("karma", "visual", 1, header + data, m.ImageEncoding(encoding))     # passes the header check
    try:
        image = decode(bad).grey                              # the stabiliser's and tracker's decoder
    except FrameRefused:
        image = None
    assert image is None or image.dtype == np.uint8
    service = FireService(board=None)
    service.camera_info[("karma", "visual")] = m.CameraInfo(
        stamp_ns=1, uav="karma", camera="visual", channel="visual", width_px=640, height_px=480,
        camera_matrix_px=[[500, 0, 320], [0, 500, 240], [0, 0, 1]])
    georef = m.GeoReference(stamp_ns=1, uav="karma", camera="visual", seq=1,
                            H_ground_from_image=np.diag([0.1, -0.1, 1.0]), h_cov=np.eye(9) * 1e-6)
    assert service.process(georef, bad) is None                # never 640x480 from these few bytes
    assert sum(service.skipped.values()) == 1


@settings(max_examples=200, deadline=None)
@given(st.binary(max_size=64), st.integers(1, 65_535), st.integers(1, 65_535))
def test_any_image_is_refused_unless_its_header_declares_its_stated_size_within_the_limit(data, width, height):
    """What the codec lets through to a decoder: a header declaring the stated size, at most max_image_pixels."""
    from bbcs.images import ImageRefused, check_declared

    for image in (testing.jpeg_header(width, height) + data, png_header(width, height) + data):
        try:
            size = check_declared(image, max_pixels=25_000_000, expected=(width, height))
        except ImageRefused:
            assert width * height > 25_000_000
        else:
            assert size == (width, height) and width * height <= 25_000_000


@pytest.mark.parametrize("value", [float("nan"), float("inf"), -float("inf")])
def test_non_finite_numbers_are_refused_with_the_field_named(value):
    with pytest.raises(ValueError, match="yaw_deg"):
        m.Telemetry(**{**testing.telemetry().model_dump(), "yaw_deg": value})
