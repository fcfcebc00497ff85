"""Mission planning: a mission file (area, targets, UAVs and their roles) becomes one task per UAV that
fits what the vehicle can do.

- ``survey`` (the airship's wide view): a loop around the area at the UAV's altitude, as far outside it
  as its altitude (an oblique view that holds the whole area), the camera kept on the area's centre.
- ``close_view`` (an autonomous helicopter's): a hover station ``standoff_m`` from the target, on the
  side of the area's centre, swaying 10 m across the line of sight, the camera kept on the target.
- ``operator`` (the teleoperated helicopter's): the same station as instructions for its pilot, in words,
  with the waypoints as a suggestion.

What a kind of UAV can fly is its :data:`bbcs.vehicle_kinds.KINDS` row; a role it cannot take, an altitude outside its
range, a target that does not exist or lies outside the area is a :class:`PlanError` naming the UAV.
"""

from __future__ import annotations

from typing import Annotated, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from bbcs import messages as m
from bbcs.vehicle_kinds import KINDS
from ground_segment.errors import PlanError


Metres = Annotated[float, Field(ge=-1e6, le=1e6, allow_inf_nan=False)]
"""A coordinate of the mission frame: finite, within 1000 km of its origin."""


class Target(BaseModel):
    model_config = ConfigDict(extra="forbid")
    name: m.Segment
    enu_m: tuple[Metres, Metres]


class UavRole(BaseModel):
    model_config = ConfigDict(extra="forbid")
    name: m.Segment
    kind: m.UavKind
    role: Literal["survey", "close_view", "operator"]
    altitude_m: Annotated[float, Field(gt=0, le=10_000, allow_inf_nan=False)]
    target: str | None = None
    standoff_m: Annotated[float, Field(gt=0, le=10_000, allow_inf_nan=False)] = 40.0


class Mission(BaseModel):
    """A mission file: its name, the area (east_min, north_min, east_max, north_max) m of the mission
    frame, the targets and the UAVs with their roles."""

    model_config = ConfigDict(extra="forbid")
    mission: m.Segment
    area_m: tuple[Metres, Metres, Metres, Metres]
    targets: list[Target] = Field(default_factory=list)
    uavs: list[UavRole] = Field(min_length=1)

    @field_validator("area_m")
    @classmethod
    def _area(cls, area: tuple[float, float, float, float]) -> tuple[float, float, float, float]:
        e0, n0, e1, n1 = area
        if not (e1 > e0 and n1 > n0):
            raise ValueError("it runs from its minimum to its maximum: east_min, north_min, east_max, north_max")
        return area


def read_mission(data: dict) -> Mission:
    try:
        return Mission.model_validate(data)
    except ValidationError as exc:
        first = exc.errors()[0]
        where = ".".join(str(p) for p in first["loc"]) or "mission"
        raise PlanError(f"{where}: {first['msg'].removeprefix('Value error, ')}") from None


def _station(target: np.ndarray, centre: np.ndarray, standoff_m: float, altitude_m: float) -> tuple[list, np.ndarray]:
    """Two hover points (sway 10 m across the line of sight) ``standoff_m`` from the target, on the centre's side."""
    towards = centre - target
    towards = towards / np.linalg.norm(towards) if np.linalg.norm(towards) > 1e-6 else np.array([0.0, -1.0])
    across = np.array([-towards[1], towards[0]])
    base = target + towards * standoff_m
    return [(*(base + s * across), altitude_m) for s in (-5.0, 5.0)], base


def plan(mission: Mission) -> m.MissionPlan:
    """One task per UAV, or a PlanError naming the UAV whose task cannot be flown."""
    e0, n0, e1, n1 = mission.area_m
    centre = np.array([(e0 + e1) / 2, (n0 + n1) / 2])
    targets = {t.name: np.asarray(t.enu_m, float) for t in mission.targets}
    for name, point in targets.items():
        if not (e0 <= point[0] <= e1 and n0 <= point[1] <= n1):
            raise PlanError(f"target {name} at ({point[0]:g}, {point[1]:g}) lies outside the area {mission.area_m}")
    tasks = []
    for uav in mission.uavs:
        kind = KINDS[uav.kind]
        if uav.role not in kind.tasks:
            raise PlanError(f"{uav.name}: a {uav.kind} cannot fly {uav.role} (it can: {', '.join(sorted(kind.tasks))})")
        low, high = kind.planned_altitude_m
        if not low <= uav.altitude_m <= high:
            raise PlanError(f"{uav.name}: a {uav.kind} flies between {low:g} and {high:g} m, not {uav.altitude_m:g} m")
        if uav.role == "survey":
            margin = uav.altitude_m
            loop = [(e0 - margin, n0 - margin), (e1 + margin, n0 - margin), (e1 + margin, n1 + margin),
                    (e0 - margin, n1 + margin)]
            tasks.append(m.Task(uav=uav.name, role=uav.role, waypoints_enu_m=[(e, n, uav.altitude_m) for e, n in loop],
                                look_at_enu_m=(*centre, 0.0)))
            continue
        if uav.target is None:
            raise PlanError(f"{uav.name}: {uav.role} needs a target (one of: {', '.join(sorted(targets)) or 'none'})")
        if uav.target not in targets:
            raise PlanError(f"{uav.name}: no target {uav.target!r} (there are: {', '.join(sorted(targets)) or 'none'})")
        target = targets[uav.target]
        waypoints, base = _station(target, centre, uav.standoff_m, uav.altitude_m)
        instructions = ""
        if uav.role == "operator":
            instructions = (f"Fly to east {base[0]:.0f} m, north {base[1]:.0f} m at {uav.altitude_m:.0f} m and hold there, "
                            f"swaying 10 m across; keep the camera on {uav.target} (east {target[0]:.0f} m, "
                            f"north {target[1]:.0f} m), {uav.standoff_m:.0f} m away.")
        tasks.append(m.Task(uav=uav.name, role=uav.role, waypoints_enu_m=waypoints, look_at_enu_m=(*target, 0.0),
                            instructions=instructions))
    return m.MissionPlan(stamp_ns=0, mission=mission.mission, tasks=tasks)
