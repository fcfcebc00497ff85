"""The geo-reference service: every stabilised frame placed on the ground, with its uncertainty.

For every ``aiip/<uav>/<cam>/motion`` the stabiliser publishes, it takes the
UAV's telemetry interpolated to the frame's exposure, the camera's intrinsics
(``uav/<uav>/camera/<cam>/info``) and gimbal angles (from the frame), runs the
camera's :class:`~aiip_core.geofilter.GeoFilter` (predict with the
motion, update with telemetry, and with the mission's landmarks found in the
frame: at once in the first frame of a filter, then at most every ``landmark_interval_s``, the filter
tracking the frames in between), and publishes ``aiip/<uav>/<cam>/georef``. It answers
``aiip/<uav>/<cam>/geolocate?x=..;y=..[;seq=..|;stamp=..]`` with a GeoPoint (ENU,
WGS84, covariance, 1-σ ellipse) for a pixel of the latest frame or of a recent one
(by sequence number, or the one exposed nearest a time in nanoseconds).

Landmarks come from ``mission/landmarks`` (or a file given to the service); the ground from
``mission/terrain`` (a plane or an elevation grid, :class:`~bbcs.messages.TerrainModel`), or a DEM file
or a height given to the service, else the plane up = 0. Every pixel whose ray meets the ground within
``max_range_m`` gets its ground point, whatever else the frame shows (the sky of an oblique view).
Frames and motions wait for each other (a few per camera,
:class:`~service_layer.pairing.FramePairing`); each camera's pairs are processed in order by the layer's
executor, and when they arrive faster than that, or too late to matter, they are dropped and counted.
"""

from __future__ import annotations

import logging
import threading
from collections import OrderedDict, deque
from dataclasses import dataclass

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, FilePath

from bbcs import keys, messages as m
from bbcs.board import Blackboard
from geometry.dem import read_elevation
from geometry.geodesy import LocalFrame
from geometry.landmarks import load_landmarks
from geometry.ground import DEFAULT_RANGE_M, HIT, Elevation, Ground, Plane, fitted_plane, from_message, refusal
from service_layer.service import StreamService
from aiip_core import landmarks as markers
from aiip_core.geofilter import GeoFilter, GeoFilterParams
from aiip_core.georef import PoseSample, homography_covariance, interpolate, locate, locate_on_ground
from geometry.camera import CameraModel

log = logging.getLogger(__name__)
TELEMETRY_KEPT_S = 10.0
HISTORY_KEPT = 50


@dataclass(frozen=True)
class Located:
    """One frame's geo-reference, kept to answer geolocate queries."""

    seq: int
    stamp_ns: int
    control_px: np.ndarray
    x: np.ndarray
    cov_x: np.ndarray
    camera: CameraModel
    pose: PoseSample
    source: str


def describe_ground(ground: Ground) -> str:
    if isinstance(ground, Plane):
        return f"the plane up = {ground.up_m:g} m" + ("" if ground.flat else f", slope {ground.slope}")
    e0, n0, e1, n1 = ground.extent_m
    return (f"the terrain of {ground.source or 'a model'} ({ground.up_m.shape[1]} x {ground.up_m.shape[0]} cells of "
            f"{ground.resolution_m:g} m over {e0:.0f}..{e1:.0f} m east, {n0:.0f}..{n1:.0f} m north)")


def ellipse(cov: np.ndarray) -> tuple[float, float, float]:
    """1-σ ellipse of a 2×2 (east, north) covariance: semi-major, semi-minor (m), major axis azimuth (deg)."""
    values, vectors = np.linalg.eigh(cov)
    major = vectors[:, 1]
    return (float(np.sqrt(max(values[1], 0))), float(np.sqrt(max(values[0], 0))),
            float(np.degrees(np.arctan2(major[0], major[1])) % 180.0))


