"""The tracking service: objects followed in camera streams, on request, and the camera steered.

Templates arrive as ``track`` commands (``uav/<uav>/cmd/track`` with the camera,
a PNG patch and a command id): each starts a track on that camera (the same
command id again replaces its template). For every frame of a tracked camera with
its motion (``aiip/<uav>/<cam>/motion``), and its geo-reference (``.../georef``) when
one comes before the next frame's motion, each track of the camera is stepped
(:class:`aiip_core.tracker.Tracker`) and ``aiip/<uav>/<cam>/tracks`` is published: per
object its id, box, centre, score, state, and its ground position and covariance when
the frame was geo-referenced. When the camera has a pan-tilt
unit (its CameraInfo says so) and ``steer`` is on, the first found track (else
the first coasting on its prediction) steers it: a ``gimbal`` command a frame along a path, within the unit's limits and rate,
that brings it to the image centre and keeps it in view
(:func:`.core.gimbal_control.steer`).
"""

from __future__ import annotations

import logging
import threading
from collections import OrderedDict

import cv2
import numpy as np

from pydantic import BaseModel, ConfigDict, Field

from bbcs import keys, messages as m
from geometry.ground import Plane
from bbcs.board import Blackboard
from aiip_core.georef import locate_by_homography
from aiip_core.gimbal_control import steer
from geometry.camera import CameraModel
from aiip_core.tracker import Tracker, warm_up
from service_layer.service import StreamService

log = logging.getLogger(__name__)


class Params(BaseModel):
    model_config = ConfigDict(extra="forbid")
    steer: bool = Field(True, description="steer pan-tilt cameras to keep the first found (else coasting) track "
                                          "centred")


