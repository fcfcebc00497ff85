"""The agent process of one simulated UAV.

It steps the scenario's world in simulated time at the vehicle's telemetry
rate and publishes, under ``comets/<mission>/``:

- ``uav/<uav>/telemetry`` every tick (noisy pose with its covariance),
- ``uav/<uav>/camera/<cam>/frame`` at each camera's frame rate, stamped at
  exposure, and ``.../info`` (intrinsics, gimbal) once a second,
- ``uav/<uav>/state`` once a second,
- ``truth/uav/<uav>/pose`` every tick and
  ``truth/uav/<uav>/camera/<cam>/frame`` with every frame.

Commands arriving on ``uav/<uav>/cmd/*`` (gimbal, goto, look_at, hold,
return) are applied at the next tick, within the vehicle's limits, and answered
on ``uav/<uav>/ack`` (applied, with what was done, or rejected, with why); a
look_at with ``dwell_s`` is a glance, after which the camera goes back to its
task. ``track`` commands are the tracker's. A mission plan on ``mission/plan``
gives the UAV its task: its waypoints, and the point its pan-tilt cameras keep
in view.

Simulated time runs from the epoch ``start_ns`` (shared by every process of a run) at
``speed`` times the wall clock; stamps are ``start_ns + t_sim``. When the machine is
too busy to render in time, a frame already a frame period late is dropped (its seq
skipped, ``frames_dropped`` counted), as a real camera's would be, so the simulated
clock keeps up with the wall clock; ``drop_late_frames=False`` renders every frame.
"""

from __future__ import annotations

import logging
import threading
import time
from collections import deque

from bbcs import keys, messages as m
from bbcs.board import Blackboard, Entry
from bbcs.camera_stream import CameraStream
from bbcs.delivery import Callback
from bbcs.vehicle_kinds import KINDS
from uav_agents.scenario import Scenario
from uav_agents.vehicles import outside_envelope
from uav_agents.world import World

log = logging.getLogger(__name__)
MAX_DWELL_S = 600.0
"""The longest glance (look_at with dwell_s) a camera takes."""
LOOK_AT_DEPTH_M = 1000.0
"""A look_at target is within this many metres of the ground, up or down. Heights (``goto``, waypoints) are
checked above the ground below them."""


def pace_to(epoch_ns: int, t_s: float, speed: float, stop: threading.Event) -> None:
    """Wait until the wall clock reaches simulated time ``t_s`` of a run that began at
    ``epoch_ns`` (pacing, not synchronisation); return at once when late, to catch up."""
    delay = (epoch_ns - time.time_ns()) / 1e9 + t_s / speed
    if delay > 0:
        stop.wait(delay)


