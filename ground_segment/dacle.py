"""DACLE, the Detection, Alarm Confirmation, Localisation and Evaluation service.

A ground-segment consumer: it reads every fire observation (``aiip/*/*/fire``, FIFO: none dropped),
the UAVs' telemetry, states (which cameras each has) and camera infos, weighs each observation's fire regions into alarms
(:class:`.core.alarms.AlarmBook`: the rule is in its docstring and ``docs/dacle.md``), asks the
best-placed camera for a second look (``uav/<uav>/cmd/look_at`` with ``dwell_s``: a glance, after
which the camera goes back to its task) and publishes every alarm under ``dacle/alarm/<id>`` when its
state changes and at most once a second while its evidence grows: the store keeps the whole history.
An observation it cannot weigh is reported under ``errors/dacle`` and counted; the service goes on.
"""

from __future__ import annotations

import logging
import threading

import numpy as np

from bbcs import keys, messages as m
from bbcs.board import Blackboard, Entry
from bbcs.delivery import Callback, Fifo
from geometry.geodesy import LocalFrame
from ground_segment.consumer import Consumer, handle_until
from ground_segment.core.alarms import AlarmBook, AlarmTrack, DacleParams
from ground_segment.core.second_look import CameraState, could_look

log = logging.getLogger(__name__)


class DacleConsumer(Consumer):
    """Alarms from fire observations, confirmed or rejected by second looks."""

    name = "dacle"
    reads = ("aiip/*/*/fire", "uav/*/telemetry", "uav/*/state", "uav/*/camera/*/info")
    writes = ("dacle/alarm/*", "uav/*/cmd/look_at")

    needs_mission_frame = True

    def __init__(self, board: Blackboard, params: DacleParams = DacleParams()) -> None:
        super().__init__(board)
        self.book = AlarmBook(params)
        self.states: dict[str, m.UavState] = {}
        self.views: dict[tuple[str, str], np.ndarray] = {}
        self.observations = self.refused = self.published = self.asked = 0
        self._lock = threading.Lock()

    # -- inputs -----------------------------------------------------------------

    @property
    def origin(self) -> LocalFrame | None:
        """The mission frame (None until it is known)."""
        return self.mission.frame

    def _on_telemetry(self, entry: Entry[m.Telemetry]) -> None:
        with self._lock:
            self.telemetry[entry.message.uav] = entry.message
        self.mission.offer(entry.message)

    def _on_camera_info(self, entry: Entry[m.CameraInfo]) -> None:
        with self._lock:
            self.camera_info[(entry.message.uav, entry.message.camera)] = entry.message

    def _on_state(self, entry: Entry[m.UavState]) -> None:
        with self._lock:
            self.states[entry.message.uav] = entry.message

    def fleet_known(self) -> bool:
        """Whether every UAV heard from has said which cameras it has, and each of them its info: until
        then DACLE cannot tell that no infrared camera could look."""
        with self._lock:
            uavs = set(self.telemetry) | {uav for uav, _ in self.camera_info}
            return all(uav in self.states and all((uav, cam) in self.camera_info for cam in self.states[uav].cameras)
                       for uav in uavs)

    def cameras(self) -> list[CameraState]:
        """Every camera with both its info and its UAV's telemetry, with its latest view."""
        with self._lock:
            return [CameraState.of(info, self.telemetry[uav], self.views.get((uav, cam)))
                    for (uav, cam), info in self.camera_info.items() if uav in self.telemetry]

    # -- work -------------------------------------------------------------------

    def handle(self, key: str, observation: m.FireObservation) -> list[m.Alarm]:
        """Weigh one observation; send the second looks it calls for; publish and return the alarms due."""
        info = self.camera_info.get((observation.uav, observation.camera))
        size = None if info is None else (info.width_px, info.height_px)
        infrared = [c for c in self.cameras() if c.channel == m.Channel.IR]
        known = self.fleet_known()
        try:
            self.book.add(observation, size, lambda place: not known or could_look(infrared, place))
        except (ValueError, np.linalg.LinAlgError) as exc:
            self.refused += 1
            self.board.report_problem(key, "invalid_observation", f"{observation.uav}/{observation.camera} frame "
                                      f"{observation.seq}: {exc}")
            return []
        self.observations += 1
        if observation.H_ground_from_image is not None:
            with self._lock:
                self.views[(observation.uav, observation.camera)] = np.asarray(observation.H_ground_from_image)
        for request in self.book.requests(observation.stamp_ns, self.cameras()):
            self._ask(request.alarm_id, request.camera, request.target_enu_m, observation.stamp_ns)
        return [self._publish(alarm) for alarm in self.book.due(observation.stamp_ns)] if self.origin else []

    def _ask(self, alarm_id: str, camera: CameraState, target_enu_m, stamp_ns: int) -> None:
        self.asked += 1
        command = m.Command(stamp_ns=stamp_ns, uav=camera.uav, verb=m.CommandVerb.LOOK_AT, camera=camera.camera,
                            command_id=f"dacle-{alarm_id}-{self.asked}"[:64], issuer=self.name,
                            target_enu_m=tuple(float(v) for v in target_enu_m), dwell_s=self.book.params.dwell_s)
        self.board.put(keys.command(self.board.mission, camera.uav, m.CommandVerb.LOOK_AT.value), command)
        log.info("dacle: asked %s to look at alarm %s", camera.name, alarm_id)

    def _publish(self, alarm: AlarmTrack) -> m.Alarm:
        message = alarm.to_message(self.origin)
        self.put_record(keys.alarm(self.board.mission, alarm.alarm_id), message)
        self.published += 1
        if alarm.state is not m.AlarmState.DETECTED:
            log.info("dacle: alarm %s %s: %s", alarm.alarm_id, alarm.state.value, alarm.reason)
        return message

    # -- lifecycle --------------------------------------------------------------

    def run(self) -> None:
        mission = self.board.mission
        self.board.subscribe(keys.telemetry(mission, "*"), m.Telemetry, Callback(self._on_telemetry))
        self.board.subscribe(keys.camera_info(mission, "*", "*"), m.CameraInfo, Callback(self._on_camera_info))
        self.board.subscribe(keys.state(mission, "*"), m.UavState, Callback(self._on_state))
        observations = self.board.subscribe(keys.fire(mission, "*", "*"), m.FireObservation, Fifo(4096))
        self.mission.start(follow_telemetry=False)
        self.board.declare_presence("ground", self.name)
        handle_until(observations, self.handle, self._stop)
        self.finish_records()
        states = [a.state.value for a in self.book.alarms.values()]
        log.info("dacle: %d observations, %d refused, %d alarms (%s), %d second looks asked", self.observations,
                 self.refused, len(states), ", ".join(f"{states.count(s)} {s}" for s in sorted(set(states))), self.asked)
