"""Rendering what a camera sees: the ground through its homography, other
vehicles where they are, sensor noise, and the encoded visual and infrared
images.

Pure functions of their inputs (and of the ``rng`` passed in), so the same
seed gives byte-identical frames.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from geometry.camera import CameraPose, ground_visible_mask, homography_image_from_ground, project
from geometry.ground import Plane
from uav_agents.terrain import Terrain

SKY_BGR = (235, 206, 170)
SKY_TEMPERATURE_K = 230.0


@dataclass(frozen=True)
class Body:
    """A thing drawn in the view: a vehicle or a moving object (a sphere-like blob)."""

    name: str
    position_enu_m: np.ndarray
    radius_m: float
    colour_bgr: tuple[int, int, int] = (40, 40, 40)
    temperature_k: float = 330.0


def image_from_texture(K: np.ndarray, pose: CameraPose, terrain: Terrain, ground: Plane = Plane()) -> np.ndarray:
    """3×3 homography from texture pixels to image pixels (the texture lies on the ground plane)."""
    return homography_image_from_ground(K, pose, ground.up_m, ground.slope) @ terrain.G_ground_from_texture


class Mipmap:
    """A ground layer (H, W[, C]) and its halvings (``cv2.pyrDown``, down to ``min_side_px``), so that each
    band of a view reads the ground from the level nearest its pixels' footprint: a camera's pixel
    integrates the ground it sees (a sparse sampling of the full layer aliases the far field into sparkle),
    and reading a small level is a fraction of the time of striding across a 4000-pixel one."""

    def __init__(self, layer: np.ndarray, min_side_px: int = 256) -> None:
        self.levels = [layer]
        while min(self.levels[-1].shape[:2]) >= 2 * min_side_px:
            self.levels.append(cv2.pyrDown(self.levels[-1]))

    def warp(self, H_image_from_layer: np.ndarray, size_px: tuple[int, int], *, border_mode: int,
             border_value, band_px: int = 60, flags: int = cv2.INTER_LINEAR) -> np.ndarray:
        """The layer seen through ``H_image_from_layer`` (3×3, pixels of level 0 to image pixels) in an image
        of ``size_px`` (width, height), band by band of ``band_px`` rows."""
        width, height = size_px
        level_of = self._band_levels(np.linalg.inv(H_image_from_layer), width, height, band_px)
        if not level_of.any():                           # all of it at full resolution: one warp
            return cv2.warpPerspective(self.levels[0], H_image_from_layer, size_px, flags=flags,
                                       borderMode=border_mode, borderValue=border_value)
        view = np.empty((height, width, *self.levels[0].shape[2:]), self.levels[0].dtype)
        for band, level in enumerate(level_of):
            y0, y1 = band * band_px, min(height, (band + 1) * band_px)
            f = 0.5 ** level                             # level pixel centres: (u + 0.5) * f - 0.5
            S = np.array([[f, 0, 0.5 * f - 0.5], [0, f, 0.5 * f - 0.5], [0, 0, 1.0]])
            T = np.array([[1.0, 0, 0], [0, 1, -y0], [0, 0, 1]])
            view[y0:y1] = cv2.warpPerspective(self.levels[level], T @ H_image_from_layer @ np.linalg.inv(S),
                                              (width, y1 - y0), flags=flags, borderMode=border_mode,
                                              borderValue=border_value)
        return view

    def _band_levels(self, H_layer_from_image: np.ndarray, width: int, height: int, band_px: int) -> np.ndarray:
        """Each band's level: one finer than log2 of the least layer pixels an image pixel spans at its rows'
        ends (the band's finest footprint: a level texel at most half a pixel, so that a marker keeps its
        edges), down to 0."""
        bands = -(-height // band_px)
        rows = np.repeat(np.arange(bands) * band_px, 2).astype(np.float64)
        rows[1::2] = np.minimum(rows[1::2] + band_px - 1, height - 1)
        here = np.column_stack([np.full(len(rows), width / 2), rows, np.ones(len(rows))])
        spans = []
        for step in ([1.0, 0, 0], [0, 1.0, 0]):
            with np.errstate(divide="ignore", invalid="ignore"):
                a, b = here @ H_layer_from_image.T, (here + step) @ H_layer_from_image.T
                spans.append(np.hypot(*(a[:, :2] / a[:, 2:] - b[:, :2] / b[:, 2:]).T))
        span = np.fmax(*spans).reshape(bands, 2).min(axis=1)
        span = np.where(np.isfinite(span) & (span > 0), span, 1.0)
        return np.clip(np.floor(np.log2(np.maximum(span, 1.0))) - 1, 0, len(self.levels) - 1).astype(int)


def render_ground(K: np.ndarray, pose: CameraPose, terrain: Terrain, size_px: tuple[int, int],
                  layer: np.ndarray | Mipmap | None = None, border_value=SKY_BGR,
                  border_mode: int = cv2.BORDER_REFLECT_101, ground: Plane = Plane()) -> np.ndarray:
    """Warp the terrain texture (or another layer of its size, or its :class:`Mipmap`), lying on the ground
    plane, into the view.

    ``size_px`` is (width, height). Ground beyond the texture's extent repeats it
    mirrored (``border_mode``); pixels whose ray misses the ground get
    ``border_value`` (the sky).
    """
    width, height = size_px
    source = terrain.image_bgr if layer is None else layer
    H = image_from_texture(K, pose, terrain, ground)
    if isinstance(source, Mipmap):
        view = source.warp(H, size_px, border_mode=border_mode, border_value=border_value)
    else:
        view = cv2.warpPerspective(source, H, (width, height), flags=cv2.INTER_LINEAR, borderMode=border_mode,
                                   borderValue=border_value)
    visible = ground_visible_mask(K, pose, width, height, ground.up_m, ground.slope)
    if not visible.all():
        view[~visible] = border_value
    return view


def draw_bodies(view: np.ndarray, K: np.ndarray, pose: CameraPose, bodies: list[Body],
                value_of=lambda body: body.colour_bgr) -> dict[str, tuple[float, float, float, float]]:
    """Draw each body as a filled disc of its projected size; return pixel boxes
    (x, y, w, h) of those in view, nearest drawn last."""
    if not bodies:
        return {}
    centres = np.array([b.position_enu_m for b in bodies], dtype=np.float64)
    pixels, depth = project(K, pose, centres)
    height, width = view.shape[:2]
    boxes = {}
    for i in np.argsort(-depth):
        if depth[i] <= 0.5:
            continue
        radius = K[0, 0] * bodies[i].radius_m / depth[i]
        x, y = pixels[i]
        if x + radius < 0 or y + radius < 0 or x - radius > width - 1 or y - radius > height - 1:
            continue
        cv2.circle(view, (int(round(x * 16)), int(round(y * 16))), max(1, int(round(radius * 16))),
                   value_of(bodies[i]), -1, cv2.LINE_AA, shift=4)
        boxes[bodies[i].name] = (x - radius, y - radius, 2 * radius, 2 * radius)
    return boxes


class NoisePool:
    """Standard-normal samples drawn once; each frame takes a window at a random
    offset. Drawing a fresh 640×480×3 field costs ~18 ms here, a window ~2 ms."""

    def __init__(self, rng: np.random.Generator, size: int = 1 << 22) -> None:
        self.samples = rng.standard_normal(size, dtype=np.float32)

    def field(self, shape: tuple[int, ...], rng: np.random.Generator) -> np.ndarray:
        n = int(np.prod(shape))
        if n > len(self.samples):
            return rng.standard_normal(shape, dtype=np.float32)
        start = int(rng.integers(0, len(self.samples) - n + 1))
        return self.samples[start:start + n].reshape(shape)


def add_sensor_noise(view: np.ndarray, sigma: float, noise: NoisePool, rng: np.random.Generator) -> np.ndarray:
    """Gaussian sensor noise of standard deviation ``sigma`` (grey levels or kelvin).

    uint8 views stay uint8 (saturated); float views stay float32.
    """
    if sigma <= 0:
        return view
    noisy = view.astype(np.float32) + sigma * noise.field(view.shape, rng)
    if view.dtype == np.uint8:
        return np.clip(noisy, 0, 255).astype(np.uint8)
    return noisy


def encode_jpeg(view_bgr: np.ndarray, quality: int) -> bytes:
    ok, buffer = cv2.imencode(".jpg", view_bgr, [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:
        raise RuntimeError("OpenCV could not encode a JPEG")
    return buffer.tobytes()


def encode_ir_png(temperature_k: np.ndarray, scale_k_per_count: float = 0.1, offset_k: float = 0.0) -> bytes:
    """Radiometric temperatures (H, W) in kelvin as a 16-bit PNG of counts.

    zlib's level 1 without PNG's row filters: on noisy 16-bit counts as small as with them (~210 kB at
    640x480), in half the time to encode (6.5 against 12.7 ms here) and three quarters of it to decode
    (every service that reads the frame decodes it)."""
    counts = np.clip(np.rint((temperature_k - offset_k) / scale_k_per_count), 0, 65535).astype(np.uint16)
    ok, buffer = cv2.imencode(".png", counts, [cv2.IMWRITE_PNG_COMPRESSION, 1,
                                               cv2.IMWRITE_PNG_FILTER, cv2.IMWRITE_PNG_FILTER_NONE])
    if not ok:
        raise RuntimeError("OpenCV could not encode a PNG")
    return buffer.tobytes()


def ground_temperature(terrain: Terrain, ambient_k: float = 295.0, contrast_k: float = 12.0) -> np.ndarray:
    """A float32 temperature layer of the terrain: darker (denser) ground warmer in the sun."""
    grey = cv2.cvtColor(terrain.image_bgr, cv2.COLOR_BGR2GRAY).astype(np.float32) / 255.0
    return (ambient_k + contrast_k * (0.5 - grey)).astype(np.float32)


# -- fire ------------------------------------------------------------------------

ASH_BGR = np.array([40, 42, 45], np.float32)
GLOW_BGR = np.array([30, 120, 255], np.float32)
FLAME_BGR = ((20, 140, 255), (40, 190, 255), (90, 230, 255))


def warp_grid(K: np.ndarray, pose: CameraPose, G_ground_from_grid: np.ndarray, grid: np.ndarray,
              size_px: tuple[int, int], border: float, ground: Plane = Plane()) -> np.ndarray:
    """A ground-registered float grid (e.g. arrival times) seen from the camera (nearest cell)."""
    H = homography_image_from_ground(K, pose, ground.up_m, ground.slope) @ G_ground_from_grid
    return cv2.warpPerspective(grid.astype(np.float32), H, size_px, flags=cv2.INTER_NEAREST,
                               borderMode=cv2.BORDER_CONSTANT, borderValue=float(border))


def paint_fire(view_bgr: np.ndarray, arrival_view_s: np.ndarray, t_s: float, residence_s: float) -> None:
    """Darken what has burnt and light up the burning band, in place (only within the fire's box)."""
    reached = (arrival_view_s <= t_s).view(np.uint8)
    x, y, w, h = cv2.boundingRect(reached)
    if w == 0 or h == 0:
        return
    box = view_bgr[y:y + h, x:x + w]
    since = t_s - arrival_view_s[y:y + h, x:x + w]
    burnt = since >= residence_s
    burning = (since >= 0) & ~burnt
    for mask, colour, keep in ((burnt, ASH_BGR, 0.25), (burning, GLOW_BGR, 0.3)):
        if mask.any():
            tinted = cv2.addWeighted(box, keep, np.full_like(box, colour.astype(np.uint8)), 1.0 - keep, 0.0)
            np.copyto(box, tinted, where=mask[..., None])


def flame_triangles(base_enu_m: np.ndarray, wind_dir: np.ndarray, length_m: float, tilt_deg: float,
                    width_m: float = 1.2, ground: Plane = Plane()) -> np.ndarray:
    """World triangles (N, 3, 3) of flames standing on base points (N, 2) of the ground, leaning downwind."""
    across = np.array([-wind_dir[1], wind_dir[0]])
    lean = length_m * np.sin(np.radians(tilt_deg))
    height = length_m * np.cos(np.radians(tilt_deg))
    left_en, right_en = base_enu_m - 0.5 * width_m * across, base_enu_m + 0.5 * width_m * across
    left = np.column_stack([left_en, ground.height_at(left_en)])
    right = np.column_stack([right_en, ground.height_at(right_en)])
    top = np.column_stack([base_enu_m + lean * wind_dir, ground.height_at(base_enu_m) + height])
    return np.stack([left, right, top], axis=1)


def draw_flames(view: np.ndarray, K: np.ndarray, pose: CameraPose, triangles: np.ndarray,
                values: list) -> None:
    """Fill each projected triangle whose corners are all in front of the camera (far first)."""
    if len(triangles) == 0:
        return
    pixels, depth = project(K, pose, triangles.reshape(-1, 3))
    pixels, depth = pixels.reshape(-1, 3, 2), depth.reshape(-1, 3)
    for i in np.argsort(-depth.mean(axis=1)):
        if (depth[i] <= 0.5).any():
            continue
        cv2.fillConvexPoly(view, np.round(pixels[i] * 16).astype(np.int32), values[i % len(values)],
                           cv2.LINE_AA, shift=4)
