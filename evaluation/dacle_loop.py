"""DACLE's closed loop in simulated time, without a blackboard: a World's fire observations
(:func:`evaluation.fire_chain.fire_chain`) into the alarm book, its second looks applied to the world's
vehicles as their agents would. For tests and benchmarks against the simulator's truth.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from bbcs import messages as m
from evaluation.fire_chain import Step, fire_chain
from ground_segment.core.alarms import AlarmBook, DacleParams
from ground_segment.core.second_look import CameraState, could_look


@dataclass(frozen=True)
class Snapshot:
    """An alarm at mission time ``t_s``: state, fused position (2,) and covariance (2×2), each UAV's own
    estimate {uav: (x (2,), P (2×2))}, and the single looks of that second {uav: [(x, P), ...]}
    (none: the position is an older one, kept)."""

    @property
    def fresh(self) -> bool:
        return any(self.single_looks.values())

    t_s: float
    alarm_id: str
    state: m.AlarmState
    position_m: np.ndarray
    cov_m2: np.ndarray
    uav_estimates: dict
    single_looks: dict


@dataclass
class LoopRun:
    book: AlarmBook
    changes: list[tuple[float, str, m.AlarmState, str]] = field(default_factory=list)
    snapshots: list[Snapshot] = field(default_factory=list)
    requests: list[tuple[float, str, str]] = field(default_factory=list)
    seconds_per_observation: list[float] = field(default_factory=list)


def closed_loop(world, cameras: list[tuple[str, str]], until_s: float, *, params: DacleParams = DacleParams(),
                georef: str = "telemetry", snapshot_every_s: float = 1.0,
                each_step: Callable[[Step, LoopRun], None] | None = None) -> LoopRun:
    """Run the world to ``until_s`` with DACLE in the loop; every state change, second look and a
    snapshot of every alarm each ``snapshot_every_s``. ``each_step`` is called after DACLE weighed each
    step's observations (a consumer beside DACLE, such as the EMS core)."""
    run = LoopRun(AlarmBook(params))
    views: dict[tuple[str, str], np.ndarray] = {}
    states: dict[str, m.AlarmState] = {}
    next_snapshot = snapshot_every_s
    for step in fire_chain(world, cameras, until_s, georef=georef):
        infrared = [CameraState.of(step.camera_info[k], step.telemetry[k[0]], views.get(k)) for k in cameras
                    if step.camera_info[k].channel == m.Channel.IR]
        for observation in step.observations:
            info = step.camera_info[(observation.uav, observation.camera)]
            started = time.perf_counter()
            run.book.add(observation, (info.width_px, info.height_px), lambda place: could_look(infrared, place))
            run.seconds_per_observation.append(time.perf_counter() - started)
            views[(observation.uav, observation.camera)] = np.asarray(observation.H_ground_from_image)
        states_now = [CameraState.of(step.camera_info[k], step.telemetry[k[0]], views.get(k)) for k in cameras]
        for request in run.book.requests(step.stamp_ns, states_now):
            world.vehicles[request.camera.uav].look_at(request.camera.camera, request.target_enu_m, params.dwell_s)
            run.requests.append((world.t_s, request.alarm_id, request.camera.name))
        for alarm in run.book.alarms.values():
            if states.get(alarm.alarm_id) is not alarm.state:
                states[alarm.alarm_id] = alarm.state
                run.changes.append((world.t_s, alarm.alarm_id, alarm.state, alarm.reason))
        if each_step is not None:
            each_step(step, run)
        if world.t_s + 1e-9 >= next_snapshot:
            next_snapshot += snapshot_every_s
            now = step.stamp_ns
            for alarm in run.book.alarms.values():
                single: dict[str, list] = {}
                fire_only = alarm.fire_seen
                for (uav, _), evidence in alarm.evidence.items():
                    single.setdefault(uav, []).extend((look.ground_m, look.cov_m2) for look in evidence.placing(fire_only)
                                                      if now - look.stamp_ns < snapshot_every_s * 1e9)
                run.snapshots.append(Snapshot(world.t_s, alarm.alarm_id, alarm.state, alarm.position_m.copy(),
                                              alarm.cov_m2.copy(), alarm.uav_estimates(), single))
    return run


def paired_errors(snapshots: list[Snapshot], truth_m) -> dict[str, dict[str, np.ndarray]]:
    """Per UAV, over the snapshots in which it placed the alarm: the fused location's error, its single
    looks' mean error and its own estimate's error (m), each (N,), paired snapshot by snapshot."""
    truth = np.asarray(truth_m, np.float64)
    out: dict[str, dict[str, list]] = {}
    for s in snapshots:
        fused = float(np.linalg.norm(s.position_m - truth))
        for uav, looks in s.single_looks.items():
            if not looks or uav not in s.uav_estimates:
                continue
            row = out.setdefault(uav, {"fused": [], "single": [], "own": []})
            row["fused"].append(fused)
            row["single"].append(float(np.mean([np.linalg.norm(x - truth) for x, _ in looks])))
            row["own"].append(float(np.linalg.norm(s.uav_estimates[uav][0] - truth)))
    return {uav: {k: np.array(v) for k, v in row.items()} for uav, row in out.items()}


def snapshots_at(run: LoopRun, place_m, within_m: float) -> list[Snapshot]:
    """The fresh snapshots of the alarm that stood longest within ``within_m`` of a place (2,): the
    alarm raised there (another passing by, as a fire's centroid may, is left out)."""
    near = [s for s in run.snapshots if s.fresh and np.linalg.norm(s.position_m - np.asarray(place_m)) < within_m]
    if not near:
        return []
    ids = [s.alarm_id for s in near]
    chosen = max(set(ids), key=ids.count)
    return [s for s in near if s.alarm_id == chosen]
