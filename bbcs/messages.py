"""Message models of the blackboard (pydantic v2), one per key-space row.

Conventions (see ``docs/keyspace.md``):

- ``stamp_ns``: UTC nanoseconds at the source (exposure time for frames).
- Local metric frame: ENU metres from the scenario origin (``*_enu_m``);
  geodetic WGS84 as ``lat_deg``/``lon_deg``, ellipsoidal height ``alt_m``.
- Attitude: ``roll_deg``, ``pitch_deg``, ``yaw_deg``; yaw is the heading,
  clockwise from north.
- Pixels: x right, y down, origin at the centre of the top-left pixel.
  Homographies are named by direction: ``H_ref_from_cur`` maps current
  pixels onto reference pixels.

Each model has a ``schema_name`` and ``schema_version``; a payload carries
both (``_schema``, ``_v``). A change that adds or renames fields bumps the
version and adds an entry to the model's ``migrations`` so that older
payloads still decode.
"""

from __future__ import annotations

from collections.abc import Callable
from enum import StrEnum
from typing import Annotated, Any, ClassVar

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, StringConstraints, ValidationInfo, model_validator

from bbcs.arrays import Covariance, Covariances2, HeightGrid, Matrix3, Points2, Points3, no_points
from bbcs.images import DEFAULT_MAX_IMAGE_PIXELS, JPEG_MAGIC, PNG_MAGIC, check_declared
from bbcs.keys import MAX_SEGMENT_CHARS

FiniteFloat = Annotated[float, Field(allow_inf_nan=False)]
NonNegFloat = Annotated[float, Field(ge=0, allow_inf_nan=False)]
PositiveFloat = Annotated[float, Field(gt=0, allow_inf_nan=False)]
Fraction = Annotated[float, Field(ge=0, le=1, allow_inf_nan=False)]
StampNs = Annotated[int, Field(ge=0, description="UTC nanoseconds since the Unix epoch")]
Segment = Annotated[str, StringConstraints(max_length=MAX_SEGMENT_CHARS, pattern=r"^[a-z0-9_-]+$")]
"""A key segment (a UAV, a camera, a component): what ``bbcs.keys`` takes."""
Vec2 = tuple[FiniteFloat, FiniteFloat]
Vec3 = tuple[FiniteFloat, FiniteFloat, FiniteFloat]
Latitude = Annotated[float, Field(ge=-90, le=90, allow_inf_nan=False)]
Longitude = Annotated[float, Field(ge=-180, le=180, allow_inf_nan=False)]
PixelBox = tuple[FiniteFloat, FiniteFloat, NonNegFloat, NonNegFloat]
"""(x, y, width, height) in pixels; (x, y) is the top-left corner."""



class Message(BaseModel):
    """Base of every blackboard message."""

    model_config = ConfigDict(extra="forbid", frozen=True, arbitrary_types_allowed=True,
                              ser_json_bytes="base64", val_json_bytes="base64")

    schema_name: ClassVar[str]
    schema_version: ClassVar[int] = 1
    migrations: ClassVar[dict[int, Callable[[dict[str, Any]], dict[str, Any]]]] = {}
    """``{old_version: fn}``: fn turns a payload of old_version into old_version + 1."""

    stamp_ns: StampNs

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        cls.schema_name = cls.__name__


class ImageEncoding(StrEnum):
    JPEG = "jpeg"
    PNG = "png"


class Channel(StrEnum):
    VISUAL = "visual"
    IR = "ir"


def max_image_pixels(info: ValidationInfo) -> int:
    """The reader's image size limit (``codec.decode(..., max_image_pixels=)`` puts it in the context)."""
    return (info.context or {}).get("max_image_pixels", DEFAULT_MAX_IMAGE_PIXELS)


def _check_image(data: bytes, encoding: ImageEncoding, info: ValidationInfo,
                 expected: tuple[int, int] | None = None) -> None:
    """The data starts like its encoding and its header declares ``expected`` (width, height) pixels,
    within the reader's limit: checked before anything decodes it."""
    if not data:
        raise ValueError("image data is empty")
    magic = JPEG_MAGIC if encoding is ImageEncoding.JPEG else PNG_MAGIC
    if not data.startswith(magic):
        raise ValueError(f"image data does not start like a {encoding.value.upper()} file")
    check_declared(data, max_pixels=max_image_pixels(info), expected=expected, what="image data")


