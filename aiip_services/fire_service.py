"""The fire service: fire seen in every geo-referenced frame, its flames sized and their bases placed.

For every frame with a geo-reference (``aiip/<uav>/<cam>/georef``; frames and geo-references wait
for each other, :class:`~service_layer.pairing.FramePairing`), it segments the fire
(:mod:`.core.fire_segmentation`: infrared by the floor of burning in kelvin, visual by colour, and the
visual fire confirmed by the same UAV's infrared view when it has one), finds the flame tips and their
bases (:mod:`.core.fire_front`), places the bases on the ground with their covariance (through the
geo-reference's homography and its uncertainty) and publishes ``aiip/<uav>/<cam>/fire``
(:class:`~bbcs.messages.FireObservation`: a PNG mask, 1 fire on the ground, 2 flames; with ``outlines``, the
view and the fire on the ground outlined in the mission frame (:mod:`aiip_core.on_ground`); and the mask's
connected regions located on the ground, infrared ones with their hottest temperature).
"""

from __future__ import annotations

import logging
import threading

import cv2
import numpy as np
from pydantic import BaseModel, ConfigDict, Field, FilePath

from bbcs import keys, messages as m
from bbcs.board import Blackboard
from service_layer.pictures import Picture
from service_layer.service import StreamService
from aiip_core.fire_regions import fire_regions
from aiip_core.flame_classifier import FlameModel
from aiip_core.fire_front import FrontParams, front_geometry, standing_edge, vertical_at
from aiip_core.fire_segmentation import (InfraredParams, VisualParams, confirmed_by_infrared,
                                                  Unit, flame_masks, infrared_mask, visual_mask)
from aiip_core.georef import locate_by_homography
from aiip_core.on_ground import outlines_on_ground, view_on_ground
from geometry.ground import Plane

log = logging.getLogger(__name__)
INFRARED_KEPT_S = 0.5
"""A visual frame is confirmed by its UAV's infrared mask exposed at most this long before or after."""


class Params(BaseModel):
    model_config = ConfigDict(extra="forbid")
    flame_model: FilePath | None = Field(None, description="a visual flame classifier (comets aiip train-flames); "
                                                       "default: the colour rule")
    outlines: bool = Field(False, description="also publish the view and the ground fire outlined on the ground, "
                                              "which EMS adds without decoding the mask (on real masks 7-13 times "
                                              "the mask's bytes: docs/fire.md)")


