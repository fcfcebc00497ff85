"""DACLE's core: fire regions become alarms, second looks confirm or reject them, the UAVs' locations
of each are fused.

The rule (``docs/dacle.md``):

- A *look* is a frame whose view holds an alarm's place. It sees fire when one of the frame's fire
  regions joins the alarm; in infrared, only when that region is fire-hot (``fire_min_k``: sun-heated
  ground, rocks and engines stay far below it, embers and flames far above).
- A camera has its say over its looks of the last ``window_s``: *fire* when at least ``min_looks`` of
  them saw fire and they are at least half; *no fire* when it has ``min_looks`` looks and fewer than
  half saw fire; else it has none yet.
- **Confirmed** when cameras of two UAVs say fire and an infrared camera says fire; when no infrared
  camera can be brought to look at the place (none has a pan-tilt unit or the place in view), two UAVs'
  visual cameras suffice.
- **Rejected** when an infrared camera says no fire and none says fire (the place is not fire-hot), or
  when ``give_up_s`` pass without confirmation.
- A rejected alarm comes back only on infrared fire (a fire that reaches the place later); a confirmed
  one stays confirmed.

The location: each UAV's estimate is the mean of its looks' ground points over the window (those that
saw fire, when any did) with the mean of their covariances (one UAV's errors are shared by all its frames, so its frames are not counted as
independent); the UAVs' estimates, independent of each other, are fused by an information filter.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from bbcs import messages as m
from geometry.geodesy import LocalFrame
from geometry.outline import convex_outline, outline_distance
from ground_segment.core.second_look import CameraState, best_camera, in_view


@dataclass(frozen=True)
class DacleParams:
    gate_sigma: float = 3.0        # a region joins an alarm within this many σ of both, plus both reaches
    gate_margin_m: float = 2.0
    flame_margin_m: float = 6.0    # more for visual regions near a confirmed fire: its flames, seen from the
    #                                side, land this much beyond the ground they stand on
    max_sigma_m: float = 20.0      # a region placed less surely than this (1 σ, m; near the horizon) raises nothing
    window_s: float = 10.0         # a camera's say is over its looks of this long
    min_looks: int = 2
    fire_min_k: float = 500.0      # infrared that sees nothing this hot at the place sees no fire
    give_up_s: float = 60.0        # unconfirmed this long after detection: rejected
    view_margin: float = 0.05      # the place must lie this far (fraction of the frame) inside a view
    dwell_s: float = 8.0           # how long a camera asked for a second look looks
    publish_period_s: float = 1.0  # an alarm whose state holds is republished at most this often
    frames_kept: int = 32
    retire_after_s: float = 300.0  # a rejected alarm with no look this long is left to the store's history


@dataclass(frozen=True)
class Look:
    """One frame's look at an alarm: whether it saw fire, and where it placed the alarm (east, north) m
    with the 2×2 covariance, when one of its regions joined (also for infrared not fire-hot)."""

    stamp_ns: int
    frame: str
    fire: bool
    ground_m: np.ndarray | None = None
    cov_m2: np.ndarray | None = None
    outline_m: np.ndarray | None = None
    peak_k: float | None = None


@dataclass
class CameraEvidence:
    uav: str
    camera: str
    channel: m.Channel
    looks: deque[Look] = field(default_factory=deque)

    def forget(self, before_ns: int) -> None:
        while self.looks and self.looks[0].stamp_ns < before_ns:
            self.looks.popleft()

    def say(self, params: DacleParams) -> bool | None:
        """True: fire; False: no fire; None: too few looks yet."""
        fire = sum(look.fire for look in self.looks)
        if fire >= params.min_looks and 2 * fire >= len(self.looks):
            return True
        if len(self.looks) >= params.min_looks and 2 * fire < len(self.looks):
            return False
        return None

    @property
    def located(self) -> list[Look]:
        return [look for look in self.looks if look.ground_m is not None]

    def placing(self, fire_only: bool) -> list[Look]:
        """The looks that place the alarm: those that saw fire, when ``fire_only``; else every located one."""
        return [look for look in self.located if look.fire or not fire_only]

    @property
    def peak_k(self) -> float | None:
        peaks = [look.peak_k for look in self.looks if look.peak_k is not None]
        return max(peaks) if peaks else None

    def location(self, fire_only: bool = False) -> tuple[np.ndarray, np.ndarray] | None:
        """Mean ground point (2,) and mean covariance (2×2) of the looks that place the alarm."""
        looks = self.placing(fire_only)
        if not looks:
            return None
        return (np.mean([look.ground_m for look in looks], axis=0), np.mean([look.cov_m2 for look in looks], axis=0))


def information_fusion(estimates: list[tuple[np.ndarray, np.ndarray]]) -> tuple[np.ndarray, np.ndarray]:
    """The fusion (x (2,), P (2×2)) of independent estimates [(x_i, P_i)]: P = (Σ P_i⁻¹)⁻¹,
    x = P Σ P_i⁻¹ x_i."""
    information = sum(np.linalg.inv(P) for _, P in estimates)
    vector = sum(np.linalg.solve(P, x) for x, P in estimates)
    P = np.linalg.inv(information)
    return P @ vector, 0.5 * (P + P.T)


@dataclass
class AlarmTrack:
    """One alarm and everything DACLE knows of it."""

    alarm_id: str
    first_ns: int
    position_m: np.ndarray
    cov_m2: np.ndarray
    outline_m: np.ndarray
    state: m.AlarmState = m.AlarmState.DETECTED
    reason: str = "seen by one camera"
    confirmed_ns: int | None = None
    updated_ns: int = 0
    evidence: dict[tuple[str, str], CameraEvidence] = field(default_factory=dict)
    asked: list[str] = field(default_factory=list)
    frames: deque[str] = field(default_factory=deque)
    published_ns: int | None = None
    published_state: m.AlarmState | None = None

    def add(self, uav: str, camera: str, channel: m.Channel, look: Look, params: DacleParams) -> None:
        evidence = self.evidence.setdefault((uav, camera), CameraEvidence(uav, camera, channel))
        evidence.looks.append(look)
        self.updated_ns = max(self.updated_ns, look.stamp_ns)
        if look.fire:
            self.frames.append(look.frame)
            while len(self.frames) > params.frames_kept:
                self.frames.popleft()

    def forget(self, before_ns: int) -> None:
        for evidence in self.evidence.values():
            evidence.forget(before_ns)

    @property
    def fire_seen(self) -> bool:
        """Whether a look of the window saw fire: then only such looks place the alarm (a region that
        joined it without being fire is less likely to be the same thing)."""
        return any(look.fire for e in self.evidence.values() for look in e.located)

    def uav_estimates(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """Each UAV's location of the alarm over all its cameras' looks that place it: mean point (2,),
        mean covariance (2×2)."""
        fire_only = self.fire_seen
        by_uav: dict[str, list[Look]] = {}
        for (uav, _), evidence in self.evidence.items():
            by_uav.setdefault(uav, []).extend(evidence.placing(fire_only))
        return {uav: (np.mean([look.ground_m for look in looks], axis=0), np.mean([look.cov_m2 for look in looks], axis=0))
                for uav, looks in by_uav.items() if looks}

    def fuse(self) -> None:
        """Position and covariance from the UAVs' estimates; outline from the looks' outlines."""
        estimates = self.uav_estimates()
        if not estimates:
            return
        self.position_m, self.cov_m2 = information_fusion(list(estimates.values()))
        fire_only = self.fire_seen
        self.outline_m = convex_outline(np.vstack([look.outline_m for e in self.evidence.values()
                                                   for look in e.placing(fire_only)]))

    @property
    def radius_m(self) -> float:
        return float(np.linalg.norm(self.outline_m - self.position_m, axis=1).max())

    def sayings(self, params: DacleParams) -> dict[tuple[str, str], bool]:
        return {name: say for name, evidence in self.evidence.items()
                if (say := evidence.say(params)) is not None}

    def decide(self, now_ns: int, params: DacleParams, infrared_can_look: bool) -> None:
        """Apply the rule (module docstring) at mission time ``now_ns``."""
        sayings = self.sayings(params)
        channel = {name: evidence.channel for name, evidence in self.evidence.items()}
        fire_uavs = sorted({uav for (uav, cam), say in sayings.items() if say})
        hot = [f"{uav}/{cam}" for (uav, cam), say in sayings.items() if say and channel[(uav, cam)] == m.Channel.IR]
        cold = [(uav, cam) for (uav, cam), say in sayings.items() if not say and channel[(uav, cam)] == m.Channel.IR]
        if self.state is m.AlarmState.CONFIRMED:
            return
        if self.state is m.AlarmState.REJECTED and not hot:
            return
        if cold and not hot:
            peaks = [self.evidence[name].peak_k for name in cold if self.evidence[name].peak_k is not None]
            looked = ", ".join(f"{uav}/{cam}" for uav, cam in cold)
            seen = f"at most {max(peaks):.0f} K" if peaks else "nothing warmer than its surroundings"
            self._set(m.AlarmState.REJECTED, f"not fire-hot: infrared {looked} saw {seen} there "
                                             f"(fire is above {params.fire_min_k:.0f} K)")
        elif len(fire_uavs) >= 2 and (hot or not infrared_can_look):
            evidence = f"infrared {', '.join(hot)} saw fire-hot ground" if hot else "no infrared camera can look"
            self._set(m.AlarmState.CONFIRMED, f"fire seen by {' and '.join(fire_uavs)}; {evidence}")
            self.confirmed_ns = now_ns
        elif self.state is not m.AlarmState.REJECTED and now_ns - self.first_ns > params.give_up_s * 1e9:
            self._set(m.AlarmState.REJECTED, f"not confirmed within {params.give_up_s:g} s (fire seen by "
                                             f"{', '.join(fire_uavs) or 'no camera'} lately)")
        elif self.state is m.AlarmState.REJECTED:       # infrared fire where an alarm was rejected: look again
            self._set(m.AlarmState.CONFIRMING, f"infrared {', '.join(hot)} now sees fire-hot ground")
        elif self.asked or len(self.evidence) > 1:
            self._set(m.AlarmState.CONFIRMING, f"fire seen by {', '.join(fire_uavs) or 'no camera yet'}; waiting for "
                                               + ("infrared" if infrared_can_look and not hot else "a second UAV"))

    def _set(self, state: m.AlarmState, reason: str) -> None:
        self.state, self.reason = state, reason

    def to_message(self, origin: LocalFrame) -> m.Alarm:
        lat, lon, _ = origin.to_geodetic((*self.position_m, 0.0))
        outline = [origin.to_geodetic((east, north, 0.0))[1::-1] for east, north in self.outline_m]
        evidence, fire_only = [], self.fire_seen
        for (uav, cam), e in self.evidence.items():
            location = e.location(fire_only)
            evidence.append(m.AlarmEvidence(
                uav=uav, camera=cam, channel=e.channel, looks=len(e.looks), fire_looks=sum(look.fire for look in e.looks),
                peak_k=e.peak_k, enu_m=None if location is None else (*location[0], 0.0),
                cov_m2=None if location is None else location[1]))
        fire_uavs = sorted({e.uav for e in self.evidence.values() if any(look.fire for look in e.looks)})
        return m.Alarm(stamp_ns=self.updated_ns, alarm_id=self.alarm_id, state=self.state,
                       position_enu_m=(*self.position_m, 0.0), lat_deg=lat, lon_deg=lon, cov_m2=self.cov_m2,
                       outline_lonlat_deg=np.array(outline).reshape(-1, 2), radius_m=self.radius_m, uavs=fire_uavs, frames=list(self.frames),
                       first_detected_ns=self.first_ns, confirmed_ns=self.confirmed_ns, evidence=evidence,
                       asked=list(self.asked), reason=self.reason)


def _outline(region: m.FireRegion) -> np.ndarray:
    """A region's ground outline (K, 2), its point alone when it came without one."""
    outline = np.asarray(region.outline_enu_m, np.float64)
    return outline if len(outline) else np.asarray(region.enu_m[:2], np.float64)[None]