class EncodedImage(Message):
    """Fields shared by every message that carries an encoded image. The header of ``data`` must declare
    ``width_px`` × ``height_px`` pixels, within the reader's ``max_image_pixels``."""

    width_px: Annotated[int, Field(gt=0)]
    height_px: Annotated[int, Field(gt=0)]
    encoding: ImageEncoding
    data: bytes = Field(repr=False)

    @model_validator(mode="after")
    def _image_header(self, info: ValidationInfo) -> EncodedImage:
        _check_image(self.data, self.encoding, info, (self.width_px, self.height_px))
        return self


# -- vehicles and sensors -----------------------------------------------------

class GpsFix(StrEnum):
    NONE = "none"
    FIX_2D = "2d"
    FIX_3D = "3d"
    RTK = "rtk"


class Telemetry(Message):
    """Pose and velocity of a UAV with their covariance, stamped at the source.

    ``pose_cov_m_deg`` is 6×6 over (east_m, north_m, up_m, roll_deg,
    pitch_deg, yaw_deg); ``velocity_cov_mps`` is 3×3 over the ENU velocity.
    """

    uav: Segment
    position_enu_m: Vec3
    lat_deg: Latitude
    lon_deg: Longitude
    alt_m: FiniteFloat
    roll_deg: FiniteFloat
    pitch_deg: FiniteFloat
    yaw_deg: FiniteFloat
    velocity_enu_mps: Vec3
    pose_cov_m_deg: Covariance(6)
    velocity_cov_mps: Covariance(3)
    gps_fix: GpsFix = GpsFix.FIX_3D
    gps_satellites: Annotated[int, Field(ge=0)] = 0
    gps_hdop: NonNegFloat = 0.0
    imu_ok: bool = True


class UavKind(StrEnum):
    AIRSHIP = "airship"
    HELICOPTER = "helicopter"
    TELEOPERATED = "teleoperated"


class UavMode(StrEnum):
    IDLE = "idle"
    MISSION = "mission"
    HOLD = "hold"
    GOTO = "goto"
    RETURNING = "returning"
    MANUAL = "manual"
    REPLAY = "replay"


class UavState(Message):
    """Kind, capabilities and mode of a UAV."""

    uav: Segment
    kind: UavKind
    mode: UavMode
    capabilities: list[str] = Field(default_factory=list)
    cameras: list[Segment] = Field(default_factory=list)
    battery_fraction: Fraction = 1.0


class CameraInfo(Message):
    """Intrinsics (OpenCV convention), distortion, mount and gimbal state.

    ``mount_rpy_deg`` is the camera's fixed rotation on the body before the
    gimbal; ``pan_deg``/``tilt_deg`` are the gimbal's current angles (tilt
    negative looks down).
    """

    uav: Segment
    camera: Segment
    channel: Channel
    width_px: Annotated[int, Field(gt=0)]
    height_px: Annotated[int, Field(gt=0)]
    camera_matrix_px: Matrix3
    distortion: list[FiniteFloat] = Field(default_factory=list, max_length=14)
    mount_rpy_deg: Vec3 = (0.0, 0.0, 0.0)
    pan_deg: FiniteFloat = 0.0
    tilt_deg: FiniteFloat = 0.0
    has_pan_tilt: bool = False
    pan_limits_deg: Vec2 = (0.0, 0.0)
    tilt_limits_deg: Vec2 = (0.0, 0.0)
    max_rate_dps: NonNegFloat = 0.0

    @model_validator(mode="after")
    def _intrinsics(self) -> CameraInfo:
        k = self.camera_matrix_px
        if k[0][0] <= 0 or k[1][1] <= 0:
            raise ValueError("camera_matrix_px: focal lengths fx, fy must be positive")
        if k[2] != (0.0, 0.0, 1.0):
            raise ValueError("camera_matrix_px: last row must be (0, 0, 1)")
        return self


class CameraExposure(Message):
    """What a camera's frame says of its exposure, with or without the pixels (the fields :class:`Frame` and
    :class:`FrameHeader` share; not a message of its own)."""

    uav: Segment
    camera: Segment
    channel: Channel
    seq: Annotated[int, Field(ge=0)]
    ir_scale_k_per_count: PositiveFloat = 0.1
    ir_offset_k: FiniteFloat = 0.0
    pan_deg: FiniteFloat | None = None
    tilt_deg: FiniteFloat | None = None


