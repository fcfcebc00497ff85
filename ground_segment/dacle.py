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
from bbcs.board import Blackboard
from pydantic import BaseModel, ConfigDict, Field

from ground_segment.consumer import Consumer
from ground_segment.core.alarms import AlarmBook, AlarmTrack, DacleParams
from ground_segment.core.second_look import CameraState, could_look

log = logging.getLogger(__name__)


class Params(BaseModel):
    model_config = ConfigDict(extra="forbid")
    give_up_s: float = Field(60.0, ge=1.0, description="seconds after detection an unconfirmed alarm is rejected")
    fire_min_k: float = Field(500.0, ge=300.0, description="kelvin: infrared that sees nothing this hot at an "
                                                           "alarm rejects it")


class DacleConsumer(Consumer):
    """Alarms from fire observations, confirmed or rejected by second looks."""

    name = "dacle"
    role = "ground"
    reads = ("aiip/*/*/fire", "uav/*/telemetry", "uav/*/state", "uav/*/camera/*/info")
    writes = ("dacle/alarm/*", "uav/*/cmd/look_at")

    needs_mission_frame = True

    Params = Params

    @classmethod
    def from_params(cls, board, params: Params, **streams: str) -> DacleConsumer:
        return cls(board, DacleParams(give_up_s=params.give_up_s, fire_min_k=params.fire_min_k))

    def __init__(self, board: Blackboard, params: DacleParams = DacleParams()) -> None:
        super().__init__(board)
        self.book = AlarmBook(params)
        self.states: dict[str, m.UavState] = {}
        self.views: dict[tuple[str, str], np.ndarray] = {}
        self.observations = self.refused = self.published = self.asked = 0
        self._lock = threading.Lock()

    # -- inputs -----------------------------------------------------------------

    def fleet_known(self) -> bool:
        """Whether every UAV heard from has said which cameras it has, and each of them its info: until
        then DACLE cannot tell that no infrared camera could look."""
        telemetry, infos = set(self.telemetry), set(self.camera_info)     # kept as they arrive: a snapshot
        with self._lock:
            states = dict(self.states)
        uavs = telemetry | {uav for uav, _ in infos}
        return all(uav in states and all((uav, cam) in infos for cam in states[uav].cameras) for uav in uavs)

    def cameras(self) -> list[CameraState]:
        """Every camera with both its info and its UAV's telemetry, with its latest view."""
        telemetry, infos = dict(self.telemetry), list(self.camera_info.items())
        with self._lock:
            views = dict(self.views)
        return [CameraState.of(info, telemetry[uav], views.get((uav, cam)))
                for (uav, cam), info in infos if uav in telemetry]

    # -- work -------------------------------------------------------------------

    def handle(self, key: str, message) -> list[m.Alarm]:
        """A UAV's state is kept (telemetry and camera info already are, as they arrive); an observation is
        weighed (:meth:`weigh`)."""
        if isinstance(message, m.UavState):
            with self._lock:
                self.states[message.uav] = message
        elif isinstance(message, m.FireObservation):
            return self.weigh(key, message)
        return []

    def weigh(self, key: str, observation: m.FireObservation) -> list[m.Alarm]:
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

    def summary(self) -> str:
        states = [a.state.value for a in self.book.alarms.values()]
        return (f"{self.observations} observations, {self.refused} refused, {len(states)} alarms ("
                f"{', '.join(f'{states.count(s)} {s}' for s in sorted(set(states)))}), {self.asked} second looks asked")
