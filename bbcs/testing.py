"""Helpers for tests and benchmarks: example messages and a local router.

Nothing here is used by the running system; it exists so that tests,
benchmarks and users' own tests build valid messages and a private Zenoh
router on loopback the same way.
"""

from __future__ import annotations

import socket
import time
from collections.abc import Iterator
from contextlib import contextmanager

import numpy as np

from bbcs import keys, messages as m
from bbcs.images import PNG_MAGIC, declared_size
from bbcs.router import Router
from bbcs.settings import Settings, ZenohSettings

# 1×1 pixel images, the smallest valid files of each kind.
TINY_PNG = bytes.fromhex(
    "89504e470d0a1a0a0000000d4948445200000001000000010800000000"
    "3a7e9b550000000a49444154789c6360000000020001e221bc330000000049454e44ae426082")
def jpeg_header(width: int = 1, height: int = 1) -> bytes:
    """The start of a JPEG declaring ``width`` × ``height`` pixels (its frame header, SOF0, one component),
    for data that is a JPEG in name only (``jpeg_header() + junk``): it passes the header check and fails
    to decode."""
    return b"\xff\xd8\xff\xc0\x00\x0b\x08" + height.to_bytes(2, "big") + width.to_bytes(2, "big") + b"\x01\x01\x11\x00"


JPEG_HEADER = jpeg_header()


def png_bomb(width: int = 20000, height: int = 20000) -> bytes:
    """A valid grey PNG of ``width`` × ``height`` black pixels, deflated to a few hundred kilobytes: decoding
    it takes ``width * height`` bytes (a decompression bomb)."""
    import struct
    import zlib

    def chunk(kind: bytes, body: bytes) -> bytes:
        return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body))
    deflate, rows, parts = zlib.compressobj(9), bytes(width + 1) * 256, []
    for start in range(0, height, 256):
        parts.append(deflate.compress(rows if start + 256 <= height else bytes(width + 1) * (height - start)))
    parts.append(deflate.flush())
    header = struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0)
    return PNG_MAGIC + chunk(b"IHDR", header) + chunk(b"IDAT", b"".join(parts)) + chunk(b"IEND", b"")
TINY_JPEG_HEADER = JPEG_HEADER + b"\xff\xd9"


def free_port() -> int:
    """A TCP port on loopback that nothing listens on right now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def client_settings(endpoint: str, *, mission: str = "demo", shared_memory: bool | None = None, **more) -> Settings:
    """Settings of a client of the router at ``endpoint`` (multicast off; ``shared_memory`` as
    :class:`~bbcs.settings.ZenohSettings` has it)."""
    return Settings(mission=mission, zenoh=ZenohSettings(mode="client", connect=[endpoint],
                                                         shared_memory=shared_memory), **more)


@contextmanager
def local_router(*, mission: str = "demo", shared_memory: bool | None = None) -> Iterator[str]:
    """A router on a fresh loopback port; yields its endpoint."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    settings = Settings(mission=mission, zenoh=ZenohSettings(mode="router", listen=[endpoint],
                                                           shared_memory=shared_memory))
    with Router(settings):
        yield endpoint


def wait_durable(board, store: str, count: int, *, timeout: float = 20.0) -> m.StoreStats:
    """Block until store ``store`` has settled ``count`` samples: committed them to disk, or (a camera
    stream's between two it writes, ``--frame-interval``) kept them as their key's latest value only.

    Asks the store's own stats queryable, so it synchronises on the store's
    state, not on time. Raises TimeoutError past ``timeout`` seconds.
    """
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        stats = board.latest(keys.store_stats(board.mission, store), m.StoreStats, timeout=5)
        if stats is not None and stats.message.durable + stats.message.thinned >= count:
            return stats.message
    raise TimeoutError(f"store {store} did not make {count} samples durable within {timeout} s")


def telemetry(uav: str = "karma", *, stamp_ns: int | None = None, east_m: float = 10.0,
              rng: np.random.Generator | None = None) -> m.Telemetry:
    """A plausible telemetry message (random noise in the pose if ``rng``)."""
    noise = rng.normal(0, 0.5, 3) if rng is not None else np.zeros(3)
    return m.Telemetry(
        stamp_ns=time.time_ns() if stamp_ns is None else stamp_ns, uav=uav,
        position_enu_m=(east_m + noise[0], 20.0 + noise[1], 150.0 + noise[2]),
        lat_deg=40.2, lon_deg=-8.4, alt_m=420.0, roll_deg=0.5, pitch_deg=-1.0, yaw_deg=92.0,
        velocity_enu_mps=(1.0, 0.0, 0.0),
        pose_cov_m_deg=np.diag([4.0, 4.0, 9.0, 0.25, 0.25, 1.0]),
        velocity_cov_mps=np.eye(3) * 0.04, gps_satellites=11, gps_hdop=0.9,
    )