class Frame(EncodedImage, CameraExposure):
    """One encoded image of a camera, stamped at exposure.

    Infrared frames are 16-bit PNG whose counts map to kelvin as
    ``T_K = count * ir_scale_k_per_count + ir_offset_k``. ``pan_deg`` and
    ``tilt_deg`` are the gimbal's angles at exposure, when the camera has one
    that reports them (CameraInfo's are only the latest, about once a second).
    """

    def header(self) -> FrameHeader:
        """What this frame says of itself without its pixels."""
        fields = {name: value for name, value in self.__dict__.items() if name != "data"}
        return FrameHeader(**fields, data_bytes=len(self.data))


class FrameHeader(CameraExposure):
    """A frame without its pixels, published beside it (``uav/<uav>/camera/<camera>/header``, the same
    ``stamp_ns`` and ``seq``) for those who need only what it says of itself: its time, size, encoding, the
    gimbal's angles. ``data_bytes``: the size of its encoded image. Its fields are the frame's but ``data``."""

    width_px: Annotated[int, Field(gt=0)]
    height_px: Annotated[int, Field(gt=0)]
    encoding: ImageEncoding
    data_bytes: Annotated[int, Field(gt=0)]


class CommandVerb(StrEnum):
    GIMBAL = "gimbal"
    GOTO = "goto"
    LOOK_AT = "look_at"
    HOLD = "hold"
    RETURN = "return"
    TRACK = "track"


_VERB_NEEDS = {
    CommandVerb.GIMBAL: ("pan_deg", "tilt_deg"),
    CommandVerb.GOTO: ("target_enu_m",),
    CommandVerb.LOOK_AT: ("target_enu_m",),
    CommandVerb.TRACK: ("template_png",),
}


class Command(Message):
    """A request to a UAV (or to a service acting for it).

    ``dwell_s`` (look_at only): look that long, then the camera goes back to what it did before (a
    second look asked by DACLE); without it the camera keeps looking at the target.
    """

    schema_version: ClassVar[int] = 2
    migrations: ClassVar[dict] = {1: lambda body: body}     # 2 added dwell_s

    uav: Segment
    verb: CommandVerb
    command_id: Annotated[str, Field(min_length=1, max_length=64)]
    issuer: Segment
    camera: Segment | None = None
    pan_deg: FiniteFloat | None = None
    tilt_deg: FiniteFloat | None = None
    target_enu_m: Vec3 | None = None
    speed_mps: PositiveFloat | None = None
    dwell_s: PositiveFloat | None = None
    template_png: bytes | None = Field(default=None, repr=False)

    @model_validator(mode="after")
    def _arguments(self, info: ValidationInfo) -> Command:
        missing = [f for f in _VERB_NEEDS.get(self.verb, ()) if getattr(self, f) is None]
        if missing:
            raise ValueError(f"command {self.verb.value!r} needs {', '.join(missing)}")
        if self.template_png is not None:
            _check_image(self.template_png, ImageEncoding.PNG, info)
        return self


class AckStatus(StrEnum):
    APPLIED = "applied"
    REJECTED = "rejected"


class CommandAck(Message):
    """A UAV's answer to a command: applied (at ``stamp_ns``, its mission time) or rejected, and why."""

    uav: Segment
    command_id: Annotated[str, Field(min_length=1, max_length=64)]
    verb: CommandVerb
    issuer: Segment
    status: AckStatus
    reason: str = ""


# -- AIIP results ------------------------------------------------------------

class FrameMotion(Message):
    """Motion of one frame: homographies to the previous and reference frames.

    ``status`` is ``"ok"`` or the reason the estimate failed (then the
    homographies are None). ``prev_seq`` is the frame ``H_prev_from_cur`` maps
    to: the last one stabilised, not always ``seq - 1`` (frames can be dropped).
    """

    uav: Segment
    camera: Segment
    seq: Annotated[int, Field(ge=0)]
    ref_seq: Annotated[int, Field(ge=0)]
    prev_seq: Annotated[int, Field(ge=0)] | None = None
    status: str = "ok"
    H_prev_from_cur: Matrix3 | None = None
    H_ref_from_cur: Matrix3 | None = None
    inliers_px: Points2 = Field(default_factory=lambda: no_points(2))
    outliers_px: Points2 = Field(default_factory=lambda: no_points(2))
    residual_px: NonNegFloat = 0.0
    elapsed_ms: NonNegFloat = 0.0


