"""Frames paired with the results of the same (uav, camera, seq) they wait for (the stabiliser's motion, the
geo-reference, or both), whichever arrives first.

A frame and its results come from different publishers (the agent, services) and can arrive in any
order; each waits for the others (a few frames per camera). When a frame's parts are all there, the pair
is handed on (``on_pair(results, frame)``: the result, or a tuple of them in the order of ``kinds``). An
``optional`` result (the tracker's geo-reference: a ground position when there is one) is waited for only
until the next frame of the stream has what it needs: then the frame goes on without it (None in its
place). What newer frames push out of the waiting room goes on with what it has when every result it
needs came (its frame never did: ``frame`` None), else it is dropped and counted.
"""

from __future__ import annotations

import logging
import threading
from collections import Counter, OrderedDict
from collections.abc import Callable

from bbcs import keys, messages as m

log = logging.getLogger(__name__)
RESULTS = {"motion": m.FrameMotion, "georef": m.GeoReference}
"""The results a frame may wait for, by name."""
Result = m.FrameMotion | m.GeoReference


class FramePairing:
    """Pairs each frame with its results of ``kinds`` by (uav, camera, seq); complete pairs go to
    ``on_pair``. Only streams that ``admit(uav, camera)`` lets in are kept (``Blackboard.admit_stream``:
    a UAV inventing camera names must not grow the waiting rooms without end)."""

    def __init__(self, skipped: Counter[str], kinds: tuple[str, ...] = ("motion",), *,
                 on_pair: Callable[[object, m.Frame | None], None], optional: tuple[str, ...] = (), kept: int = 16,
                 admit: Callable[[str, str], bool] | None = None) -> None:
        unknown = [kind for kind in kinds if kind not in RESULTS] + [kind for kind in optional if kind not in kinds]
        if not kinds or unknown or set(optional) == set(kinds):
            raise ValueError(f"a frame pairs with {', '.join(RESULTS)} (one at least not optional), not "
                             f"{unknown or 'nothing'}")
        self.kinds, self.kept, self.skipped, self.on_pair = kinds, kept, skipped, on_pair
        self.required = ("frame", *(kind for kind in kinds if kind not in optional))
        self.admit = admit or (lambda uav, camera: True)
        self.waiting: dict[tuple[str, str], OrderedDict[int, dict[str, object]]] = {}
        self._lock = threading.Lock()

    def kind_of(self, message) -> str | None:
        """Which of its kinds a message is (None: not one it waits for)."""
        return next((kind for kind in self.kinds if isinstance(message, RESULTS[kind])), None)

    def frame(self, frame: m.Frame) -> None:
        self._add(frame.uav, frame.camera, frame.seq, "frame", frame)

    def result(self, result: Result) -> None:
        self._add(result.uav, result.camera, result.seq, self.kind_of(result), result)

    def _add(self, uav: str, camera: str, seq: int, part: str, item) -> None:
        if not self.admit(uav, camera):
            self.skipped["refused: too many camera streams for its UAV"] += 1
            return
        handed = []
        with self._lock:
            stream = self.waiting.setdefault((uav, camera), OrderedDict())
            parts = stream.setdefault(seq, {})
            parts[part] = item
            if all(p in parts for p in self.required):
                for earlier in [s for s in stream if s < seq and all(p in stream[s] for p in self.required)]:
                    handed.append(stream.pop(earlier))      # waited for an optional result long enough
                if len(parts) == len(self.kinds) + 1:
                    handed.append(stream.pop(seq))
            while len(stream) > self.kept:            # the oldest waiting: its frame or a result never came
                _, old = stream.popitem(last=False)
                if all(p in old for p in self.required[1:]):
                    handed.append(old)
                else:
                    missing = [p for p in self.required if p not in old]
                    self.skipped[f"dropped: its {' or '.join(missing)} never came"] += 1
        for parts in handed:
            results = tuple(parts.get(kind) for kind in self.kinds)
            self.on_pair(results[0] if len(results) == 1 else results, parts.get("frame"))

    def release(self, uav: str) -> None:
        """Forget what waits of ``uav``'s streams (another instance serves it now)."""
        with self._lock:
            for stream in [stream for stream in self.waiting if stream[0] == uav]:
                del self.waiting[stream]


def refuse_frame(board, skipped: Counter, frame: m.Frame, reason: str) -> None:
    """Count a frame that cannot be used (``reason``: why) and report it under ``errors/<component>``
    (kind ``corrupt_image``); ``board`` None (offline): counted only."""
    skipped[reason] += 1
    if board is not None:
        board.report_problem(keys.frame(board.mission, frame.uav, frame.camera), "corrupt_image",
                             f"{frame.uav}/{frame.camera} frame {frame.seq}: {reason}")
