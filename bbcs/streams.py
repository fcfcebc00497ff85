"""How many camera streams each UAV may open.

A UAV names its cameras itself, so a faulty or hostile one could invent a new camera name with every
frame and make every service that keeps state per stream (a stabiliser, a filter, a thread) grow
without end. Services and stores admit at most ``Settings.max_cameras_per_uav`` cameras per UAV, the
first ones seen; frames of any other are refused and reported (kind ``too_many_streams``).
"""

from __future__ import annotations

import threading


class StreamBudget:
    """The (uav, camera) streams admitted so far, at most ``per_uav`` cameras per UAV."""

    def __init__(self, per_uav: int) -> None:
        if per_uav < 1:
            raise ValueError("a UAV must be allowed at least one camera stream")
        self.per_uav = per_uav
        self.refused = 0
        self._cameras: dict[str, set[str]] = {}
        self._lock = threading.Lock()

    def admit(self, uav: str, camera: str) -> bool:
        """Whether the stream may be processed: it was admitted before, or its UAV has room for it."""
        with self._lock:
            cameras = self._cameras.setdefault(uav, set())
            if camera in cameras:
                return True
            if len(cameras) >= self.per_uav:
                self.refused += 1
                return False
            cameras.add(camera)
            return True

    def reason(self, uav: str, camera: str) -> str:
        with self._lock:
            known = ", ".join(sorted(self._cameras.get(uav, ())))
        return (f"{uav} already has {self.per_uav} camera streams ({known}); {camera!r} is refused "
                "(max_cameras_per_uav)")
