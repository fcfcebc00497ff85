"""From an autopilot's MAVLink messages to the blackboard's, and back: pure conversions, no I/O.

Units on the MAVLink side are the messages' own (degE7, mm, cm/s, rad, cdeg); on the blackboard's, degrees,
metres, m/s and ENU (east, north, up) in the mission frame. NED velocities become ENU ((vy, vx, -vz)).

The covariance of a position comes from GPS_RAW_INT's accuracies where the autopilot reports them
(``h_acc``, ``v_acc`` in mm, 1 σ; ``vel_acc`` in mm/s), else from its HDOP and VDOP times a user range
error of :data:`UERE_M` (the usual figure for a single-frequency receiver), else :data:`DEFAULT_SIGMA_M`.
ATTITUDE carries no accuracy: :data:`ATTITUDE_SIGMA_DEG` (roll, pitch, yaw; a small autopilot's EKF).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from bbcs import messages as m

UERE_M = 4.0
"""User range error (1 σ, m): σ horizontal = HDOP × UERE when the receiver reports no accuracy."""
DEFAULT_SIGMA_M = (5.0, 5.0, 10.0)
"""1 σ of east, north, up (m) when GPS_RAW_INT reports neither accuracies nor DOPs."""
ATTITUDE_SIGMA_DEG = (1.0, 1.0, 3.0)
"""1 σ of roll, pitch, yaw (deg): ATTITUDE reports none."""
VELOCITY_SIGMA_MPS = 0.5
"""1 σ of each velocity component when GPS_RAW_INT reports no ``vel_acc``."""

MAV_TYPE_KIND = {7: m.UavKind.AIRSHIP}
"""MAV_TYPE -> kind; every other vehicle type is a rotorcraft here (``helicopter``), unless told (--kind)."""

GPS_FIX = {0: m.GpsFix.NONE, 1: m.GpsFix.NONE, 2: m.GpsFix.FIX_2D}
"""GPS_FIX_TYPE -> fix; 3 (3D) and better (DGPS, RTK) are a 3-D fix."""

MODE_OF_NAME = {
    "RTL": m.UavMode.RETURNING, "RETURN": m.UavMode.RETURNING, "AUTO.RTL": m.UavMode.RETURNING,
    "SMART_RTL": m.UavMode.RETURNING, "LAND": m.UavMode.RETURNING, "AUTO.LAND": m.UavMode.RETURNING,
    "LOITER": m.UavMode.HOLD, "HOLD": m.UavMode.HOLD, "AUTO.LOITER": m.UavMode.HOLD, "POSHOLD": m.UavMode.HOLD,
    "BRAKE": m.UavMode.HOLD,
    "GUIDED": m.UavMode.GOTO, "OFFBOARD": m.UavMode.GOTO,
    "AUTO": m.UavMode.MISSION, "MISSION": m.UavMode.MISSION, "AUTO.MISSION": m.UavMode.MISSION,
}
"""Autopilot mode names (pymavlink's ``mode_string_v10``, ArduPilot's and PX4's) -> the blackboard's mode;
any other armed mode is ``manual`` (a pilot flies it)."""

ARMED = 128
"""MAV_MODE_FLAG_SAFETY_ARMED in HEARTBEAT.base_mode."""

RESULT_REASON = {1: "temporarily rejected", 2: "denied", 3: "unsupported", 4: "failed", 6: "cancelled",
                 7: "not in the right mode (command_long only)", 8: "not in the right mode (command_int only)",
                 9: "the vehicle is not in the right state"}
"""MAV_RESULT (but ACCEPTED 0 and IN_PROGRESS 5) -> why, for a rejected CommandAck."""


@dataclass(frozen=True)
class Fix:
    """The latest GPS_RAW_INT: its fix, satellites, DOPs and accuracies (m, m/s; None: not reported)."""

    fix: m.GpsFix
    satellites: int
    hdop: float | None
    vdop: float | None
    h_acc_m: float | None
    v_acc_m: float | None
    vel_acc_mps: float | None


def fix_of(msg) -> Fix:
    """GPS_RAW_INT -> Fix (UINT16_MAX and 0 mean "not reported" in its DOPs and accuracies)."""
    def dop(value) -> float | None:
        return None if value in (None, 0, 65535) else value / 100.0

    def accuracy(name: str, scale: float) -> float | None:
        value = getattr(msg, name, 0)          # MAVLink 2 extensions: absent over MAVLink 1
        return value / scale if value else None
    fix = GPS_FIX.get(msg.fix_type, m.GpsFix.FIX_3D)
    satellites = msg.satellites_visible if msg.satellites_visible != 255 else 0
    return Fix(fix, satellites, dop(msg.eph), dop(msg.epv), accuracy("h_acc", 1000.0), accuracy("v_acc", 1000.0),
               accuracy("vel_acc", 1000.0))


def position_sigma_m(fix: Fix | None) -> tuple[float, float, float]:
    """1 σ of east, north, up (m) from a fix's accuracies, else its DOPs, else the defaults."""
    if fix is None:
        return DEFAULT_SIGMA_M
    horizontal = fix.h_acc_m or (fix.hdop * UERE_M if fix.hdop else None) or DEFAULT_SIGMA_M[0]
    vertical = fix.v_acc_m or (fix.vdop * UERE_M if fix.vdop else None) or DEFAULT_SIGMA_M[2]
    return horizontal, horizontal, vertical


@dataclass(frozen=True)
class Position:
    """GLOBAL_POSITION_INT in the blackboard's units: WGS84 (deg, m above mean sea level), the height above
    home (m), ENU velocity (m/s), heading (deg, None: unknown) and the autopilot's boot time (ms)."""

    lat_deg: float
    lon_deg: float
    alt_m: float
    relative_alt_m: float
    velocity_enu_mps: tuple[float, float, float]
    heading_deg: float | None
    time_boot_ms: int


def position_of(msg) -> Position:
    """GLOBAL_POSITION_INT -> Position; ValueError for coordinates off the Earth (an autopilot with no fix
    sends lat = lon = 0, which is on it: its GPS_RAW_INT says there is no fix)."""
    lat, lon = msg.lat / 1e7, msg.lon / 1e7
    if not (-90 <= lat <= 90 and -180 <= lon <= 180):
        raise ValueError(f"GLOBAL_POSITION_INT at lat {lat}, lon {lon}: not on the Earth")
    heading = None if msg.hdg == 65535 else msg.hdg / 100.0
    return Position(lat, lon, msg.alt / 1000.0, msg.relative_alt / 1000.0,
                    (msg.vy / 100.0, msg.vx / 100.0, -msg.vz / 100.0), heading, msg.time_boot_ms)


SEA_LEVEL_M = (-500.0, 12_000.0)
"""Heights above mean sea level a position may have (the Dead Sea's shore to above any UAV's ceiling)."""


def implausible(position: Position, *, origin=None, max_range_m: float, ceiling_m: float) -> str | None:
    """Why a position cannot be the vehicle's, or None: (0, 0) (an autopilot without a fix), a height above
    sea level off :data:`SEA_LEVEL_M`, a height above home beyond the kind's ``ceiling_m``, or more than
    ``max_range_m`` from the mission's ``origin`` (a :class:`~geometry.geodesy.LocalFrame`, when known)."""
    if position.lat_deg == 0 and position.lon_deg == 0:
        return "at lat 0, lon 0 (an autopilot without a fix sends that)"
    if not SEA_LEVEL_M[0] <= position.alt_m <= SEA_LEVEL_M[1]:
        return f"{position.alt_m:.0f} m above sea level, off {SEA_LEVEL_M[0]:.0f}..{SEA_LEVEL_M[1]:.0f} m"
    if abs(position.relative_alt_m) > ceiling_m:
        return f"{position.relative_alt_m:.0f} m above home, beyond this kind's ceiling of {ceiling_m:.0f} m"
    if origin is not None:
        east, north, _ = origin.enu_m([[position.lat_deg, position.lon_deg, origin.alt_m]])[0]
        away = math.hypot(east, north)
        if not away <= max_range_m:
            return f"{away / 1000:.0f} km from the mission's origin, beyond {max_range_m / 1000:g} km"
    return None


def attitude_deg(msg) -> tuple[float, float, float]:
    """ATTITUDE -> roll, pitch, yaw (deg; yaw clockwise from north in [0, 360)); ValueError if not finite."""
    values = (math.degrees(msg.roll), math.degrees(msg.pitch), math.degrees(msg.yaw) % 360.0)
    if not all(map(math.isfinite, values)):
        raise ValueError(f"ATTITUDE {values}: not finite")
    return values


def covariances(fix: Fix | None) -> tuple[np.ndarray, np.ndarray]:
    """The 6×6 pose covariance (m², deg²) and the 3×3 velocity covariance ((m/s)²) of a telemetry sample."""
    sigma = np.array([*position_sigma_m(fix), *ATTITUDE_SIGMA_DEG])
    velocity = (fix.vel_acc_mps if fix is not None and fix.vel_acc_mps else VELOCITY_SIGMA_MPS)
    return np.diag(sigma ** 2), np.eye(3) * velocity ** 2


def mode_of(base_mode: int, mode_name: str) -> m.UavMode:
    """The blackboard's mode of a HEARTBEAT (its base mode flags and the autopilot's mode name)."""
    if not base_mode & ARMED:
        return m.UavMode.IDLE
    return MODE_OF_NAME.get(mode_name.upper(), m.UavMode.MANUAL)


def gimbal_pan_tilt_deg(q: tuple[float, float, float, float], *, yaw_in_earth_frame: bool = False,
                        vehicle_yaw_deg: float = 0.0) -> tuple[float, float]:
    """A gimbal's attitude quaternion (w, x, y, z: GIMBAL_DEVICE_ATTITUDE_STATUS) -> pan (deg, about the body's
    down axis, from the nose) and tilt (deg, negative looks down). A yaw in the earth frame is made relative to
    the vehicle's heading."""
    w, x, y, z = q
    norm = math.sqrt(w * w + x * x + y * y + z * z)
    if not math.isfinite(norm) or norm < 1e-6:
        raise ValueError(f"gimbal attitude quaternion {q}: not a rotation")
    w, x, y, z = w / norm, x / norm, y / norm, z / norm
    pitch = math.degrees(math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x)))))
    yaw = math.degrees(math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))
    if yaw_in_earth_frame:
        yaw -= vehicle_yaw_deg
    return (yaw + 180.0) % 360.0 - 180.0, pitch


class ClockOffset:
    """The autopilot's boot clock on the blackboard's (UTC ns): the offset is the least (arrival - boot time)
    seen, the message that crossed the link fastest (a stamp is then late by the link's least latency, not by
    each message's queueing). It starts again when the boot time goes back (the autopilot rebooted)."""

    def __init__(self) -> None:
        self.offset_ns: int | None = None
        self._last_boot_ms = -1

    def stamp_ns(self, time_boot_ms: int, arrival_ns: int) -> int:
        if time_boot_ms < self._last_boot_ms:
            self.offset_ns = None
        self._last_boot_ms = time_boot_ms
        offset = arrival_ns - time_boot_ms * 1_000_000
        if self.offset_ns is None or offset < self.offset_ns:
            self.offset_ns = offset
        return time_boot_ms * 1_000_000 + self.offset_ns
