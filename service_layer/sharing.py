"""Instances of one service share its UAVs: membership by Zenoh liveliness, assignment by rendezvous hashing.

Every instance of service ``<name>`` declares ``alive/<role>/<name>/<instance>`` (``<instance>``: its Zenoh
session's id, also the id in the timestamp of everything it writes) and watches the others', and the
UAVs present (``alive/agent/<uav>``). Every instance computes the same owner of each UAV from the same
members and UAVs, with nothing exchanged (:func:`assign`): each UAV goes to the instance of highest weight
``hash(instance, uav)`` (highest-random-weight, or rendezvous, hashing) that does not hold its fair share
yet (no instance two UAVs above another: a fleet of three over two instances is split 2 + 1, which
hashing alone leaves all on one a quarter of the time). When an instance leaves, its UAVs move; one that
joins takes its share; the others' UAVs stay where they are but for what the shares' bound moves. A UAV
with frames but no presence (a test's publisher) goes by its weight alone. No broker: the Zenoh routers
carry the tokens.

The unit is a UAV, not a camera, so that a UAV's visual and infrared streams stay on one instance (the
fire service confirms one with the other). A killed instance's token goes when its router notices: at
once when its connection closes (a process killed on a live host), within Zenoh's lease (10 s by
default) when its host falls off the network; its UAVs then move to the others. While two instances
disagree on the members (the few milliseconds a token takes to travel) both may serve a UAV.
"""

from __future__ import annotations

import hashlib
import logging
import threading
from collections.abc import Callable, Iterable

import zenoh

from bbcs import keys
from bbcs.errors import InvalidKeyError

log = logging.getLogger(__name__)
MEMBERS_TIMEOUT_S = 2.0
"""How long an instance waits, when it starts, for the others' tokens (a liveliness query)."""
UAVS_KEPT = 1024
"""UAVs present an instance follows at most (their names come from tokens any UAV may declare: bounded)."""


def weight(instance: str, uav: str) -> int:
    """The rendezvous weight of ``instance`` for ``uav``: 64 bits of BLAKE2b, the same in every process."""
    return int.from_bytes(hashlib.blake2b(f"{instance}\0{uav}".encode(), digest_size=8).digest(), "big")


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


def instances(board, timeout: float = 2.0) -> dict[tuple[str, str], set[str]]:
    """The live instances of every shared service: (role, name) -> instance ids."""
    found: dict[tuple[str, str], set[str]] = {}
    for reply in board.session.liveliness().get(keys.worker(board.mission, "*", "*", "*"), timeout=timeout):
        if reply.ok is not None:
            parsed = board.parse_key(str(reply.ok.key_expr))
            found.setdefault((parsed.parts["role"], parsed.parts["name"]), set()).add(parsed.parts["instance"])
    return found


class Share:
    """This instance's part of service ``name``'s UAVs among the live instances (:meth:`owns`).

    ``on_change(members)`` is called (on Zenoh's thread) each time the members or the UAVs present change,
    after ``owns`` follows them."""

    def __init__(self, board, role: str, name: str, on_change: Callable[[frozenset[str]], None] | None = None) -> None:
        self.board = board
        self.role, self.name = role, name
        self.instance = str(board.session.zid())
        self.members: frozenset[str] = frozenset({self.instance})
        self.uavs: frozenset[str] = frozenset()
        """The UAVs present (``alive/agent/<uav>``)."""
        self._table: dict[str, str] = {}
        self._on_change = on_change
        self._lock = threading.Lock()

    def start(self) -> None:
        """Declare this instance, learn the others (waiting up to MEMBERS_TIMEOUT_S for their tokens) and
        follow them."""
        mission = self.board.mission
        session = self.board.session
        self.board.own(session.liveliness().declare_token(keys.worker(mission, self.role, self.name, self.instance)))
        for expr, kind in ((keys.worker(mission, self.role, self.name, "*"), "members"),
                           (keys.alive(mission, "agent", "*"), "uavs")):
            self.board.own(session.liveliness().declare_subscriber(
                expr, lambda sample, kind=kind: self._on_token(kind, sample), history=True))
            for reply in session.liveliness().get(expr, timeout=MEMBERS_TIMEOUT_S):
                if reply.ok is not None:
                    self._on_token(kind, reply.ok)
        log.info("%s instance %s, one of %d, %d UAVs present", self.name, self.instance, len(self.members),
                 len(self.uavs))

    def _on_token(self, kind: str, sample: zenoh.Sample) -> None:
        """An instance (``kind`` "members") or a UAV ("uavs") came or went."""
        name = str(sample.key_expr).rsplit("/", 1)[1]
        came = sample.kind == zenoh.SampleKind.PUT
        with self._lock:
            members, uavs = self.members, self.uavs
            if kind == "members" and name != self.instance:
                members = members | {name} if came else members - {name}
            elif kind == "uavs" and (len(uavs) < UAVS_KEPT or not came):
                uavs = uavs | {name} if came else uavs - {name}
            if (members, uavs) == (self.members, self.uavs):
                return
            self.members, self.uavs = members, uavs
            self._table = assign(members, uavs)
        log.info("%s: %s %s %s; %d instances, %d UAVs", self.name, "instance" if kind == "members" else "UAV", name,
                 "came" if came else "went", len(members), len(self.uavs))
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