def frame(uav: str = "karma", camera: str = "visual", *, data: bytes | None = None, seq: int = 0,
          stamp_ns: int | None = None) -> m.Frame:
    """A frame message of the size its ``data`` declares; ``data`` defaults to a tiny PNG."""
    width, height = declared_size(TINY_PNG if data is None else data) or (1, 1)
    return m.Frame(stamp_ns=time.time_ns() if stamp_ns is None else stamp_ns, uav=uav, camera=camera,
                   channel=m.Channel.VISUAL, seq=seq, width_px=width, height_px=height,
                   encoding=m.ImageEncoding.PNG if data is None else m.ImageEncoding.JPEG,
                   data=TINY_PNG if data is None else data)


def one_of_each(mission: str = "demo") -> list[tuple[str, m.Message]]:
    """(key, message) for every message schema, each under its own key."""
    t = time.time_ns()
    h = np.array([[1.0, 0.01, 3.0], [0.0, 1.0, -2.0], [1e-5, 0.0, 1.0]])
    k = [[500.0, 0.0, 320.0], [0.0, 500.0, 240.0], [0.0, 0.0, 1.0]]
    est = m.Estimate(value=1.5, sigma=0.2)
    rng = np.random.default_rng(0)
    return [
        (keys.telemetry(mission, "karma"), telemetry(stamp_ns=t)),
        (keys.state(mission, "karma"), m.UavState(stamp_ns=t, uav="karma", kind=m.UavKind.AIRSHIP,
                                                   mode=m.UavMode.MISSION, capabilities=["visual", "survey"],
                                                   cameras=["visual"], battery_fraction=0.8)),
        (keys.camera_info(mission, "marvin", "ir"),
         m.CameraInfo(stamp_ns=t, uav="marvin", camera="ir", channel=m.Channel.IR, width_px=640, height_px=480,
                      camera_matrix_px=k, distortion=[0.01, -0.002, 0, 0, 0], has_pan_tilt=True,
                      pan_limits_deg=(-170, 170), tilt_limits_deg=(-90, 10), max_rate_dps=30)),
        (keys.frame(mission, "karma", "visual"), frame(stamp_ns=t, seq=7)),
        (keys.frame_header(mission, "karma", "visual"), frame(stamp_ns=t, seq=7).header()),
        (keys.command(mission, "marvin", "gimbal"),
         m.Command(stamp_ns=t, uav="marvin", verb=m.CommandVerb.GIMBAL, command_id="c-1", issuer="station",
                   pan_deg=10.0, tilt_deg=-45.0)),
        (keys.motion(mission, "marvin", "visual"),
         m.FrameMotion(stamp_ns=t, uav="marvin", camera="visual", seq=8, ref_seq=0, H_prev_from_cur=h,
                       H_ref_from_cur=h, inliers_px=rng.uniform(0, 640, (50, 2)),
                       outliers_px=rng.uniform(0, 640, (5, 2)), residual_px=0.4, elapsed_ms=6.2)),
        (keys.stabilised(mission, "marvin", "visual"),
         m.StabilisedFrame(stamp_ns=t, uav="marvin", camera="visual", seq=8, ref_seq=0, H_ref_from_cur=h,
                           width_px=1, height_px=1, encoding=m.ImageEncoding.PNG, data=TINY_PNG, scale=0.5)),
        (keys.tracks(mission, "karma", "visual"),
         m.TrackSet(stamp_ns=t, uav="karma", camera="visual", seq=3, tracks=[
             m.Track(track_id=1, box_px=(100, 120, 30, 20), centre_px=(115, 130), score=0.9,
                     state=m.TrackState.FOUND, ground_enu_m=(12.0, 30.0, 0.0), ground_cov_m2=np.eye(2))])),
        (keys.georef(mission, "karma", "visual"),
         m.GeoReference(stamp_ns=t, uav="karma", camera="visual", seq=3, H_ground_from_image=h,
                        h_cov=np.eye(9) * 1e-6)),
        (keys.geolocate(mission, "karma", "visual"),
         m.GeoPoint(stamp_ns=t, uav="karma", camera="visual", seq=3, pixel=(320.0, 240.0), enu_m=(12.0, 30.0, 0.0),
                    lat_deg=40.116, lon_deg=-8.247, alt_m=800.0, cov_m2=np.diag([4.0, 1.0]),
                    ellipse_m=(2.0, 1.0, 90.0), source="telemetry+tracking")),
        (keys.landmarks(mission),
         m.Landmarks(stamp_ns=t, landmarks=[m.Landmark(name="sw", enu_m=(-6.0, -6.0)),
                                            m.Landmark(name="tower", lat_deg=40.1161, lon_deg=-8.2471, side_m=2.0)])),
        (keys.terrain(mission), m.TerrainModel(stamp_ns=t, heights_m=np.array([[1.0, 2.0], [np.nan, 3.0]]),
                                               east_min_m=-10.0, north_max_m=10.0, resolution_m=10.0, source="example")),
        (keys.origin(mission), m.MissionOrigin(stamp_ns=t, lat_deg=40.116, lon_deg=-8.247, alt_m=780.0,
                                               height_datum=m.HeightDatum.GEOID, geoid_height_m=55.1,
                                               source="example")),
        (keys.fire(mission, "marvin", "ir"),
         m.FireObservation(stamp_ns=t, uav="marvin", camera="ir", seq=9, channel=m.Channel.IR,
                           threshold=520.0, fire_area_px=340, mask_png=TINY_PNG,
                           base_px=rng.uniform(0, 640, (20, 2)), top_px=rng.uniform(0, 640, (20, 2)),
                           base_enu_m=rng.uniform(0, 100, (20, 3)), base_cov_m2=np.tile(np.eye(2), (20, 1, 1)))),
        (keys.alarm(mission, "a1"),
         m.Alarm(stamp_ns=t, alarm_id="a1", state=m.AlarmState.CONFIRMED, position_enu_m=(40, 50, 0),
                 lat_deg=40.2, lon_deg=-8.4, cov_m2=np.eye(2) * 2, uavs=["karma", "marvin"],
                 frames=["karma/visual/3"], first_detected_ns=t - 10**9)),
        (keys.front(mission),
         m.FireFront(stamp_ns=t, front_lonlat_deg=[np.array([[-8.4, 40.2], [-8.3999, 40.2001]])],
                     burnt_lonlat_deg=np.array([[-8.4, 40.2], [-8.3999, 40.2], [-8.3999, 40.2001]]),
                     rate_of_spread_mps=est, flame_length_m=est, flame_height_m=est, base_width_m=est,
                     uavs=["karma"])),
        (keys.terrain_map(mission),
         m.TerrainMap(stamp_ns=t, width_px=1, height_px=1, encoding=m.ImageEncoding.PNG, data=TINY_PNG,
                      east_min_m=-50, north_min_m=-50, resolution_m_per_px=0.25, origin_lat_deg=40.2,
                      origin_lon_deg=-8.4)),
        (keys.ack(mission, "karma"),
         m.CommandAck(stamp_ns=t, uav="karma", command_id="c1", verb="gimbal", issuer="tester", status="applied")),
        (keys.plan(mission),
         m.MissionPlan(stamp_ns=t, mission=mission, tasks=[
             m.Task(uav="karma", role="survey", waypoints_enu_m=[(0, 0, 150), (100, 0, 150)])])),
        (keys.status(mission), m.MissionStatus(stamp_ns=t, mission=mission, state=m.MissionState.RUNNING,
                                               uavs_alive=["karma"])),
        (keys.errors(mission, "tester"), m.ErrorReport(stamp_ns=t, component="tester", key="comets/x",
                                                       kind="malformed", reason="example")),
        (keys.truth(mission, "uav", "karma", "pose"),
         m.TruthPose(stamp_ns=t, uav="karma", position_enu_m=(1, 2, 150), velocity_enu_mps=(0, 1, 0),
                     roll_deg=0, pitch_deg=1, yaw_deg=45)),
        (keys.truth(mission, "uav", "karma", "camera", "visual", "frame"),
         m.TruthFrame(stamp_ns=t, uav="karma", camera="visual", seq=3, H_image_from_ground=h,
                      R_world_from_cam=np.eye(3), centre_enu_m=(0, 0, 150),
                      boxes=[m.TruthBox(name="marvin", box_px=(10, 20, 5, 5))])),
        (keys.truth(mission, "fire"),
         m.TruthFire(stamp_ns=t, front_enu_m=[np.array([[10.0, 5.0], [10.5, 95.0]])],
                     burnt_enu_m=np.array([[0.0, 5.0], [10.0, 5.0], [10.5, 95.0], [0.0, 95.0]]),
                     rate_of_spread_mps=0.2, intensity_kw_m=6000, flame_length_m=4.2, flame_height_m=3.7,
                     flame_tilt_deg=28)),
        (keys.beat(mission, "aiip", "stabiliser", "a1b2c3"),
         m.WorkerBeat(stamp_ns=t, role="aiip", name="stabiliser", instance="a1b2c3", uavs=["karma", "marvin"])),
        (keys.store_stats(mission, "store"), m.StoreStats(stamp_ns=t, name="store", keys=1, accepted=1,
                                                          durable=1, rejected=0, samples_on_disk=1)),
        (keys.durable(mission, "store"), m.DurableReceipt(stamp_ns=t, name="store", key=keys.alarm(mission, "a1"),
                                                          time_ns=t, durable=True)),
    ]
