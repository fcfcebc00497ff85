"""A real drone on the blackboard: its autopilot's MAVLink (PX4, ArduPilot) as a UAV agent.

``comets agent --mavlink URL --uav NAME`` (URL as MAVLink tools take it: ``udpin:0.0.0.0:14550``,
``tcp:HOST:5760``, ``/dev/ttyUSB0,57600``) turns

- GLOBAL_POSITION_INT, with the latest ATTITUDE and GPS_RAW_INT, into ``uav/<uav>/telemetry`` (the
  position in the mission frame, its covariance from the receiver's accuracies, :mod:`.mavlink`);
- HEARTBEAT (mode, armed), SYS_STATUS (battery) into ``uav/<uav>/state`` once a second;
- GIMBAL_DEVICE_ATTITUDE_STATUS (or the older MOUNT_STATUS) into the pan and tilt of
  ``uav/<uav>/camera/<cam>/info`` (with ``--camera FILE``: the camera's intrinsics, as JSON), and of each
  frame of its live video (``--video URL``, :mod:`uav_agents.video`);

and carries the blackboard's commands out: ``gimbal`` as MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW, ``look_at``
as MAV_CMD_DO_SET_ROI_LOCATION, ``goto`` and ``hold`` as MAV_CMD_DO_REPOSITION (to the target, or where
it is), ``return`` as MAV_CMD_NAV_RETURN_TO_LAUNCH; each command's COMMAND_ACK becomes the blackboard's
``CommandAck`` (accepted: applied; any refusal: rejected, with MAVLink's reason; none within
``ACK_TIMEOUT_S`` after ``ACK_TRIES`` sends: rejected, "no acknowledgement").

Presence (``alive/agent/<uav>``) follows the link: declared at the autopilot's first heartbeat, withdrawn
when none came for ``link_timeout_s`` (the dashboard and ``comets status`` show it), declared again when
heartbeats return.

Time: a message's stamp is the autopilot's boot time carried onto the blackboard's clock by the least
(arrival − boot time) seen (:class:`~.mavlink.ClockOffset`): late by the link's least latency.

Heights: GLOBAL_POSITION_INT gives them above mean sea level; the blackboard's are above the WGS84
ellipsoid. The geoid's height comes from GPS_RAW_INT (``alt_ellipsoid − alt``) when the receiver reports
both, else from ``mission/origin`` (its ``geoid_height_m``), else it is taken as 0 (said once in the log).
The mission frame is ``mission/origin`` when published, else the ground under the first position (its
height less the height above home).

One vehicle per link: the agent takes the autopilot whose heartbeat comes first, and from then on its
system and component ids only (its gimbal's and camera's components for their attitude); on ``udpin``
also that sender's address only (pymavlink's own udpin answers every address that ever sent it a
datagram: a second sender would get the agent's heartbeats and commands). Another sender is reported and
ignored. While the link is lost the address may change (a companion computer restarted), not the ids.

Bad input (garbage bytes, a message with impossible values, a vehicle that never sends its position) is
counted and reported under ``errors/agent-<uav>``; the agent goes on. So is a position that cannot be the
vehicle's (:func:`~.mavlink.implausible`: (0, 0), a height off the Earth or beyond the kind's ceiling, or
more than ``max_range_m`` from the mission's origin), and the telemetry is published at most
``max_rate_hz`` times a second whatever the autopilot sends.
"""

from __future__ import annotations

import errno
import json
import logging
import os
import socket
import threading
import time
from collections import deque
from dataclasses import dataclass
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")          # MAVLink 2 (it reads 1 too): GPS_RAW_INT's accuracies are v2 fields
from pymavlink import mavutil  # noqa: E402

from bbcs import keys, messages as m
from bbcs.board import Blackboard
from bbcs.delivery import Callback
from bbcs.vehicle_kinds import KINDS
from geometry.geodesy import LocalFrame
from uav_agents import mavlink as mav
from uav_agents.errors import AgentError
from uav_agents.video import VideoSource

log = logging.getLogger(__name__)
mavlink2 = mavutil.mavlink

GCS_SYSTEM, GCS_COMPONENT = 255, 190
"""This agent's MAVLink ids: a ground station's (MAV_COMP_ID_MISSIONPLANNER)."""
ACK_TIMEOUT_S, ACK_TRIES = 1.5, 3
STATE_EVERY_S = 1.0
STREAMS_HZ = {mavlink2.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 10, mavlink2.MAVLINK_MSG_ID_ATTITUDE: 10,
              mavlink2.MAVLINK_MSG_ID_GPS_RAW_INT: 2, mavlink2.MAVLINK_MSG_ID_SYS_STATUS: 1,
              mavlink2.MAVLINK_MSG_ID_GIMBAL_DEVICE_ATTITUDE_STATUS: 10}
