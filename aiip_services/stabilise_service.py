"""The stabilisation service: the stabiliser on every camera stream of the blackboard.

It reads ``uav/*/camera/*/frame`` keeping only the newest frame of each stream
(a ring of one: a frame that arrives while the previous one is being processed
replaces any waiting one, and the drop is counted), runs one
:class:`~aiip_core.stabilisation.Stabiliser` per stream on its own
thread, and publishes for every processed frame:

- ``aiip/<uav>/<cam>/motion``: FrameMotion (homographies to the previous and
  reference frames, inlier and outlier points, residual, time taken; or the
  reason it failed),
- ``aiip/<uav>/<cam>/stabilised``: the frame warped onto its reference,
  downscaled by ``scale``, as JPEG.

Infrared frames (16-bit PNG) are matched, and published, as the 8-bit
equalisation of each frame (:mod:`.core.intensity`: the ground's texture survives
beside the fire).
"""

from __future__ import annotations

import logging
import threading
import time

import cv2
import numpy as np

from bbcs import keys, messages as m
from bbcs.arrays import no_points
from bbcs.board import Blackboard
from bbcs.delivery import Buffer
from aiip_core.homography import warm_up
from aiip_core.stabilisation import Stabiliser
from service_layer.service import StreamService

log = logging.getLogger(__name__)


class Stream:
    """One camera's frames: the newest waiting frame, its stabiliser and its worker thread."""

    def __init__(self, service: StabiliseService, uav: str, camera: str) -> None:
        self.service = service
        self.uav, self.camera = uav, camera
        self.waiting: Buffer[m.Frame] = Buffer(1, drop_oldest=True)
        self.stabiliser = Stabiliser()
        self.seq_of: dict[int, int] = {}          # frame seq of each stabiliser index
        self.thread = threading.Thread(target=self._work, name=f"stabilise-{uav}-{camera}", daemon=True)
        self.thread.start()

    def _work(self) -> None:
        board, mission = self.service.board, self.service.board.mission
        motion_pub = board.publisher(keys.motion(mission, self.uav, self.camera), m.FrameMotion)
        stabilised_pub = board.publisher(keys.stabilised(mission, self.uav, self.camera), m.StabilisedFrame)
        while (frame := self.waiting.pop()) is not None:
            start = time.perf_counter()
            picture = self.service.picture(frame)
            if picture is None:
                continue
            image = picture.pixels if picture.pixels.dtype == np.uint8 else picture.grey   # infrared: equalised
            try:
                step = self.stabiliser.step(picture.grey)
            except Exception:                     # one frame's failure never ends the stream
                log.exception("stabilising %s/%s frame %d failed", self.uav, self.camera, frame.seq)
                self.service.skipped["internal error (see the log)"] += 1
                continue
            self.seq_of[step.index] = frame.seq
            elapsed = (time.perf_counter() - start) * 1e3
            ok = step.status == "ok"
            if not ok:
                self.service.skipped[step.status.split(":")[0][:60]] += 1
            ref_seq = self.seq_of.get(step.ref_index, frame.seq)
            prev_seq = self.seq_of.get(step.prev_index) if ok and step.prev_index is not None else None
            for index in [i for i in self.seq_of if i < min(step.ref_index, step.index - 8)]:
                del self.seq_of[index]          # later steps refer only to the reference and the last frames
            motion_pub.put(m.FrameMotion(
                stamp_ns=frame.stamp_ns, uav=self.uav, camera=self.camera, seq=frame.seq, ref_seq=ref_seq,
                prev_seq=prev_seq,
                status=step.status, H_prev_from_cur=step.H_prev_from_cur if ok else None,
                H_ref_from_cur=step.H_ref_from_cur if ok else None,
                inliers_px=step.inliers_px.astype(np.float64).reshape(-1, 2) if ok else no_points(2),
                outliers_px=step.outliers_px.astype(np.float64).reshape(-1, 2),
                residual_px=step.residual_px, elapsed_ms=elapsed))
            if ok:
                stabilised_pub.put(self._stabilised(frame, image, step.H_ref_from_cur, ref_seq))
            self.service.processed += 1

    def _stabilised(self, frame: m.Frame, image: np.ndarray, H_ref_from_cur: np.ndarray,
                    ref_seq: int) -> m.StabilisedFrame:
        scale = self.service.scale
        S = np.diag([scale, scale, 1.0])
        size = (max(1, int(frame.width_px * scale)), max(1, int(frame.height_px * scale)))
        warped = cv2.warpPerspective(image, S @ H_ref_from_cur, size, flags=cv2.INTER_LINEAR)
        ok, data = cv2.imencode(".jpg", warped, [cv2.IMWRITE_JPEG_QUALITY, 85])
        return m.StabilisedFrame(stamp_ns=frame.stamp_ns, uav=self.uav, camera=self.camera, seq=frame.seq,
                                 ref_seq=ref_seq, H_ref_from_cur=H_ref_from_cur, scale=scale, width_px=size[0],
                                 height_px=size[1], encoding=m.ImageEncoding.JPEG, data=data.tobytes())

    def stop(self) -> None:
        self.waiting.close()


class StabiliseService(StreamService):
    """Stabilises every camera stream under ``uav/<uav>/camera/<camera>/frame`` (wildcards allowed)."""

    name = "stabiliser"
    reads = ("uav/{uav}/camera/{camera}/frame",)
    writes = ("aiip/{uav}/{camera}/motion", "aiip/{uav}/{camera}/stabilised")

    def __init__(self, board: Blackboard, *, uav: str = "*", camera: str = "*", scale: float = 0.5) -> None:
        if not 0 < scale <= 1:
            raise ValueError("scale must be in (0, 1]")
        super().__init__(board, uav=uav, camera=camera)
        self.scale = scale
        self.streams: dict[tuple[str, str], Stream] = {}
        self.released: list[Stream] = []
        self._lock = threading.Lock()

    def on_frame(self, frame: m.Frame) -> None:
        if not self.board.admit_stream(frame.uav, frame.camera):
            self.skipped["refused: too many camera streams for its UAV"] += 1
            return
        with self._lock:
            stream = self.streams.get((frame.uav, frame.camera))
            if stream is None:
                stream = self.streams[(frame.uav, frame.camera)] = Stream(self, frame.uav, frame.camera)
                log.info("stabilising %s/%s", frame.uav, frame.camera)
        dropped = stream.waiting.dropped
        stream.waiting.push(frame)
        if stream.waiting.dropped > dropped:
            self.skipped["dropped: the stream is faster than the stabiliser"] += 1

    def release(self, uav: str) -> None:
        """Another instance stabilises ``uav`` now (from a reference of its own): its streams end here."""
        with self._lock:
            released = [self.streams.pop(stream) for stream in list(self.streams) if stream[0] == uav]
            self.released = [s for s in self.released if s.thread.is_alive()] + released
        for stream in released:
            stream.stop()

    def setup(self) -> None:
        warm_up()

    def teardown(self) -> None:
        with self._lock:
            streams = list(self.streams.values()) + self.released
        for stream in streams:
            stream.stop()
        for stream in streams:
            stream.thread.join(10)              # each finishes its frame before the board closes
