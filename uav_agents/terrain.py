"""Planar terrain: a ground texture at a stated resolution over a ground extent.

The texture is procedural (seeded multi-octave noise with shrub patches, rich
enough for feature matching) or an orthophoto given with its extent. Texture
pixel (u, v), with the centre of the top-left pixel at (0, 0), covers the
ground around ``east = east_min + (u + 0.5) * res``,
``north = north_max - (v + 0.5) * res``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from geometry.landmarks import marker_pattern
from uav_agents.errors import ScenarioError


@dataclass(frozen=True)
class Terrain:
    """A ground texture (H, W, 3) uint8 BGR and where it lies (metres, ENU)."""

    image_bgr: np.ndarray
    east_min_m: float
    north_min_m: float
    resolution_m_per_px: float

    @property
    def north_max_m(self) -> float:
        return self.north_min_m + self.image_bgr.shape[0] * self.resolution_m_per_px

    @property
    def east_max_m(self) -> float:
        return self.east_min_m + self.image_bgr.shape[1] * self.resolution_m_per_px

    @property
    def G_ground_from_texture(self) -> np.ndarray:
        """3×3 affine map of texture pixels (u, v, 1) to ground (east, north, 1)."""
        r = self.resolution_m_per_px
        return np.array([[r, 0.0, self.east_min_m + 0.5 * r],
                         [0.0, -r, self.north_max_m - 0.5 * r],
                         [0.0, 0.0, 1.0]])

    def ground_to_texture(self, east_north_m: np.ndarray) -> np.ndarray:
        """Texture pixel coordinates (N, 2) of ground points (N, 2)."""
        G_inv = np.linalg.inv(self.G_ground_from_texture)
        pts = np.column_stack([east_north_m, np.ones(len(east_north_m))]) @ G_inv.T
        return pts[:, :2]


def procedural(extent_m: tuple[float, float, float, float], resolution_m_per_px: float,
               rng: np.random.Generator) -> Terrain:
    """A seeded shrubland texture over (east_min, north_min, east_max, north_max)."""
    e0, n0, e1, n1 = extent_m
    width, height = int(round((e1 - e0) / resolution_m_per_px)), int(round((n1 - n0) / resolution_m_per_px))
    if width < 8 or height < 8:
        raise ScenarioError("terrain.extent_m", "the terrain must be at least 8 texture pixels wide and high")
    field = np.zeros((height, width), np.float32)
    for octave, weight in ((4, 1.0), (16, 0.6), (64, 0.35), (256, 0.25), (1024, 0.18)):
        cells = max(2, int(octave * max(width, height) / 4000))
        grid = rng.random((max(2, cells * height // max(width, height)), cells)).astype(np.float32)
        field += weight * cv2.resize(grid, (width, height), interpolation=cv2.INTER_CUBIC)
    field += 0.15 * rng.random((height, width), dtype=np.float32)          # grain at pixel scale
    field = (field - field.min()) / max(1e-6, float(field.max() - field.min()))
    soil = np.array([70, 110, 140], np.float32)      # BGR dry soil
    shrub = np.array([40, 85, 55], np.float32)       # BGR shrub
    image = soil * (1 - field[..., None]) + shrub * field[..., None]
    n_shrubs = int(width * height * resolution_m_per_px ** 2 / 12)         # one clump per ~12 m²
    centres = rng.random((n_shrubs, 2)) * [width, height]
    radii = rng.uniform(0.3, 1.5, n_shrubs) / resolution_m_per_px
    shades = rng.uniform(0.5, 1.1, n_shrubs)
    for (u, v), radius, shade in zip(centres, radii, shades):
        cv2.circle(image, (int(u), int(v)), max(1, int(radius)), (shrub * shade).tolist(), -1, cv2.LINE_AA)
    return Terrain(np.clip(image, 0, 255).astype(np.uint8), e0, n0, resolution_m_per_px)


def orthophoto(path: Path, extent_m: tuple[float, float, float, float]) -> Terrain:
    """An orthophoto (any image OpenCV reads) stretched over a ground extent."""
    image = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if image is None:
        raise ScenarioError("terrain.image", f"cannot read the orthophoto {path}")
    e0, n0, e1, n1 = extent_m
    res_e, res_n = (e1 - e0) / image.shape[1], (n1 - n0) / image.shape[0]
    if abs(res_e - res_n) > 1e-6 * max(res_e, res_n):
        raise ScenarioError("terrain.extent_m", f"{path}: the extent gives non-square pixels ({res_e} × {res_n} m)")
    return Terrain(image, e0, n0, res_e)


def paint_markers(terrain: Terrain, landmarks) -> None:
    """Paint each landmark's marker (:func:`geometry.landmarks.marker_pattern`) into the texture, in place."""
    r = terrain.resolution_m_per_px
    for landmark in landmarks:
        if landmark.enu_m is None:
            raise ScenarioError(f"landmark {landmark.name}", "a scenario's landmarks need enu_m")
        pattern = marker_pattern(landmark.side_m, r)
        n = len(pattern)
        u, v = terrain.ground_to_texture(np.array([landmark.enu_m]))[0]
        u0, v0 = int(round(u - n / 2 + 0.5)), int(round(v - n / 2 + 0.5))
        h, w = terrain.image_bgr.shape[:2]
        if u0 < 0 or v0 < 0 or u0 + n > w or v0 + n > h:
            raise ScenarioError(f"landmark {landmark.name}", "its marker is not inside the terrain")
        terrain.image_bgr[v0:v0 + n, u0:u0 + n] = (255 * pattern[:, :, None]).astype(np.uint8)


DECOY_LOOKS = {                     # kind: (visual BGR, temperature K)
    "hot_rock": ((62, 64, 70), 345.0),      # dull grey rock, sun-heated to about 70 °C
    "red_vehicle": ((35, 45, 225), 312.0),  # fire-red paint, barely warm
    "glint": ((120, 220, 255), 290.0),      # the sun's golden glint on water, cold
}
"""What each kind of decoy looks like to the visual and infrared cameras."""


def paint_decoys(terrain: Terrain, temperature_k: np.ndarray, decoys) -> None:
    """Paint each decoy as a disc into the texture and the temperature layer (texture-registered), in
    place."""
    r = terrain.resolution_m_per_px
    h, w = terrain.image_bgr.shape[:2]
    for decoy in decoys:
        u, v = terrain.ground_to_texture(np.array([decoy.enu_m]))[0]
        if not (0 <= u < w and 0 <= v < h):
            raise ScenarioError(f"decoy {decoy.name}", "it is not inside the terrain")
        colour, kelvin = DECOY_LOOKS[decoy.kind]
        centre, radius = (int(round(u)), int(round(v))), max(1, int(round(decoy.radius_m / r)))
        cv2.circle(terrain.image_bgr, centre, radius, colour, -1)
        cv2.circle(temperature_k, centre, radius, kelvin, -1)
