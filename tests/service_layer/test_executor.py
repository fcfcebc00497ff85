"""The executor: fair across the streams (a stream made ten times costlier does not starve the others), work
dropped before it starts once its deadline has passed (a fake clock), ordered slots lose nothing, and a
stop lets go of the work in hand within a second."""

from __future__ import annotations

import threading
import time
from collections import Counter

from service_layer.executor import Executor, Work


class FakeClock:
    """UTC ns that move only when told to (each piece of work moves it by what it "costs")."""

    def __init__(self) -> None:
        self.now = 0
        self.lock = threading.Lock()

    def __call__(self) -> int:
        return self.now

    def advance(self, ns: int) -> None:
        with self.lock:
            self.now += ns


def test_a_stream_ten_times_costlier_does_not_starve_the_others():
    """Four cameras offer a frame every 100 ms of (fake) time, each to be started within 500 ms of its exposure;
    one stream's frames cost ten times the others' (200 ms against 20): 2.6 times what one worker can do. Every
    stream is served, at an even rate; the costly one as a stream among others, not all of the time."""
    clock = FakeClock()
    executor = Executor(1, clock_ns=clock)
    cost_ms = {"a": 20, "b": 20, "c": 20, "heavy": 200}
    served: Counter[str] = Counter()
    tick, end = [0], 20_000_000_000                         # 20 s of frames

    def offer_due() -> None:
        while tick[0] <= min(clock(), end):
            for stream in cost_ms:
                executor.submit(stream, Work(frame(stream), deadline_ns=tick[0] + 500_000_000))
            tick[0] += 100_000_000

    def frame(stream: str):
        def run() -> None:
            clock.advance(cost_ms[stream] * 1_000_000)     # the work's cost, in the fake clock's time
            served[stream] += 1
            offer_due()
        return run
    offer_due()
    executor.start()
    assert executor.idle(60)
    executor.stop()
    print(f"frames served per stream of 200 each: {dict(served)}; {dict(executor.counts)}")
    assert min(served.values()) >= 20                                  # none starves
    assert max(served.values()) <= 2 * min(served.values())           # an even rate, within a factor of two
    busy = {stream: served[stream] * cost_ms[stream] for stream in cost_ms}
    assert busy["heavy"] < 0.8 * sum(busy.values())                    # not all the worker's time


def test_work_past_its_deadline_is_dropped_before_it_starts_and_counted():
    clock = FakeClock()
    executor = Executor(1, clock_ns=clock)                   # not started: the work waits
    ran, dropped = [], []
    for seq in range(3):
        executor.submit(("karma", "visual", seq), Work(lambda seq=seq: ran.append(seq), deadline_ns=1000 * (seq + 1),
                                                       on_drop=dropped.append))
    executor.submit("consumer", Work(lambda: ran.append("record"), deadline_ns=0, droppable=False), mode="ordered",
                    capacity=8)
    clock.advance(2500)                                      # the first two are too late now, the third is not
    executor.start()
    assert executor.idle(10)
    executor.stop()
    assert sorted(map(str, ran)) == ["2", "record"] and dropped == ["stale", "stale"]
    assert executor.counts["stale"] == 2 and executor.counts["done"] == 2


def test_a_newer_frame_replaces_the_waiting_one_and_a_full_fifo_drops_its_oldest():
    executor = Executor(1)
    ran, dropped = [], []
    for seq in range(3):
        executor.submit("latest", Work(lambda seq=seq: ran.append(("latest", seq)), on_drop=dropped.append))
    for seq in range(5):
        executor.submit("fifo", Work(lambda seq=seq: ran.append(("fifo", seq)), on_drop=dropped.append), mode="fifo",
                        capacity=3)
    executor.start()
    assert executor.idle(10)
    executor.stop()
    assert [seq for kind, seq in ran if kind == "latest"] == [2]
    assert [seq for kind, seq in ran if kind == "fifo"] == [2, 3, 4]
    assert sorted(dropped) == ["overflow", "overflow", "superseded", "superseded"]


def test_a_slot_runs_one_item_at_a_time_and_in_order_with_several_workers():
    executor = Executor(4).start()
    running, most, order = [0], [0], []
    lock = threading.Lock()

    def step(seq: int):
        def run():
            with lock:
                running[0] += 1
                most[0] = max(most[0], running[0])
            time.sleep(0.002)                                # a little work, to overlap if it could
            with lock:
                running[0] -= 1
                order.append(seq)
        return run
    for seq in range(50):
        executor.submit("one stream", Work(step(seq)), mode="ordered", capacity=100)
    assert executor.idle(30)
    executor.stop()
    assert most[0] == 1 and order == list(range(50))


def test_stopping_waits_for_the_work_in_hand_only_and_drops_what_waits():
    """A stop waits for the items in hand (each worker's one), never for the queue: however much work waits,
    stopping takes the time of one item (a frame's work: a fraction of a second; the bench times it)."""
    executor = Executor(2).start()
    in_hand = threading.Semaphore(0)
    release = threading.Event()
    ran: list[int] = []

    def work(seq: int):
        def run():
            ran.append(seq)
            in_hand.release()
            release.wait()
        return run
    for seq in range(100):
        executor.submit(("stream", seq % 10), Work(work(seq)), mode="fifo", capacity=20)
    assert in_hand.acquire(timeout=10) and in_hand.acquire(timeout=10)     # both workers busy
    stopped = []
    stopper = threading.Thread(target=lambda: stopped.append(executor.stop(timeout=30)))
    stopper.start()
    release.set()                                         # the items in hand end
    stopper.join(30)
    assert stopped == [True] and len(ran) == 2 and executor.counts["stopped"] == 98


def test_a_slower_camera_whose_frames_may_wait_longer_is_not_served_last():
    """Three 10-Hz cameras (a frame may wait 0.5 s) and a 2-Hz one (1 s: two of its intervals), 1.5 times what
    one worker can do: the slow camera's frames are taken in their turn by age, not left to the end of
    every queue by their later deadline (and replaced by the next before their turn)."""
    clock = FakeClock()
    executor = Executor(1, clock_ns=clock)
    served: Counter[str] = Counter()
    offered: Counter[str] = Counter()
    ticks = {"a": 0, "b": 0, "c": 0, "slow": 0}
    period = {"a": 100_000_000, "b": 100_000_000, "c": 100_000_000, "slow": 500_000_000}
    allowance = {"a": 500_000_000, "b": 500_000_000, "c": 500_000_000, "slow": 1_000_000_000}

    def offer_due() -> None:
        for stream in ticks:
            while ticks[stream] <= min(clock(), 20_000_000_000):
                t = ticks[stream]
                executor.submit(stream, Work(frame(stream), deadline_ns=t + allowance[stream], since_ns=t))
                offered[stream] += 1
                ticks[stream] += period[stream]

    def frame(stream: str):
        def run() -> None:
            clock.advance(50_000_000)                      # 50 ms a frame, whatever the camera
            served[stream] += 1
            offer_due()
        return run
    offer_due()
    executor.start()
    assert executor.idle(60)
    executor.stop()
    shares = {stream: served[stream] / offered[stream] for stream in ticks}
    print(f"shares served: {shares}")
    assert shares["slow"] >= 0.9 and min(shares.values()) >= 0.5
