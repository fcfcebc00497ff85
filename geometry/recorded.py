"""Reading recorded drone imagery: images, their pose and their camera.

Pure reading, no blackboard: :mod:`uav_agents.replay` publishes what this
module reads.

- Position: EXIF GPS (latitude, longitude, altitude).
- Attitude: XMP ``drone-dji:GimbalYawDegree`` ... when present, else the DJI
  maker-note text ``[GimbalDegree(Y,P,R):1623,-373,0]`` (tenths of a degree),
  else a ``poses.csv`` beside the images (``file,lat_deg,lon_deg,alt_m,
  yaw_deg,pitch_deg,roll_deg``).
- Intrinsics: ``camera.json`` in the image's folder when present
  (``{"hfov_deg": ...}`` or ``{"camera_matrix_px": [[...]]}``), else the EXIF
  35 mm-equivalent focal length (``f_px = f35 / 36 mm × width``), else a known
  horizontal field of view of the camera model.
- Radiometric temperature: a float TIFF (°C) of the same stem under
  ``tiff/`` for a thermal image.
"""

from __future__ import annotations

import csv
import json
import re
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path

import cv2
import numpy as np
from PIL import Image, UnidentifiedImageError

from bbcs.images import ImageRefused, check_file
from geometry.errors import RecordingError

GPS_IFD, EXIF_IFD = 0x8825, 0x8769
MAKER_NOTE, FOCAL_35 = 37500, 41989
KNOWN_HFOV_DEG = {("DJI", "MAVIC2-ENTERPRISE-ADVANCED", "thermal"): 57.0}
_XMP = re.compile(rb'drone-dji:(GimbalYawDegree|GimbalPitchDegree|GimbalRollDegree|RelativeAltitude)="([^"]+)"')
_NOTE = re.compile(rb"\[GimbalDegree\(Y,P,R\):(-?\d+),(-?\d+),(-?\d+)")
IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png", ".tif", ".tiff")


@dataclass(frozen=True)
class RecordedPose:
    lat_deg: float
    lon_deg: float
    alt_m: float
    yaw_deg: float
    pitch_deg: float
    roll_deg: float
    relative_alt_m: float | None = None


@dataclass(frozen=True)
class RecordedFrame:
    """One recorded image with what is known about it."""

    path: Path
    channel: str                        # "visual" or "ir"
    width_px: int
    height_px: int
    pose: RecordedPose
    camera_matrix_px: np.ndarray
    temperature_c: np.ndarray | None    # (H, W) float32 for radiometric IR


def _degrees(dms) -> float:
    d, m, s = (float(Fraction(v)) if not isinstance(v, float) else v for v in dms)
    return d + m / 60.0 + s / 3600.0


def _gps(exif) -> tuple[float, float, float]:
    gps = exif.get_ifd(GPS_IFD)
    if not gps or 2 not in gps or 4 not in gps:
        raise RecordingError("no EXIF GPS position")
    lat = _degrees(gps[2]) * (-1 if gps.get(1) == "S" else 1)
    lon = _degrees(gps[4]) * (-1 if gps.get(3) == "W" else 1)
    alt = float(gps.get(6, 0.0)) * (-1 if gps.get(5) in (b"\x01", 1) else 1)
    return lat, lon, alt


def _attitude(raw: bytes, exif) -> tuple[float, float, float, float | None] | None:
    xmp = dict(_XMP.findall(raw))
    if b"GimbalYawDegree" in xmp:
        rel = xmp.get(b"RelativeAltitude")
        return (float(xmp[b"GimbalYawDegree"]), float(xmp.get(b"GimbalPitchDegree", b"0")),
                float(xmp.get(b"GimbalRollDegree", b"0")), float(rel) if rel else None)
    note = exif.get_ifd(EXIF_IFD).get(MAKER_NOTE)
    match = _NOTE.search(note if isinstance(note, bytes) else raw)
    if match:
        y, p, r = (int(v) / 10.0 for v in match.groups())
        return y, p, r, None
    return None


def read_poses_csv(folder: Path) -> dict[str, RecordedPose]:
    path = folder / "poses.csv"
    if not path.exists():
        return {}
    poses = {}
    with path.open() as f:
        for row in csv.DictReader(f):
            try:
                poses[row["file"]] = RecordedPose(float(row["lat_deg"]), float(row["lon_deg"]), float(row["alt_m"]),
                                                  float(row["yaw_deg"]), float(row["pitch_deg"]),
                                                  float(row["roll_deg"]))
            except (KeyError, ValueError) as exc:
                raise RecordingError(f"{path}: bad row {row}: {exc}") from None
    return poses


