"""Replaying recorded imagery as a UAV on the blackboard.

``comets agent --replay DIR`` publishes each recorded image as a frame of
``uav/<uav>/camera/<visual|ir>/frame`` with telemetry of the pose it was
taken from and camera info from its metadata (:mod:`geometry.recorded`),
at ``rate_hz`` images a second. Images that share a name stem (a visual and
a thermal shot) share one sequence number and stamp. A radiometric TIFF
beside a thermal image becomes a 16-bit PNG of kelvin (×10); without one,
the thermal JPEG is sent as it is. An unreadable image or one without pose
is skipped, reported under ``errors/<component>``, and the replay goes on.

The local ENU origin is the first image's position on the ground: its GPS
altitude less the recorded height above take-off when known, else less
``height_agl_m`` (which must then be given: FLAME 3's frames record none).
"""

from __future__ import annotations

import logging
import threading
import time
from pathlib import Path

import numpy as np

from bbcs import keys, messages as m
from bbcs.board import Blackboard
from uav_agents.agent import pace_to
from geometry.errors import RecordingError
from uav_agents.errors import ReplayError
from geometry.geodesy import LocalFrame
from geometry.recorded import RecordedFrame, read_frame, read_poses_csv, recording
from uav_agents.render import encode_ir_png

log = logging.getLogger(__name__)
NOMINAL_POSE_SIGMA = (3.0, 3.0, 5.0, 2.0, 2.0, 3.0)
"""1-σ of a recorded pose whose quality is not recorded: m (E, N, U) and deg (R, P, Y)."""


class Replayer:
    def __init__(self, board: Blackboard, folder: Path, *, uav: str = "replay", rate_hz: float = 1.0,
                 height_agl_m: float = 0.0, start_ns: int | None = None) -> None:
        if rate_hz <= 0:
            raise ValueError("rate_hz must be positive")
        self.board = board
        self.folder = Path(folder)
        self.uav = keys.validate_segment(uav, what="uav")
        self.rate_hz = rate_hz
        self.height_agl_m = height_agl_m
        self.start_ns = time.time_ns() if start_ns is None else start_ns
        self.items = recording(self.folder)
        self.stop_event = threading.Event()
        self.published = 0
        self.skipped = 0
        self.origin: LocalFrame | None = None

    def _origin(self, frame: RecordedFrame) -> LocalFrame:
        above = frame.pose.relative_alt_m if frame.pose.relative_alt_m is not None else self.height_agl_m
        if above <= 0:
            raise ReplayError(f"{frame.path} records no height above the ground (no relative altitude in its "
                              "metadata): give it (--height-agl), or every ray starts on the ground")
        return LocalFrame(frame.pose.lat_deg, frame.pose.lon_deg, frame.pose.alt_m - above)

    def run(self) -> None:
        board = self.board
        board.declare_presence("agent", self.uav)
        poses = {}
        stems = sorted({path.stem for path, _ in self.items})
        seq_of = {stem: i for i, stem in enumerate(stems)}
        for path, channel in self.items:
            if self.stop_event.is_set():
                break
            seq = seq_of[path.stem]
            pace_to(self.start_ns, seq / self.rate_hz, 1.0, self.stop_event)
            folder = path.parent
            if folder not in poses:
                poses[folder] = read_poses_csv(folder)
            try:
                recorded = read_frame(path, channel, poses[folder])
            except RecordingError as exc:
                self.skipped += 1
                board.report_problem(str(path), "replay", str(exc))
                continue
            self.origin = self.origin or self._origin(recorded)
            self._publish(recorded, seq, self.start_ns + int(round(seq / self.rate_hz * 1e9)))
        log.info("replay of %s: %d frames published, %d skipped", self.folder, self.published, self.skipped)

    def _publish(self, recorded: RecordedFrame, seq: int, stamp: int) -> None:
        board, mission, uav = self.board, self.board.mission, self.uav
        camera = recorded.channel
        pose = recorded.pose
        position = self.origin.to_enu(pose.lat_deg, pose.lon_deg, pose.alt_m)
        board.put(keys.telemetry(mission, uav), m.Telemetry(
            stamp_ns=stamp, uav=uav, position_enu_m=tuple(position), lat_deg=pose.lat_deg, lon_deg=pose.lon_deg,
            alt_m=pose.alt_m, roll_deg=0.0, pitch_deg=0.0, yaw_deg=pose.yaw_deg % 360,
            velocity_enu_mps=(0.0, 0.0, 0.0), pose_cov_m_deg=np.diag(np.square(NOMINAL_POSE_SIGMA)),
            velocity_cov_mps=np.eye(3), gps_satellites=0))
        board.put(keys.camera_info(mission, uav, camera), m.CameraInfo(
            stamp_ns=stamp, uav=uav, camera=camera, channel=recorded.channel, width_px=recorded.width_px,
            height_px=recorded.height_px, camera_matrix_px=recorded.camera_matrix_px, pan_deg=0.0,
            tilt_deg=pose.pitch_deg, has_pan_tilt=True))
        if recorded.temperature_c is not None:
            data, encoding = encode_ir_png(recorded.temperature_c + 273.15), m.ImageEncoding.PNG
        else:
            data = recorded.path.read_bytes()
            encoding = m.ImageEncoding.PNG if data.startswith(m.PNG_MAGIC) else m.ImageEncoding.JPEG
        frame = m.Frame(stamp_ns=stamp, uav=uav, camera=camera, channel=recorded.channel, seq=seq,
                        width_px=recorded.width_px, height_px=recorded.height_px, encoding=encoding, data=data)
        board.put(keys.frame_header(mission, uav, camera), frame.header())
        board.put(keys.frame(mission, uav, camera), frame)
        self.published += 1

    def stop(self) -> None:
        self.stop_event.set()
