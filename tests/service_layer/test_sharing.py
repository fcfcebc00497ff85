"""Instances of a service share the UAVs (service_layer.sharing): the rule, the membership on a real router,
and three stabiliser processes on three routers in a mesh taking each UAV exactly once, through a join
and a SIGKILL."""

from __future__ import annotations

import signal
import subprocess
import sys
import threading
import time
from collections import defaultdict
from contextlib import ExitStack

import cv2
import numpy as np
import pytest
import zenoh

from bbcs import keys, messages as m, testing
from bbcs.board import Blackboard
from bbcs.delivery import Callback
from service_layer.sharing import Share, assign, kept_uavs, owner, uav_rank

UAVS = [f"uav{i}" for i in range(40)]
MEMBERS = {"a1", "b2", "c3", "d4"}


def test_by_weight_alone_every_uav_has_one_owner_and_a_leaving_instance_moves_only_its_own():
    before = {uav: owner(MEMBERS, uav) for uav in UAVS}
    assert before == {uav: owner(sorted(MEMBERS, reverse=True), uav) for uav in UAVS}   # order does not matter
    many = [owner(MEMBERS, f"uav{i}") for i in range(4000)]
    assert all(900 < many.count(member) < 1100 for member in MEMBERS)   # the hash spreads them evenly
    after = {uav: owner(MEMBERS - {"b2"}, uav) for uav in UAVS}
    moved = {uav for uav in UAVS if after[uav] != before[uav]}
    assert moved == {uav for uav in UAVS if before[uav] == "b2"}   # only the leaver's UAVs move
    joined = {uav: owner(MEMBERS | {"e5"}, uav) for uav in UAVS}
    assert {uav for uav in UAVS if joined[uav] != before[uav]} == {uav for uav in UAVS if joined[uav] == "e5"}


@pytest.mark.parametrize("fleet, members", [(3, 2), (12, 3), (40, 4), (5, 8)])
def test_the_uavs_present_are_split_in_fair_shares_and_a_leaver_hands_over_its_own(fleet, members):
    uavs, instances = UAVS[:fleet], [f"w{i}x" for i in range(members)]
    table = assign(instances, uavs)
    assert table == assign(reversed(instances), reversed(uavs))           # the same in every process
    loads = [list(table.values()).count(w) for w in instances]
    assert sorted(table) == sorted(uavs) and max(loads) - min(loads) <= 1, loads
    leaver = table[uavs[0]]
    after = assign(set(instances) - {leaver}, uavs)
    assert all(after[uav] != leaver for uav in uavs)
    kept = sum(after[uav] == table[uav] for uav in uavs if table[uav] != leaver)
    assert kept >= 0.75 * sum(table[uav] != leaver for uav in uavs)      # the others' UAVs mostly stay


def test_instances_on_a_router_learn_each_other_and_split_the_uavs_exactly():
    with testing.local_router() as endpoint, ExitStack() as stack:
        boards = [stack.enter_context(Blackboard(testing.client_settings(endpoint), component=f"w{i}"))
                  for i in range(3)]
        changed = threading.Event()
        shares = []
        for board in boards:
            share = Share(board, "aiip", "test", lambda members: changed.set())
            share.start()
            shares.append(share)
        deadline = time.monotonic() + 10
        while any(len(s.members) < 3 for s in shares) and time.monotonic() < deadline:
            changed.wait(0.5)
            changed.clear()
        assert all(s.members == {t.instance for t in shares} for s in shares)
        assert all(sum(s.owns(uav) for s in shares) == 1 for uav in UAVS)
        for uav in UAVS[:4]:                                    # UAVs present: fair shares
            boards[0].declare_presence("agent", uav)
        deadline = time.monotonic() + 10
        while any(len(s.uavs) < 4 for s in shares) and time.monotonic() < deadline:
            changed.wait(0.5)
            changed.clear()
        assert sorted(sum(s.owns(uav) for uav in UAVS[:4]) for s in shares) == [1, 1, 2]
        assert all(s.owns_key(keys.frame("demo", uav, "visual")) == s.owns(uav) for s in shares for uav in UAVS[:5])
        assert all(s.owns_key(keys.front("demo")) for s in shares)          # keys of no UAV reach everyone
        gone = shares.pop(1)
        boards[1].close()
        deadline = time.monotonic() + 10
        while any(gone.instance in s.members for s in shares) and time.monotonic() < deadline:
            changed.wait(0.5)
            changed.clear()
        assert all(s.members == {t.instance for t in shares} for s in shares)
        assert all(sum(s.owns(uav) for s in shares) == 1 for uav in UAVS)
        assert sorted(sum(s.owns(uav) for uav in UAVS[:4]) for s in shares) == [2, 2]


# -- three stabiliser processes on three routers in a mesh ----------------------------------------------

