"""A drone's live video as the blackboard's frames: whatever FFmpeg opens (RTSP, UDP MPEG-TS, a file),
through PyAV.

:class:`VideoSource` decodes the stream on a thread of its own and publishes at most ``rate_hz`` frames a
second as ``uav/<uav>/camera/<camera>/frame`` (JPEG, quality ``jpeg_quality``), each with the gimbal's
angles at that moment when ``gimbal()`` knows them. A frame's stamp is its packet's arrival less
``latency_s``, the camera's own delay from exposure to the packet reaching the host (an encoder's and a
radio link's, which the host cannot see: measure it once, by filming a clock, and give it); the host's
own decoding comes after the arrival and does not move the stamp.

A stream that cannot be opened, that breaks off or that is not video is said (logged, and reported under
``errors/<component>``, kind ``bad_video``) and opened again after 1, 2, 4 ... up to ``MAX_BACKOFF_S``
seconds; frames larger than the blackboard's ``max_image_pixels`` are refused.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable

import av
import cv2

from bbcs import messages as m
from bbcs.camera_stream import CameraStream

log = logging.getLogger(__name__)
MAX_BACKOFF_S = 30.0


class VideoSource:
    """Frames of the video at ``url`` as camera ``camera`` of UAV ``uav`` on ``board``."""

    def __init__(self, board, url: str, uav: str, camera: str, *, rate_hz: float = 5.0, latency_s: float = 0.0,
                 jpeg_quality: int = 85, gimbal: Callable[[], tuple[float, float] | None] | None = None,
                 timeout_s: float = 5.0) -> None:
        """``timeout_s``: how long a silent stream is waited for before it is opened again."""
        if not rate_hz > 0:
            raise ValueError("rate_hz must be positive")
        self.board = board
        self.url = url
        self.uav, self.camera = uav, camera
        self.rate_hz = rate_hz
        self.latency_s = latency_s
        self.jpeg_quality = jpeg_quality
        self.timeout_s = timeout_s
        self.gimbal = gimbal or (lambda: None)
        self.published = 0
        self.decoded = 0
        self.reconnects = 0
        self.stopping = threading.Event()
        self.connected = threading.Event()
        self._seq = 0
        self._thread = threading.Thread(target=self._run, name=f"video-{uav}-{camera}", daemon=True)

    def start(self) -> VideoSource:
        self._publisher = CameraStream(self.board, self.uav, self.camera)
        self._thread.start()
        return self

    def stop(self) -> None:
        self.stopping.set()
        self._thread.join(self.timeout_s + 5)

    def _run(self) -> None:
        backoff = 1.0
        while not self.stopping.is_set():
            try:
                container = av.open(self.url, timeout=self.timeout_s, options={"fflags": "nobuffer"})
            except (av.FFmpegError, OSError) as exc:
                self._problem(f"cannot open the video {self.url}: {exc}")
            else:
                try:
                    if not container.streams.video:
                        self._problem(f"{self.url} has no video stream (it has {len(container.streams)} others)")
                    else:
                        backoff = 1.0 if self._stream(container) else backoff
                except (av.FFmpegError, OSError, ValueError) as exc:
                    self._problem(f"the video {self.url} broke off: {exc}")
                finally:
                    container.close()
                    self.connected.clear()
            if self.stopping.wait(backoff):
                break
            self.reconnects += 1
            log.info("%s/%s: opening %s again (after %.0f s)", self.uav, self.camera, self.url, backoff)
            backoff = min(2 * backoff, MAX_BACKOFF_S)

    def _problem(self, reason: str) -> None:
        self.board.report_problem(f"video:{self.url}", "bad_video", f"{self.uav}/{self.camera}: {reason}"[:1000])

    def _stream(self, container) -> bool:
        """Publish the stream's frames until it ends or breaks; whether any frame came."""
        stream = container.streams.video[0]
        stream.thread_type = "SLICE"          # frame threads would hold a frame back per thread
        max_pixels = self.board.settings.max_image_pixels
        period = 1.0 / self.rate_hz
        next_due = 0.0
        any_frame = False
        for packet in container.demux(stream):
            if self.stopping.is_set():
                break
            arrival_ns = time.time_ns()
            for frame in packet.decode():
                any_frame = True
                self.connected.set()
                self.decoded += 1
                now = time.monotonic()
                if now < next_due:
                    continue                                   # over the camera's rate: passed over
                next_due = now + period if now - next_due > period else next_due + period
                if frame.width * frame.height > max_pixels:
                    self._problem(f"a {frame.width}x{frame.height} frame: over max_image_pixels ({max_pixels})")
                    continue
                self._publish(frame.to_ndarray(format="bgr24"), arrival_ns - int(self.latency_s * 1e9))
        return any_frame

    def _publish(self, bgr, stamp_ns: int) -> None:
        ok, data = cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, self.jpeg_quality])
        if not ok:
            return
        angles = self.gimbal()
        pan, tilt = angles if angles is not None else (None, None)
        self._publisher.put(m.Frame(stamp_ns=stamp_ns, uav=self.uav, camera=self.camera, channel=m.Channel.VISUAL,
                                    seq=self._seq, width_px=bgr.shape[1], height_px=bgr.shape[0],
                                    encoding=m.ImageEncoding.JPEG, data=data.tobytes(), pan_deg=pan, tilt_deg=tilt))
        self._seq += 1
        self.published += 1
