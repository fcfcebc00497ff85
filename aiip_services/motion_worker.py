"""What the services that follow the stabiliser share: frames paired with their motions, whichever
arrives first, and the worker loop that takes the pairs one at a time, in order.

A frame and its motion come from different publishers (the agent, the stabiliser) and can arrive in
either order; each waits for the other (a few per camera). A frame whose motion never comes is
dropped when newer ones push it out; a motion whose frame never comes is handed on alone.
"""

from __future__ import annotations

import logging
import threading
from collections import Counter, OrderedDict
from collections.abc import Callable

from bbcs import messages as m
from bbcs.delivery import Buffer

log = logging.getLogger(__name__)
Pair = tuple[m.FrameMotion, m.Frame | None]


class FramePairing:
    """Pairs each motion with its frame by (uav, camera, seq); complete pairs go to ``pairs``."""

    def __init__(self, skipped: Counter[str], kept: int = 16, queued: int = 64) -> None:
        self.kept = kept
        self.skipped = skipped
        self.pairs: Buffer[Pair] = Buffer(queued, drop_oldest=True)
        self.frames: dict[tuple[str, str], OrderedDict[int, m.Frame]] = {}
        self.motions: dict[tuple[str, str], OrderedDict[int, m.FrameMotion]] = {}
        self._lock = threading.Lock()

    def frame(self, frame: m.Frame) -> None:
        with self._lock:
            motion = self.motions.get((frame.uav, frame.camera), {}).pop(frame.seq, None)
            if motion is None:
                self._wait(self.frames, (frame.uav, frame.camera), frame.seq, frame)
                return
        self._push((motion, frame))

    def motion(self, motion: m.FrameMotion) -> None:
        with self._lock:
            frame = self.frames.get((motion.uav, motion.camera), {}).pop(motion.seq, None)
            if frame is None:
                late = self._wait(self.motions, (motion.uav, motion.camera), motion.seq, motion)
                if late is not None:
                    self._push((late, None))        # its frame never came; it goes on alone
                return
        self._push((motion, frame))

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

    def close(self) -> None:
        self.pairs.close()


def process_each(pairs: Buffer[Pair], process: Callable[[m.FrameMotion, m.Frame | None], object],
                 skipped: Counter, what: str) -> None:
    """Call ``process`` on every (motion, frame) until the buffer closes; an exception on one frame is
    logged and counted in ``skipped``, never fatal."""
    while (pair := pairs.pop()) is not None:
        motion = pair[0]
        try:
            process(*pair)
        except Exception:
            log.exception("%s of %s/%s frame %d failed", what, motion.uav, motion.camera, motion.seq)
            skipped["internal error (see the log)"] += 1
