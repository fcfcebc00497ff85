"""What the dashboard shows, kept live from the blackboard: the dashboard's model.

:class:`LiveView` subscribes to the mission's keys and keeps, in sections the page draws separately,
the fleet (status, trails), the cameras (from their frames' headers; their images only while a page
watches them, :mod:`.watched`), the terrain map, the tracks on the ground, the alarms, the fire front
with its history, the latency from exposure to each result (the raw frame's header, the stabiliser's
motion, the tracks, the fire observation), the commands' acknowledgements, the errors reported and the
plug-ins' result streams (``ext/``). Every
position is ENU metres of the mission frame (``mission/origin``, :class:`~service_layer.mission_frame.MissionFrame`),
rounded to 0.1 m. Each section carries a version that grows
when it changes; :meth:`LiveView.changes` gives the sections newer than a reader's versions.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from dataclasses import dataclass

import numpy as np

from bbcs import keys, messages as m
from bbcs.board import Blackboard, Entry
from bbcs.delivery import Callback
from bbcs.extensions import UndeclaredExtension
from geometry.geodesy import LocalFrame
from ground_segment.dashboard.watched import WatchedImages
from ground_segment.monitor import FleetWatch
from service_layer.mission_frame import MissionFrame

TRAIL_POINTS = 240
"""Positions kept per UAV for its trail (one per TRAIL_STEP_S of telemetry)."""
TRAIL_STEP_S = 1.0
FRONT_HISTORY = 60
"""Past fire fronts kept; when full every other one is let go, so the history spans the whole fire."""
TRACK_TIMEOUT_S = 5.0
LATENCY_WINDOW = 300
"""Latest samples each latency figure is taken over."""
ACKS_KEPT = 20
EXTENSION_KEYS = 256
"""Plug-in result keys listed (more are counted in ``extensions_unlisted``)."""
SECTIONS = ("fleet", "cameras", "map", "tracks", "alarms", "front", "latency", "acks", "errors", "extensions")


def _en(points) -> list[list[float]]:
    return [[round(float(e), 1), round(float(n), 1)] for e, n in points]


def lonlat_to_en(origin: LocalFrame, lonlat_deg) -> list[list[float]]:
    """(N, 2) lon/lat degrees onto the mission frame's ground, [[east, north], ...] metres."""
    return _en(origin.ground_enu_m(lonlat_deg))


@dataclass(frozen=True)
class LatencyFigure:
    median_ms: float
    p95_ms: float
    samples: int


def latency_figure(samples_ms) -> LatencyFigure | None:
    values = np.asarray(samples_ms, dtype=np.float64)
    if not len(values):
        return None
    return LatencyFigure(round(float(np.median(values)), 1), round(float(np.percentile(values, 95)), 1), len(values))


