"""An example third-party image service of COMETS-Z: smoke above the fire, published under its own keys.

Smoke, in a visual frame, is grey (low saturation, neither dark nor blown out), it drifts slowly (from
one frame to the next, once the camera's own motion is taken out, it changes a little, where ground
does not change and a moving vehicle changes a lot), and it rises above the flames. For every visual
frame with the stabiliser's motion (``aiip/<uav>/<cam>/motion``) it publishes
``ext/smoke/<uav>/<cam>/smoke``: a :class:`SmokeObservation` with the regions found.

It is a demonstration of the service plug-in API (docs/services.md), not an evaluated detector: the
project's real imagery has no smoke truth to measure it on. ``smoke-broken`` points at a module that
does not exist, to show a broken plug-in reported and skipped.

Install it beside COMETS-Z (``pip install examples/smoke-detector``), then ``comets services list``
and ``comets services run smoke``.
"""

from __future__ import annotations

import cv2
import numpy as np
from pydantic import BaseModel, Field

from aiip_core.fire_segmentation import visual_mask
from bbcs import keys, messages as m
from bbcs.extensions import ExtensionMessage
from service_layer.service import StreamService

MAX_SATURATION = 0.25      # of 1: grey
GREY_LEVELS = (70, 240)    # neither shadow nor sky blown out
DRIFT = (2, 40)            # grey levels changed between two frames, the camera's motion taken out
MIN_AREA_PX = 200


class SmokeRegion(BaseModel):
    box_px: m.PixelBox
    area_px: int = Field(ge=1)


class SmokeObservation(ExtensionMessage):
    """Smoke in one visual frame: its regions (boxes in pixels) and the share of the frame they cover."""

    plugin = "smoke"
    uav: m.Segment
    camera: m.Segment
    seq: int = Field(ge=0)
    regions: list[SmokeRegion] = Field(default_factory=list, max_length=256)
    smoke_fraction: m.Fraction = 0.0


SCHEMAS = (SmokeObservation,)


def above_fire(fire: np.ndarray, margin_px: int = 40) -> np.ndarray:
    """(H, W) bool: the pixels above some fire pixel of their column (within ``margin_px`` sideways)."""
    columns = cv2.dilate(fire.astype(np.uint8), np.ones((1, 2 * margin_px + 1), np.uint8)) > 0
    return np.flipud(np.maximum.accumulate(np.flipud(columns), axis=0))    # fire at or below


def smoke_mask(bgr: np.ndarray, previous_grey: np.ndarray | None, H_prev_from_cur: np.ndarray | None) -> np.ndarray:
    """(H, W) bool smoke of a BGR frame (H, W, 3), given the previous frame's grey levels and the homography
    taking this frame's pixels to it; nothing without a previous frame."""
    if previous_grey is None or H_prev_from_cur is None:
        return np.zeros(bgr.shape[:2], bool)
    hsv = cv2.cvtColor(bgr, cv2.COLOR_BGR2HSV)
    grey = (hsv[..., 1] <= MAX_SATURATION * 255) & (hsv[..., 2] >= GREY_LEVELS[0]) & (hsv[..., 2] <= GREY_LEVELS[1])
    now = cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY)
    before = cv2.warpPerspective(previous_grey, H_prev_from_cur, now.shape[::-1], flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP)
    change = cv2.blur(cv2.absdiff(now, before), (9, 9))
    drifting = (change >= DRIFT[0]) & (change <= DRIFT[1])
    mask = (grey & drifting & above_fire(visual_mask(bgr))).astype(np.uint8)
    return cv2.morphologyEx(mask, cv2.MORPH_CLOSE, np.ones((9, 9), np.uint8)) > 0


class SmokeDetector(StreamService):
    api_version = 1
    name = "smoke"
    reads = ("uav/{uav}/camera/{camera}/frame", "aiip/{uav}/{camera}/motion")
    writes = ("ext/smoke/{uav}/{camera}/smoke",)
    schemas = SCHEMAS
    pairs = "motion"
    backlog = 4

    def setup(self) -> None:
        self.previous: dict[tuple[str, str], tuple[int, np.ndarray]] = {}     # seq, grey

    def wants(self, uav: str, camera: str, frame: m.Frame | None) -> bool:
        return frame is None or frame.channel == m.Channel.VISUAL

    def process(self, motion: m.FrameMotion, frame: m.Frame | None) -> SmokeObservation | None:
        picture = self.picture(frame) if frame is not None else None
        if picture is None:
            return None                                 # an infrared stream's motion, or a lost frame
        stream = (frame.uav, frame.camera)
        seq, grey = self.previous.get(stream, (None, None))
        chained = motion.status == "ok" and motion.prev_seq == seq and motion.H_prev_from_cur is not None
        mask = smoke_mask(picture.pixels, grey if chained else None,
                          np.asarray(motion.H_prev_from_cur) if chained else None)
        self.previous[stream] = (frame.seq, picture.grey)
        count, _, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8))
        regions = [SmokeRegion(box_px=tuple(float(v) for v in stats[i, :4]), area_px=int(stats[i, 4]))
                   for i in range(1, count) if stats[i, 4] >= MIN_AREA_PX][:256]
        observation = SmokeObservation(stamp_ns=frame.stamp_ns, uav=frame.uav, camera=frame.camera, seq=frame.seq,
                                       regions=regions, smoke_fraction=sum(r.area_px for r in regions) / mask.size)
        self.board.put(keys.ext(self.board.mission, self.name, frame.uav, frame.camera, "smoke"), observation)
        self.processed += 1
        return observation
