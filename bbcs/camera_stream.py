"""Where a camera's frames go: each frame under ``uav/<uav>/camera/<camera>/frame`` and, just before it, its
header under ``.../header`` (:class:`~bbcs.messages.FrameHeader`: the frame without its pixels), so that a
reader who needs only a frame's time, size or gimbal angles (a status table, a rate monitor) does not take
in its pixels. The frame's own payload is unchanged: a foreign client reads frames as before."""

from __future__ import annotations

from bbcs import keys, messages as m
from bbcs.board import Blackboard


class CameraStream:
    """The publishers of one camera's frames and their headers; ``sent`` counts the frames put."""

    def __init__(self, board: Blackboard, uav: str, camera: str) -> None:
        self._headers = board.publisher(keys.frame_header(board.mission, uav, camera), m.FrameHeader)
        self._frames = board.publisher(keys.frame(board.mission, uav, camera), m.Frame)

    @property
    def sent(self) -> int:
        return self._frames.sent

    def put(self, frame: m.Frame) -> None:
        """Publish the frame's header, then the frame."""
        self._headers.put(frame.header())
        self._frames.put(frame)