"""The messages asked of the autopilot (MAV_CMD_SET_MESSAGE_INTERVAL) and how often."""
NO_POSITION_S = 10.0
"""A vehicle whose heartbeats come without a position for this long is reported (once)."""
FROM_ANY_COMPONENT = frozenset({"GIMBAL_DEVICE_ATTITUDE_STATUS", "MOUNT_STATUS"})
"""What the vehicle's other components (its gimbal, its camera) may send; the rest comes from its autopilot."""
FOREIGN_PER_READ = 64
"""Datagrams of other senders passed over in one read at most (a flood must not keep the agent reading)."""


class LockedUdpIn(mavutil.mavudp):
    """A ``udpin`` link that, once :meth:`lock` ed on the vehicle's address, reads and answers that address
    only (``foreign`` counts the datagrams of others, passed over)."""

    def __init__(self, device: str, **options) -> None:
        super().__init__(device, input=True, **options)
        self.peer: tuple | None = None
        self.last_from: tuple | None = None
        self.foreign = 0

    def recv(self, n=None):
        for _ in range(FOREIGN_PER_READ):
            try:
                data, sender = self.port.recvfrom(mavutil.UDP_MAX_PACKET_LEN)
            except OSError as exc:
                if exc.errno in (errno.EAGAIN, errno.EWOULDBLOCK, errno.ECONNREFUSED):
                    return ""
                raise
            if self.peer is not None and sender != self.peer:
                self.foreign += 1
                continue
            self.last_from = sender
            self.clients.add(sender)
            self.clients_last_alive[sender] = time.time()
            return data
        return ""

    def lock(self, address: tuple) -> None:
        self.peer = address
        self.clients, self.clients_last_alive = {address}, {address: time.time()}

    def unlock(self) -> None:
        self.peer = None


def open_link(url: str):
    """The MAVLink link of ``url`` (:class:`LockedUdpIn` for ``udpin:``/``udp:``, pymavlink's otherwise)."""
    ids = {"source_system": GCS_SYSTEM, "source_component": GCS_COMPONENT}
    for prefix in ("udpin:", "udp:"):
        if url.startswith(prefix):
            return LockedUdpIn(url[len(prefix):], **ids)
    return mavutil.mavlink_connection(url, autoreconnect=True, **ids)


def camera_info_from(path: Path, uav: str) -> m.CameraInfo:
    """A camera's CameraInfo from a JSON file (as ``comets bb get --json`` prints one; ``uav`` is set, the
    camera's name is the file's ``camera``, else ``visual``); AgentError naming the file and the field when it
    is not one."""
    try:
        data = json.loads(Path(path).read_text())
        if not isinstance(data, dict):
            raise ValueError("not a JSON object")
        data = {k: v for k, v in data.items() if k not in ("schema", "schema_version")}
        return m.CameraInfo(**{"stamp_ns": 0, "channel": "visual", "camera": "visual", **data, "uav": uav})
    except (OSError, ValueError) as exc:
        raise AgentError(f"{path}: not a camera description (CameraInfo as JSON): {exc}") from None


@dataclass
class Pending:
    """A command sent to the autopilot and waiting for its COMMAND_ACK."""

    command: m.Command
    mav_command: int
    params: tuple[float, ...]
    sent_at: float = 0.0
    tries: int = 0


@dataclass
class Vehicle:
    """What the agent knows of the autopilot."""

    system: int | None = None
    component: int = 1
    kind: m.UavKind = m.UavKind.HELICOPTER
    mode: m.UavMode = m.UavMode.IDLE
    battery: float = 1.0
    last_heartbeat: float = 0.0
    first_heartbeat: float = 0.0
    attitude: tuple[float, float, float] | None = None
    fix: mav.Fix | None = None
    geoid_height_m: float | None = None
    position: mav.Position | None = None
    gimbal: tuple[float, float] | None = None