@dataclass(frozen=True)
class LookRequest:
    alarm_id: str
    camera: CameraState
    target_enu_m: tuple[float, float, float]


class AlarmBook:
    """Every alarm of a mission: :meth:`add` each fire observation, :meth:`requests` for second looks,
    :meth:`due` for the alarms to publish."""

    def __init__(self, params: DacleParams = DacleParams()) -> None:
        self.params = params
        self.alarms: dict[str, AlarmTrack] = {}
        self.busy_until_ns: dict[str, int] = {}        # camera asked for a look: until its glance ends
        self.unplaced = 0                               # regions too uncertain on the ground to weigh
        self.retired = 0                                # rejected alarms no longer looked at, let go

    def _gate(self, alarm: AlarmTrack, region: m.FireRegion, visual: bool) -> float:
        """The gap between the region's and the alarm's outlines over the gate (≤ 1 joins)."""
        p = self.params
        cov = np.asarray(region.cov_m2) + alarm.cov_m2
        sigma = float(np.sqrt(max(np.linalg.eigvalsh(cov).max(), 0.0)))
        margin = p.gate_margin_m + (p.flame_margin_m if visual and alarm.state is m.AlarmState.CONFIRMED else 0.0)
        return outline_distance(_outline(region), alarm.outline_m) / (p.gate_sigma * sigma + margin)

    def _join(self, region: m.FireRegion, visual: bool) -> AlarmTrack | None:
        """The alarm the region most likely shows (the least gate, rejected alarms included: a decoy's
        region placed loosely may also lie within a fire's gate, but it lies nearer its own alarm)."""
        candidates = [(self._gate(a, region, visual), a) for a in self.alarms.values()]
        best = min(candidates, key=lambda c: c[0], default=None)
        return best[1] if best is not None and best[0] <= 1.0 else None

    def add(self, observation: m.FireObservation, size_px: tuple[int, int] | None,
            infrared_can_look: Callable[[np.ndarray], bool] = lambda place: False) -> list[AlarmTrack]:
        """Weigh one fire observation (its view of size ``size_px``, or None when unknown: then only its
        regions count); ``infrared_can_look(place)`` says whether an infrared camera can look at a
        place (2,). Returns the alarms it touched. Raises ValueError, weighing nothing, when a region's
        covariance is not positive definite."""
        p, uav, cam = self.params, observation.uav, observation.camera
        for k, region in enumerate(observation.regions):
            if np.linalg.eigvalsh(np.asarray(region.cov_m2)).min() <= 0:
                raise ValueError(f"region {k}'s covariance {np.asarray(region.cov_m2).tolist()} is not positive definite")
        frame = f"{uav}/{cam}/{observation.seq}"
        now = observation.stamp_ns
        infrared = observation.channel == m.Channel.IR
        joined: dict[str, list[m.FireRegion]] = {}
        for region in observation.regions:
            if np.linalg.eigvalsh(np.asarray(region.cov_m2)).max() > p.max_sigma_m ** 2:
                self.unplaced += 1
                continue
            alarm = self._join(region, not infrared)
            if alarm is None:
                alarm = AlarmTrack(f"{uav}-{cam}-{now // 10**6}-{len(joined)}", now,     # camera, ms, region
                                   np.asarray(region.enu_m[:2], np.float64), np.asarray(region.cov_m2), _outline(region))
                self.alarms[alarm.alarm_id] = alarm
            joined.setdefault(alarm.alarm_id, []).append(region)
        touched = []
        for alarm in self.alarms.values():
            regions = joined.get(alarm.alarm_id)
            if regions is None:
                if size_px is None or observation.H_ground_from_image is None or not in_view(
                        observation.H_ground_from_image, size_px, alarm.position_m, p.view_margin):
                    continue
                look = Look(now, frame, fire=False)
            else:
                main = max(regions, key=lambda r: r.area_px)
                peak = max((r.peak_k for r in regions if r.peak_k is not None), default=None)
                look = Look(now, frame, fire=not infrared or (peak is not None and peak >= p.fire_min_k),
                            ground_m=np.asarray(main.enu_m[:2], np.float64), cov_m2=np.asarray(main.cov_m2),
                            outline_m=convex_outline(np.vstack([_outline(r) for r in regions])), peak_k=peak)
            alarm.add(uav, cam, observation.channel, look, p)
            touched.append(alarm)
        for alarm in list(self.alarms.values()):
            alarm.forget(now - int(p.window_s * 1e9))
            if alarm in touched:
                alarm.fuse()
            alarm.decide(now, p, infrared_can_look(alarm.position_m))
            if alarm.state is m.AlarmState.REJECTED and now - alarm.updated_ns > p.retire_after_s * 1e9:
                del self.alarms[alarm.alarm_id]
                self.retired += 1
        return touched

    def requests(self, now_ns: int, cameras: list[CameraState]) -> list[LookRequest]:
        """Second looks to ask for now: for each open alarm, what its evidence lacks (infrared, when an
        infrared camera can turn to it; else a second UAV), from the best-placed camera not busy, unless
        a camera that would do already has the place in view."""
        p = self.params
        out = []
        open_alarms = [a for a in self.alarms.values() if a.state in (m.AlarmState.DETECTED, m.AlarmState.CONFIRMING)]
        for alarm in sorted(open_alarms, key=lambda a: (len(a.asked), a.first_ns)):     # the least asked first
            sayings = alarm.sayings(p)
            fire_uavs = frozenset(uav for (uav, _), say in sayings.items() if say)
            has_infrared = any(alarm.evidence[n].channel == m.Channel.IR for n in sayings)
            place = (*alarm.position_m, 0.0)
            free = [c for c in cameras if self.busy_until_ns.get(c.name, 0) <= now_ns]
            wanted = None
            if not has_infrared and best_camera(cameras, place, channel=m.Channel.IR) is not None:
                wanted = dict(channel=m.Channel.IR)
            elif len(fire_uavs) < 2:
                wanted = dict(uavs_excluded=fire_uavs if fire_uavs else frozenset(u for u, _ in alarm.evidence))
            if wanted is None:
                continue
            fits = [c for c in cameras if (wanted.get("channel") is None or c.channel == wanted["channel"])
                    and c.uav not in wanted.get("uavs_excluded", frozenset())]
            if any(c.view is not None and in_view(c.view, c.size_px, alarm.position_m, p.view_margin) for c in fits):
                continue                                    # already looking: its looks will tell
            chosen = best_camera(free, place, **wanted)
            if chosen is None:
                continue
            self.busy_until_ns[chosen.name] = now_ns + int((p.dwell_s + 2.0) * 1e9)
            alarm.asked.append(chosen.name)
            alarm.decide(now_ns, p, True)
            out.append(LookRequest(alarm.alarm_id, chosen, place))
        return out

    def due(self, now_ns: int) -> list[AlarmTrack]:
        """The alarms to publish now: those whose state changed, and those with news at most every
        ``publish_period_s``; marked as published."""
        out = []
        for alarm in self.alarms.values():
            changed = alarm.state is not alarm.published_state
            news = alarm.published_ns is None or (alarm.updated_ns > alarm.published_ns and now_ns - alarm.published_ns
                                                  >= self.params.publish_period_s * 1e9)
            if changed or news:
                alarm.published_ns, alarm.published_state = now_ns, alarm.state
                out.append(alarm)
        return out
