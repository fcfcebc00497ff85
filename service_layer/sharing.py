"""Instances of one service share its UAVs: membership by Zenoh liveliness confirmed by beats, assignment by
rendezvous hashing.

Every instance of service ``<name>`` declares ``alive/<role>/<name>/<instance>`` (``<instance>``: its Zenoh
session's id, also the id in the timestamp of everything it writes) and says it is at work once every
``BEAT_S`` under ``workers/<role>/<name>/<instance>`` (a :class:`~bbcs.messages.WorkerBeat`: the UAVs it
serves). An instance counts as a member only while both stand: its token, and a beat heard within
``BEAT_TIMEOUT_S`` that it wrote itself (the beat's key, its ``instance`` and its timestamp's id agree).
A token alone (a rogue session's, which does no work) takes no UAV; an instance that stops (SIGSTOP, a
hung host) loses its UAVs once its beats stop, within seconds, not at the end of Zenoh's 10-s lease.
Under the router's access control only the service's own user may declare its tokens and beats
(:mod:`bbcs.access`).

Every instance computes the same owner of each UAV from the same members and UAVs present
(``alive/agent/<uav>``), with nothing else exchanged (:func:`assign`): each UAV goes to the instance of
highest weight ``hash(instance, uav)`` (highest-random-weight, or rendezvous, hashing) that does not hold
its fair share yet (no instance two UAVs above another: a fleet of three over two instances is split 2 + 1,
which hashing alone leaves all on one a quarter of the time). When an instance leaves, its UAVs move; one
that joins takes its share; the others' UAVs stay where they are but for what the shares' bound moves. A
UAV with frames but no presence (a test's publisher) goes by its weight alone. No broker: the Zenoh routers
carry the tokens and beats.

The UAVs followed are bounded (``UAVS_KEPT``; their names come from tokens any UAV may declare) the same
way in every instance: the ``UAVS_KEPT`` of lowest :func:`uav_rank` among those present, whatever the
order they came in; when one of them leaves while more were present, the set is asked again.

The unit is a UAV, not a camera, so that a UAV's visual and infrared streams stay on one instance (the
fire service confirms one with the other). While two instances disagree on the members (the milliseconds
a beat or a token takes to travel) both may serve a UAV.
"""

from __future__ import annotations

import hashlib
import logging
import threading
import time
from collections.abc import Callable, Iterable

import zenoh

from bbcs import keys, messages as m
from bbcs.delivery import Callback
from bbcs.errors import InvalidKeyError

log = logging.getLogger(__name__)
MEMBERS_TIMEOUT_S = 2.0
"""How long an instance waits, when it starts, for the others' tokens (a liveliness query)."""
BEAT_S = 1.0
"""How often an instance says it is at work."""
BEAT_TIMEOUT_S = 3.0
"""An instance not heard for this long no longer counts: its UAVs move to the others."""
UAVS_KEPT = 1024
"""UAVs present an instance follows at most (their names come from tokens any UAV may declare: bounded)."""


def weight(instance: str, uav: str) -> int:
    """The rendezvous weight of ``instance`` for ``uav``: 64 bits of BLAKE2b, the same in every process."""
    return int.from_bytes(hashlib.blake2b(f"{instance}\0{uav}".encode(), digest_size=8).digest(), "big")


def uav_rank(uav: str) -> tuple[int, str]:
    """The order in which UAVs are kept when more than UAVS_KEPT are present (the same in every process)."""
    return int.from_bytes(hashlib.blake2b(uav.encode(), digest_size=8).digest(), "big"), uav


def kept_uavs(present: Iterable[str], most: int = UAVS_KEPT) -> frozenset[str]:
    """The ``most`` UAVs of lowest rank among those present."""
    return frozenset(sorted(set(present), key=uav_rank)[:most])


def ranked(members: Iterable[str], uav: str) -> list[str]:
    """The members by their weight for ``uav``, highest first."""
    return sorted(members, key=lambda instance: (weight(instance, uav), instance), reverse=True)


def owner(members: Iterable[str], uav: str) -> str:
    """The member of highest weight for ``uav`` (members: a non-empty set of instance ids)."""
    return ranked(members, uav)[0]


def assign(members: Iterable[str], uavs: Iterable[str]) -> dict[str, str]:
    """Each UAV's member: its highest-weight one that is not full, the UAVs taken in name order (the same
    table in every process). Full: holding floor(UAVs / members), or one more for the first
    ``UAVs % members`` members to reach it (so that no member holds two more than another)."""
    members, uavs = sorted(set(members)), sorted(set(uavs))
    if not members:
        return {}
    base, extra = divmod(len(uavs), len(members))
    load = dict.fromkeys(members, 0)
    table = {}
    for uav in uavs:
        chosen = next(m for m in ranked(members, uav) if load[m] < base or (load[m] == base and extra > 0))
        extra -= load[chosen] == base
        load[chosen] += 1
        table[uav] = chosen
    return table