class MavlinkAgent:
    """One autopilot behind ``url`` as UAV ``uav`` on ``board``."""

    def __init__(self, board: Blackboard, url: str, uav: str, *, kind: m.UavKind | None = None,
                 camera: m.CameraInfo | None = None, link_timeout_s: float = 3.0, video: str | None = None,
                 video_hz: float = 5.0, video_latency_s: float = 0.0, no_position_s: float = NO_POSITION_S,
                 max_range_m: float = 100_000.0, max_rate_hz: float = 50.0) -> None:
        """``video``: the camera's live video (a URL FFmpeg opens), published as ``camera``'s frames
        (:class:`~uav_agents.video.VideoSource`) at ``video_hz``, stamped ``video_latency_s`` before arrival."""
        self.board = board
        self.url = url
        self.uav = keys.validate_segment(uav, what="uav")
        self.kind = kind
        self.camera = camera
        self.link_timeout_s = link_timeout_s
        self.no_position_s = no_position_s
        self.max_range_m = max_range_m
        self.min_interval_s = 1.0 / max_rate_hz
        self.too_fast = 0
        """Positions that came faster than ``max_rate_hz`` (not published)."""
        self.foreign = 0
        """Messages of another sender than the vehicle (passed over)."""
        self._published_at = -1e9
        self._foreign_datagrams = 0
        self.vehicle = Vehicle()
        self.clock = mav.ClockOffset()
        self.origin: LocalFrame | None = None
        self.origin_geoid_m: float | None = None
        self.stop_event = threading.Event()
        self.commands: deque[m.Command] = deque(maxlen=64)
        self.pending: dict[int, Pending] = {}
        self.queued: deque[Pending] = deque(maxlen=64)
        self.presence = None
        self.published = 0
        self.refused = 0
        self.video = (VideoSource(board, video, self.uav, camera.camera if camera is not None else "visual",
                                  rate_hz=video_hz, latency_s=video_latency_s, gimbal=lambda: self.vehicle.gimbal)
                      if video else None)
        self._reported_no_position = False
        self._warned_geoid = False
        try:
            self.link = open_link(url)
        except Exception as exc:                          # a bad URL, a port in use, a missing device
            raise AgentError(f"cannot open the MAVLink link {url!r}: {exc}") from None

    # -- inputs from the blackboard ------------------------------------------------

    def _on_command(self, entry) -> None:
        if entry.message.uav == self.uav and entry.message.verb is not m.CommandVerb.TRACK:
            self.commands.append(entry.message)          # taken by the link's thread

    def _origin_from_board(self) -> None:
        stored = self.board.latest(keys.origin(self.board.mission), m.MissionOrigin, timeout=2.0)
        if stored is not None:
            origin = stored.message
            self.origin = LocalFrame(origin.lat_deg, origin.lon_deg, origin.alt_m)
            self.origin_geoid_m = origin.geoid_height_m or None

    # -- the loop ------------------------------------------------------------------

    def run(self) -> None:
        board, mission = self.board, self.board.mission
        self._origin_from_board()
        self.telemetry_pub = board.publisher(keys.telemetry(mission, self.uav), m.Telemetry)
        self.ack_pub = board.publisher(keys.ack(mission, self.uav), m.CommandAck)
        board.subscribe(keys.command(mission, self.uav, "*"), m.Command, Callback(self._on_command))
        next_state = next_heartbeat = 0.0
        if self.video is not None:
            self.video.start()
        try:
            while not self.stop_event.is_set():
                try:
                    msg = self.link.recv_match(blocking=True, timeout=0.1)
                except Exception as exc:                 # a link that broke: pymavlink reconnects
                    self._refuse("link", f"reading the link failed: {exc}")
                    msg = None
                if msg is not None:
                    self._take(msg)
                now = time.monotonic()
                if now >= next_heartbeat:               # a ground station says it is there, once a second
                    self._send(lambda: self.link.mav.heartbeat_send(mavlink2.MAV_TYPE_GCS,
                                                                    mavlink2.MAV_AUTOPILOT_INVALID, 0, 0, 0))
                    next_heartbeat = now + 1.0
                self._follow_link(now)
                if self.vehicle.system is not None:
                    self._command_out(now)
                    if now >= next_state:
                        self._publish_state()
                        next_state = now + STATE_EVERY_S
        finally:
            self.link.close()
            if self.video is not None:
                self.video.stop()
        log.info("mavlink agent %s: %d telemetry samples, %d refused messages (%d of other senders, %d too fast)",
                 self.uav, self.published, self.refused, self.foreign, self.too_fast)

    def stop(self) -> None:
        self.stop_event.set()

    def _send(self, send) -> None:
        try:
            send()
        except Exception as exc:                         # a serial port unplugged, a host unreachable
            log.warning("%s: sending on %s failed: %s", self.uav, self.url, exc)

    def _refuse(self, what: str, reason: str, kind: str = "bad_mavlink") -> None:
        """Count and report refused input (each ``kind`` reported at once, then at most once a second)."""
        self.refused += 1
        self.board.report_problem(f"mavlink:{self.url}:{what}", kind, f"{self.uav}: {reason}")

    # -- the autopilot's messages ----------------------------------------------------

    def _take(self, msg) -> None:
        kind = msg.get_type()
        if kind == "BAD_DATA":
            self._refuse("bytes", f"{len(msg.get_msgbuf() or b'')} bytes that are not MAVLink: {msg.reason}"[:300])
            return
        if self.vehicle.system is not None and not self._from_vehicle(msg, kind):
            return
        arrival = time.time_ns()
        try:
            if kind == "HEARTBEAT":
                self._heartbeat(msg)
            elif kind == "GLOBAL_POSITION_INT":
                self._position(msg, arrival)
            elif kind == "ATTITUDE":
                self.vehicle.attitude = mav.attitude_deg(msg)
                self.clock.stamp_ns(msg.time_boot_ms, arrival)
            elif kind == "GPS_RAW_INT":
                self.vehicle.fix = mav.fix_of(msg)
                ellipsoid = getattr(msg, "alt_ellipsoid", 0)
                if ellipsoid:
                    self.vehicle.geoid_height_m = (ellipsoid - msg.alt) / 1000.0
            elif kind == "SYS_STATUS" and msg.battery_remaining >= 0:
                self.vehicle.battery = min(1.0, msg.battery_remaining / 100.0)
            elif kind == "GIMBAL_DEVICE_ATTITUDE_STATUS":
                in_earth = bool(msg.flags & mavlink2.GIMBAL_DEVICE_FLAGS_YAW_IN_EARTH_FRAME)
                yaw = self.vehicle.attitude[2] if self.vehicle.attitude else 0.0
                self.vehicle.gimbal = mav.gimbal_pan_tilt_deg(tuple(msg.q), yaw_in_earth_frame=in_earth,
                                                              vehicle_yaw_deg=yaw)
            elif kind == "MOUNT_STATUS":
                self.vehicle.gimbal = (msg.pointing_c / 100.0, msg.pointing_a / 100.0)
            elif kind == "COMMAND_ACK":
                self._ack(msg)
        except (ValueError, TypeError) as exc:
            self._refuse(kind.lower(), str(exc))

    def _from_vehicle(self, msg, kind: str) -> bool:
        """Whether a message comes from the vehicle taken (its autopilot; its other components for their
        attitude); another sender's is counted and reported."""
        vehicle = self.vehicle
        system, component = msg.get_srcSystem(), msg.get_srcComponent()
        if system == vehicle.system and (component == vehicle.component or kind in FROM_ANY_COMPONENT):
            return True
        if kind == "HEARTBEAT" and msg.autopilot == mavlink2.MAV_AUTOPILOT_INVALID:
            return False                                  # a gimbal's, a camera's or a ground station's
        self.foreign += 1
        self._refuse("sender", f"{kind} from {system}/{component}: this link's vehicle is {vehicle.system}/"
                               f"{vehicle.component} (one vehicle per link; {self.foreign} passed over)", "foreign_sender")
        return False

    def _heartbeat(self, msg) -> None:
        vehicle = self.vehicle
        if msg.autopilot == mavlink2.MAV_AUTOPILOT_INVALID:
            return                                        # a gimbal's, a camera's or a ground station's
        if isinstance(self.link, LockedUdpIn) and self.link.peer is None:
            self.link.lock(self.link.last_from)          # this sender only, from now on
        if vehicle.system is None:
            vehicle.system, vehicle.component = msg.get_srcSystem(), msg.get_srcComponent()
            vehicle.first_heartbeat = time.monotonic()
            self.link.target_system, self.link.target_component = vehicle.system, vehicle.component
            log.info("%s: autopilot %d/%d on %s (MAV_TYPE %d)", self.uav, vehicle.system, vehicle.component,
                     self.url, msg.type)
            self._ask_for_streams()
        vehicle.kind = self.kind or mav.MAV_TYPE_KIND.get(msg.type, m.UavKind.HELICOPTER)
        vehicle.mode = mav.mode_of(msg.base_mode, mavutil.mode_string_v10(msg))
        vehicle.last_heartbeat = time.monotonic()
        if self.presence is None:
            self.presence = self.board.declare_presence("agent", self.uav)
            log.info("%s: link up", self.uav)
            self._publish_state()

    def _ask_for_streams(self) -> None:
        for message_id, hz in STREAMS_HZ.items():
            self._send(lambda: self.link.mav.command_long_send(
                self.vehicle.system, self.vehicle.component, mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                message_id, 1e6 / hz, 0, 0, 0, 0, 0))

    def _follow_link(self, now: float) -> None:
        vehicle = self.vehicle
        if self.presence is not None and now - vehicle.last_heartbeat > self.link_timeout_s:
            self.board.disown(self.presence)
            self.presence = None
            if isinstance(self.link, LockedUdpIn):
                self.link.unlock()                       # the vehicle may come back from another address
            log.warning("%s: link lost (no heartbeat for %.1f s)", self.uav, self.link_timeout_s)
        if isinstance(self.link, LockedUdpIn) and self.link.foreign > self._foreign_datagrams:
            self._foreign_datagrams = self.link.foreign
            self._refuse("sender", f"{self.link.foreign} datagrams from other addresses than the vehicle's "
                                   f"{self.link.peer} passed over (one vehicle per link)", "foreign_sender")
        if (vehicle.system is not None and vehicle.position is None and not self._reported_no_position
                and now - vehicle.first_heartbeat > self.no_position_s):
            self._reported_no_position = True
            self._refuse("position", f"heartbeats for {self.no_position_s:g} s but no GLOBAL_POSITION_INT: no telemetry "
                                     "until the autopilot sends its position")

    def _geoid_m(self) -> float:
        if self.vehicle.geoid_height_m is not None:
            return self.vehicle.geoid_height_m
        if self.origin_geoid_m is not None:
            return self.origin_geoid_m
        if not self._warned_geoid:
            self._warned_geoid = True
            log.warning("%s: the geoid's height is unknown (no alt_ellipsoid in GPS_RAW_INT, none in mission/origin): "
                        "heights above mean sea level are taken as above the ellipsoid", self.uav)
        return 0.0

    def _position(self, msg, arrival_ns: int) -> None:
        position = mav.position_of(msg)
        kind = self.kind or self.vehicle.kind
        why = mav.implausible(position, origin=self.origin, max_range_m=self.max_range_m,
                              ceiling_m=KINDS[kind].ceiling_m)
        if why is not None:
            self._refuse("position", f"GLOBAL_POSITION_INT {why}: not the vehicle's position, not published",
                         "implausible_position")
            return
        self.vehicle.position = position
        stamp = self.clock.stamp_ns(position.time_boot_ms, arrival_ns)
        if self.vehicle.attitude is None:
            return                                        # a pose needs its attitude
        now = time.monotonic()
        if now - self._published_at < self.min_interval_s:
            self.too_fast += 1
            self._refuse("rate", f"positions faster than {1 / self.min_interval_s:g} a second: "
                                 f"{self.too_fast} not published", "too_fast")
            return
        alt = position.alt_m + self._geoid_m()
        if self.origin is None:                           # the ground under the first position
            self.origin = LocalFrame(position.lat_deg, position.lon_deg, alt - position.relative_alt_m)
            log.info("%s: the mission frame is the ground under the first position (no mission/origin)", self.uav)
        roll, pitch, yaw = self.vehicle.attitude
        pose_cov, velocity_cov = mav.covariances(self.vehicle.fix)
        fix = self.vehicle.fix
        telemetry = m.Telemetry(
            stamp_ns=stamp, uav=self.uav,
            position_enu_m=tuple(float(v) for v in self.origin.enu_m([[position.lat_deg, position.lon_deg, alt]])[0]),
            lat_deg=position.lat_deg, lon_deg=position.lon_deg, alt_m=alt, roll_deg=roll, pitch_deg=pitch,
            yaw_deg=yaw, velocity_enu_mps=position.velocity_enu_mps, pose_cov_m_deg=pose_cov,
            velocity_cov_mps=velocity_cov, gps_fix=fix.fix if fix else m.GpsFix.FIX_3D,
            gps_satellites=fix.satellites if fix else 0, gps_hdop=(fix.hdop or 0.0) if fix else 0.0)
        self.telemetry_pub.put(telemetry)
        self._published_at = now
        self.published += 1

    def _publish_state(self) -> None:
        vehicle = self.vehicle
        stamp = time.time_ns()
        cameras = [self.camera.camera] if self.camera is not None else []
        capabilities = ["mavlink"] + (["pan_tilt"] if self.camera is not None and self.camera.has_pan_tilt else [])
        self.board.put(keys.state(self.board.mission, self.uav), m.UavState(
            stamp_ns=stamp, uav=self.uav, kind=vehicle.kind, mode=vehicle.mode, capabilities=capabilities,
            cameras=cameras, battery_fraction=vehicle.battery))
        if self.camera is not None:
            pan, tilt = vehicle.gimbal if vehicle.gimbal is not None else (self.camera.pan_deg, self.camera.tilt_deg)
            info = self.camera.model_copy(update={"stamp_ns": stamp, "pan_deg": pan, "tilt_deg": tilt})
            self.board.put(keys.camera_info(self.board.mission, self.uav, self.camera.camera), info)

    # -- commands out ------------------------------------------------------------------

    def _mav_command(self, command: m.Command) -> tuple[int, tuple[float, ...]] | str:
        """The MAVLink command and its seven parameters for a blackboard command, or why it cannot be sent."""
        verb = command.verb
        if verb is m.CommandVerb.GIMBAL:
            return mavlink2.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW, (command.tilt_deg, command.pan_deg, float("nan"),
                                                                  float("nan"), 0, 0, 0)
        if verb in (m.CommandVerb.LOOK_AT, m.CommandVerb.GOTO, m.CommandVerb.HOLD):
            if self.origin is None:
                return "no position yet, so no mission frame to place the target in"
            if verb is m.CommandVerb.HOLD:
                position = self.vehicle.position
                target = (position.lat_deg, position.lon_deg, position.alt_m + self._geoid_m())
            else:
                target = tuple(self.origin.geodetic([command.target_enu_m])[0])
            lat, lon, alt = target[0], target[1], target[2] - self._geoid_m()   # MAVLink's heights: above sea level
            if verb is m.CommandVerb.LOOK_AT:
                return mavlink2.MAV_CMD_DO_SET_ROI_LOCATION, (0, 0, 0, 0, lat, lon, alt)
            speed = command.speed_mps or -1
            return mavlink2.MAV_CMD_DO_REPOSITION, (speed, mavlink2.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE, 0,
                                                    float("nan"), lat, lon, alt)
        if verb is m.CommandVerb.RETURN:
            return mavlink2.MAV_CMD_NAV_RETURN_TO_LAUNCH, (0, 0, 0, 0, 0, 0, 0)
        return f"{verb.value} is not a vehicle command"

    def _command_out(self, now: float) -> None:
        while self.commands:
            command = self.commands.popleft()
            made = self._mav_command(command)
            if isinstance(made, str):
                self._answer(command, m.AckStatus.REJECTED, made)
            else:
                self.queued.append(Pending(command, *made))
        for pending in list(self.queued):                # one outstanding per MAVLink command id
            if pending.mav_command not in self.pending:
                self.queued.remove(pending)
                self.pending[pending.mav_command] = pending
        for mav_command, pending in list(self.pending.items()):
            if pending.tries and now - pending.sent_at < ACK_TIMEOUT_S:
                continue
            if pending.tries >= ACK_TRIES:
                del self.pending[mav_command]
                self._answer(pending.command, m.AckStatus.REJECTED,
                             f"no acknowledgement from the autopilot after {ACK_TRIES} sends")
                continue
            self._send(lambda: self.link.mav.command_long_send(self.vehicle.system, self.vehicle.component,
                                                               mav_command, pending.tries, *pending.params))
            pending.tries += 1
            pending.sent_at = now

    def _ack(self, msg) -> None:
        pending = self.pending.get(msg.command)
        if pending is None or msg.result == mavlink2.MAV_RESULT_IN_PROGRESS:
            return
        del self.pending[msg.command]
        if msg.result == mavlink2.MAV_RESULT_ACCEPTED:
            self._answer(pending.command, m.AckStatus.APPLIED, f"accepted by the autopilot ({pending.command.verb.value})")
        else:
            why = mav.RESULT_REASON.get(msg.result, f"MAV_RESULT {msg.result}")
            self._answer(pending.command, m.AckStatus.REJECTED, f"the autopilot refused it: {why}")

    def _answer(self, command: m.Command, status: m.AckStatus, reason: str) -> None:
        log.info("%s: %s %s: %s", self.uav, command.verb.value, status.value, reason)
        self.ack_pub.put(m.CommandAck(stamp_ns=time.time_ns(), uav=self.uav, command_id=command.command_id,
                                      verb=command.verb, issuer=command.issuer, status=status, reason=reason[:500]))