class StabilisedFrame(EncodedImage):
    """A frame warped onto its reference, optionally downscaled by ``scale``."""

    uav: Segment
    camera: Segment
    seq: Annotated[int, Field(ge=0)]
    ref_seq: Annotated[int, Field(ge=0)]
    H_ref_from_cur: Matrix3
    scale: Annotated[float, Field(gt=0, le=1)] = 1.0


class TrackState(StrEnum):
    FOUND = "found"
    COASTING = "coasting"
    LOST = "lost"


class Track(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, arbitrary_types_allowed=True)

    track_id: Annotated[int, Field(ge=0)]
    box_px: PixelBox
    centre_px: Vec2
    score: FiniteFloat
    state: TrackState
    ground_enu_m: Vec3 | None = None
    ground_cov_m2: Covariance(2) | None = None


class TrackSet(Message):
    uav: Segment
    camera: Segment
    seq: Annotated[int, Field(ge=0)]
    tracks: list[Track] = Field(default_factory=list)


class GeoReference(Message):
    """Image-to-ground homography of one frame and its covariance.

    ``H_ground_from_image`` maps pixel (x, y, 1) to ground (east_m, north_m, 1) on the ground plane
    ``up = ground_up_m + ground_slope · (east, north)`` (over a terrain: the plane through the ground
    points of the frame's control pixels, the homography exact at those pixels). It is normalised so
    that H[2, 2] = ±1 and the third coordinate of H @ (x, y, 1) is positive for the pixels on the ground
    side of the horizon (v1: H[2, 2] = 1 and that side unmarked). ``h_cov`` is the 9×9 covariance of its
    row-major entries. ``camera_enu_m`` is where the camera was (for the range of a pixel's ground point).
    """

    schema_version: ClassVar[int] = 2
    migrations: ClassVar[dict] = {1: lambda body: body}     # 2 added ground_slope, camera_enu_m; signed H

    uav: Segment
    camera: Segment
    seq: Annotated[int, Field(ge=0)]
    H_ground_from_image: Matrix3
    h_cov: Covariance(9)
    ground_up_m: FiniteFloat = 0.0
    ground_slope: Vec2 = (0.0, 0.0)
    camera_enu_m: Vec3 | None = None
    source: str = "telemetry"


class GeoPoint(Message):
    """A pixel of a frame located on the ground: local ENU and WGS84, with its covariance.

    ``cov_m2`` is 2×2 over (east, north); ``ellipse_m`` its 1-σ ellipse as
    (semi-major, semi-minor, orientation of the major axis in degrees east of north).
    """

    uav: Segment
    camera: Segment
    seq: Annotated[int, Field(ge=0)]
    pixel: Vec2
    enu_m: Vec3
    lat_deg: Latitude
    lon_deg: Longitude
    alt_m: FiniteFloat
    cov_m2: Covariance(2)
    ellipse_m: Vec3
    source: str


class TerrainModel(Message):
    """The mission's ground, as cartography gives it (``mission/terrain``): a plane ``up = up_m + slope ·
    (east, north)`` of the mission frame, or, with ``heights_m``, a grid of heights (ENU up, metres;
    (H, W), north up, NaN where there is no data) whose cell (row, col) is centred at ``east = east_min_m
    + (col + 0.5) * resolution_m``, ``north = north_max_m - (row + 0.5) * resolution_m``. ``source`` says
    where it came from (a DEM file, a point cloud, a scenario)."""

    up_m: FiniteFloat = 0.0
    slope: Vec2 = (0.0, 0.0)
    heights_m: HeightGrid | None = Field(default=None, repr=False)
    east_min_m: FiniteFloat = 0.0
    north_max_m: FiniteFloat = 0.0
    resolution_m: PositiveFloat = 1.0
    source: Annotated[str, Field(max_length=512)] = ""


class HeightDatum(StrEnum):
    ELLIPSOID = "ellipsoid"
    GEOID = "geoid"


