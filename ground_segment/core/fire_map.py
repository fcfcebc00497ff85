"""The fire on a ground raster, from every observation: the burnt area, the active front and its rate
of spread (the core of the Event Monitoring Service).

Each observation (a fire mask and its frame's ground homography) is warped onto a raster of the
ground (ENU metres, ``resolution_m`` cells), one layer per source (a UAV). A cell remembers, per
source, when it was first seen on fire, when last seen flaming, when last seen in view without fire,
when first seen at all, and how steeply it was last seen. The burnt area at t is a vote of the
sources (:meth:`FireMap.burnt`); the active front is the burnt area's outline where the fire arrived
within ``active_s``, next to ground seen unburnt and near ground seen flaming within ``active_s``
(not the edge of a camera's view, nor an edge where the fire stopped), smoothed. The rate of spread
at a front point is its distance to the burnt area of ``dt_s`` earlier divided by ``dt_s`` (the
front's advance along its normal), where nothing out of view then was nearer (else the fire may have
come from there unseen). The fire base width is the depth of the band seen flaming now: its area over
the front's length.

Pure numpy/OpenCV.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from aiip_services.core.georef import ground_per_pixel
from bbcs.outline import outline_runs, smooth_polyline


@dataclass(frozen=True)
class GroundGrid:
    """A raster of the ground: cell (u, v) = (column, row), row 0 at ``north_max``."""

    east_min: float
    north_min: float
    east_max: float
    north_max: float
    resolution_m: float

    @property
    def shape(self) -> tuple[int, int]:
        return (int(np.ceil((self.north_max - self.north_min) / self.resolution_m)),
                int(np.ceil((self.east_max - self.east_min) / self.resolution_m)))

    @property
    def G_ground_from_raster(self) -> np.ndarray:
        """3×3: raster (u, v, 1) to ground (east, north, 1), at cell centres."""
        r = self.resolution_m
        return np.array([[r, 0.0, self.east_min + 0.5 * r], [0.0, -r, self.north_max - 0.5 * r], [0.0, 0.0, 1.0]])

    def to_ground(self, cells_vu: np.ndarray) -> np.ndarray:
        """(N, 2) east, north of cells given as (row, column)."""
        uv1 = np.column_stack([cells_vu[:, 1], cells_vu[:, 0], np.ones(len(cells_vu))])
        return (uv1 @ self.G_ground_from_raster.T)[:, :2]

    def to_cells(self, points_enu_m: np.ndarray) -> np.ndarray:
        """(N, 2) (row, column) of the cells ground points (N, 2) east, north fall in (maybe off the raster)."""
        uv1 = np.column_stack([points_enu_m, np.ones(len(points_enu_m))]) @ np.linalg.inv(self.G_ground_from_raster).T
        return np.round(uv1[:, 1::-1] / uv1[:, 2:]).astype(int)


def view_steepness(H_ground_from_image: np.ndarray, shape: tuple[int, int], step_px: int = 16) -> np.ndarray:
    """(H, W) float32: the sine of the view's elevation over the ground at each pixel, from the
    homography alone: a pixel's ground footprint is stretched along the line of sight by
    1 / sin(elevation) (the ratio of the singular values of d ground / d pixel); at least 1e-3."""
    h, w = shape
    xs, ys = np.meshgrid(np.arange(0, w + step_px, step_px, dtype=np.float64),
                         np.arange(0, h + step_px, step_px, dtype=np.float64))
    J = ground_per_pixel(np.asarray(H_ground_from_image, np.float64), np.column_stack([xs.ravel(), ys.ravel()]))
    singular = np.linalg.svd(J, compute_uv=False)
    coarse = (singular[:, 1] / np.maximum(singular[:, 0], 1e-12)).reshape(xs.shape).astype(np.float32)
    fine = cv2.resize(coarse, (xs.shape[1] * step_px, xs.shape[0] * step_px), interpolation=cv2.INTER_LINEAR)
    return np.maximum(fine[:h, :w], 1e-3)


def footprint_box(H_raster_from_image: np.ndarray, image_shape: tuple[int, int],
                  raster_shape: tuple[int, int]) -> tuple[int, int, int, int] | None:
    """(u0, v0, u1, v1) cells of the raster an image (rows, cols) covers, clipped to the raster (rows,
    cols) (all of it when the image sees the horizon); None when it covers none of it."""
    h, w = image_shape
    corners = np.array([[0, 0, 1], [w - 1, 0, 1], [w - 1, h - 1, 1], [0, h - 1, 1], [w / 2, h / 2, 1]],
                       np.float64) @ H_raster_from_image.T
    corners, centre_w = corners[:4], corners[4, 2]
    rows, cols = raster_shape
    if (corners[:, 2] * centre_w <= 1e-12 * centre_w ** 2).any():
        return 0, 0, cols, rows
    uv = corners[:, :2] / corners[:, 2:]
    u0, v0 = np.maximum(np.floor(uv.min(axis=0)).astype(int), 0)
    u1, v1 = np.minimum(np.ceil(uv.max(axis=0)).astype(int) + 1, (cols, rows))
    return (int(u0), int(v0), int(u1), int(v1)) if u1 > u0 and v1 > v0 else None


SMOOTH = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (5, 5))
"""The burnt area is opened by this (cells): streaks and specks thinner than it (flames laid on the
ground by a low view, noise) are not burnt ground."""


class Layer:
    """What one source (a UAV) has shown of the fire, per cell (seconds): when it first saw fire there,
    when it last saw it flaming (in visual: infrared sees embers hot long after the flames), when it
    last saw the ground there clear, when it first saw the cell at all."""

    def __init__(self, shape: tuple[int, int]) -> None:
        self.first_s = np.full(shape, np.inf, np.float32)
        self.flaming_s = np.full(shape, -np.inf, np.float32)
        self.clear_s = np.full(shape, -np.inf, np.float32)
        self.viewed_s = np.full(shape, np.inf, np.float32)
        self.steepness = np.zeros(shape, np.float32)      # sine of the latest view's elevation (0 unseen)


class FireMap:
    """What the observations of every source have shown of the fire on ``grid``.

    A cell is burnt at t when at least half of the sources that could tell saw fire there (one source
    decides alone; a tie goes to the steeper view; :meth:`burnt`): each UAV's errors (flames laid on
    the ground ahead of the front, a grazing view from far away) are its own, and a vote keeps them
    from adding up the way a union would.
    """

    def __init__(self, grid: GroundGrid, active_s: float = 10.0, flaming_reach_m: float = 2.0,
                 smooth_m: float = 2.0, veto_s: float = 30.0, visual_quorum: int = 2) -> None:
        self.grid = grid
        self.smooth_m = smooth_m
        self.active_s = active_s
        self.flaming_reach_m = flaming_reach_m
        self.veto_s = veto_s
        self.visual_quorum = visual_quorum
        self.layers: dict[str, Layer] = {}
        self.visual_first_s = np.full(grid.shape, np.inf, np.float32)   # first seen on fire by a visual camera
        self.hot_first_s = np.full(grid.shape, np.inf, np.float32)      # first seen fire-hot by an infrared one
        self.vetoed = np.zeros(grid.shape, bool)      # seen cold by an infrared camera soon after a visual claim
        self._burnt: dict[float, np.ndarray] = {}     # burnt(t) of the reports since the last observation

    def layer(self, source: str) -> Layer:
        if source not in self.layers:
            self.layers[source] = Layer(self.grid.shape)
        return self.layers[source]

    def add(self, fire: np.ndarray, H_ground_from_image: np.ndarray, t_s: float, source: str = "",
            flaming: bool = True, infrared: bool = False) -> int:
        """Add one observation of ``source``: ``fire`` (H, W) bool, the pixels of fire on the ground,
        under the frame's homography, at ``t_s`` seconds (``flaming``: the fire it shows is flaming, as
        in visual, not any hot ground; ``infrared``: it is an infrared camera's, whose fire is fire-hot
        ground and whose view without fire is ground seen cold); returns how many cells it put on fire."""
        rows, cols = self.grid.shape
        H = np.linalg.inv(self.grid.G_ground_from_raster) @ np.asarray(H_ground_from_image, np.float64)
        box = footprint_box(H, fire.shape, (rows, cols))
        if box is None:
            return 0
        u0, v0, u1, v1 = box
        H_box = np.array([[1.0, 0, -u0], [0, 1.0, -v0], [0, 0, 1.0]]) @ H
        size = (u1 - u0, v1 - v0)
        on_fire = cv2.warpPerspective(fire.astype(np.uint8), H_box, size, flags=cv2.INTER_NEAREST) > 0
        steep = cv2.warpPerspective(view_steepness(H_ground_from_image, fire.shape), H_box, size,
                                    flags=cv2.INTER_LINEAR)
        in_view = steep > 0
        layer = self.layer(source)
        self._burnt.clear()
        window = np.s_[v0:v1, u0:u1]
        clear, first, flaming_s, viewed, steepness = (a[window] for a in (
            layer.clear_s, layer.first_s, layer.flaming_s, layer.viewed_s, layer.steepness))
        steepness[in_view] = steep[in_view]
        clear[in_view & ~on_fire] = t_s
        viewed[in_view] = np.minimum(viewed[in_view], t_s)
        first[on_fire] = np.minimum(first[on_fire], t_s)
        if flaming:
            flaming_s[on_fire] = t_s
        visual_first, hot_first, vetoed = (a[window] for a in (self.visual_first_s, self.hot_first_s, self.vetoed))
        if infrared:
            hot_first[on_fire] = np.minimum(hot_first[on_fire], t_s)
            vetoed[on_fire] = False
            cold = in_view & ~on_fire & (visual_first <= t_s) & (t_s <= visual_first + self.veto_s)
            if self.veto_s > 0:
                vetoed[cold & ~(hot_first <= t_s)] = True
        else:
            visual_first[on_fire] = np.minimum(visual_first[on_fire], t_s)
        return int(on_fire.sum())

    def add_points(self, points_enu_m: np.ndarray, t_s: float, source: str = "") -> int:
        """Put ground points (N, 2) on fire at ``t_s`` (flame bases: the front itself, which the flames
        standing on it hide from the camera); returns how many fell on the raster."""
        cells = self.grid.to_cells(points_enu_m)
        cells = cells[((cells >= 0) & (cells < self.grid.shape)).all(axis=1)]
        v, u = cells[:, 0], cells[:, 1]
        layer = self.layer(source)
        self._burnt.clear()
        layer.first_s[v, u] = np.minimum(layer.first_s[v, u], t_s)
        layer.flaming_s[v, u] = t_s
        layer.viewed_s[v, u] = np.minimum(layer.viewed_s[v, u], t_s)
        self.visual_first_s[v, u] = np.minimum(self.visual_first_s[v, u], t_s)
        return len(cells)

    def viewed(self, t_s: float) -> np.ndarray:
        """Cells (rows, cols) bool some source had seen by ``t_s``."""
        seen = np.zeros(self.grid.shape, bool)
        for layer in self.layers.values():
            seen |= layer.viewed_s <= t_s
        return seen

    def burnt(self, t_s: float) -> np.ndarray:
        """Cells (rows, cols) bool burnt by ``t_s``: at least half of the sources that could tell saw fire
        there: those that had seen the cell before any source saw fire there (one that first looked
        later cannot tell ash from unburnt ground, nor embers gone cold: it abstains); a tie goes to the
        steeper view. A report asks for the same times several times: the answer is kept until the next
        observation."""
        if t_s not in self._burnt:
            self._burnt[t_s] = self._vote(t_s)
        return self._burnt[t_s]

    def _vote(self, t_s: float) -> np.ndarray:
        first_claim = np.full(self.grid.shape, np.inf, np.float32)
        for layer in self.layers.values():
            np.minimum(first_claim, layer.first_s, out=first_claim)
        np.minimum(first_claim, t_s, out=first_claim)
        fire = np.zeros(self.grid.shape, np.int16)
        seen = np.zeros(self.grid.shape, np.int16)
        steepest_fire = np.zeros(self.grid.shape, np.float32)
        steepest_clear = np.zeros(self.grid.shape, np.float32)
        for layer in self.layers.values():
            saw_fire = layer.first_s <= t_s
            voter = saw_fire | (layer.viewed_s <= first_claim)
            fire += saw_fire
            seen += voter
            np.maximum(steepest_fire, np.where(saw_fire, layer.steepness, 0), out=steepest_fire)
            np.maximum(steepest_clear, np.where(voter & ~saw_fire, layer.steepness, 0), out=steepest_clear)
        tie_to_fire = steepest_fire >= steepest_clear       # a tie goes to the steeper view
        voted = (fire > 0) & ((2 * fire > seen) | ((2 * fire == seen) & tie_to_fire))
        hot = self.hot_first_s <= t_s
        agreed = (fire >= self.visual_quorum) & ~self.vetoed          # fire to the eye alone: several, never cold
        return cv2.morphologyEx((voted & (hot | agreed)).astype(np.uint8), cv2.MORPH_OPEN, SMOOTH) > 0

    def _latest(self, name: str) -> np.ndarray:
        """The latest time (rows, cols) any source saw ``name`` (``clear_s`` or ``flaming_s``)."""
        latest = np.full(self.grid.shape, -np.inf, np.float32)
        for layer in self.layers.values():
            np.maximum(latest, getattr(layer, name), out=latest)
        return latest

    def active(self, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        """(burnt, active) (rows, cols) bool at ``t_s``: the burnt area, and its cells burnt within
        ``active_s`` next to ground seen unburnt within ``active_s`` (not the edge of what a camera
        saw, nor an edge where the fire stopped: the plot's boundary, a break) and near ground seen
        flaming within ``active_s`` (``flaming_reach_m``: the front is where the fire burns, not an
        old edge some view has just laid fire on)."""
        burnt = self.burnt(t_s)
        recent = t_s - self.active_s
        clear = ((self._latest("clear_s") >= recent) & ~burnt).astype(np.uint8)
        beside_clear = cv2.dilate(clear, np.ones((3, 3), np.uint8)) > 0
        reach = 2 * int(round(self.flaming_reach_m / self.grid.resolution_m)) + 1
        flaming = (self._latest("flaming_s") >= recent).astype(np.uint8)
        near_flames = cv2.dilate(flaming, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (reach, reach))) > 0
        return burnt, burnt & ~self.burnt(recent) & beside_clear & near_flames

    def front_runs(self, t_s: float) -> list[np.ndarray]:
        """The active front at ``t_s``: runs (N, 2) of (row, column) cells along the burnt area's outer
        outline where it is active, in order."""
        burnt, active = self.active(t_s)
        return [uv[:, ::-1].astype(int) for uv in outline_runs(burnt, active, min_points=4)]

    def front_lines(self, t_s: float) -> list[np.ndarray]:
        """The active front at ``t_s``: polylines (N, 2) east, north along the burnt area's outline,
        smoothed over ``smooth_m`` and resampled every half cell (the raster's staircase is not the
        front's shape, nor should it weigh a ragged stretch more than a straight one)."""
        window = int(round(self.smooth_m / self.grid.resolution_m)) | 1
        return [smooth_polyline(self.grid.to_ground(run.astype(np.float64)), window, self.grid.resolution_m / 2)
                for run in self.front_runs(t_s)]

    def front_enu_m(self, t_s: float) -> np.ndarray:
        """(N, 2) east, north of the points of the front's lines."""
        lines = self.front_lines(t_s)
        return np.vstack(lines) if lines else np.zeros((0, 2))

    def cells_of(self, points_enu_m: np.ndarray) -> np.ndarray:
        """(N, 2) (row, column) of ground points (N, 2), clipped to the raster."""
        return np.clip(self.grid.to_cells(points_enu_m), 0, np.array(self.grid.shape) - 1)

    def burnt_polygon(self, t_s: float) -> np.ndarray:
        """Exterior ring (N, 2) east, north of the largest burnt region (empty when nothing burnt)."""
        contours, _ = cv2.findContours(self.burnt(t_s).astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        if not contours:
            return np.zeros((0, 2))
        ring = max(contours, key=cv2.contourArea)[:, 0, ::-1].astype(np.float64)
        return self.grid.to_ground(np.vstack([ring, ring[:1]]))

    def rate_of_spread(self, t_s: float, dt_s: float = 20.0, lines: list[np.ndarray] | None = None) -> np.ndarray:
        """(N,) m/s at the active front's points (``lines``: :meth:`front_lines` of ``t_s``, if at hand) whose
        advance since ``t_s - dt_s`` was watched: the distance to the burnt area then, over ``dt_s``, where
        no ground out of view then was nearer."""
        lines = self.front_lines(t_s) if lines is None else lines
        cells = self.cells_of(np.vstack(lines) if lines else np.zeros((0, 2)))
        before = self.burnt(t_s - dt_s)
        if len(cells) == 0 or not before.any():
            return np.zeros(0)
        r = self.grid.resolution_m
        to_burnt = cv2.distanceTransform((~before).astype(np.uint8), cv2.DIST_L2, 5) * r
        to_unseen = cv2.distanceTransform(self.viewed(t_s - dt_s).astype(np.uint8), cv2.DIST_L2, 5) * r
        d_burnt, d_unseen = (a[cells[:, 0], cells[:, 1]] for a in (to_burnt, to_unseen))
        return d_burnt[d_burnt < d_unseen] / dt_s

    def base_width(self, t_s: float, now_s: float = 2.0, lines: list[np.ndarray] | None = None) -> float | None:
        """Metres: the area seen flaming within ``now_s`` before ``t_s``, over the active front's length
        (``lines``: :meth:`front_lines` of ``t_s``, if at hand; None without a front)."""
        lines = self.front_lines(t_s) if lines is None else lines
        if not lines:
            return None
        on_fire = (self._latest("flaming_s") >= t_s - now_s) & self.burnt(t_s)
        length_m = sum(float(np.linalg.norm(np.diff(line, axis=0), axis=1).sum()) for line in lines)
        return float(on_fire.sum()) * self.grid.resolution_m ** 2 / length_m if length_m > 0 else None