FLEET = [f"u{i}" for i in range(8)]
RATE_HZ = 5.0
LEASE_S = 10.0              # Zenoh's default lease: the longest a dead instance's token may outlive it


class Motions:
    """Every motion seen: (uav, seq) -> writers, and per UAV the (arrival, writer) of each."""

    def __init__(self) -> None:
        self.writers: dict[tuple[str, int], set[str]] = defaultdict(set)
        self.arrivals: dict[str, list[tuple[float, str]]] = defaultdict(list)
        self.lock = threading.Lock()

    def __call__(self, entry) -> None:
        with self.lock:
            self.writers[(entry.message.uav, entry.message.seq)].add(entry.writer)
            self.arrivals[entry.message.uav].append((time.monotonic(), entry.writer))

    def since(self, start: float) -> dict[str, set[str]]:
        """Per UAV, who wrote its motions that arrived after ``start``."""
        with self.lock:
            return {uav: {w for t, w in seen if t >= start} for uav, seen in self.arrivals.items()}


class Members:
    """The live instances of the stabiliser, as a liveliness subscriber sees them."""

    def __init__(self, board: Blackboard) -> None:
        self.now: set[str] = set()
        self.changed = threading.Condition()
        self.left_at: dict[str, float] = {}
        board.own(board.session.liveliness().declare_subscriber(
            keys.worker("demo", "aiip", "stabiliser", "*"), self._on, history=True))

    def _on(self, sample) -> None:
        instance = str(sample.key_expr).rsplit("/", 1)[1]
        with self.changed:
            if sample.kind == zenoh.SampleKind.PUT:
                self.now.add(instance)
            else:
                self.now.discard(instance)
                self.left_at[instance] = time.monotonic()
            self.changed.notify_all()

    def wait(self, count: int, timeout: float = 60.0) -> set[str]:
        with self.changed:
            assert self.changed.wait_for(lambda: len(self.now) == count, timeout), f"{self.now} != {count} instances"
            return set(self.now)


def publish_frames(board: Blackboard, stop: threading.Event) -> None:
    """FLEET's visual frames at RATE_HZ: a textured ground panning a few pixels a frame."""
    rng = np.random.default_rng(3)
    ground = cv2.resize(rng.integers(0, 255, (120, 160), dtype=np.uint8), (960, 720), interpolation=cv2.INTER_CUBIC)
    ground = cv2.cvtColor(ground, cv2.COLOR_GRAY2BGR)
    seq = 0
    next_at = time.monotonic()
    while not stop.is_set():
        x = 20 + (seq * 4) % 400
        jpeg = cv2.imencode(".jpg", ground[100:340, x:x + 320], [cv2.IMWRITE_JPEG_QUALITY, 90])[1].tobytes()
        for uav in FLEET:
            board.put(keys.frame("demo", uav, "visual"), testing.frame(uav, data=jpeg, seq=seq))
        seq += 1
        next_at += 1.0 / RATE_HZ
        stop.wait(max(0.0, next_at - time.monotonic()))       # pacing the publisher, not synchronising


def served_by_rule(motions: Motions, members: set[str], start: float, timeout: float = 60.0) -> dict[str, set[str]]:
    """Wait until every UAV's motions after ``start`` come from the rule's owner alone; what was seen. (A
    newcomer's first motion of a UAV waits for its stabiliser's start: 30 s were once too few with the whole
    suite beside it.)"""
    deadline = time.monotonic() + timeout
    table = assign(members, FLEET)
    expected = {uav: {table[uav]} for uav in FLEET}
    seen = {}
    while time.monotonic() < deadline:
        seen = motions.since(start)
        if all(seen.get(uav) == expected[uav] for uav in FLEET):
            return seen
        time.sleep(0.5)                                    # polling what arrived, not synchronising a writer
    raise AssertionError(f"motions since the change: {seen}; the rule gives {expected}")


