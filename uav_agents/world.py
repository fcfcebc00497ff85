"""The simulated world of a scenario: terrain, vehicles, their cameras and
navigation sensors, stepped in simulated time.

Every process that needs the world builds it from the same scenario and seed
and steps it the same way, so all of them see the same terrain and the same
scripted motion; an agent applies commands only to its own vehicle. Random
streams are derived from (seed, name, purpose), never shared.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass

import cv2
import numpy as np

from bbcs import messages as m
from uav_agents import render, terrain as terrain_mod
from uav_agents.fire import FLAME_K, RESIDENCE_S, Fire
from geometry.camera import CameraModel, CameraPose, homography_image_from_ground, intrinsics, rot_x, rot_y, rot_z
from geometry.ground import Plane
from geometry.geodesy import LocalFrame
from uav_agents.scenario import CameraSpec, Scenario, VehicleSpec
from uav_agents.sensors import NavigationNoise, NoiseSpec
from bbcs.vehicle_kinds import KINDS
from uav_agents.vehicles import Gimbal, Vehicle, VehicleState


def stream(seed: int, *names: str | int) -> np.random.Generator:
    """An independent random stream for (seed, names...)."""
    key = [seed] + [zlib.crc32(n.encode()) if isinstance(n, str) else int(n) for n in names]
    return np.random.default_rng(key)


@dataclass(frozen=True)
class RenderedFrame:
    """One camera frame and its truth."""

    frame: m.Frame
    pose: CameraPose
    H_image_from_ground: np.ndarray
    boxes_px: dict[str, tuple[float, float, float, float]]


class World:
    """Terrain and vehicles of a scenario at simulated time ``t_s``."""

    def __init__(self, scenario: Scenario) -> None:
        self.scenario = scenario
        self.t_s = 0.0
        self.frame = LocalFrame(scenario.origin.lat_deg, scenario.origin.lon_deg, scenario.origin.alt_m)
        spec = scenario.terrain
        if spec.image is not None:
            self.terrain = terrain_mod.orthophoto(spec.image, spec.extent_m)
        else:
            self.terrain = terrain_mod.procedural(spec.extent_m, spec.resolution_m_per_px,
                                                  stream(scenario.seed, "terrain"))
        terrain_mod.paint_markers(self.terrain, scenario.landmarks)
        self.ground_temperature_k = render.ground_temperature(self.terrain, spec.ground_k, spec.ground_contrast_k)
        terrain_mod.paint_decoys(self.terrain, self.ground_temperature_k, scenario.decoys)
        self.texture_levels = render.Mipmap(self.terrain.image_bgr)
        self.temperature_levels = render.Mipmap(self.ground_temperature_k)
        self.noise_pool = render.NoisePool(stream(scenario.seed, "sensor-noise"))
        self.ground = Plane(0.0, tuple(spec.slope))
        self.fire = Fire(scenario.fire, scenario.duration_s, slope=spec.slope) if scenario.fire is not None else None
        if self.fire is not None:   # the plot's ambient temperatures, sampled from the terrain's
            plot_uv = self.terrain.ground_to_texture(self.fire.grid_to_ground(
                np.argwhere(np.ones_like(self.fire.arrival_s, bool))[:, ::-1].astype(np.float64)))
            self.fire_ambient_k = cv2.remap(self.ground_temperature_k, plot_uv[:, 0].astype(np.float32).reshape(
                self.fire.arrival_s.shape), plot_uv[:, 1].astype(np.float32).reshape(self.fire.arrival_s.shape),
                cv2.INTER_LINEAR)
        self.vehicles = {v.name: self._vehicle(v) for v in scenario.vehicles}
        self.noise = {v.name: NavigationNoise(NoiseSpec(**v.noise.model_dump()), stream(scenario.seed, v.name, "nav"))
                      for v in scenario.vehicles}
        self.intrinsics = {(v.name, c.name): intrinsics(c.width_px, c.height_px, c.hfov_deg)
                           for v in scenario.vehicles for c in v.cameras}

    def _vehicle(self, spec: VehicleSpec) -> Vehicle:
        gimbals = {c.name: Gimbal(c.pan_deg, c.tilt_deg, c.pan_limits_deg, c.tilt_limits_deg,
                                  c.max_rate_dps, movable=c.has_pan_tilt) for c in spec.cameras}
        state = VehicleState(np.array(spec.start_enu_m, dtype=np.float64), np.zeros(3))
        vehicle = Vehicle(spec.name, spec.kind, KINDS[spec.kind].motion, state,
                          stream(self.scenario.seed, spec.name, "motion"),
                          [np.array(w, dtype=np.float64) for w in spec.waypoints_enu_m], gimbals)
        for camera in spec.cameras:
            if camera.look_at_enu_m is not None:
                vehicle.look_at(camera.name, camera.look_at_enu_m)
                gimbals[camera.name].pan_deg = gimbals[camera.name].target_pan_deg   # start on target
                gimbals[camera.name].tilt_deg = gimbals[camera.name].target_tilt_deg
        return vehicle

    def step(self, dt_s: float) -> None:
        for vehicle in self.vehicles.values():
            vehicle.step(dt_s)
        self.t_s += dt_s

    def frames_at_rates(self, cameras: list[tuple[str, str]], until_s: float, *, step_s: float = 0.05,
                        epoch_ns: int = 0):
        """Step to ``until_s``, yielding each step's ``(stamp_ns, [(uav, camera, RenderedFrame), ...])``:
        the frames of ``cameras`` due then, each at its frame rate (frame numbers count from 1)."""
        due = dict.fromkeys(cameras, self.t_s)
        seq = 0
        while self.t_s < until_s - 1e-9:
            self.step(step_s)
            stamp = epoch_ns + int(round(self.t_s * 1e9))
            frames = []
            for uav, camera in cameras:
                if self.t_s + 1e-9 >= due[(uav, camera)]:
                    due[(uav, camera)] += 1.0 / self.camera_spec(uav, camera).frame_hz
                    seq += 1
                    frames.append((uav, camera, self.render(uav, camera, seq, stamp)))
            yield stamp, frames

    # -- cameras ------------------------------------------------------------

    def camera_spec(self, uav: str, camera: str) -> CameraSpec:
        for spec in self.scenario.vehicle(uav).cameras:
            if spec.name == camera:
                return spec
        raise KeyError(f"{uav} has no camera {camera!r}")

    def camera_info(self, uav: str, camera: str, stamp_ns: int) -> m.CameraInfo:
        """The camera's intrinsics, limits and current gimbal angles, as its agent publishes them."""
        spec, gimbal = self.camera_spec(uav, camera), self.vehicles[uav].gimbals[camera]
        return m.CameraInfo(
            stamp_ns=stamp_ns, uav=uav, camera=camera, channel=spec.channel, width_px=spec.width_px,
            height_px=spec.height_px, camera_matrix_px=self.intrinsics[(uav, camera)], pan_deg=gimbal.pan_deg,
            tilt_deg=gimbal.tilt_deg, has_pan_tilt=spec.has_pan_tilt, pan_limits_deg=spec.pan_limits_deg,
            tilt_limits_deg=spec.tilt_limits_deg, max_rate_dps=spec.max_rate_dps)

    def camera_pose(self, uav: str, camera: str, seq: int) -> CameraPose:
        """True camera pose, with this frame's vibration about the optical centre."""
        vehicle, spec = self.vehicles[uav], self.camera_spec(uav, camera)
        gimbal = vehicle.gimbals[camera]
        jitter = None
        if spec.vibration_deg > 0:
            a = stream(self.scenario.seed, uav, camera, "vibration", seq).normal(0, spec.vibration_deg, 3)
            jitter = rot_x(a[0]) @ rot_y(a[1]) @ rot_z(a[2])
        s = vehicle.state
        model = CameraModel(self.intrinsics[(uav, camera)], spec.width_px, spec.height_px, gimbal.pan_deg, gimbal.tilt_deg)
        return model.pose(s.position_enu_m, s.roll_deg, s.pitch_deg, s.yaw_deg, jitter)

    def bodies(self, except_uav: str) -> list[render.Body]:
        return [render.Body(v.name, v.state.position_enu_m.copy(), self.scenario.vehicle(v.name).radius_m)
                for v in self.vehicles.values() if v.name != except_uav]

    def render(self, uav: str, camera: str, seq: int, stamp_ns: int) -> RenderedFrame:
        """Render, add noise and encode one frame of a camera (deterministic in seed and seq)."""
        spec = self.camera_spec(uav, camera)
        K = self.intrinsics[(uav, camera)]
        pose = self.camera_pose(uav, camera, seq)
        size = (spec.width_px, spec.height_px)
        bodies = self.bodies(uav)
        flames = self._flames(seq, uav, camera)
        if spec.channel == "visual":
            view = render.render_ground(K, pose, self.terrain, size, layer=self.texture_levels, ground=self.ground)
            if self.fire is not None:
                arrival = render.warp_grid(K, pose, self.fire.G_ground_from_grid, self.fire.arrival_s, size, np.inf,
                                           self.ground)
                render.paint_fire(view, arrival, self.t_s, RESIDENCE_S)
                render.draw_flames(view, K, pose, flames, list(render.FLAME_BGR))
            boxes = render.draw_bodies(view, K, pose, bodies)
            view = render.add_sensor_noise(view, spec.noise_sigma, self.noise_pool,
                                           stream(self.scenario.seed, uav, camera, seq))
            data, encoding = render.encode_jpeg(view, spec.jpeg_quality), m.ImageEncoding.JPEG
        else:
            temps = render.render_ground(K, pose, self.terrain, size, layer=self.temperature_levels,
                                         border_value=render.SKY_TEMPERATURE_K, ground=self.ground)
            if self.fire is not None:
                fire_k = render.warp_grid(K, pose, self.fire.G_ground_from_grid,
                                          self.fire.temperature_k(self.t_s, self.fire_ambient_k), size, -1.0,
                                          self.ground)
                inside = fire_k > 0
                temps[inside] = fire_k[inside]
                render.draw_flames(temps, K, pose, flames, [FLAME_K])
            boxes = render.draw_bodies(temps, K, pose, bodies, value_of=lambda b: b.temperature_k)
            temps = render.add_sensor_noise(temps, 0.1 * spec.noise_sigma, self.noise_pool,
                                            stream(self.scenario.seed, uav, camera, seq))
            data, encoding = render.encode_ir_png(temps), m.ImageEncoding.PNG
        gimbal = self.vehicles[uav].gimbals[camera]
        frame = m.Frame(stamp_ns=stamp_ns, uav=uav, camera=camera, channel=spec.channel, seq=seq,
                        width_px=spec.width_px, height_px=spec.height_px, encoding=encoding, data=data,
                        pan_deg=gimbal.pan_deg, tilt_deg=gimbal.tilt_deg)
        return RenderedFrame(frame, pose, homography_image_from_ground(K, pose, self.ground.up_m, self.ground.slope),
                             boxes)

    def template(self, uav: str, camera: str, target: str) -> bytes:
        """PNG of the square patch (side the target's box width) around ``target`` in ``uav``'s ``camera``
        view now: the template a user would cut out to ask for a track."""
        rendered = self.render(uav, camera, 0, 0)
        image = cv2.imdecode(np.frombuffer(rendered.frame.data, np.uint8), cv2.IMREAD_UNCHANGED)
        if target not in rendered.boxes_px:
            raise ValueError(f"{target} is not in view of {uav}/{camera}")
        x, y, w, h = rendered.boxes_px[target]
        cx, cy, half = int(round(x + w / 2)), int(round(y + h / 2)), int(round(w / 2))
        return cv2.imencode(".png", image[max(cy - half, 0):cy + half + 1, max(cx - half, 0):cx + half + 1])[1].tobytes()

    def _flames(self, seq: int, uav: str, camera: str) -> np.ndarray:
        """World triangles of the flames on the front now (about one per metre of front)."""
        if self.fire is None:
            return np.zeros((0, 3, 3))
        cells = self.fire.front_cells(self.t_s)
        metrics = self.fire.metrics(self.t_s, cells)
        if metrics is None:
            return np.zeros((0, 3, 3))
        step = max(1, int(round(1.0 / self.fire.resolution_m)))
        cells = cells[(cells[:, 0] % step == 0) & (cells[:, 1] % step == 0)]
        base = self.fire.grid_to_ground(cells[:, ::-1].astype(np.float64))
        wind = self.fire.wind_enu_mps / max(1e-9, float(np.linalg.norm(self.fire.wind_enu_mps)))
        flicker = stream(self.scenario.seed, "flames", int(self.t_s * 10)).uniform(0.6, 1.3, len(base))
        triangles = render.flame_triangles(base, wind, metrics.flame_length_m, metrics.flame_tilt_deg,
                                           ground=self.ground)
        triangles[:, 2, :] = triangles[:, 0:2, :].mean(axis=1) + (triangles[:, 2, :] - triangles[:, 0:2, :].mean(
            axis=1)) * flicker[:, None]
        return triangles

    # -- telemetry ------------------------------------------------------------

    def telemetry(self, uav: str, dt_s: float, stamp_ns: int) -> m.Telemetry:
        """The vehicle's telemetry with this sample's sensor errors (advances its noise)."""
        vehicle = self.vehicles[uav]
        noise = self.noise[uav]
        d_pos, d_att, d_vel = noise.step(dt_s)
        s = vehicle.state
        measured = s.position_enu_m + d_pos
        lat, lon, alt = self.frame.to_geodetic(measured)
        return m.Telemetry(
            stamp_ns=stamp_ns, uav=uav, position_enu_m=tuple(measured), lat_deg=lat, lon_deg=lon, alt_m=alt,
            roll_deg=s.roll_deg + d_att[0], pitch_deg=s.pitch_deg + d_att[1],
            yaw_deg=(s.yaw_deg + d_att[2]) % 360, velocity_enu_mps=tuple(s.velocity_enu_mps + d_vel),
            pose_cov_m_deg=noise.spec.pose_covariance(), velocity_cov_mps=noise.spec.velocity_covariance(),
            gps_satellites=10, gps_hdop=0.9)
