"""The stabilisation service: the stabiliser on every camera stream of the blackboard.

It reads ``uav/*/camera/*/frame`` and stabilises the newest frame of each stream as the layer's executor
gives it (a frame that arrives while the previous one of its stream waits replaces it, one too late to
matter is dropped; both counted), one :class:`~aiip_core.stabilisation.Stabiliser` per stream, and
publishes for every processed frame:

- ``aiip/<uav>/<cam>/motion``: FrameMotion (homographies to the previous and
  reference frames, inlier and outlier points, residual, time taken; or the
  reason it failed),
- ``aiip/<uav>/<cam>/stabilised``: the frame warped onto its reference,
  downscaled by ``scale``, as JPEG.

Infrared frames (16-bit PNG) are matched, and published, as the 8-bit
equalisation of each frame (:mod:`aiip_core.intensity`: the ground's texture survives
beside the fire).
"""

from __future__ import annotations

import logging
import time

import cv2
import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from bbcs import keys, messages as m
from bbcs.arrays import no_points
from bbcs.board import Blackboard
from aiip_core.homography import warm_up
from aiip_core.stabilisation import Stabiliser
from service_layer.service import StreamService

log = logging.getLogger(__name__)


class Stream:
    """One camera: its stabiliser, the frame seq of each of its indices, its publishers."""

    def __init__(self, board: Blackboard, uav: str, camera: str) -> None:
        self.board = board
        self.stabiliser = Stabiliser()
        self.seq_of: dict[int, int] = {}          # frame seq of each stabiliser index
        self.motion_pub = board.publisher(keys.motion(board.mission, uav, camera), m.FrameMotion)
        self.stabilised_pub = board.publisher(keys.stabilised(board.mission, uav, camera), m.StabilisedFrame)

    def close(self) -> None:
        """Another instance stabilises the stream now (from a reference of its own)."""
        for publisher in (self.motion_pub, self.stabilised_pub):
            self.board.disown(publisher)


class Params(BaseModel):
    model_config = ConfigDict(extra="forbid")
    scale: float = Field(0.5, gt=0, le=1, description="the stabilised frames' scale (1: full size)")


class StabiliseService(StreamService):
    """Stabilises every camera stream under ``uav/<uav>/camera/<camera>/frame`` (wildcards allowed)."""

    name = "stabiliser"
    reads = ("uav/{uav}/camera/{camera}/frame",)
    writes = ("aiip/{uav}/{camera}/motion", "aiip/{uav}/{camera}/stabilised")
    Params = Params

    def __init__(self, board: Blackboard, *, uav: str = "*", camera: str = "*", scale: float = 0.5) -> None:
        if not 0 < scale <= 1:
            raise ValueError("scale must be in (0, 1]")
        super().__init__(board, uav=uav, camera=camera)
        self.scale = scale
        self.streams.make = self._stream

    def _stream(self, uav: str, camera: str) -> Stream:
        log.info("stabilising %s/%s", uav, camera)
        return Stream(self.board, uav, camera)

    def process_frame(self, frame: m.Frame) -> m.FrameMotion | None:
        """Stabilise one frame of its stream; publish and return its motion."""
        start = time.perf_counter()
        picture = self.picture(frame)
        if picture is None:
            return None
        stream = self.streams.of(frame.uav, frame.camera)
        image = picture.pixels if picture.pixels.dtype == np.uint8 else picture.grey   # infrared: equalised
        step = stream.stabiliser.step(picture.grey)
        stream.seq_of[step.index] = frame.seq
        elapsed = (time.perf_counter() - start) * 1e3
        ok = step.status == "ok"
        if not ok:
            self.skipped[step.status.split(":")[0][:60]] += 1
        ref_seq = stream.seq_of.get(step.ref_index, frame.seq)
        prev_seq = stream.seq_of.get(step.prev_index) if ok and step.prev_index is not None else None
        for index in [i for i in stream.seq_of if i < min(step.ref_index, step.index - 8)]:
            del stream.seq_of[index]          # later steps refer only to the reference and the last frames
        motion = m.FrameMotion(
            stamp_ns=frame.stamp_ns, uav=frame.uav, camera=frame.camera, seq=frame.seq, ref_seq=ref_seq,
            prev_seq=prev_seq, status=step.status, H_prev_from_cur=step.H_prev_from_cur if ok else None,
            H_ref_from_cur=step.H_ref_from_cur if ok else None,
            inliers_px=step.inliers_px.astype(np.float64).reshape(-1, 2) if ok else no_points(2),
            outliers_px=step.outliers_px.astype(np.float64).reshape(-1, 2),
            residual_px=step.residual_px, elapsed_ms=elapsed)
        stream.motion_pub.put(motion)
        if ok:
            stream.stabilised_pub.put(self._stabilised(frame, image, step.H_ref_from_cur, ref_seq))
        self.processed += 1
        return motion

    def _stabilised(self, frame: m.Frame, image: np.ndarray, H_ref_from_cur: np.ndarray,
                    ref_seq: int) -> m.StabilisedFrame:
        scale = self.scale
        S = np.diag([scale, scale, 1.0])
        size = (max(1, int(frame.width_px * scale)), max(1, int(frame.height_px * scale)))
        warped = cv2.warpPerspective(image, S @ H_ref_from_cur, size, flags=cv2.INTER_LINEAR)
        ok, data = cv2.imencode(".jpg", warped, [cv2.IMWRITE_JPEG_QUALITY, 85])
        return m.StabilisedFrame(stamp_ns=frame.stamp_ns, uav=frame.uav, camera=frame.camera, seq=frame.seq,
                                 ref_seq=ref_seq, H_ref_from_cur=H_ref_from_cur, scale=scale, width_px=size[0],
                                 height_px=size[1], encoding=m.ImageEncoding.JPEG, data=data.tobytes())

    def setup(self) -> None:
        warm_up()
