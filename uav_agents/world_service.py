"""The world process: the simulated fire's truth on the blackboard.

``comets world --scenario NAME`` publishes ``truth/fire`` (front lines,
burnt polygon, rate of spread, intensity, flame length, height and tilt)
once per simulated second, on the same epoch as the agents, and, once at the start, the
mission frame's origin under ``mission/origin``, the scenario's ground-control markers under
``mission/landmarks`` and its ground (a plane, level or on a slope) under ``mission/terrain``: the
cartography a station would publish.
"""

from __future__ import annotations

import logging
import threading
import time

from bbcs import keys, messages as m
from bbcs.arrays import no_points
from bbcs.board import Blackboard
from bbcs.durable import put_confirmed
from geometry.ground import Plane, to_message
from uav_agents.agent import pace_to
from uav_agents.fire import Fire, FrontMetrics
from uav_agents.scenario import Scenario

log = logging.getLogger(__name__)
TRUTH_PERIOD_S = 1.0
NO_FIRE = FrontMetrics(0.0, 0.0, 0.0, 0.0, 0.0)
"""Behaviour reported before ignition and after burn-out."""


def fire_truth(fire: Fire, t_s: float, stamp_ns: int) -> m.TruthFire:
    metrics = fire.metrics(t_s) or NO_FIRE
    polygon = fire.burnt_polygon(t_s)
    return m.TruthFire(
        stamp_ns=stamp_ns, front_enu_m=fire.front_lines(t_s),
        burnt_enu_m=polygon if polygon is not None else no_points(2),
        rate_of_spread_mps=metrics.rate_of_spread_mps, intensity_kw_m=metrics.intensity_kw_m,
        flame_length_m=metrics.flame_length_m, flame_height_m=metrics.flame_height_m,
        flame_tilt_deg=metrics.flame_tilt_deg)


class WorldService:
    """Publishes the world's truth until stopped or the scenario's end."""

    def __init__(self, board: Blackboard, scenario: Scenario, *, speed: float = 1.0,
                 duration_s: float | None = None, start_ns: int | None = None) -> None:
        self.board = board
        self.scenario = scenario
        self.speed = speed
        self.duration_s = scenario.duration_s if duration_s is None else duration_s
        self.start_ns = time.time_ns() if start_ns is None else start_ns
        self.fire = Fire(scenario.fire, scenario.duration_s, slope=scenario.terrain.slope) \
            if scenario.fire is not None else None
        self.stop_event = threading.Event()
        self.published = 0

    def run(self) -> None:
        self.board.declare_presence("world", self.scenario.name)
        origin = self.scenario.origin
        put_confirmed(self.board, keys.origin(self.board.mission), m.MissionOrigin(     # kept: every service reads it
            stamp_ns=self.start_ns, lat_deg=origin.lat_deg, lon_deg=origin.lon_deg, alt_m=origin.alt_m,
            source=f"scenario {self.scenario.name}"))
        if self.scenario.landmarks:                  # the surveyed markers, as a station would publish them
            self.board.put(keys.landmarks(self.board.mission),
                           m.Landmarks(stamp_ns=self.start_ns, landmarks=self.scenario.landmarks))
        self.board.put(keys.terrain(self.board.mission), to_message(
            Plane(0.0, tuple(self.scenario.terrain.slope)), self.start_ns, f"scenario {self.scenario.name}"))
        if self.fire is None:
            self.stop_event.wait(self.duration_s / self.speed)
            return
        publisher = self.board.publisher(keys.truth(self.board.mission, "fire"), m.TruthFire)
        steps = int(self.duration_s / TRUTH_PERIOD_S)
        for k in range(1, steps + 1):
            t = k * TRUTH_PERIOD_S
            pace_to(self.start_ns, t, self.speed, self.stop_event)
            if self.stop_event.is_set():
                break
            publisher.put(fire_truth(self.fire, t, self.start_ns + int(round(t * 1e9))))
            self.published += 1
        log.info("world %s done: %d fire truths", self.scenario.name, self.published)

    def stop(self) -> None:
        self.stop_event.set()