class LiveView:
    """The blackboard as the dashboard shows it, until closed (``with LiveView(board) as view: ...``)."""

    def __init__(self, board: Blackboard) -> None:
        self.board = board
        self.fleet = FleetWatch(board, frames=False, telemetry=False)   # both come through here, decoded once
        self._lock = threading.Lock()
        self._versions = dict.fromkeys(SECTIONS, 0)
        self.mission_frame = MissionFrame(board)
        self._trails: dict[str, deque] = {}
        self._trail_stamp: dict[str, int] = {}
        self._cameras: dict[tuple[str, str], dict] = {}
        """(uav, camera): its channel and whether it has been stabilised, from headers and motions."""
        self.images = WatchedImages(board, known=self.has_camera)
        self.terrain: m.TerrainMap | None = None
        self._tracks: dict[tuple[str, str], tuple[float, list[dict]]] = {}
        self._alarms: dict[str, m.Alarm] = {}
        self._front: m.FireFront | None = None
        self._front_history: list[m.FireFront] = []
        self._latency = {kind: deque(maxlen=LATENCY_WINDOW) for kind in ("frame", "motion", "tracks", "fire")}
        self._acks: deque = deque(maxlen=ACKS_KEPT)
        self._errors: dict[str, dict] = {}
        self._extensions: dict[str, dict] = {}
        self.extensions_unlisted = 0
        mission = board.mission
        self._subscriptions = [board.subscribe(selector, model, Callback(handler)) for selector, model, handler in (
            (keys.telemetry(mission, "*"), m.Telemetry, self._on_telemetry),
            (keys.frame_header(mission, "*", "*"), m.FrameHeader, self._on_header),
            (keys.motion(mission, "*", "*"), m.FrameMotion, self._on_motion),
            (keys.tracks(mission, "*", "*"), m.TrackSet, self._on_tracks),
            (keys.fire(mission, "*", "*"), m.FireObservation, self._on_fire),
            (keys.alarm(mission, "*"), m.Alarm, self._on_alarm),
            (keys.front(mission), m.FireFront, self._on_front),
            (keys.terrain_map(mission), m.TerrainMap, self._on_terrain),
            (keys.ack(mission, "*"), m.CommandAck, self._on_ack),
            (keys.errors(mission, "*"), m.ErrorReport, self._on_error),
            (keys.ext(mission, "*", "**"), None, self._on_extension),
        )]
        self.mission_frame.start(follow_telemetry=False)

    # -- what arrives ----------------------------------------------------------

    def _changed(self, section: str) -> None:
        self._versions[section] += 1

    def _latency_sample(self, kind: str, stamp_ns: int) -> None:
        self._latency[kind].append((time.time_ns() - stamp_ns) / 1e6)
        self._changed("latency")

    @property
    def origin(self) -> LocalFrame | None:
        """The mission frame (None until it is known)."""
        return self.mission_frame.frame

    def _on_telemetry(self, entry: Entry[m.Telemetry]) -> None:
        sample = entry.message
        self.fleet.telemetry_seen(sample)
        self.mission_frame.offer(sample)
        with self._lock:
            last = self._trail_stamp.get(sample.uav)
            if last is None or sample.stamp_ns - last >= TRAIL_STEP_S * 1e9:
                self._trail_stamp[sample.uav] = sample.stamp_ns
                self._trails.setdefault(sample.uav, deque(maxlen=TRAIL_POINTS)).append(
                    _en([sample.position_enu_m[:2]])[0])

    def _on_header(self, entry: Entry[m.FrameHeader]) -> None:
        header = entry.message
        if not self.board.admit_stream(header.uav, header.camera):
            return
        self.fleet.frame_seen(header)
        with self._lock:
            self._latency_sample("frame", header.stamp_ns)
            if (header.uav, header.camera) not in self._cameras:
                self._cameras[(header.uav, header.camera)] = {"channel": header.channel.value, "stabilised": False}
                self._changed("cameras")

    def _on_motion(self, entry: Entry[m.FrameMotion]) -> None:
        motion = entry.message
        with self._lock:
            camera = self._cameras.get((motion.uav, motion.camera))
            if camera is None:                   # a motion of a camera whose frames were never announced
                return
            self._latency_sample("motion", motion.stamp_ns)
            if motion.status == "ok" and not camera["stabilised"]:
                camera["stabilised"] = True
                self._changed("cameras")

    def has_camera(self, uav: str, camera: str) -> bool:
        """Whether a frame's header of this camera has come (only those can be watched)."""
        with self._lock:
            return (uav, camera) in self._cameras

    def _on_tracks(self, entry: Entry[m.TrackSet]) -> None:
        found = entry.message
        on_ground = [{"uav": found.uav, "camera": found.camera, "track_id": t.track_id, "state": t.state.value,
                      "enu": _en([t.ground_enu_m[:2]])[0]} for t in found.tracks if t.ground_enu_m is not None]
        with self._lock:
            self._latency_sample("tracks", found.stamp_ns)
            if on_ground or self._tracks.get((found.uav, found.camera), (0, []))[1]:
                self._changed("tracks")
            self._tracks[(found.uav, found.camera)] = (time.monotonic(), on_ground)

    def _on_fire(self, entry: Entry[m.FireObservation]) -> None:
        with self._lock:
            self._latency_sample("fire", entry.message.stamp_ns)

    def _on_alarm(self, entry: Entry[m.Alarm]) -> None:
        with self._lock:
            self._alarms[entry.message.alarm_id] = entry.message
            self._changed("alarms")

    def _on_front(self, entry: Entry[m.FireFront]) -> None:
        with self._lock:
            if self._front is not None:
                self._front_history.append(self._front)
                if len(self._front_history) > FRONT_HISTORY:
                    self._front_history = self._front_history[1::2]
            self._front = entry.message
            self._changed("front")

    def _on_terrain(self, entry: Entry[m.TerrainMap]) -> None:
        with self._lock:
            self.terrain = entry.message
            self._changed("map")

    def _on_ack(self, entry: Entry[m.CommandAck]) -> None:
        self.record_ack(entry.message)

    def record_ack(self, ack: m.CommandAck) -> None:
        with self._lock:
            if all(known["command_id"] != ack.command_id for known in self._acks):
                self._acks.append({"uav": ack.uav, "verb": ack.verb.value, "status": ack.status.value,
                                   "reason": ack.reason, "command_id": ack.command_id, "issuer": ack.issuer,
                                   "stamp_ns": ack.stamp_ns})
                self._changed("acks")

    def _on_error(self, entry: Entry[m.ErrorReport]) -> None:
        report = entry.message
        with self._lock:
            self._errors[report.component] = {"component": report.component, "kind": report.kind,
                                              "reason": report.reason, "count": report.count,
                                              "key": report.key}
            self._changed("errors")

    def _on_extension(self, entry: Entry) -> None:
        message = entry.message
        undeclared = isinstance(message, UndeclaredExtension)
        with self._lock:
            known = self._extensions.get(entry.key)
            if known is None:
                if len(self._extensions) >= EXTENSION_KEYS:
                    self.extensions_unlisted += 1
                    return
                known = self._extensions[entry.key] = {"key": entry.key, "count": 0}
            known.update(count=known["count"] + 1, stamp_ns=message.stamp_ns, installed=not undeclared,
                         schema=message.declared_schema if undeclared else message.schema_name)
            self._changed("extensions")

    # -- what the page reads ---------------------------------------------------

    def changes(self, seen: dict[str, int]) -> dict[str, dict]:
        """Sections newer than ``seen`` (section: version; updated in place), each ``{"version", "data"}``.

        The fleet is always included: its rates and links age with the clock.
        """
        with self._lock:
            newer = [s for s in SECTIONS if s == "fleet" or self._versions[s] > seen.get(s, -1)]
            for section in newer:
                seen[section] = self._versions[section]
            out = {s: {"version": self._versions[s], "data": getattr(self, f"_{s}_data")()}
                   for s in newer if s != "fleet"}
            trails = {uav: list(points) for uav, points in self._trails.items()}
        out["fleet"] = {"version": seen["fleet"], "data": self._fleet_data(trails)}
        return out

    def _fleet_data(self, trails: dict[str, list]) -> dict:
        uavs = [{"uav": s.uav, "present": s.present, "link": s.link, "mode": s.mode,
                 "enu": None if s.position_enu_m is None else [round(v, 1) for v in s.position_enu_m],
                 "yaw_deg": None if s.yaw_deg is None else round(s.yaw_deg, 1),
                 "battery": s.battery_fraction, "telemetry_hz": round(s.telemetry_hz, 1),
                 "cameras": [{"camera": c.camera, "frame_hz": round(c.frame_hz, 1),
                              "latency_ms": None if c.latency_ms is None else round(c.latency_ms)}
                             for c in s.cameras],
                 "trail": trails.get(s.uav, [])} for s in self.fleet.status()]
        services = [{"role": role, "name": name, "present": alive}
                    for (role, name), alive in self.fleet.services().items()]
        return {"uavs": uavs, "services": services}

    def _cameras_data(self) -> list[dict]:
        return [{"uav": uav, "camera": cam, **known} for (uav, cam), known in sorted(self._cameras.items())]

    def _map_data(self) -> dict | None:
        t = self.terrain
        if t is None:
            return None
        return {"east_min": t.east_min_m, "north_min": t.north_min_m,
                "east_max": t.east_min_m + t.width_px * t.resolution_m_per_px,
                "north_max": t.north_min_m + t.height_px * t.resolution_m_per_px,
                "frames": t.frames, "stamp_ns": t.stamp_ns}

    def _tracks_data(self) -> list[dict]:
        fresh = time.monotonic() - TRACK_TIMEOUT_S
        return [track for seen, tracks in self._tracks.values() if seen >= fresh for track in tracks]

    def _alarms_data(self) -> list[dict]:
        return [{"alarm_id": a.alarm_id, "state": a.state.value, "enu": _en([a.position_enu_m[:2]])[0],
                 "radius_m": round(a.radius_m, 1), "uavs": a.uavs, "reason": a.reason,
                 "outline": lonlat_to_en(self.origin, a.outline_lonlat_deg) if self.origin else [],
                 "detected_ns": a.first_detected_ns, "confirmed_ns": a.confirmed_ns}
                for a in sorted(self._alarms.values(), key=lambda a: a.first_detected_ns)]

    def _front_lines(self, front: m.FireFront) -> list[list[list[float]]]:
        return [lonlat_to_en(self.origin, line) for line in front.front_lonlat_deg if len(line) >= 2]

    def _front_data(self) -> dict | None:
        front = self._front
        if front is None or self.origin is None:
            return None

        def estimate(value: m.Estimate | None) -> list[float] | None:
            return None if value is None else [round(value.value, 2), round(value.sigma, 2)]
        return {"stamp_ns": front.stamp_ns, "lines": self._front_lines(front),
                "burnt": [lonlat_to_en(self.origin, ring) for ring in (front.burnt_lonlat_deg,
                                                                       *front.other_burnt_lonlat_deg)],
                "withheld": [{"status": r.status.value, "reason": r.reason, "alarm_id": r.alarm_id,
                              "area_m2": round(r.area_m2, 1), "outline": lonlat_to_en(self.origin, r.outline_lonlat_deg)}
                             for r in front.withheld],
                "history": [{"stamp_ns": f.stamp_ns, "lines": self._front_lines(f)} for f in self._front_history],
                "rate_of_spread_mps": estimate(front.rate_of_spread_mps),
                "flame_length_m": estimate(front.flame_length_m), "flame_height_m": estimate(front.flame_height_m),
                "uavs": front.uavs}

    def _latency_data(self) -> dict:
        return {kind: (None if (f := latency_figure(samples)) is None else f.__dict__)
                for kind, samples in self._latency.items()}

    def _acks_data(self) -> list[dict]:
        return list(self._acks)

    def _errors_data(self) -> list[dict]:
        return sorted(self._errors.values(), key=lambda e: e["component"])

    def _extensions_data(self) -> list[dict]:
        return [dict(x) for _, x in sorted(self._extensions.items())]

    def close(self) -> None:
        for subscription in self._subscriptions:
            subscription.close()
        self.images.close()
        self.fleet.close()

    def __enter__(self) -> LiveView:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
