"""The fleet as the station sees it: who is there, where each UAV is, how its link and its cameras are doing.

Pure bookkeeping: the caller hands in what arrives (telemetry, states, frame stamps, presence changes)
with the wall-clock time it arrived, and asks for each UAV's status at a time. Rates and latencies are
over the last ``window_s``; the link is ``ok`` while telemetry keeps coming (its last sample at most
``ok_s`` old), ``late`` up to ``lost_s``, ``lost`` beyond, and ``gone`` once the UAV's presence has left
(its process ended or its Zenoh lease ran out).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class FleetParams:
    window_s: float = 5.0
    ok_s: float = 1.0
    lost_s: float = 5.0


@dataclass(frozen=True)
class CameraStatus:
    camera: str
    frame_hz: float              # frames received a second over the window
    latency_ms: float | None     # median of arrival minus exposure over the window


@dataclass(frozen=True)
class UavStatus:
    """One UAV: presence and link, position (ENU m, WGS84), heading, battery and mode, telemetry rate,
    the age of its last telemetry (s) and each camera's frame rate and latency."""

    uav: str
    present: bool
    link: str
    position_enu_m: tuple[float, float, float] | None
    lat_deg: float | None
    lon_deg: float | None
    yaw_deg: float | None
    battery_fraction: float | None
    mode: str | None
    telemetry_hz: float
    telemetry_age_s: float | None
    cameras: list[CameraStatus]


@dataclass
class _Uav:
    telemetry: object = None
    state: object = None
    present: bool = False
    telemetry_arrivals: deque = field(default_factory=deque)
    frames: dict = field(default_factory=dict)          # camera: deque of (arrival_ns, exposure_ns)


class FleetMonitor:
    """Everything the station heard of each UAV; :meth:`status` at a time (UTC ns)."""

    def __init__(self, params: FleetParams = FleetParams()) -> None:
        self.params = params
        self.uavs: dict[str, _Uav] = {}

    def _uav(self, uav: str) -> _Uav:
        return self.uavs.setdefault(uav, _Uav())

    def _trim(self, arrivals: deque, now_ns: int, key=lambda item: item) -> None:
        while arrivals and key(arrivals[0]) < now_ns - self.params.window_s * 1e9:
            arrivals.popleft()

    def telemetry(self, message, arrived_ns: int) -> None:
        record = self._uav(message.uav)
        record.telemetry = message
        record.telemetry_arrivals.append(arrived_ns)
        self._trim(record.telemetry_arrivals, arrived_ns)

    def state(self, message) -> None:
        self._uav(message.uav).state = message

    def frame(self, uav: str, camera: str, exposure_ns: int, arrived_ns: int) -> None:
        arrivals = self._uav(uav).frames.setdefault(camera, deque())
        arrivals.append((arrived_ns, exposure_ns))
        self._trim(arrivals, arrived_ns, key=lambda item: item[0])

    def presence(self, uav: str, alive: bool) -> None:
        self._uav(uav).present = alive

    def status(self, now_ns: int) -> list[UavStatus]:
        p = self.params
        out = []
        for name, record in sorted(self.uavs.items()):
            self._trim(record.telemetry_arrivals, now_ns)
            age = (now_ns - record.telemetry_arrivals[-1]) / 1e9 if record.telemetry_arrivals else None
            if not record.present:
                link = "gone"
            elif age is None or age > p.lost_s:
                link = "lost"
            else:
                link = "ok" if age <= p.ok_s else "late"
            cameras = []
            for camera, arrivals in sorted(record.frames.items()):
                self._trim(arrivals, now_ns, key=lambda item: item[0])
                latencies = [(a - e) / 1e6 for a, e in arrivals]
                cameras.append(CameraStatus(camera, len(arrivals) / p.window_s,
                                            float(np.median(latencies)) if latencies else None))
            t, s = record.telemetry, record.state
            out.append(UavStatus(
                uav=name, present=record.present, link=link,
                position_enu_m=tuple(t.position_enu_m) if t is not None else None,
                lat_deg=t.lat_deg if t is not None else None, lon_deg=t.lon_deg if t is not None else None,
                yaw_deg=t.yaw_deg if t is not None else None,
                battery_fraction=s.battery_fraction if s is not None else None,
                mode=s.mode.value if s is not None else None,
                telemetry_hz=len(record.telemetry_arrivals) / p.window_s, telemetry_age_s=age, cameras=cameras))
        return out


def status_table(statuses: list[UavStatus]) -> str:
    """The fleet as a text table, one UAV a line."""
    rows = [f"{'uav':8} {'link':5} {'east':>7} {'north':>7} {'up':>6} {'hdg':>4} {'batt':>5} {'mode':8} "
            f"{'tlm Hz':>6}  cameras (frames/s, latency ms)"]
    for s in statuses:
        e, n, u = s.position_enu_m if s.position_enu_m else (np.nan,) * 3
        cams = ", ".join(f"{c.camera} {c.frame_hz:.1f}/s {c.latency_ms:.0f} ms" if c.latency_ms is not None else
                         f"{c.camera} -" for c in s.cameras) or "-"
        battery = f"{s.battery_fraction:.0%}" if s.battery_fraction is not None else "-"
        heading = f"{s.yaw_deg:.0f}" if s.yaw_deg is not None else "-"
        rows.append(f"{s.uav:8} {s.link:5} {e:7.1f} {n:7.1f} {u:6.1f} {heading:>4} {battery:>5} {s.mode or '-':8} "
                    f"{s.telemetry_hz:6.1f}  {cams}")
    return "\n".join(rows)


def services_line(services: dict[tuple[str, str], bool]) -> str:
    """The services heard of, as ``role/name``, those gone marked so."""
    return "services: " + (", ".join(f"{role}/{name}" + ("" if alive else " (gone)")
                                      for (role, name), alive in services.items()) or "none heard of")
