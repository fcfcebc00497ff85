"""Locating one pixel on the ground, on files (``comets aiip geolocate``): the pose from a CameraInfo and
a Telemetry, or from a photo's own metadata (EXIF GPS, DJI gimbal attitude), the ground a plane or an
elevation file, the answer WGS84 and ENU with the 1-σ ellipse.

The pixel's ray is intersected with the ground itself (:func:`~.core.georef.locate_on_ground`), its
covariance carried from the pose's and the pixel's.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydantic import ValidationError

from aiip_core.georef import locate_on_ground
from geometry.camera import CameraModel
from aiip_services.georef_service import ellipse
from bbcs import codec, messages as m
from geometry.dem import read_elevation
from bbcs.files import read_text
from geometry.geodesy import LocalFrame, origin_from
from geometry.ground import DEFAULT_RANGE_M, HIT, Ground, Plane, refusal


@dataclass(frozen=True)
class Viewpoint:
    """A camera at a pose: the mission frame it is expressed in, the pose vector (6,) and its covariance
    (6×6, m and deg; the camera's vibration included), the camera."""

    frame: LocalFrame
    pose: np.ndarray
    cov: np.ndarray
    camera: CameraModel


def from_messages(camera_file: Path, pose_file: Path, jitter_deg: float = 0.5) -> Viewpoint:
    """A Viewpoint from a CameraInfo and a Telemetry as JSON files; ValueError naming what is wrong."""
    try:
        info = m.CameraInfo.model_validate_json(read_text(camera_file))
        telemetry = m.Telemetry.model_validate_json(read_text(pose_file))
    except ValidationError as exc:
        raise ValueError(f"the camera or pose file is not valid: {codec.validation_summary(exc)}") from None
    cov = np.asarray(telemetry.pose_cov_m_deg, np.float64).copy()
    cov[3:, 3:] += np.eye(3) * jitter_deg ** 2
    camera = CameraModel.of(info)
    pose = np.array([*telemetry.position_enu_m, telemetry.roll_deg, telemetry.pitch_deg, telemetry.yaw_deg])
    return Viewpoint(origin_from(telemetry), pose, cov, camera)


def from_photo(image: Path, ground_alt_m: float | None, sigma_m: float, sigma_deg: float,
               frame: LocalFrame | None = None) -> Viewpoint:
    """A Viewpoint from a photo's metadata, in ``frame`` or else a frame whose origin is on the ground under
    the camera (the ground's altitude ``ground_alt_m``, or the photo's relative altitude below it)."""
    from geometry.recorded import read_frame

    recorded = read_frame(image, "visual")              # RecordingError (a ValueError) says why not
    p = recorded.pose
    height = p.relative_alt_m if ground_alt_m is None else p.alt_m - ground_alt_m
    if height is None:
        raise ValueError(f"{image}: no relative altitude in its metadata: give --ground-alt")
    frame = frame or LocalFrame(p.lat_deg, p.lon_deg, p.alt_m - height)
    cov = np.diag([sigma_m ** 2] * 3 + [sigma_deg ** 2] * 3)
    camera = CameraModel(recorded.camera_matrix_px, recorded.width_px, recorded.height_px, 0.0, p.pitch_deg)
    return Viewpoint(frame, np.array([*frame.to_enu(p.lat_deg, p.lon_deg, p.alt_m), 0.0, 0.0, p.yaw_deg]), cov, camera)


def ground_of(viewpoint: Viewpoint, dem: Path | None, vertical_offset_m: float = 0.0,
              max_range_m: float = DEFAULT_RANGE_M) -> Ground:
    """The plane up = 0 of the viewpoint's frame, or the elevation file's ground within the range of it."""
    if dem is None:
        return Plane()
    e, n = viewpoint.pose[:2]
    return read_elevation(dem, viewpoint.frame, within_m=(e - max_range_m, n - max_range_m, e + max_range_m,
                                                          n + max_range_m), vertical_offset_m=vertical_offset_m)


def locate_pixel(viewpoint: Viewpoint, pixel: tuple[float, float], ground: Ground, pixel_sigma_px: float = 1.0,
                 max_range_m: float = DEFAULT_RANGE_M) -> dict:
    """The ground point of a pixel: lat, lon, alt, ENU, its covariance and 1-σ ellipse; ValueError with
    why when the pixel has none (at or above the horizon, beyond the range, over a hole of the terrain)."""
    camera = viewpoint.camera
    x, y = pixel
    if not (0 <= x <= camera.width_px - 1 and 0 <= y <= camera.height_px - 1):
        raise ValueError(f"pixel ({x:g}, {y:g}) is outside the {camera.width_px} x {camera.height_px} image")
    points, cov, why = locate_on_ground(viewpoint.pose, viewpoint.cov, camera, np.array([[x, y]]), ground,
                                        pixel_sigma_px, max_range_m)
    if why[0] != HIT:
        raise ValueError(f"pixel ({x:g}, {y:g}) has no ground point: it {refusal(int(why[0]), max_range_m)}")
    enu = tuple(float(v) for v in points[0])
    lat, lon, alt = viewpoint.frame.to_geodetic(enu)
    major, minor, azimuth = ellipse(cov[0])
    return {"lat_deg": lat, "lon_deg": lon, "alt_m": alt, "enu_m": enu, "cov_m2": cov[0].tolist(),
            "ellipse_m": {"semi_major": major, "semi_minor": minor, "azimuth_deg": azimuth}}