class Stream:
    """One camera: its filter, its recent geo-references, and its geolocate queryable while this instance
    serves it."""

    def __init__(self, uav: str, camera: str) -> None:
        self.uav, self.camera = uav, camera
        self.filter: GeoFilter | None = None
        self.filtered_seq: int | None = None        # the frame the filter's state is of
        self.history: OrderedDict[int, Located] = OrderedDict()
        self.searched_ns = -2**62                   # the exposure of the last frame searched for landmarks
        self.lock = threading.Lock()
        self.board = self.queryable = None

    def close(self) -> None:
        """Another instance geo-references the camera now (from the telemetry, which every instance keeps,
        and the landmarks): its queryable goes."""
        if self.queryable is not None:
            self.board.disown(self.queryable)


class Params(BaseModel):
    model_config = ConfigDict(extra="forbid")
    landmarks: FilePath | None = Field(None, description="a landmarks file (YAML or JSON, a list under "
                                                         "'landmarks'); default: mission/landmarks on the blackboard")
    ground_alt_m: float | None = Field(None, description="the ground plane's height in the mission frame, m "
                                                         "(default: mission/terrain, else 0)")
    dem: FilePath | None = Field(None, description="the terrain: a GeoTIFF elevation model or a LAS/LAZ point "
                                                   "cloud (default: mission/terrain on the blackboard)")
    vertical_offset_m: float = Field(0.0, description="with dem: the geoid's height above the ellipsoid, m, "
                                                      "added to the file's heights")
    max_range_m: float = Field(DEFAULT_RANGE_M, ge=1.0, description="the farthest ground point, m from the camera")
    landmark_interval_s: float = Field(0.3, ge=0.0, description="the least time between two searches of a camera's "
                                                                "frames for the landmarks (the filter tracks the "
                                                                "frames in between)")