def instances(board, listen_s: float = 1.5 * BEAT_S) -> dict[tuple[str, str], dict[str, list[str] | None]]:
    """The instances of every shared service, (role, name) -> {instance id: the UAVs its beat says it
    serves, or None for a token heard without a beat (not at work: not counted)}, listening ``listen_s``
    for their beats."""
    beats: dict[tuple[str, str, str], list[str]] = {}

    def heard(entry) -> None:
        beat = entry.message
        if entry.writer == beat.instance == board.parse_key(entry.key).parts["instance"]:
            beats[(beat.role, beat.name, beat.instance)] = beat.uavs
    subscription = board.subscribe(keys.beat(board.mission, "*", "*", "*"), m.WorkerBeat, Callback(heard))
    found: dict[tuple[str, str], dict[str, list[str] | None]] = {}
    try:
        for reply in board.session.liveliness().get(keys.worker(board.mission, "*", "*", "*"), timeout=listen_s):
            if reply.ok is not None:
                parsed = board.parse_key(str(reply.ok.key_expr))
                found.setdefault((parsed.parts["role"], parsed.parts["name"]), {})[parsed.parts["instance"]] = None
        time.sleep(listen_s)                             # a listening window: every instance beats within it
    finally:
        board.disown(subscription)
    for (role, name, instance), uavs in beats.items():
        if instance in found.get((role, name), {}):
            found[(role, name)][instance] = uavs
    return found