class FireService(StreamService):
    """Fire observations of the streams of ``uav``/``camera`` (wildcards allowed).

    At most ``backlog`` geo-referenced frames wait to be observed; when frames come faster than they
    are observed, the oldest waiting one is dropped (and counted in ``skipped``), so an observation
    is never older than the backlog's worth of work."""

    name = "fire"
    reads = ("uav/{uav}/camera/{camera}/info", "uav/{uav}/camera/{camera}/frame", "aiip/{uav}/{camera}/georef")
    writes = ("aiip/{uav}/{camera}/fire",)
    pairs = "georef"
    backlog = 5

    Params = Params

    @classmethod
    def from_params(cls, board, params: Params, **streams: str) -> FireService:
        """The service of its declared parameters (the flame model read now: ValueError naming the file)."""
        return cls(board, **streams, flames=FlameModel.load(params.flame_model) if params.flame_model is not None else None,
                   outlines=params.outlines)

    def __init__(self, board: Blackboard, *, uav: str = "*", camera: str = "*",
                 infrared: InfraredParams = InfraredParams(), visual: VisualParams = VisualParams(),
                 front: FrontParams = FrontParams(), flames: FlameModel | None = None, outlines: bool = False) -> None:
        """``flames``: a trained flame classifier for the visual frames (else the colour rule); ``outlines``: the
        observations carry the view and the ground fire outlined on the ground too."""
        super().__init__(board, uav=uav, camera=camera)
        self.flames = flames
        self.outlines = outlines
        self.infrared, self.visual, self.front = infrared, visual, front
        self.infrared_seen: dict[str, tuple[int, np.ndarray, np.ndarray]] = {}   # uav: stamp, mask, H_ground
        self.unconfirmed_px = 0
        self._lock = threading.Lock()

    def process(self, georef: m.GeoReference, frame: m.Frame | None) -> m.FireObservation | None:
        """Observe the fire in one geo-referenced frame; publish and return the observation."""
        if frame is None:
            self.skipped["the frame of a geo-reference did not arrive"] += 1
            return None
        info = self.camera_info.get((frame.uav, frame.camera))
        if info is None:
            self.skipped["no camera info yet"] += 1
            return None
        picture = self.picture(frame)
        if picture is None:
            return None
        observation = self.observe(picture, np.asarray(info.camera_matrix_px), georef)
        self.board.put(keys.fire(self.board.mission, frame.uav, frame.camera), observation)
        self.processed += 1
        return observation

    def observe(self, picture: Picture, K: np.ndarray, georef: m.GeoReference) -> m.FireObservation:
        """The fire observation of a decoded frame with intrinsics K (3×3)."""
        frame, image = picture.frame, picture.pixels
        H = np.asarray(georef.H_ground_from_image, np.float64)
        ground = Plane(georef.ground_up_m, tuple(georef.ground_slope))
        size = (frame.width_px, frame.height_px)
        flames = kelvin = None
        if frame.channel == m.Channel.IR:
            kelvin = picture.kelvin
            fire, threshold = infrared_mask(kelvin, self.infrared, Unit.kelvin)
            value = threshold.value
            with self._lock:
                self.infrared_seen[frame.uav] = (frame.stamp_ns, fire, H)
        else:
            fire = self.flames.mask(image) if self.flames is not None else visual_mask(image, self.visual)
            infrared = self._infrared_in(frame, H, size)
            if infrared is not None:
                confirmed = confirmed_by_infrared(fire, *infrared)
                self.unconfirmed_px += int(fire.sum() - confirmed.sum())
                fire = confirmed
            flames, yellow = flame_masks(image, fire, self.visual)
            value = float(self.visual.min_red)
        area = int(fire.sum())
        labels = fire.astype(np.uint8)
        if flames is not None and flames.any():
            labels[flames] = m.MASK_FLAMES
            _, up, px_per_m = vertical_at(flames, K, H, ground)
            if px_per_m >= self.front.min_px_per_m:      # where flames show their base, it is burning ground
                labels[standing_edge(flames, fire, up)] = m.MASK_GROUND_FIRE
        on_ground = labels == m.MASK_GROUND_FIRE
        fields: dict = {"mask_png": cv2.imencode(".png", labels)[1].tobytes()}     # a blank one is small
        if self.outlines:
            fields.update(view_enu_m=view_on_ground(H, size),
                          fire_outlines_enu_m=outlines_on_ground(on_ground, H, m.MAX_OUTLINE_VERTICES))
        height = length = None
        if flames is not None and yellow.any():
            geometry = front_geometry(fire, yellow, K, H, ground, self.front)
            bases, cov, valid = locate_by_homography(H, georef.h_cov, geometry.base_px)
            ok = valid & np.isfinite(cov).all(axis=(1, 2))
            fields.update(base_px=geometry.base_px[ok], top_px=geometry.top_px[ok],
                          base_enu_m=np.column_stack([bases[ok], ground.height_at(bases[ok])]),
                          base_cov_m2=cov[ok])
            height, length = m.Estimate.median_of(geometry.height_m[ok]), m.Estimate.median_of(geometry.length_m[ok])
        regions = [m.FireRegion(centre_px=tuple(r.centre_px), area_px=r.area_px,
                                enu_m=(*r.ground_m, float(ground.height_at(r.ground_m)[0])), cov_m2=r.cov_m2,
                                outline_enu_m=r.outline_m,
                                radius_m=r.radius_m,
                                peak_k=r.peak if kelvin is not None else None)
                   for r in fire_regions(fire, H, georef.h_cov, kelvin, on_ground=on_ground)]
        return m.FireObservation(
            stamp_ns=frame.stamp_ns, uav=frame.uav, camera=frame.camera, seq=frame.seq, channel=frame.channel,
            threshold=value, fire_area_px=area, H_ground_from_image=H,
            flame_height_m=height, flame_length_m=length, regions=regions, **fields)

    def _infrared_in(self, frame: m.Frame, H_ground_from_visual: np.ndarray, size: tuple[int, int]):
        """(fire, view) (H, W) bool: the same UAV's infrared fire exposed near this frame and what that
        camera saw, warped into this frame; None without one."""
        with self._lock:
            seen = self.infrared_seen.get(frame.uav)
        if seen is None or abs(seen[0] - frame.stamp_ns) > INFRARED_KEPT_S * 1e9:
            return None
        stamp, hot, H_ground_from_ir = seen
        H_visual_from_ir = np.linalg.solve(H_ground_from_visual, H_ground_from_ir)
        return tuple(cv2.warpPerspective(mask.astype(np.uint8), H_visual_from_ir, size, flags=cv2.INTER_NEAREST) > 0
                     for mask in (hot, np.ones_like(hot)))

    def summary(self) -> str:
        return f"{self.processed} observations, {self.unconfirmed_px} visual fire pixels not confirmed by infrared"
