"""`comets agent --mavlink`: a scripted autopilot (pymavlink, UDP loopback) as a real drone would be: its
telemetry and state on the blackboard with the right values and units, the gimbal's attitude in the camera
info, a look_at carried out and acknowledged, a refused return reported as rejected, the link's loss and
return in presence, and garbage on the link refused and reported while the rest goes on."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

from bbcs import keys, messages as m, testing  # noqa: E402
from bbcs.board import Blackboard  # noqa: E402
from bbcs.delivery import Fifo  # noqa: E402
from uav_agents import mavlink as mav  # noqa: E402
from uav_agents.mavlink_agent import MavlinkAgent  # noqa: E402

M = mavutil.mavlink
LAT, LON = 40.1160, -8.2470
ALT_MSL, GEOID, ABOVE_HOME = 850.0, 55.0, 100.0
PX4_AUTO_MISSION = (4 << 16) | (4 << 24)          # PX4's main mode AUTO, sub mode MISSION


class Autopilot:
    """A PX4-like autopilot flying east at 5 m/s: heartbeat, position, attitude, GPS, battery and gimbal at
    20 Hz; it accepts every command but return to launch, which it denies."""

    def __init__(self, port: int, *, position: bool = True) -> None:
        self.position = position
        self.link = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=1, source_component=1)
        self.commands: list = []
        self.sending = threading.Event()
        self.sending.set()
        self.stop = threading.Event()
        self.start_s = time.monotonic()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        while not self.stop.is_set():
            if self.sending.is_set():
                self._send_all()
            while (msg := self.link.recv_match(blocking=False)) is not None:
                if msg.get_type() == "COMMAND_LONG" and msg.command != M.MAV_CMD_SET_MESSAGE_INTERVAL:
                    self.commands.append(msg)
                    result = M.MAV_RESULT_DENIED if msg.command == M.MAV_CMD_NAV_RETURN_TO_LAUNCH else M.MAV_RESULT_ACCEPTED
                    self.link.mav.command_ack_send(msg.command, result)
            time.sleep(0.05)                            # the autopilot's own 20-Hz loop

    def _send_all(self) -> None:
        t = time.monotonic() - self.start_s
        boot_ms = int(t * 1000) + 60_000                # booted a minute before
        east = 5.0 * t
        lat = LAT
        lon = LON + east / (111_320.0 * math.cos(math.radians(LAT)))
        mav_link = self.link.mav
        mav_link.heartbeat_send(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4,
                                M.MAV_MODE_FLAG_SAFETY_ARMED | M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, PX4_AUTO_MISSION,
                                M.MAV_STATE_ACTIVE)
        if not self.position:
            return                                      # a vehicle that never sends where it is
        mav_link.attitude_send(boot_ms, 0.1, -0.05, math.radians(90.0), 0, 0, 0)
        mav_link.gps_raw_int_send(boot_ms * 1000, 3, int(lat * 1e7), int(lon * 1e7), int(ALT_MSL * 1000), 80, 120,
                                  500, 9000, 14, int((ALT_MSL + GEOID) * 1000), 1500, 3000, 200, 0)
        mav_link.global_position_int_send(boot_ms, int(lat * 1e7), int(lon * 1e7), int(ALT_MSL * 1000),
                                          int(ABOVE_HOME * 1000), 0, 500, 0, 9000)
        mav_link.sys_status_send(0, 0, 0, 500, 12000, 1000, 76, 0, 0, 0, 0, 0, 0)
        q = rotation_quaternion(yaw_deg=20.0, pitch_deg=-30.0)
        mav_link.gimbal_device_attitude_status_send(0, 0, boot_ms, 0, q, 0, 0, 0, 0)

    def close(self) -> None:
        self.stop.set()
        self.thread.join(5)
        self.link.close()


def rotation_quaternion(*, yaw_deg: float, pitch_deg: float) -> list[float]:
    """(w, x, y, z) of a yaw then a pitch (Z-Y-X, no roll)."""
    cy, sy = math.cos(math.radians(yaw_deg) / 2), math.sin(math.radians(yaw_deg) / 2)
    cp, sp = math.cos(math.radians(pitch_deg) / 2), math.sin(math.radians(pitch_deg) / 2)
    return [cy * cp, -sy * sp, cy * sp, sy * cp]


def test_the_gimbal_quaternion_becomes_pan_and_tilt_and_the_clock_takes_the_fastest_message():
    assert mav.gimbal_pan_tilt_deg(tuple(rotation_quaternion(yaw_deg=20.0, pitch_deg=-30.0))) == \
        pytest.approx((20.0, -30.0))
    pan, tilt = mav.gimbal_pan_tilt_deg(tuple(rotation_quaternion(yaw_deg=100.0, pitch_deg=-10.0)),
                                        yaw_in_earth_frame=True, vehicle_yaw_deg=90.0)
    assert (pan, tilt) == pytest.approx((10.0, -10.0))
    with pytest.raises(ValueError):
        mav.gimbal_pan_tilt_deg((0.0, 0.0, 0.0, 0.0))
    clock = mav.ClockOffset()
    assert clock.stamp_ns(1000, 5_000_000_000) == 5_000_000_000
    assert clock.stamp_ns(1100, 5_300_000_000) == 5_100_000_000       # a slow message: stamped on the fast one's clock
    assert clock.stamp_ns(1200, 5_150_000_000) == 5_150_000_000       # a faster one moves the offset
    assert clock.stamp_ns(10, 9_000_000_000) == 9_000_000_000         # a reboot starts again


def test_a_scripted_autopilot_flies_on_the_blackboard_and_takes_its_commands(tmp_path):
    port = testing.free_port()
    camera = tmp_path / "camera.json"
    camera.write_text(json.dumps({"camera": "visual", "width_px": 1280, "height_px": 720, "has_pan_tilt": True,
                                  "camera_matrix_px": [[1000, 0, 640], [0, 1000, 360], [0, 0, 1]],
                                  "pan_limits_deg": [-170, 170], "tilt_limits_deg": [-90, 0]}))
    with testing.local_router() as endpoint, Blackboard(testing.client_settings(endpoint), component="gcs") as board:
        telemetry = board.subscribe(keys.telemetry("demo", "drone"), m.Telemetry, Fifo(256))
        states = board.subscribe(keys.state("demo", "drone"), m.UavState, Fifo(16))
        infos = board.subscribe(keys.camera_info("demo", "drone", "visual"), m.CameraInfo, Fifo(16))
        acks = board.subscribe(keys.ack("demo", "drone"), m.CommandAck, Fifo(16))
        errors = board.subscribe(keys.errors("demo", "agent-drone"), m.ErrorReport, Fifo(16))
        present = threading.Event()
        gone = threading.Event()
        board.watch_presence(lambda role, name, alive: (present if alive else gone).set() if name == "drone" else None,
                             "agent")
        agent = subprocess.Popen([sys.executable, "-m", "bbcs", "agent", "--mavlink", f"udpin:127.0.0.1:{port}",
                                  "--uav", "drone", "--camera", str(camera), "--link-timeout", "1.5", "--mission",
                                  "demo", "-e", endpoint], stderr=subprocess.PIPE, text=True)
        autopilot = None
        try:
            assert "on the MAVLink link" in agent.stderr.readline()
            autopilot = Autopilot(port)
            assert present.wait(20)
            first = telemetry.recv(timeout=10).message
            sample = telemetry.recv(timeout=10).message
            assert first.alt_m == pytest.approx(ALT_MSL + GEOID)           # above the ellipsoid
            assert first.position_enu_m[2] == pytest.approx(ABOVE_HOME, abs=0.05)   # the frame: the ground below
            assert (sample.lat_deg, sample.lon_deg) == pytest.approx((LAT, sample.lon_deg), abs=1e-7)
            assert sample.position_enu_m[0] > first.position_enu_m[0]      # flying east
            assert sample.velocity_enu_mps == pytest.approx((5.0, 0.0, 0.0))
            assert (sample.roll_deg, sample.pitch_deg, sample.yaw_deg) == pytest.approx((5.7296, -2.8648, 90.0), abs=1e-3)
            assert np.diag(np.asarray(sample.pose_cov_m_deg))[:3] == pytest.approx([1.5 ** 2, 1.5 ** 2, 3.0 ** 2])
            assert sample.gps_satellites == 14 and sample.gps_hdop == pytest.approx(0.8)
            assert abs(sample.stamp_ns - time.time_ns()) < 2e9 and sample.stamp_ns > first.stamp_ns
            state = states.recv(timeout=10).message               # the first at the first heartbeat
            while state.battery_fraction == 1.0:                     # then once a second, with SYS_STATUS's
                state = states.recv(timeout=10).message
            assert (state.kind, state.mode, state.battery_fraction) == ("helicopter", "mission", pytest.approx(0.76))
            info = None
            while info is None or info.pan_deg == 0.0:
                info = infos.recv(timeout=10).message
            assert (info.pan_deg, info.tilt_deg, info.width_px) == (pytest.approx(20.0), pytest.approx(-30.0), 1280)

            target = (first.position_enu_m[0] + 100.0, first.position_enu_m[1] + 50.0, 0.0)
            board.put(keys.command("demo", "drone", "look_at"), m.Command(
                stamp_ns=time.time_ns(), uav="drone", verb="look_at", command_id="roi-1", issuer="gcs",
                camera="visual", target_enu_m=target))
            ack = acks.recv(timeout=10).message
            assert (ack.command_id, ack.status) == ("roi-1", "applied")
            roi = next(c for c in autopilot.commands if c.command == M.MAV_CMD_DO_SET_ROI_LOCATION)
            assert roi.param7 == pytest.approx(ALT_MSL - ABOVE_HOME, abs=0.1)   # the ground, above sea level
            assert roi.param5 > LAT and roi.param6 > LON                  # north-east of the start
            board.put(keys.command("demo", "drone", "return"), m.Command(
                stamp_ns=time.time_ns(), uav="drone", verb="return", command_id="rtl-1", issuer="gcs"))
            ack = acks.recv(timeout=10).message
            assert (ack.command_id, ack.status) == ("rtl-1", "rejected") and "denied" in ack.reason

            autopilot.link.write(b"\xfd\x09not mavlink at all" * 4)     # on the vehicle's own link: not MAVLink,
            autopilot.link.write(bytes([0xFD, 30, 0, 0, 7, 1, 1, 33, 0, 0]))    # and a cut packet
            report = errors.recv(timeout=10).message
            assert report.kind == "bad_mavlink"
            count = len([telemetry.recv(timeout=5) for _ in range(5)])     # it goes on
            assert count == 5

            autopilot.sending.clear()                                    # the radio link drops
            assert gone.wait(10)
            present.clear()
            autopilot.sending.set()
            assert present.wait(10)                                      # and comes back
        finally:
            if autopilot is not None:
                autopilot.close()
            agent.send_signal(2)
            assert agent.wait(20) == 0, agent.stderr.read()[-2000:]


def test_a_vehicle_that_never_sends_its_position_is_reported_and_its_commands_refused():
    port = testing.free_port()
    with testing.local_router() as endpoint, \
            Blackboard(testing.client_settings(endpoint), component="agent-mute") as agent_board, \
            Blackboard(testing.client_settings(endpoint), component="gcs") as board:
        errors = board.subscribe(keys.errors("demo", "agent-mute"), m.ErrorReport, Fifo(16))
        acks = board.subscribe(keys.ack("demo", "mute"), m.CommandAck, Fifo(16))
        agent = MavlinkAgent(agent_board, f"udpin:127.0.0.1:{port}", "mute", no_position_s=1.0)
        worker = threading.Thread(target=agent.run, daemon=True)
        worker.start()
        autopilot = Autopilot(port, position=False)
        try:
            report = errors.recv(timeout=20).message
            assert report.kind == "bad_mavlink" and "no GLOBAL_POSITION_INT" in report.reason
            assert board.wait_for_subscribers(keys.command("demo", "mute", "goto"))
            board.put(keys.command("demo", "mute", "goto"), m.Command(
                stamp_ns=time.time_ns(), uav="mute", verb="goto", command_id="go-1", issuer="gcs",
                target_enu_m=(10.0, 0.0, 30.0)))
            ack = acks.recv(timeout=10).message
            assert ack.status == "rejected" and "no position yet" in ack.reason
            assert agent.published == 0
        finally:
            autopilot.close()
            agent.stop()
            worker.join(10)