class MissionOrigin(Message):
    """The mission frame (``mission/origin``): the WGS84 point (``alt_m`` above the ellipsoid) that is ENU
    (0, 0, 0), and the datum the terrain's heights are given in (above the ellipsoid, or above the geoid,
    which lies ``geoid_height_m`` above the ellipsoid at the origin). ``source``: who set it (a scenario,
    a mission file)."""

    lat_deg: Latitude
    lon_deg: Longitude
    alt_m: FiniteFloat = 0.0
    height_datum: HeightDatum = HeightDatum.ELLIPSOID
    geoid_height_m: FiniteFloat = 0.0
    source: Annotated[str, Field(max_length=512)] = ""


class Landmark(BaseModel):
    """A surveyed ground-control marker (``geometry.landmarks`` says what it looks like): its position as
    ``enu_m`` (east, north in the mission frame) or ``lat_deg`` and ``lon_deg``, and its side."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    name: Annotated[str, Field(min_length=1)]
    enu_m: Vec2 | None = None
    lat_deg: Latitude | None = None
    lon_deg: Longitude | None = None
    side_m: PositiveFloat = 3.0

    @model_validator(mode="after")
    def _one_position(self) -> Landmark:
        if (self.enu_m is None) == (self.lat_deg is None or self.lon_deg is None):
            raise ValueError(f"landmark {self.name!r}: give either enu_m or both lat_deg and lon_deg")
        return self


class Landmarks(Message):
    """The mission's ground-control markers."""

    landmarks: list[Landmark] = Field(max_length=1000)