class Share:
    """This instance's part of service ``name``'s UAVs among the live instances (:meth:`owns`); it beats
    (every ``beat_s``) and counts others only while it hears theirs (``timeout_s``).

    ``on_change(members)`` is called (on Zenoh's thread or the beat's) each time the members or the UAVs
    present change, after ``owns`` follows them."""

    def __init__(self, board, role: str, name: str, on_change: Callable[[frozenset[str]], None] | None = None, *,
                 beat_s: float = BEAT_S, timeout_s: float = BEAT_TIMEOUT_S, uavs_kept: int = UAVS_KEPT) -> None:
        self.board = board
        self.role, self.name = role, name
        self.instance = str(board.session.zid())
        self.beat_s, self.timeout_s, self.uavs_kept = beat_s, timeout_s, uavs_kept
        self.members: frozenset[str] = frozenset({self.instance})
        """The instances counted now: this one, and those with a token and a recent beat of their own."""
        self.tokens: frozenset[str] = frozenset()
        """The other instances' tokens present (whether they beat or not)."""
        self.uavs: frozenset[str] = frozenset()
        """The UAVs present (``alive/agent/<uav>``), at most ``uavs_kept`` of them."""
        self.forged = 0
        """Beats refused: another instance's id, or written by another session than the one they name."""
        self._heard: dict[str, float] = {}
        self._overflowed = False
        self._table: dict[str, str] = {}
        self._on_change = on_change
        self._lock = threading.Lock()
        self._hearing = threading.Condition(self._lock)
        self._stop = threading.Event()
        self._publication = None

    def start(self) -> None:
        """Declare this instance and beat, learn the others (their tokens, up to MEMBERS_TIMEOUT_S, and their
        first beats, up to 1.5 beats) and follow them."""
        mission, session = self.board.mission, self.board.session
        self.board.own(session.liveliness().declare_token(keys.worker(mission, self.role, self.name, self.instance)))
        self._publication = self.board.publisher(keys.beat(mission, self.role, self.name, self.instance),
                                                 m.WorkerBeat)
        self.board.subscribe(keys.beat(mission, self.role, self.name, "*"), m.WorkerBeat,
                             Callback(self._on_beat, direct=True))
        for expr, kind in ((keys.worker(mission, self.role, self.name, "*"), "members"),
                           (keys.alive(mission, "agent", "*"), "uavs")):
            self.board.own(session.liveliness().declare_subscriber(
                expr, lambda sample, kind=kind: self._on_token(kind, sample), history=True))
            for reply in session.liveliness().get(expr, timeout=MEMBERS_TIMEOUT_S):
                if reply.ok is not None:
                    self._on_token(kind, reply.ok)
        self._beat()
        threading.Thread(target=self._beating, name=f"{self.name}-beat", daemon=True).start()
        with self._lock:                                 # the others' first beats, for 1.5 beats at most
            self._hearing.wait_for(lambda: not self.tokens - set(self._heard), 1.5 * self.beat_s)
        self._refresh()
        log.info("%s instance %s, one of %d, %d UAVs present", self.name, self.instance, len(self.members),
                 len(self.uavs))

    def stop(self) -> None:
        self._stop.set()

    # -- what it hears --------------------------------------------------------------

    def _on_token(self, kind: str, sample: zenoh.Sample) -> None:
        """An instance's token (``kind`` "members") or a UAV's ("uavs") came or went."""
        name = str(sample.key_expr).rsplit("/", 1)[1]
        came = sample.kind == zenoh.SampleKind.PUT
        ask_again = False
        with self._lock:
            if kind == "members" and name != self.instance:
                self.tokens = self.tokens | {name} if came else self.tokens - {name}
            elif kind == "uavs":
                ask_again = self._follow_uav(name, came)
        self._refresh(f"{'instance' if kind == 'members' else 'UAV'} {name} {'came' if came else 'went'}")
        if ask_again:
            threading.Thread(target=self._ask_uavs, name=f"{self.name}-uavs", daemon=True).start()

    def _follow_uav(self, uav: str, came: bool) -> bool:
        """Keep the UAVs of lowest rank (under the lock); whether the UAVs present must be asked again (one of
        those kept left while others were passed over)."""
        uavs = self.uavs
        if came and uav not in uavs:
            if len(uavs) < self.uavs_kept:
                self.uavs = uavs | {uav}
            else:
                self._overflowed = True
                worst = max(uavs, key=uav_rank)
                if uav_rank(uav) < uav_rank(worst):
                    self.uavs = uavs - {worst} | {uav}
        elif not came and uav in uavs:
            self.uavs = uavs - {uav}
            return self._overflowed
        return False

    def _ask_uavs(self) -> None:
        """Every UAV present, asked again: the kept ones the same in every instance."""
        present = {str(reply.ok.key_expr).rsplit("/", 1)[1]
                   for reply in self.board.session.liveliness().get(keys.alive(self.board.mission, "agent", "*"),
                                                                      timeout=MEMBERS_TIMEOUT_S)
                   if reply.ok is not None}
        with self._lock:
            self._overflowed = len(present) > self.uavs_kept
            self.uavs = kept_uavs(present, self.uavs_kept)
        self._refresh("the UAVs present asked again")

    def _on_beat(self, entry) -> None:
        beat = entry.message
        instance = self.board.parse_key(entry.key).parts["instance"]
        if instance == self.instance:
            return
        if beat.instance != instance or entry.writer != instance:
            self.forged += 1
            self.board.report_problem(entry.key, "forged_beat", f"a beat of instance {instance} written by "
                                      f"{entry.writer or 'a sample with no timestamp'} (naming {beat.instance}): "
                                      "not counted")
            return
        with self._lock:
            self._heard[instance] = time.monotonic()
            self._hearing.notify_all()
        if instance not in self.members:
            self._refresh(f"instance {instance} at work")

    # -- what it says and computes -------------------------------------------------

    def _beating(self) -> None:
        next_beat = time.monotonic() + self.beat_s
        while not self._stop.wait(min(0.25, self.beat_s / 4)):
            if time.monotonic() >= next_beat:
                self._beat()
                next_beat += self.beat_s
            self._refresh()                              # the instances not heard for timeout_s

    def _beat(self) -> None:
        try:
            self._publication.put(m.WorkerBeat(stamp_ns=time.time_ns(), role=self.role, name=self.name,
                                               instance=self.instance, uavs=sorted(u for u in self.uavs if self.owns(u))))
        except Exception:                                # a closing session: the instance is going anyway
            log.debug("%s could not beat", self.name, exc_info=True)

    def _refresh(self, why: str = "") -> None:
        """Count the members anew (tokens with a recent beat of their own) and, when they or the UAVs
        changed, the table; then tell ``on_change``."""
        now = time.monotonic()
        with self._lock:
            heard = {i for i, t in self._heard.items() if now - t <= self.timeout_s}
            self._heard = {i: self._heard[i] for i in heard | (set(self._heard) & self.tokens)}
            members = frozenset({self.instance} | (self.tokens & heard))
            changed = members != self.members or set(self._table) != set(self.uavs)
            silent = (self.members - members) & self.tokens
            if changed:
                self.members = members
                self._table = assign(members, self.uavs)
        if not changed:
            return
        if silent:
            why = f"{', '.join(sorted(silent))} not heard for {self.timeout_s:g} s"
        log.info("%s: %s; %d instances, %d UAVs", self.name, why or "a change", len(members), len(self.uavs))
        if self._on_change is not None:
            self._on_change(members)

    def owns(self, uav: str) -> bool:
        """Whether this instance serves ``uav`` among the members it knows now."""
        table = self._table
        return (table[uav] if uav in table else owner(self.members, uav)) == self.instance

    def owns_key(self, key: str) -> bool:
        """Whether the sample under ``key`` is of a UAV this instance serves (keys of no UAV, and keys that
        do not parse, which the decoding then refuses and reports: yes)."""
        try:
            uav = self.board.parse_key(key).uav
        except InvalidKeyError:
            return True
        return uav is None or self.owns(uav)