class TrackService(StreamService):
    """Follows the requested objects in the streams of ``uav``/``camera`` (wildcards allowed)."""

    name = "tracker"
    reads = ("uav/{uav}/cmd/track", "uav/{uav}/camera/{camera}/info", "uav/{uav}/camera/{camera}/frame",
             "aiip/{uav}/{camera}/georef", "aiip/{uav}/{camera}/motion")
    writes = ("aiip/{uav}/{camera}/tracks", "uav/{uav}/cmd/gimbal")
    pairs = ("motion", "georef")
    optional = ("georef",)
    backlog = 64
    Params = Params

    def __init__(self, board: Blackboard, *, uav: str = "*", camera: str = "*", steer: bool = True) -> None:
        super().__init__(board, uav=uav, camera=camera)
        self.steer = steer
        self.tracks: dict[tuple[str, str], OrderedDict[str, tuple[int, Tracker]]] = {}
        self.previous: dict[tuple[str, str], tuple[int, int, np.ndarray]] = {}   # seq, stamp, grey
        self.gimbal_commands = 0
        self.last_box: dict[int, tuple[float, float, float, float]] = {}
        self._next_id = 0
        self._lock = threading.Lock()

    # -- inputs -----------------------------------------------------------------

    def on_message(self, key: str, message) -> None:
        if isinstance(message, m.Command):
            self._start_track(key, message)

    def wants(self, uav: str, camera: str, frame: m.Frame | None) -> bool:
        return (uav, camera) in self.tracks          # frames and motions matter only where something is tracked

    def _start_track(self, key: str, command: m.Command) -> None:
        camera = command.camera
        if camera is None:
            self.board.report_problem(key, "invalid_command", "a track command needs the camera")
            return
        template = cv2.imdecode(np.frombuffer(command.template_png, np.uint8), cv2.IMREAD_GRAYSCALE)
        try:
            tracker = Tracker(template)
        except (ValueError, AttributeError) as exc:
            self.board.report_problem(key, "invalid_template", f"command {command.command_id}: {exc}")
            return
        with self._lock:
            streams = self.tracks.setdefault((command.uav, camera), OrderedDict())
            track_id = streams[command.command_id][0] if command.command_id in streams else self._next_id
            self._next_id += command.command_id not in streams
            streams[command.command_id] = (track_id, tracker)
        log.info("tracking %s on %s/%s as track %d", command.command_id, command.uav, camera, track_id)

    def release(self, uav: str) -> None:
        """Another instance steps ``uav``'s tracks now: its last frames go (its tracks' templates stay: every
        instance hears the track commands, and one taking a camera over finds the objects again by their
        templates)."""
        with self._lock:
            for stream in [stream for stream in list(self.previous) if stream[0] == uav]:
                self.previous.pop(stream, None)

    # -- work -------------------------------------------------------------------

    def process(self, results: tuple[m.FrameMotion, m.GeoReference | None], frame: m.Frame | None) -> m.TrackSet | None:
        """Step every track of a camera on its frame (with its motion and, when one came, its geo-reference);
        publish and return the TrackSet."""
        motion, georef = results
        stream = (motion.uav, motion.camera)
        with self._lock:
            tracks = list(self.tracks.get(stream, {}).values())
        if frame is None:
            self.skipped["the frame of a motion did not arrive"] += 1
            return None
        picture = self.picture(frame, grey_only=True)
        if picture is None:
            return None
        gray = picture.grey
        previous = self.previous.get(stream)
        self.previous[stream] = (motion.seq, motion.stamp_ns, gray)
        interval_s = 1.0 if previous is None else max((motion.stamp_ns - previous[1]) / 1e9, 1e-3)
        usable = (previous is not None and motion.status == "ok" and motion.H_prev_from_cur is not None
                  and motion.prev_seq == previous[0])      # the homography is to the frame tracked last
        H_cur_from_prev = np.linalg.inv(np.asarray(motion.H_prev_from_cur)) if usable else None
        results = []
        for track_id, tracker in tracks:
            fix = tracker.step(previous[2] if usable else None, gray, H_cur_from_prev, motion.stamp_ns,
                               np.asarray(motion.outliers_px))
            if fix.state == "lost":                  # box and centre: where it was last
                x, y, w, h = self.last_box.get(track_id, (0.0, 0.0, 1.0, 1.0))
                results.append(m.Track(track_id=track_id, box_px=(max(x, 0.0), max(y, 0.0), w, h),
                                       centre_px=(x + w / 2, y + h / 2), score=0.0, state=m.TrackState.LOST))
                continue
            self.last_box[track_id] = fix.box
            ground = None
            if georef is not None:
                points, covs, valid = locate_by_homography(georef.H_ground_from_image, georef.h_cov, [fix.centre])
                ground = (points[0], covs[0]) if valid[0] else None
            results.append(m.Track(
                track_id=track_id, box_px=tuple(max(0.0, v) if i < 2 else v for i, v in enumerate(fix.box)),
                centre_px=fix.centre, score=fix.score, state=m.TrackState(fix.state),
                ground_enu_m=None if ground is None else (float(ground[0][0]), float(ground[0][1]), float(Plane(
                    georef.ground_up_m, tuple(georef.ground_slope)).height_at(ground[0])[0])),
                ground_cov_m2=None if ground is None else ground[1]))
        followed = [r for r in results if r.state == "found"] or [r for r in results if r.state == "coasting"]
        if self.steer and followed:                 # the first found track, else the first one coasting
            self._steer(frame, followed[0].centre_px, interval_s)
        track_set = m.TrackSet(stamp_ns=motion.stamp_ns, uav=motion.uav, camera=motion.camera, seq=motion.seq,
                               tracks=results)
        self.board.put(keys.tracks(self.board.mission, motion.uav, motion.camera), track_set)
        self.processed += 1
        return track_set

    def _steer(self, frame: m.Frame, centre: tuple[float, float], interval_s: float) -> None:
        """Command the gimbal along a path that brings ``centre`` to the image centre and keeps it in view,
        as far as its rate allows until the next frame (``interval_s`` after this one)."""
        info = self.camera_info.get((frame.uav, frame.camera))
        if info is None or not info.has_pan_tilt or frame.pan_deg is None or frame.tilt_deg is None:
            return
        camera = CameraModel.of(info, frame)
        pan, tilt = steer(camera.K, camera.size_px, (camera.pan_deg, camera.tilt_deg), centre, camera.gimbal,
                          interval_s, camera.mount_rpy_deg)
        self.gimbal_commands += 1
        self.board.put(keys.command(self.board.mission, frame.uav, "gimbal"), m.Command(
            stamp_ns=frame.stamp_ns, uav=frame.uav, verb=m.CommandVerb.GIMBAL, camera=frame.camera,
            command_id=f"track-{self.gimbal_commands}", issuer="tracker", pan_deg=pan, tilt_deg=tilt))

    def setup(self) -> None:
        warm_up()

    def summary(self) -> str:
        return f"{self.processed} track sets, {self.gimbal_commands} gimbal commands"