class GeorefService(StreamService):
    """Geo-references every stabilised camera stream of ``uav``/``camera`` (wildcards allowed)."""

    name = "georef"
    reads = ("uav/{uav}/telemetry", "uav/{uav}/camera/{camera}/info", "uav/{uav}/camera/{camera}/frame",
             "mission/landmarks", "mission/terrain", "aiip/{uav}/{camera}/motion")
    writes = ("aiip/{uav}/{camera}/georef",)
    pairs = "motion"
    needs_mission_frame = True

    Params = Params

    @classmethod
    def from_params(cls, board, params: Params, **streams: str) -> GeorefService:
        """The service of its declared parameters: the landmarks file read now (ValueError naming it), the DEM
        once the mission frame is known."""
        given = load_landmarks(params.landmarks) if params.landmarks is not None else None
        reader = None if params.dem is None else (
            lambda frame: read_elevation(params.dem, frame, vertical_offset_m=params.vertical_offset_m))
        ground = None if params.ground_alt_m is None else Plane(params.ground_alt_m)
        return cls(board, **streams, landmarks=given, ground=ground, dem=reader, max_range_m=params.max_range_m,
                   landmark_interval_s=params.landmark_interval_s)

    def __init__(self, board: Blackboard, *, uav: str = "*", camera: str = "*",
                 landmarks: list[m.Landmark] | None = None, params: GeoFilterParams = GeoFilterParams(),
                 ground: Ground | None = None, dem=None, pixel_sigma_px: float = 1.0,
                 max_range_m: float = DEFAULT_RANGE_M, landmark_interval_s: float = 0.3) -> None:
        """``ground``: the ground, if given (else ``mission/terrain``, else the plane up = 0); ``dem``: a
        callable that reads it once the mission's origin is known (``LocalFrame -> Ground``)."""
        super().__init__(board, uav=uav, camera=camera)
        self.params = params
        self.given_ground = ground is not None or dem is not None
        self.ground: Ground = ground or Plane()
        self._dem = dem
        self.max_range_m = max_range_m
        self.landmark_interval_ns = int(landmark_interval_s * 1e9)
        self.pixel_sigma_px = pixel_sigma_px
        self.given_landmarks = landmarks
        self.landmarks: list[m.Landmark] = list(landmarks or [])
        self.poses: dict[str, deque[PoseSample]] = {}
        self.streams.make = self._new_stream
        self.sightings = 0
        self._lock = threading.Lock()

    # -- inputs -----------------------------------------------------------------

    def on_mission_frame(self, frame: LocalFrame) -> None:
        with self._lock:
            dem, self._dem = self._dem, None
        if dem is not None:                           # a DEM file is placed in the mission frame once it is known
            try:
                self.ground = dem(frame)
            except ValueError as exc:
                self.board.report_problem("dem", "unusable_terrain", str(exc))
                log.error("georef: %s; the ground stays the plane up = 0", exc)

    def on_telemetry(self, t: m.Telemetry) -> None:
        with self._lock:
            samples = self.poses.setdefault(t.uav, deque())
            samples.append(PoseSample.from_telemetry(t))
            while samples and samples[-1].stamp_ns - samples[0].stamp_ns > TELEMETRY_KEPT_S * 1e9:
                samples.popleft()

    def on_message(self, key: str, message) -> None:
        if isinstance(message, m.Landmarks):
            self._take_landmarks(message)
        elif isinstance(message, m.TerrainModel):
            self._take_terrain(key, message)

    def _take_landmarks(self, landmarks: m.Landmarks) -> None:
        if self.given_landmarks is None:
            self.landmarks = list(landmarks.landmarks)
            log.info("georef: %d landmarks from the blackboard", len(self.landmarks))

    def _take_terrain(self, key: str, terrain: m.TerrainModel) -> None:
        if self.given_ground:
            return
        try:
            self.ground = from_message(terrain)
        except ValueError as exc:
            self.board.report_problem(key, "unusable_terrain", str(exc))
            return
        log.info("georef: the ground is %s", describe_ground(self.ground))

    def _new_stream(self, uav: str, camera: str) -> Stream:
        """The camera's stream, with its geolocate queryable, on its first motion."""
        stream = Stream(uav, camera)
        stream.board = self.board
        stream.queryable = self.board.answer(keys.geolocate(self.board.mission, uav, camera), m.GeoPoint,
                                             lambda parameters: self._geolocate(stream, parameters))
        log.info("geo-referencing %s/%s", uav, camera)
        return stream

    # -- work -------------------------------------------------------------------

    def _pose_at(self, uav: str, stamp_ns: int) -> PoseSample | None:
        with self._lock:
            samples = list(self.poses.get(uav, ()))
        if not samples:
            return None
        after = next((s for s in samples if s.stamp_ns >= stamp_ns), None)
        before = next((s for s in reversed(samples) if s.stamp_ns <= stamp_ns), None)
        if before is None or after is None:
            nearest = before or after
            if abs(nearest.stamp_ns - stamp_ns) > 0.5e9:
                return None                         # too far from any telemetry to trust
            return nearest
        return interpolate(before, after, stamp_ns)

    def process(self, motion: m.FrameMotion, frame: m.Frame | None) -> m.GeoReference | None:
        """Geo-reference the frame of one motion, publish it, and return it (None when skipped)."""
        stream = self.streams.of(motion.uav, motion.camera)
        info = self.camera_info.get((motion.uav, motion.camera))
        if info is None:
            self.skipped["no camera info yet"] += 1
            return None
        pose = self._pose_at(motion.uav, motion.stamp_ns)
        if pose is None:
            self.skipped["no telemetry near the frame's exposure"] += 1
            return None
        camera = CameraModel.of(info, frame)
        filt = stream.filter
        tracked = (filt is not None and filt.ready and motion.status == "ok" and motion.H_prev_from_cur is not None
                   and motion.prev_seq == stream.filtered_seq)
        if not tracked or filt.ground is not self.ground:   # first frame, a broken chain, a new ground: telemetry
            filt = stream.filter = GeoFilter(camera, self.params, self.ground, self.max_range_m)
            tracked = False
        filt.camera = camera
        if tracked:
            inliers = max(len(motion.inliers_px), 8)
            filt.predict(np.asarray(motion.H_prev_from_cur), motion.stamp_ns,
                         2.0 * motion.residual_px * np.sqrt(8.0 / inliers))
        failure = filt.update_telemetry(pose)
        if failure is not None:
            stream.filter = None
            self.skipped[failure.reason[:60]] += 1
            return None
        stream.filtered_seq = motion.seq
        source = "telemetry+tracking" if tracked else "telemetry"
        due = not tracked or frame is not None and frame.stamp_ns - stream.searched_ns >= self.landmark_interval_ns
        if self.landmarks and frame is not None and self.origin is not None and due:   # a new filter: at once
            stream.searched_ns = frame.stamp_ns
            if self._use_landmarks(filt, frame):
                source += "+landmarks"
        H = filt.H_ground_from_image
        if not (np.isfinite(H).all() and np.isfinite(filt.cov_x).all()):
            stream.filter = None
            self.skipped["no finite ground relation (a camera at or below the ground?)"] += 1
            return None
        plane = self._plane_of(filt.x)
        georef = m.GeoReference(stamp_ns=motion.stamp_ns, uav=motion.uav, camera=motion.camera, seq=motion.seq,
                                H_ground_from_image=H, h_cov=homography_covariance(filt.x, filt.cov_x, filt.control_px),
                                ground_up_m=plane.up_m, ground_slope=plane.slope,
                                camera_enu_m=tuple(pose.position_enu_m), source=source)
        self.board.put(keys.georef(self.board.mission, motion.uav, motion.camera), georef)
        with stream.lock:
            stream.history[motion.seq] = Located(motion.seq, motion.stamp_ns, filt.control_px.copy(), filt.x.copy(),
                                                 filt.cov_x.copy(), camera, pose, source)
            while len(stream.history) > HISTORY_KEPT:
                stream.history.popitem(last=False)
        self.processed += 1
        return georef

    def _plane_of(self, x: np.ndarray) -> Plane:
        """The ground's plane through the control pixels' ground points (x (8,)): the ground itself when it
        is a plane."""
        if isinstance(self.ground, Plane):
            return self.ground
        points = x.reshape(4, 2)
        heights = self.ground.height_at(points)
        if not np.isfinite(heights).all():
            return Plane(float(np.nanmean(heights)) if np.isfinite(heights).any() else 0.0)
        return fitted_plane(np.column_stack([points, heights]))

    def _use_landmarks(self, filt: GeoFilter, frame: m.Frame) -> bool:
        """Search the frame for the landmarks and fuse those found; whether any was used."""
        centres = np.array([self._enu(lm) for lm in self.landmarks])
        sides = np.array([lm.side_m for lm in self.landmarks])
        radius = markers.search_radii(filt, centres)
        if not radius.any():
            return False                             # none can be in view
        picture = self.picture(frame, grey_only=True)
        if picture is None:
            return False
        found = markers.find(picture.grey, filt.H_ground_from_image, centres, sides, radius)
        if not found:
            return False
        used = filt.update_landmarks(np.array([s.pixel for s in found]), centres[[s.index for s in found]])
        self.sightings += int(used.sum())
        return bool(used.any())

    def _enu(self, landmark: m.Landmark) -> tuple[float, float]:
        if landmark.enu_m is not None:
            return landmark.enu_m
        e, n, _ = self.origin.to_enu(landmark.lat_deg, landmark.lon_deg, self.origin.alt_m)
        up = self.ground.height_at(np.array([[e, n]]))[0]
        if np.isfinite(up):                          # on its ground: ENU's east and north shift with height
            e, n, _ = self.origin.to_enu(landmark.lat_deg, landmark.lon_deg, self.origin.alt_m + float(up))
        return float(e), float(n)

    # -- queries ----------------------------------------------------------------

    def _geolocate(self, stream: Stream, parameters: dict[str, str]) -> m.GeoPoint:
        try:
            pixel = np.array([[float(parameters["x"]), float(parameters["y"])]])
        except (KeyError, ValueError):
            raise ValueError("geolocate needs numeric x and y parameters, e.g. ?x=320;y=240") from None
        if not np.isfinite(pixel).all():
            raise ValueError("x and y must be finite")
        with stream.lock:
            if not stream.history:
                raise ValueError(f"no geo-referenced frame of {stream.uav}/{stream.camera} yet")
            if "seq" in parameters:
                try:
                    located = stream.history.get(int(parameters["seq"]))
                except ValueError:
                    raise ValueError("seq must be an integer") from None
                if located is None:
                    raise ValueError(f"frame {parameters['seq']} is not among the {len(stream.history)} kept "
                                     f"({next(iter(stream.history))}..{next(reversed(stream.history))})")
            elif "stamp" in parameters:                # the frame exposed nearest that time (ns)
                try:
                    stamp = int(parameters["stamp"])
                except ValueError:
                    raise ValueError("stamp must be an integer time in nanoseconds") from None
                located = min(stream.history.values(), key=lambda f: abs(f.stamp_ns - stamp))
                if abs(located.stamp_ns - stamp) > 1e9:
                    raise ValueError(f"no kept frame within 1 s of stamp {stamp}")
            else:
                located = next(reversed(stream.history.values()))
        enu, cov, source = self._locate(located, pixel)
        lat, lon, alt = self.origin.to_geodetic(enu) if self.origin is not None else (0.0, 0.0, 0.0)
        return m.GeoPoint(stamp_ns=located.stamp_ns, uav=stream.uav, camera=stream.camera, seq=located.seq,
                          pixel=tuple(pixel[0]), enu_m=enu, lat_deg=lat, lon_deg=lon, alt_m=alt,
                          cov_m2=cov, ellipse_m=ellipse(cov), source=source)

    def _locate(self, located: Located, pixel: np.ndarray) -> tuple[tuple[float, float, float], np.ndarray, str]:
        """A pixel (1, 2) of a kept frame on the ground: ENU (3,), its covariance (2×2), how it was found.
        On a plane, through the filtered homography; on a terrain, its ray meets the terrain itself (from
        the frame's telemetry pose). ValueError, with why, for a pixel that has no ground point."""
        where = f"pixel ({pixel[0, 0]:g}, {pixel[0, 1]:g})"
        if isinstance(self.ground, Elevation):
            cov_pose = located.pose.cov.copy()
            cov_pose[3:, 3:] += np.eye(3) * self.params.camera_jitter_deg ** 2
            points, cov, why = locate_on_ground(located.pose.vector, cov_pose, located.camera, pixel, self.ground,
                                                self.pixel_sigma_px, self.max_range_m)
            if why[0] != HIT:
                raise ValueError(f"{where} has no ground point: it {refusal(int(why[0]), self.max_range_m)}")
            return tuple(float(v) for v in points[0]), cov[0], "telemetry+terrain"
        ground, cov, valid = locate(located.x, located.cov_x, pixel, located.control_px, self.pixel_sigma_px)
        if not valid[0]:
            raise ValueError(f"{where} has no ground point: it looks at or above the horizon")
        reach = float(np.linalg.norm(ground[0] - located.pose.position_enu_m[:2]))
        if reach > self.max_range_m:
            raise ValueError(f"{where} has no ground point: it meets the ground {reach:.0f} m away, beyond the "
                             f"range ({self.max_range_m:g} m)")
        up = float(self.ground.height_at(ground)[0])
        return (float(ground[0, 0]), float(ground[0, 1]), up), cov[0], located.source

    def setup(self) -> None:
        mission = self.board.mission
        if self.given_landmarks is None:
            stored = self.board.latest(keys.landmarks(mission), m.Landmarks, timeout=2.0)
            if stored is not None:
                self._take_landmarks(stored.message)
        if not self.given_ground:
            stored = self.board.latest(keys.terrain(mission), m.TerrainModel, timeout=2.0)
            if stored is not None:
                self._take_terrain(stored.key, stored.message)

    def summary(self) -> str:
        return f"{self.processed} published, {self.sightings} landmark sightings used"
