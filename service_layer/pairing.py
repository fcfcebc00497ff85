"""Frames paired with a result of the same (uav, camera, seq) (the stabiliser's motion, the
geo-reference), whichever arrives first, and the worker loop that takes the pairs one at a time, in order.

A frame and its result come from different publishers (the agent, a service) and can arrive in
either order; each waits for the other (a few per camera). A frame whose result never comes is
dropped when newer ones push it out; a result whose frame never comes is handed on alone.
"""

from __future__ import annotations

import logging
import threading
from collections import Counter, OrderedDict
from collections.abc import Callable

from bbcs import keys, messages as m
from bbcs.delivery import Buffer

log = logging.getLogger(__name__)
Result = m.FrameMotion | m.GeoReference
Pair = tuple[Result, m.Frame | None]


class FramePairing:
    """Pairs each result (a motion, a geo-reference) with its frame by (uav, camera, seq); complete pairs
    go to ``pairs``. Only streams that ``admit(uav, camera)`` lets in are kept (``Blackboard.admit_stream``:
    a UAV inventing camera names must not grow the waiting rooms without end)."""

    def __init__(self, skipped: Counter[str], kept: int = 16, queued: int = 64,
                 admit: Callable[[str, str], bool] | None = None) -> None:
        self.kept = kept
        self.skipped = skipped
        self.admit = admit or (lambda uav, camera: True)
        self.pairs: Buffer[Pair] = Buffer(queued, drop_oldest=True)
        self.frames: dict[tuple[str, str], OrderedDict[int, m.Frame]] = {}
        self.results: dict[tuple[str, str], OrderedDict[int, Result]] = {}
        self._lock = threading.Lock()

    def frame(self, frame: m.Frame) -> None:
        if not self.admit(frame.uav, frame.camera):
            self.skipped["refused: too many camera streams for its UAV"] += 1
            return
        with self._lock:
            result = self.results.get((frame.uav, frame.camera), {}).pop(frame.seq, None)
            if result is None:
                self._wait(self.frames, (frame.uav, frame.camera), frame.seq, frame)
                return
        self._push((result, frame))

    def result(self, result: Result) -> None:
        if not self.admit(result.uav, result.camera):
            self.skipped["refused: too many camera streams for its UAV"] += 1
            return
        with self._lock:
            frame = self.frames.get((result.uav, result.camera), {}).pop(result.seq, None)
            if frame is None:
                late = self._wait(self.results, (result.uav, result.camera), result.seq, result)
                if late is not None:
                    self._push((late, None))        # its frame never came; it goes on alone
                return
        self._push((result, frame))

    def _wait(self, store: dict, stream: tuple[str, str], seq: int, item):
        """Keep ``item`` until its partner comes; return what it pushes out (oldest), if anything."""
        waiting = store.setdefault(stream, OrderedDict())
        waiting[seq] = item
        return waiting.popitem(last=False)[1] if len(waiting) > self.kept else None

    def _push(self, pair: Pair) -> None:
        dropped = self.pairs.dropped
        self.pairs.push(pair)
        if self.pairs.dropped > dropped:
            self.skipped["dropped: frames arrive faster than they are processed"] += 1

    def release(self, uav: str) -> None:
        """Forget what waits of ``uav``'s streams (another instance serves it now)."""
        with self._lock:
            for store in (self.frames, self.results):
                for stream in [stream for stream in store if stream[0] == uav]:
                    del store[stream]

    def close(self) -> None:
        self.pairs.close()


def refuse_frame(board, skipped: Counter, frame: m.Frame, reason: str) -> None:
    """Count a frame that cannot be used (``reason``: why) and report it under ``errors/<component>``
    (kind ``corrupt_image``); ``board`` None (offline): counted only."""
    skipped[reason] += 1
    if board is not None:
        board.report_problem(keys.frame(board.mission, frame.uav, frame.camera), "corrupt_image",
                             f"{frame.uav}/{frame.camera} frame {frame.seq}: {reason}")


def process_each(pairs: Buffer[Pair], process: Callable[[Result, m.Frame | None], object],
                 skipped: Counter, what: str) -> None:
    """Call ``process`` on every (result, frame) until the buffer closes; an exception on one frame is
    logged and counted in ``skipped``, never fatal."""
    while (pair := pairs.pop()) is not None:
        result = pair[0]
        try:
            process(*pair)
        except Exception:
            log.exception("%s of %s/%s frame %d failed", what, result.uav, result.camera, result.seq)
            skipped["internal error (see the log)"] += 1