class Estimate(BaseModel):
    """A value with its 1-σ uncertainty."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    value: FiniteFloat
    sigma: NonNegFloat

    @classmethod
    def median_of(cls, samples, floor: float = 0.0) -> Estimate | None:
        """The median of the finite ``samples`` and its 1-σ, 1.25 × their spread / √n (at least
        ``floor``; a single sample is ± itself); None without finite samples."""
        values = np.asarray(samples, np.float64).ravel()
        values = values[np.isfinite(values)]
        if len(values) == 0:
            return None
        sigma = 1.25 * float(np.std(values)) / np.sqrt(len(values)) if len(values) > 1 else abs(float(values[0]))
        return cls(value=float(np.median(values)), sigma=max(sigma, floor))


MASK_GROUND_FIRE, MASK_FLAMES = 1, 2
"""Values of a FireObservation's ``mask_png`` (0: no fire): fire on the ground (hot ground, the glowing
base, the flames' lower edge where the view shows it), flames (above the ground, hiding what is
behind them)."""


class FireRegion(BaseModel):
    """One connected fire region of a frame, located on the ground.

    ``enu_m`` is where its pixels' centroid lands (east, north, up) with ``cov_m2`` (2×2 over east, north:
    the geo-reference's uncertainty and a pixel of the centroid's); ``outline_enu_m`` the convex outline
    of its pixels on the ground (east, north), ``radius_m`` how far that reaches from ``enu_m``;
    ``peak_k`` its hottest pixel (infrared only, kelvin).
    """

    model_config = ConfigDict(extra="forbid", frozen=True, arbitrary_types_allowed=True)

    centre_px: Vec2
    area_px: Annotated[int, Field(gt=0)]
    enu_m: Vec3
    cov_m2: Covariance(2)
    outline_enu_m: Points2 = Field(default_factory=lambda: no_points(2))
    radius_m: NonNegFloat
    peak_k: FiniteFloat | None = None


MAX_VIEW_VERTICES = 64
MAX_OUTLINE_VERTICES = 20_000
"""A fire observation's ground outlines hold at most this many vertices in all (the fire service simplifies
a mask of speckles until they fit)."""


class FireObservation(Message):
    """Fire seen in one frame: mask, flame bases and tips, geo-located.

    ``mask_png`` (8-bit, the frame's size): 0 no fire, 1 fire on the ground (hot ground, the glowing
    base), 2 flames (visual only: what stands above the ground). ``base_px``/``top_px`` are the flame
    tips' bases and tips, ``base_enu_m`` the bases on the ground (east, north, up) with ``base_cov_m2``
    (2×2 over east, north each). ``H_ground_from_image`` is the frame's geo-reference; the flame
    height and length are the frame's medians over its tips (None when the view cannot size them).
    ``regions`` are the mask's connected regions on the ground (the alarms DACLE weighs). ``threshold``
    is what decided the fire: kelvin for infrared (the floor of burning), the red floor (grey level) for
    visual. ``view_enu_m`` (K, 2) is the ground the frame shows (its image cut at the horizon, mapped by
    the homography), ``fire_outlines_enu_m`` the outlines on the ground of the mask's fire on the ground
    (value 1), holes among them (even-odd): what EMS puts on its raster without decoding the mask (both
    None from a writer that gives only the mask).
    """

    schema_version: ClassVar[int] = 3
    migrations: ClassVar[dict] = {1: lambda body: body, 2: lambda body: body}   # 2 added regions, 3 the outlines

    uav: Segment
    camera: Segment
    seq: Annotated[int, Field(ge=0)]
    channel: Channel
    threshold: FiniteFloat
    fire_area_px: Annotated[int, Field(ge=0)]
    mask_png: bytes | None = Field(default=None, repr=False)
    base_px: Points2 = Field(default_factory=lambda: no_points(2))
    top_px: Points2 = Field(default_factory=lambda: no_points(2))
    base_enu_m: Points3 = Field(default_factory=lambda: no_points(3))
    base_cov_m2: Covariances2 = Field(default_factory=lambda: no_points(2, 2))
    H_ground_from_image: Matrix3 | None = None
    flame_height_m: Estimate | None = None
    flame_length_m: Estimate | None = None
    regions: list[FireRegion] = Field(default_factory=list, max_length=1024)
    view_enu_m: Points2 | None = None
    fire_outlines_enu_m: list[Points2] | None = Field(None, max_length=4096)

    @model_validator(mode="after")
    def _consistent(self, info: ValidationInfo) -> FireObservation:
        if self.view_enu_m is not None and len(self.view_enu_m) > MAX_VIEW_VERTICES:
            raise ValueError(f"view_enu_m has {len(self.view_enu_m)} vertices, more than {MAX_VIEW_VERTICES}")
        if self.fire_outlines_enu_m is not None and sum(map(len, self.fire_outlines_enu_m)) > MAX_OUTLINE_VERTICES:
            raise ValueError(f"fire_outlines_enu_m has more than {MAX_OUTLINE_VERTICES} vertices in all")
        if len(self.base_px) != len(self.top_px):
            raise ValueError("base_px and top_px must have one row per flame")
        if len(self.base_enu_m) != len(self.base_cov_m2):
            raise ValueError("base_enu_m and base_cov_m2 must have one row per point")
        if self.mask_png is not None:
            _check_image(self.mask_png, ImageEncoding.PNG, info)
        return self


# -- ground segment ----------------------------------------------------------

class AlarmState(StrEnum):
    DETECTED = "detected"
    CONFIRMING = "confirming"
    CONFIRMED = "confirmed"
    REJECTED = "rejected"


class AlarmEvidence(BaseModel):
    """What one camera made of an alarm's place in the frames it looked at.

    ``looks`` counts the frames whose view held the place, ``fire_looks`` those that saw fire there (in
    infrared: fire-hot, see ``docs/dacle.md``); ``peak_k`` is the hottest infrared pixel seen there.
    ``enu_m``/``cov_m2`` are this camera's own location of the alarm (east, north, up; 2×2), None until
    it saw fire.
    """

    model_config = ConfigDict(extra="forbid", frozen=True, arbitrary_types_allowed=True)

    uav: Segment
    camera: Segment
    channel: Channel
    looks: Annotated[int, Field(ge=0)]
    fire_looks: Annotated[int, Field(ge=0)]
    peak_k: FiniteFloat | None = None
    enu_m: Vec3 | None = None
    cov_m2: Covariance(2) | None = None


class Alarm(Message):
    """A possible fire and what DACLE made of it, at ``stamp_ns`` (mission time of its latest evidence).

    ``position_enu_m``/``cov_m2`` fuse the UAVs' locations (an information filter over one estimate per
    UAV); ``outline_lonlat_deg`` is the convex outline of what was seen there lately (lon, lat; GeoJSON
    order), ``radius_m`` how far it reaches from the position. ``uavs`` saw fire there, ``frames`` are
    the latest frames that did (``uav/camera/seq``), ``asked`` the cameras asked to look (``uav/camera``).
    ``reason`` says why the alarm is in its state.
    """

    alarm_id: Segment
    state: AlarmState
    position_enu_m: Vec3
    lat_deg: Latitude
    lon_deg: Longitude
    cov_m2: Covariance(2)
    outline_lonlat_deg: Points2 = Field(default_factory=lambda: no_points(2))
    radius_m: NonNegFloat = 0.0
    uavs: list[Segment] = Field(default_factory=list)
    frames: list[str] = Field(default_factory=list, max_length=256)
    first_detected_ns: StampNs
    confirmed_ns: StampNs | None = None
    evidence: list[AlarmEvidence] = Field(default_factory=list, max_length=256)
    asked: list[str] = Field(default_factory=list, max_length=256)
    reason: str = ""


class WithheldStatus(StrEnum):
    UNCONFIRMED = "unconfirmed"     # fire to the eye of too few UAVs; no infrared camera saw it hot
    REJECTED = "rejected"           # an infrared camera saw it cold, or DACLE rejected the alarm there


class WithheldRegion(BaseModel):
    """A fire-like region EMS kept out of the front, with why: its exterior ring ``outline_lonlat_deg``
    (lon, lat), its area, and the DACLE alarm whose rejection holds it out, if any."""

    model_config = ConfigDict(extra="forbid", frozen=True, arbitrary_types_allowed=True)

    status: WithheldStatus
    reason: Annotated[str, StringConstraints(max_length=512)]
    outline_lonlat_deg: Points2
    area_m2: NonNegFloat
    alarm_id: Segment | None = None


class FireFront(Message):
    """Fused fire front at ``stamp_ns``.

    ``front_lonlat_deg`` is a list of polylines, ``burnt_lonlat_deg`` the
    burnt polygon's exterior ring, both (lon, lat) in WGS84 (GeoJSON order). A metric is None
    when nothing measured it in the period (no advance watched, no view that could size the flames).
    ``other_burnt_lonlat_deg`` are the rings of the burnt regions apart from it (spot fires), largest
    first; ``withheld`` the fire-like regions the evidence keeps out of the front (largest first).
    """

    schema_version: ClassVar[int] = 2
    migrations: ClassVar[dict] = {1: lambda body: body}     # 2 added other_burnt_lonlat_deg, withheld

    front_lonlat_deg: list[Points2]
    burnt_lonlat_deg: Points2
    rate_of_spread_mps: Estimate | None = None
    flame_length_m: Estimate | None = None
    flame_height_m: Estimate | None = None
    base_width_m: Estimate | None = None
    uavs: list[Segment] = Field(default_factory=list)
    other_burnt_lonlat_deg: list[Points2] = Field(default_factory=list, max_length=64)
    withheld: list[WithheldRegion] = Field(default_factory=list, max_length=64)


class TerrainMap(EncodedImage):
    """Geo-referenced mosaic, north up: pixel (0, 0)'s top-left corner is at (east_min_m, north_max_m) of
    the mission frame, whose origin is (origin_lat_deg, origin_lon_deg, origin_alt_m). ``coverage_png``
    (8-bit, the map's size) is 255 where the ground was seen, 0 where not; ``frames`` counts the frames
    that went into it."""

    east_min_m: FiniteFloat
    north_min_m: FiniteFloat
    resolution_m_per_px: PositiveFloat
    origin_lat_deg: Latitude
    origin_lon_deg: Longitude
    origin_alt_m: FiniteFloat = 0.0
    coverage_png: bytes | None = Field(default=None, repr=False)
    frames: Annotated[int, Field(ge=0)] = 0

    @model_validator(mode="after")
    def _coverage(self, info: ValidationInfo) -> TerrainMap:
        if self.coverage_png is not None:
            _check_image(self.coverage_png, ImageEncoding.PNG, info, (self.width_px, self.height_px))
        return self

    @property
    def extent_m(self) -> tuple[float, float, float, float]:
        """(east_min, north_min, east_max, north_max) in metres."""
        return (
            self.east_min_m,
            self.north_min_m,
            self.east_min_m + self.width_px * self.resolution_m_per_px,
            self.north_min_m + self.height_px * self.resolution_m_per_px,
        )


class Task(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    uav: Segment
    role: str
    waypoints_enu_m: list[Vec3] = Field(default_factory=list)
    look_at_enu_m: Vec3 | None = None
    instructions: str = ""


class MissionPlan(Message):
    mission: Segment
    tasks: list[Task] = Field(default_factory=list)


class MissionState(StrEnum):
    PLANNING = "planning"
    RUNNING = "running"
    PAUSED = "paused"
    DONE = "done"
    ABORTED = "aborted"


class MissionStatus(Message):
    mission: Segment
    state: MissionState
    uavs_alive: list[Segment] = Field(default_factory=list)
    message: str = ""


class ErrorReport(Message):
    """A rejected input: where it came from, what was wrong, how many so far."""

    component: Segment
    key: str
    kind: str
    reason: str
    count: Annotated[int, Field(ge=1)] = 1
    suppressed: Annotated[int, Field(ge=0)] = 0


class WorkerBeat(Message):
    """One instance of a shared service at work (``workers/<role>/<name>/<instance>``, once every
    ``period_s``): its instance id (its Zenoh session's) and the UAVs it serves now."""

    role: Segment
    name: Segment
    instance: Segment
    uavs: Annotated[list[Segment], Field(max_length=4096)] = Field(default_factory=list)
    period_s: PositiveFloat = 1.0


class StoreStats(Message):
    """What a store holds and has made durable: samples ``accepted`` (in its memory), ``durable`` (on its
    disk), ``unwritten`` (accepted but never written: its disk failed or was too far behind), ``waiting``
    for the disk now, ``disk_error`` while its disk fails ("" when it works), and ``thinned``: camera
    stream samples kept as their key's latest value only (its frame interval)."""

    schema_version: ClassVar[int] = 3
    migrations: ClassVar[dict] = {1: lambda body: body,     # 2 added unwritten, waiting, disk_error
                                  2: lambda body: body}     # 3 added thinned

    name: Segment
    keys: Annotated[int, Field(ge=0)]
    accepted: Annotated[int, Field(ge=0)]
    durable: Annotated[int, Field(ge=0)]
    rejected: Annotated[int, Field(ge=0)]
    samples_on_disk: Annotated[int, Field(ge=0)]
    unwritten: Annotated[int, Field(ge=0)] = 0
    waiting: Annotated[int, Field(ge=0)] = 0
    disk_error: Annotated[str, Field(max_length=500)] = ""
    thinned: Annotated[int, Field(ge=0)] = 0


class DurableReceipt(Message):
    """A store's answer to a query on ``store/<name>/durable?key=K;t=TIME_NS;id=TS_ID_HEX;wait=S`` (is
    the sample put under K with that Zenoh timestamp on disk?): ``durable`` once it is committed there,
    waiting up to S seconds for it; else ``reason`` says why not."""

    name: Segment
    key: Annotated[str, Field(min_length=1, max_length=1024)]
    time_ns: Annotated[int, Field(ge=0)]
    durable: bool
    reason: str = ""


# -- simulator truth (under truth/, for evaluation only) ---------------------

class TruthPose(Message):
    """A vehicle's true pose."""

    uav: Segment
    position_enu_m: Vec3
    velocity_enu_mps: Vec3
    roll_deg: FiniteFloat
    pitch_deg: FiniteFloat
    yaw_deg: FiniteFloat


class TruthBox(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    name: Segment
    box_px: PixelBox


class TruthFrame(Message):
    """What was true when a frame was exposed: camera pose, ground homography, objects in view."""

    uav: Segment
    camera: Segment
    seq: Annotated[int, Field(ge=0)]
    H_image_from_ground: Matrix3
    R_world_from_cam: Matrix3
    centre_enu_m: Vec3
    boxes: list[TruthBox] = Field(default_factory=list)


class TruthFire(Message):
    """The simulated fire at ``stamp_ns``: front, burnt area and behaviour (ENU metres)."""

    front_enu_m: list[Points2]
    burnt_enu_m: Points2
    rate_of_spread_mps: NonNegFloat
    intensity_kw_m: NonNegFloat
    flame_length_m: NonNegFloat
    flame_height_m: NonNegFloat
    flame_tilt_deg: FiniteFloat


ALL_MESSAGES: tuple[type[Message], ...] = (
    Telemetry, UavState, CameraInfo, Frame, FrameHeader, Command, CommandAck, FrameMotion, StabilisedFrame,
    TrackSet, GeoReference, GeoPoint, Landmarks, TerrainModel, MissionOrigin, FireObservation, Alarm, FireFront, TerrainMap,
    MissionPlan, MissionStatus, ErrorReport, WorkerBeat, StoreStats, DurableReceipt, TruthPose, TruthFrame,
    TruthFire,
)
BY_SCHEMA: dict[str, type[Message]] = {m.schema_name: m for m in ALL_MESSAGES}
