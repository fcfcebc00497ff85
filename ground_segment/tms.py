"""TMS, the Terrain Mapping Service: a geo-referenced mosaic of the ground from the UAVs' frames.

A ground-segment consumer: it pairs each visual frame (``uav/*/camera/*/frame``) with its
geo-reference (``aiip/*/*/georef``), warps it onto the mosaic (:class:`.core.mosaic.Mosaic`: the
surest view wins, by its pixels' ground size and the geo-reference's uncertainty at the frame's centre;
the latest among equals), and every ``period_s`` of mission time (the frames'
exposure stamps) publishes ``tms/map``: a JPEG of the map with its extent, the mission frame's origin
and a PNG of where the ground was seen. ``comets tms export`` writes it as a GeoTIFF for QGIS.
"""

from __future__ import annotations

import logging
import threading

import cv2
import numpy as np

from bbcs import keys, messages as m
from bbcs.board import Blackboard
from aiip_core.georef import locate_by_homography
from pydantic import BaseModel, ConfigDict, Field

from ground_segment.consumer import Extent
from service_layer.pace import Periods, Thinning
from service_layer.service import StreamService
from ground_segment.core.mosaic import Mosaic, MosaicParams

log = logging.getLogger(__name__)
DEFAULT_EXTENT_M = (-150.0, -150.0, 250.0, 250.0)
"""The ground mapped by default (m, mission frame): 400 m square around the origin."""


def placement_sigma_m(georef: m.GeoReference, width_px: int, height_px: int) -> float | None:
    """How surely a geo-reference places its frame: the 1-σ (largest axis, m) of the frame's centre on
    the ground; None when the centre is not on the ground."""
    centre = (width_px / 2, height_px / 2)
    _, cov, valid = locate_by_homography(np.asarray(georef.H_ground_from_image), georef.h_cov, [centre])
    if not valid[0] or not np.isfinite(cov).all():
        return None
    return float(np.sqrt(max(np.linalg.eigvalsh(cov[0]).max(), 0.0)))


class Params(BaseModel):
    model_config = ConfigDict(extra="forbid")
    extent_m: Extent = Field(DEFAULT_EXTENT_M, description="the ground to map: east min, north min, east max, "
                                                           "north max (m, mission frame)")
    resolution_m: float = Field(0.25, ge=0.05, description="the map's cell size, m")
    period_s: float = Field(5.0, ge=0.5, description="seconds of mission time between published maps")
    min_interval_s: float = Field(1.0, ge=0.0, description="seconds of exposure time between a camera's frames "
                                                           "put on the map (0: every frame)")


class TmsConsumer(StreamService):
    """Keeps the mosaic of every visual camera's geo-referenced frames; publishes ``tms/map``."""

    name = "tms"
    role = "ground"
    reads = ("uav/*/camera/*/frame", "aiip/*/*/georef")
    writes = ("tms/map",)
    pairs = "georef"
    needs_mission_frame = True

    Params = Params

    def __init__(self, board: Blackboard, *, extent_m: tuple[float, float, float, float] = DEFAULT_EXTENT_M,
                 resolution_m: float = 0.25, period_s: float = 5.0, min_interval_s: float = 1.0,
                 params: MosaicParams = MosaicParams()) -> None:
        super().__init__(board)
        self.mosaic = Mosaic(extent_m, resolution_m, params)
        self.periods = Periods(period_s, aligned=False)
        self.thinning = Thinning(min_interval_s)
        self.published = 0
        self._lock = threading.Lock()

    def wants(self, uav: str, camera: str, frame: m.Frame | None) -> bool:
        """A visual frame due on the map (one a camera every ``min_interval_s``: the others are passed over
        before they are paired or decoded), and every geo-reference."""
        if frame is None:
            return True
        if frame.channel != m.Channel.VISUAL or not self.thinning.due((uav, camera), frame.stamp_ns):
            return False
        self.thinning.took((uav, camera), frame.stamp_ns)
        return True

    def process(self, georef: m.GeoReference, frame: m.Frame | None) -> bool:
        """Put one geo-referenced frame on the map (at most one a camera every ``min_interval_s``);
        publish the map when a period has passed. Whether the frame was used."""
        if frame is None:
            return False                 # an infrared stream's geo-reference, a frame passed over or that did not come
        picture = self.picture(frame)
        if picture is None:
            return False
        sigma = placement_sigma_m(georef, frame.width_px, frame.height_px)
        if sigma is None:
            self.skipped["the frame's centre is not on the ground"] += 1
            return False
        with self._lock:
            self.mosaic.add(picture.pixels, np.asarray(georef.H_ground_from_image), sigma)
        if self.periods.ended(frame.stamp_ns):      # a map at the frame that ends a period, the missed ones skipped
            self.publish(frame.stamp_ns)
        return True

    def release(self, uav: str) -> None:
        self.thinning.release(uav)

    def terrain_map(self, stamp_ns: int) -> m.TerrainMap:
        origin = self.mission.frame
        with self._lock:
            image, seen, frames = self.mosaic.image.copy(), self.mosaic.seen, self.mosaic.frames
        mosaic = self.mosaic
        return m.TerrainMap(
            stamp_ns=stamp_ns, width_px=mosaic.width, height_px=mosaic.height, encoding=m.ImageEncoding.JPEG,
            data=cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, 90])[1].tobytes(),
            east_min_m=mosaic.east_min, north_min_m=mosaic.north_min, resolution_m_per_px=mosaic.resolution_m,
            origin_lat_deg=origin.lat_deg, origin_lon_deg=origin.lon_deg, origin_alt_m=origin.alt_m,
            coverage_png=cv2.imencode(".png", seen.astype(np.uint8) * 255)[1].tobytes(), frames=frames)

    def publish(self, stamp_ns: int) -> m.TerrainMap | None:
        if self.mission.frame is None:
            self.skipped["no mission frame yet (no mission/origin, no telemetry)"] += 1
            return None
        terrain = self.terrain_map(stamp_ns)
        self.board.put(keys.terrain_map(self.board.mission), terrain)
        self.published += 1
        return terrain

    def summary(self) -> str:
        return f"{self.mosaic.frames} frames on the map, {self.published} maps published"