def _intrinsics(exif, width: int, height: int, channel: str, folder: Path) -> np.ndarray:
    override = folder / "camera.json"
    if override.exists():
        spec = json.loads(override.read_text())
        if "camera_matrix_px" in spec:
            return np.asarray(spec["camera_matrix_px"], dtype=np.float64)
        hfov = float(spec["hfov_deg"])
        f = width / 2 / np.tan(np.radians(hfov) / 2)
    else:
        details = exif.get_ifd(EXIF_IFD)
        if details.get(FOCAL_35):
            f = float(details[FOCAL_35]) / 36.0 * width
        else:
            hfov = KNOWN_HFOV_DEG.get((exif.get(271), exif.get(272), "thermal" if channel == "ir" else "visual"))
            if hfov is None:
                raise RecordingError("no focal length in EXIF and no camera.json in the folder")
            f = width / 2 / np.tan(np.radians(hfov) / 2)
    return np.array([[f, 0.0, (width - 1) / 2], [0.0, f, (height - 1) / 2], [0.0, 0.0, 1.0]])


def read_frame(path: Path, channel: str, poses: dict[str, RecordedPose] | None = None) -> RecordedFrame:
    """Read one recorded image; RecordingError names what is missing or unreadable."""
    path = Path(path)
    try:
        check_file(path)                      # its header, before anything decodes it
    except ImageRefused as exc:
        raise RecordingError(str(exc)) from None
    try:
        raw = path.read_bytes()
        with Image.open(path) as image:
            image.verify()
        with Image.open(path) as image:
            exif = image.getexif()
            width, height = image.size
    except (OSError, UnidentifiedImageError, SyntaxError) as exc:
        raise RecordingError(f"{path}: unreadable image: {exc}") from None
    if cv2.imdecode(np.frombuffer(raw, np.uint8), cv2.IMREAD_UNCHANGED) is None:
        raise RecordingError(f"{path}: the image data is corrupt")
    known = (poses or {}).get(path.name)
    if known is None:
        try:
            lat, lon, alt = _gps(exif)
        except RecordingError as exc:
            raise RecordingError(f"{path}: {exc} (and no poses.csv row)") from None
        attitude = _attitude(raw, exif)
        if attitude is None:
            raise RecordingError(f"{path}: no gimbal attitude (XMP or DJI maker note) and no poses.csv row")
        known = RecordedPose(lat, lon, alt, attitude[0], attitude[1], attitude[2], attitude[3])
    temperature = None
    if channel == "ir":
        tiff = path.parent.parent / "tiff" / f"{path.stem}.tiff"
        if tiff.exists():
            temperature = cv2.imread(str(tiff), cv2.IMREAD_UNCHANGED)
            if temperature is None or temperature.shape != (height, width):
                raise RecordingError(f"{tiff}: unreadable or not the size of {path.name}")
            temperature = temperature.astype(np.float32)
    try:
        K = _intrinsics(exif, width, height, channel, path.parent)
    except RecordingError as exc:
        raise RecordingError(f"{path}: {exc}") from None
    return RecordedFrame(path, channel, width, height, known, K, temperature)


def recording(folder: Path) -> list[tuple[Path, str]]:
    """(image, channel) pairs of a recording, in time order (sorted by name).

    ``rgb/`` (or ``visual/``) images are visual, ``thermal/`` (or ``ir/``)
    infrared; a flat folder of images is visual.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise RecordingError(f"{folder}: not a folder")
    channels = {"rgb": "visual", "visual": "visual", "thermal": "ir", "ir": "ir"}
    found = [(p, channels[sub.name]) for sub in sorted(folder.iterdir()) if sub.is_dir() and sub.name in channels
             for p in sorted(sub.iterdir()) if p.suffix.lower() in IMAGE_SUFFIXES]
    if not found:
        found = [(p, "visual") for p in sorted(folder.iterdir()) if p.suffix.lower() in IMAGE_SUFFIXES]
    if not found:
        raise RecordingError(f"{folder}: no images (expected rgb/ and thermal/ sub-folders, or images)")
    return sorted(found, key=lambda item: (item[0].stem, item[1]))
