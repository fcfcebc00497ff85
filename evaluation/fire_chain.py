"""The fire chain in simulated time, without a blackboard: a World's frames at their cameras' rates,
geo-referenced from the UAVs' noisy telemetry (each frame on its own, as the geo-reference service does
for a frame it cannot chain) or from the truth, through the fire service's observation.

For tests and benchmarks that need minutes of perception faster than real time. The world is stepped
between yields, so a caller can command its vehicles (second looks) as the agents would.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from bbcs import messages as m
from geometry.ground import Plane
from aiip_core.geofilter import GeoFilter
from aiip_core.georef import PoseSample, homography_covariance
from geometry.camera import CameraModel
from aiip_services.fire_service import FireService
from service_layer.pictures import decode


def telemetry_georef(telemetry: m.Telemetry, info: m.CameraInfo, frame: m.Frame,
                     ground: Plane = Plane()) -> m.GeoReference | None:
    """The geo-reference of a frame from its UAV's telemetry alone, its camera pointed as the frame says (None
    when the view misses the ground)."""
    seq, stamp_ns = frame.seq, frame.stamp_ns
    camera = CameraModel.of(info, frame)
    geofilter = GeoFilter(camera, ground=ground)
    if geofilter.update_telemetry(PoseSample.from_telemetry(telemetry)) is not None:
        return None
    return m.GeoReference(stamp_ns=stamp_ns, uav=info.uav, camera=info.camera, seq=seq,
                          H_ground_from_image=geofilter.H_ground_from_image,
                          h_cov=homography_covariance(geofilter.x, geofilter.cov_x, geofilter.control_px),
                          ground_up_m=ground.up_m, ground_slope=ground.slope,
                          camera_enu_m=tuple(telemetry.position_enu_m))


def true_georef(rendered, uav: str, camera: str, stamp_ns: int, ground: Plane = Plane(),
                h_cov: np.ndarray | None = None) -> m.GeoReference:
    """The geo-reference a frame truly has (its world's ground plane ``ground``), with a token covariance."""
    H = np.linalg.inv(rendered.H_image_from_ground)
    return m.GeoReference(stamp_ns=stamp_ns, uav=uav, camera=camera, seq=rendered.frame.seq,
                          H_ground_from_image=H / abs(H[2, 2]), h_cov=np.eye(9) * 1e-10 if h_cov is None else h_cov,
                          ground_up_m=ground.up_m, ground_slope=ground.slope,
                          camera_enu_m=tuple(rendered.pose.centre_enu_m), source="truth")


@dataclass(frozen=True)
class Step:
    """One step of the simulation: its stamp, every UAV's telemetry, the camera infos and the fire
    observations of the frames exposed then (and the frames, rendered)."""

    stamp_ns: int
    telemetry: dict[str, m.Telemetry]
    camera_info: dict[tuple[str, str], m.CameraInfo]
    observations: list[m.FireObservation]
    frames: list[tuple[str, str, object]]


def fire_chain(world, cameras: list[tuple[str, str]], until_s: float, *, georef: str = "telemetry",
               step_s: float = 0.05, epoch_ns: int = 10**12) -> Iterator[Step]:
    """Step ``world`` to ``until_s``; yield each step's :class:`Step`. ``georef`` is ``"telemetry"``
    or ``"truth"``."""
    if georef not in ("telemetry", "truth"):
        raise ValueError(f"georef is 'telemetry' or 'truth', not {georef!r}")
    service = FireService(board=None)
    uavs = sorted({uav for uav, _ in cameras})
    for stamp, frames in world.frames_at_rates(cameras, until_s, step_s=step_s, epoch_ns=epoch_ns):
        telemetry = {uav: world.telemetry(uav, step_s, stamp) for uav in uavs}
        infos = {(uav, cam): world.camera_info(uav, cam, stamp) for uav, cam in cameras}
        observations = []
        for uav, cam, rendered in frames:
            ref = (true_georef(rendered, uav, cam, stamp, world.ground) if georef == "truth"
                   else telemetry_georef(telemetry[uav], infos[(uav, cam)], rendered.frame, world.ground))
            if ref is None:
                continue
            picture = decode(rendered.frame)
            observations.append(service.observe(picture, world.intrinsics[(uav, cam)], ref))
        yield Step(stamp, telemetry, infos, observations, frames)