class Agent:
    """One UAV of a scenario on the blackboard (``run()`` until stopped or done)."""

    def __init__(self, board: Blackboard, scenario: Scenario, uav: str, *, speed: float = 1.0,
                 duration_s: float | None = None, start_ns: int | None = None, drop_late_frames: bool = True) -> None:
        if speed <= 0:
            raise ValueError("speed must be positive")
        self.board = board
        self.scenario = scenario
        self.spec = scenario.vehicle(uav)
        self.uav = uav
        self.speed = speed
        self.duration_s = scenario.duration_s if duration_s is None else duration_s
        self.world = World(scenario)
        self.start_ns = time.time_ns() if start_ns is None else start_ns      # after the world is built
        self.stop_event = threading.Event()
        self.drop_late_frames = drop_late_frames
        self.frames_sent = 0
        self.frames_dropped = 0
        self.ticks = 0
        self.commands_applied = 0
        self._commands: deque[m.Command] = deque()
        self._plans: deque[m.MissionPlan] = deque()
        self.tasks_followed = 0

    # -- commands -------------------------------------------------------------

    def _on_command(self, entry: Entry[m.Command]) -> None:
        self._commands.append(entry.message)

    def _on_plan(self, entry: Entry[m.MissionPlan]) -> None:
        self._plans.append(entry.message)

    def _follow(self, plan: m.MissionPlan) -> None:
        """Fly this UAV's task of a mission plan: its waypoints, every pan-tilt camera on its point."""
        task = next((t for t in plan.tasks if t.uav == self.uav), None)
        if task is None:
            return
        vehicle = self.world.vehicles[self.uav]
        area = self.scenario.terrain.extent_m
        refusal = next(filter(None, [outside_envelope(w, area, vehicle.motion.height_m, "waypoint", self._ground_at(w))
                                     for w in task.waypoints_enu_m]
                              + ([outside_envelope(task.look_at_enu_m, area, (-LOOK_AT_DEPTH_M, LOOK_AT_DEPTH_M),
                                                   "look_at", self._ground_at(task.look_at_enu_m))]
                                 if task.look_at_enu_m is not None else [])), None)
        if refusal is not None:
            self.board.report_problem(keys.plan(self.board.mission), "refused_task",
                                      f"{self.uav} does not follow its {task.role} task: {refusal}")
            return
        if task.waypoints_enu_m:
            vehicle.follow(task.waypoints_enu_m)
        if task.look_at_enu_m is not None:
            for camera in self.spec.cameras:
                if camera.has_pan_tilt:
                    vehicle.look_at(camera.name, task.look_at_enu_m)
        self.tasks_followed += 1
        log.info("%s follows its %s task of mission %s (%d waypoints)%s", self.uav, task.role, plan.mission,
                 len(task.waypoints_enu_m), f": {task.instructions}" if task.instructions else "")

    def _refusal(self, command: m.Command) -> str | None:
        """Why a command is outside what this vehicle may do (the mission area, its heights, its speed,
        a glance of at most MAX_DWELL_S), or None."""
        vehicle = self.world.vehicles[self.uav]
        area = self.scenario.terrain.extent_m
        if command.speed_mps is not None and command.speed_mps > vehicle.motion.max_speed_mps:
            return f"speed {command.speed_mps:g} m/s is over this vehicle's {vehicle.motion.max_speed_mps:g} m/s"
        if command.dwell_s is not None and command.dwell_s > MAX_DWELL_S:
            return f"a glance of {command.dwell_s:g} s is longer than {MAX_DWELL_S:g} s; send look_at without dwell_s"
        if command.verb is m.CommandVerb.GOTO:
            return outside_envelope(command.target_enu_m, area, vehicle.motion.height_m,
                                    ground_up_m=self._ground_at(command.target_enu_m))
        if command.verb is m.CommandVerb.LOOK_AT:
            return outside_envelope(command.target_enu_m, area, (-LOOK_AT_DEPTH_M, LOOK_AT_DEPTH_M), "look_at",
                                    ground_up_m=self._ground_at(command.target_enu_m))
        return None

    def _ground_at(self, point_enu_m) -> float:
        return self.scenario.terrain.height_at(float(point_enu_m[0]), float(point_enu_m[1]))

    def _apply(self, command: m.Command) -> tuple[m.AckStatus, str]:
        """Apply a command within the vehicle's limits: (applied, what was done) or (rejected, why)."""
        refusal = self._refusal(command)
        if refusal is not None:
            log.warning("%s rejected %s (%s): %s", self.uav, command.verb.value, command.command_id, refusal)
            return m.AckStatus.REJECTED, refusal
        vehicle = self.world.vehicles[self.uav]
        camera = command.camera or self.spec.cameras[0].name
        verb = command.verb
        if verb in (m.CommandVerb.GIMBAL, m.CommandVerb.LOOK_AT):
            spec = next((c for c in self.spec.cameras if c.name == camera), None)
            if spec is None:
                return m.AckStatus.REJECTED, f"{self.uav} has no camera {camera!r} (it has {', '.join(c.name for c in self.spec.cameras)})"
            if not spec.has_pan_tilt:
                return m.AckStatus.REJECTED, f"{self.uav}/{camera} has no pan-tilt unit"
            if verb is m.CommandVerb.GIMBAL:
                pan, tilt = vehicle.point_gimbal(camera, command.pan_deg, command.tilt_deg)
            else:
                pan, tilt = vehicle.look_at(camera, command.target_enu_m, command.dwell_s)
            done = f"{camera} to pan {pan:.1f}, tilt {tilt:.1f} deg (within its limits)"
        elif verb is m.CommandVerb.GOTO:
            vehicle.goto(command.target_enu_m)
            done = f"flying to {tuple(round(v, 1) for v in command.target_enu_m)}"
        elif verb is m.CommandVerb.HOLD:
            vehicle.goto(vehicle.state.position_enu_m.copy())
            done = "holding here"
        elif verb is m.CommandVerb.RETURN:
            vehicle.goto(self.spec.start_enu_m)
            done = "returning to the start point"
        else:
            return m.AckStatus.REJECTED, f"{verb.value} is not a vehicle command"
        self.commands_applied += 1
        log.info("%s applied %s (%s): %s", self.uav, verb.value, command.command_id, done)
        return m.AckStatus.APPLIED, done

    # -- publishing -----------------------------------------------------------

    def _stamp(self, t_s: float) -> int:
        return self.start_ns + int(round(t_s * 1e9))

    def _state(self, stamp_ns: int) -> m.UavState:
        capabilities = sorted({c.channel for c in self.spec.cameras}
                              | ({"pan_tilt"} if any(c.has_pan_tilt for c in self.spec.cameras) else set())
                              | KINDS[self.spec.kind].flight)
        return m.UavState(stamp_ns=stamp_ns, uav=self.uav, kind=self.spec.kind, mode=m.UavMode.MISSION,
                          capabilities=capabilities, cameras=[c.name for c in self.spec.cameras],
                          battery_fraction=max(0.0, 1.0 - self.world.t_s / (4 * self.scenario.duration_s)))

    def run(self) -> None:
        board, mission, uav = self.board, self.board.mission, self.uav
        telemetry_pub = board.publisher(keys.telemetry(mission, uav), m.Telemetry)
        truth_pub = board.publisher(keys.truth(mission, "uav", uav, "pose"), m.TruthPose)
        frame_pubs = {c.name: CameraStream(board, uav, c.name) for c in self.spec.cameras}
        truth_frame_pubs = {c.name: board.publisher(keys.truth(mission, "uav", uav, "camera", c.name, "frame"),
                                                    m.TruthFrame) for c in self.spec.cameras}
        ack_pub = board.publisher(keys.ack(mission, uav), m.CommandAck)
        board.subscribe(keys.command(mission, uav, "*"), m.Command, Callback(self._on_command))
        board.subscribe(keys.plan(mission), m.MissionPlan, Callback(self._on_plan))
        board.declare_presence("agent", uav)
        dt = 1.0 / self.spec.telemetry_hz
        next_frame_s = {c.name: 0.0 for c in self.spec.cameras}
        seq = {c.name: 0 for c in self.spec.cameras}
        next_info_s = 0.0
        total_ticks = int(round(self.duration_s * self.spec.telemetry_hz))
        t = 0.0
        while not self.stop_event.is_set() and self.ticks < total_ticks:
            while self._plans:
                self._follow(self._plans.popleft())
            while self._commands:
                command = self._commands.popleft()
                if command.verb is m.CommandVerb.TRACK:
                    continue                              # for the tracker, which answers it
                status, reason = self._apply(command)
                ack_pub.put(m.CommandAck(stamp_ns=self._stamp(t), uav=uav, command_id=command.command_id,
                                         verb=command.verb, issuer=command.issuer, status=status, reason=reason))
            self.world.step(dt)
            t = (self.ticks + 1) * dt            # counted, not accumulated: no drift of the stamps
            stamp = self._stamp(t)
            pace_to(self.start_ns, t, self.speed, self.stop_event)   # what is measured at t is sent after t
            state = self.world.vehicles[uav].state
            truth_pub.put(m.TruthPose(stamp_ns=stamp, uav=uav, position_enu_m=tuple(state.position_enu_m),
                                      velocity_enu_mps=tuple(state.velocity_enu_mps), roll_deg=state.roll_deg,
                                      pitch_deg=state.pitch_deg, yaw_deg=state.yaw_deg % 360))
            telemetry_pub.put(self.world.telemetry(uav, dt, stamp))
            self.ticks += 1
            if t >= next_info_s:
                board.put(keys.state(mission, uav), self._state(stamp))
                for camera in self.spec.cameras:
                    board.put(keys.camera_info(mission, uav, camera.name), self.world.camera_info(uav, camera.name, stamp))
                next_info_s += 1.0
            for camera in self.spec.cameras:
                if t + 1e-9 >= next_frame_s[camera.name]:
                    if self.drop_late_frames and self._behind_s(t) > 1.0 / camera.frame_hz:
                        self.frames_dropped += 1                  # a frame period late already: skip it
                    else:
                        self._publish_frame(camera.name, seq[camera.name], stamp, frame_pubs, truth_frame_pubs)
                    seq[camera.name] += 1
                    next_frame_s[camera.name] += 1.0 / camera.frame_hz
        log.info("agent %s done: %d ticks, %d frames, %d dropped late, %.1f s simulated", uav, self.ticks,
                 self.frames_sent, self.frames_dropped, t)

    def _behind_s(self, t_s: float) -> float:
        """How far (simulated s) the wall clock is past simulated time ``t_s``."""
        return (time.time_ns() - self.start_ns) / 1e9 * self.speed - t_s

    def _publish_frame(self, camera: str, seq: int, stamp: int, frame_pubs, truth_frame_pubs) -> None:
        rendered = self.world.render(self.uav, camera, seq, stamp)
        frame_pubs[camera].put(rendered.frame)
        truth_frame_pubs[camera].put(m.TruthFrame(
            stamp_ns=stamp, uav=self.uav, camera=camera, seq=seq, H_image_from_ground=rendered.H_image_from_ground,
            R_world_from_cam=rendered.pose.R_world_from_cam, centre_enu_m=tuple(rendered.pose.centre_enu_m),
            boxes=[m.TruthBox(name=name, box_px=box) for name, box in rendered.boxes_px.items()]))
        self.frames_sent += 1

    def stop(self) -> None:
        self.stop_event.set()

