"""The kinds of UAV the system knows, in one place: how each moves and what each can do.

The scenario loader and the simulator's vehicles take the motion model from here, the agent the
capabilities it announces (``UavState.capabilities``), the mission planner the tasks a kind may be given
and the heights it is planned at. A new kind is a new :class:`~bbcs.messages.UavKind` and a row of
:data:`KINDS`.
"""

from __future__ import annotations

from dataclasses import dataclass

from bbcs.messages import UavKind


@dataclass(frozen=True)
class MotionSpec:
    """How a kind of vehicle moves (all 1-σ values are per √s of the OU gusts)."""

    max_speed_mps: float
    response_s: float          # time constant of reaching a commanded velocity
    gust_sigma_mps: float      # random velocity disturbance (wind, operator)
    gust_tau_s: float
    attitude_wobble_deg: float
    height_m: tuple[float, float]        # the heights above the ground it may be sent to (min, max)
    arrive_radius_m: float = 1.0


@dataclass(frozen=True)
class VehicleKind:
    """A kind of UAV: how it moves, what it can hold (``hover`` or only ``survey``), the mission tasks it may
    be given (``survey``, ``close_view``, ``operator``) and the altitudes (m above the ground) it is planned at."""

    kind: UavKind
    motion: MotionSpec
    flight: frozenset[str]
    tasks: frozenset[str]
    planned_altitude_m: tuple[float, float]
    ceiling_m: float = 3000.0
    """The most it can be above (or below) where it took off, m: a real vehicle's reported height beyond is
    not believed."""


KINDS: dict[UavKind, VehicleKind] = {k.kind: k for k in (
    VehicleKind(UavKind.AIRSHIP,
                MotionSpec(max_speed_mps=3.0, response_s=20.0, gust_sigma_mps=0.4, gust_tau_s=30.0,
                           attitude_wobble_deg=1.0, height_m=(30.0, 1000.0)),
                frozenset({"survey"}), frozenset({"survey"}), (80.0, 400.0), ceiling_m=3000.0),
    VehicleKind(UavKind.HELICOPTER,
                MotionSpec(max_speed_mps=6.0, response_s=2.0, gust_sigma_mps=0.15, gust_tau_s=3.0,
                           attitude_wobble_deg=0.5, height_m=(5.0, 500.0)),
                frozenset({"hover"}), frozenset({"survey", "close_view"}), (10.0, 150.0), ceiling_m=3000.0),
    VehicleKind(UavKind.TELEOPERATED,
                MotionSpec(max_speed_mps=5.0, response_s=1.0, gust_sigma_mps=0.8, gust_tau_s=1.5,
                           attitude_wobble_deg=2.5, height_m=(3.0, 300.0)),
                frozenset({"hover"}), frozenset({"close_view", "operator"}), (10.0, 120.0), ceiling_m=1500.0),
)}