def test_three_workers_on_a_mesh_serve_each_uav_once_through_a_join_and_a_kill():
    a, b, c = (f"tcp/127.0.0.1:{testing.free_port()}" for _ in range(3))
    with ExitStack() as stack:
        routers = [subprocess.Popen([sys.executable, "-m", "bbcs", "router", "-l", listen, *connect, "--name", name],
                                    stderr=subprocess.PIPE, text=True)
                   for name, listen, connect in (("vehicles", a, []), ("ground-1", b, ["--connect", a]),
                                                 ("ground-2", c, ["--connect", b]))]
        workers: list[subprocess.Popen] = []

        def stop_all() -> None:
            for process in workers + routers:
                if process.poll() is None:
                    process.send_signal(signal.SIGINT)
            for process in workers + routers:
                try:
                    process.wait(20)
                except subprocess.TimeoutExpired:
                    process.kill()
        stack.callback(stop_all)
        for router in routers:
            assert "listening on" in router.stderr.readline()

        def worker(endpoint: str) -> subprocess.Popen:
            process = subprocess.Popen([sys.executable, "-m", "bbcs", "services", "run", "stabiliser", "--mission", "demo",
                                        "-e", endpoint], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            workers.append(process)
            return process

        uav_board = stack.enter_context(Blackboard(testing.client_settings(a), component="fleet"))
        for uav in FLEET:                                     # present, as their agents would be
            uav_board.declare_presence("agent", uav)
        ground = stack.enter_context(Blackboard(testing.client_settings(c), component="ground"))
        motions = Motions()
        ground.subscribe(keys.motion("demo", "*", "visual"), m.FrameMotion, Callback(motions, direct=True))
        members = Members(ground)
        stop = threading.Event()
        stack.callback(stop.set)
        threading.Thread(target=publish_frames, args=(uav_board, stop), daemon=True).start()

        instances: dict[str, subprocess.Popen] = {}         # instance id -> its process, as each joins
        for endpoint in (b, c):
            process = worker(endpoint)
            before = set(members.now)
            instances[(members.wait(len(before) + 1) - before).pop()] = process
        two = set(instances)
        served_by_rule(motions, two, time.monotonic() + 1.0)

        process = worker(a)                                   # a third worker takes its share
        newcomer = (members.wait(3) - two).pop()
        instances[newcomer] = process
        three = set(instances)
        settled = time.monotonic() + 1.0
        served_by_rule(motions, three, settled)
        assert {uav for uav in FLEET if assign(three, FLEET)[uav] == newcomer} == \
            {uav for uav, writers in motions.since(settled).items() if newcomer in writers}
        listed = subprocess.run([sys.executable, "-m", "bbcs", "services", "workers", "--mission", "demo", "-e", c],
                                capture_output=True, text=True, timeout=60)
        assert listed.returncode == 0, listed.stderr
        rows = dict(line.split(None, 1) for line in listed.stdout.splitlines()[1:])   # instance -> its UAVs
        assert listed.stdout.startswith("aiip/stabiliser: 3 instance(s)")
        assert {w: set(u.split(", ")) for w, u in rows.items()} == \
            {w: {uav for uav, o in assign(three, FLEET).items() if o == w} for w in three}

        victim = max(three, key=lambda w: sum(assign(three, FLEET)[uav] == w for uav in FLEET))
        orphans = [uav for uav in FLEET if assign(three, FLEET)[uav] == victim]
        assert len(orphans) == 3                             # fair shares: 3 + 3 + 2
        killed_at = time.monotonic()
        instances[victim].send_signal(signal.SIGKILL)
        left = members.wait(2, timeout=LEASE_S + 5)
        assert left == three - {victim}
        served_by_rule(motions, left, time.monotonic() + 1.0)
        for uav in orphans:                                   # each resumed on a survivor within the lease
            with motions.lock:
                resumed = next(t for t, w in motions.arrivals[uav] if t > killed_at and w != victim)
            assert resumed - killed_at < LEASE_S, f"{uav} resumed {resumed - killed_at:.1f} s after the kill"
        with motions.lock:
            twice = [key for key, writers in motions.writers.items() if len(writers) > 1]
        assert len(twice) <= 3 * len(FLEET), twice            # only while a change travels: a few frames


def test_more_uavs_than_kept_leave_every_instance_with_the_same_set_whatever_their_order():
    fleet = [f"x{i}" for i in range(30)]
    with testing.local_router() as endpoint, ExitStack() as stack:
        boards = [stack.enter_context(Blackboard(testing.client_settings(endpoint), component=f"w{i}"))
                  for i in range(4)]
        changed = threading.Event()
        shares = [Share(board, "aiip", "kept", lambda members: changed.set(), uavs_kept=20) for board in boards[:2]]
        for share in shares:
            share.start()
        rng = np.random.default_rng(5)
        tokens = {uav: boards[3].declare_presence("agent", uav) for uav in rng.permutation(fleet)}
        late = Share(boards[2], "aiip", "kept", lambda members: changed.set(), uavs_kept=20)
        late.start()                                          # joins with every token already there
        shares.append(late)
        expected = kept_uavs(fleet, 20)

        def settle(want: frozenset) -> None:
            deadline = time.monotonic() + 15
            while any(s.uavs != want for s in shares) and time.monotonic() < deadline:
                changed.wait(0.5)
                changed.clear()
        settle(expected)
        assert all(s.uavs == expected for s in shares), [len(s.uavs ^ expected) for s in shares]
        leaver = sorted(expected, key=uav_rank)[3]            # a kept UAV leaves: the next one comes in
        boards[3].disown(tokens.pop(leaver))
        settle(kept_uavs(set(fleet) - {leaver}, 20))
        assert all(s.uavs == kept_uavs(set(fleet) - {leaver}, 20) for s in shares)
        assert all(sum(s.owns(uav) for s in shares) == 1 for uav in fleet)
