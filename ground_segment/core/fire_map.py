"""The fire on a ground raster, from every observation: the burnt area, the active front and its rate
of spread (the core of the Event Monitoring Service).

Each observation (its view and fire outlined on the ground, or a fire mask and its frame's ground
homography) is put on a raster of the ground (ENU metres, ``resolution_m`` cells), one layer per source
(a UAV). A cell remembers, per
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
from typing import NamedTuple

import cv2
import numpy as np

from aiip_core.georef import ground_per_pixel
from geometry.outline import outline_runs, smooth_polyline
from ground_segment.core.masked import copy_where, set_where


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

    def to_raster(self, points_enu_m: np.ndarray) -> np.ndarray:
        """(N, 2) raster (u, v), in cells, of ground points (N, 2) east, north (cell centres at integers)."""
        uv1 = np.column_stack([np.asarray(points_enu_m, np.float64), np.ones(len(points_enu_m))]) \
            @ np.linalg.inv(self.G_ground_from_raster).T
        return uv1[:, :2] / uv1[:, 2:]

    def to_cells(self, points_enu_m: np.ndarray) -> np.ndarray:
        """(N, 2) (row, column) of the cells ground points (N, 2) east, north fall in (maybe off the raster)."""
        return np.round(self.to_raster(points_enu_m)[:, ::-1]).astype(int)


def _singular_ratio(J: np.ndarray) -> np.ndarray:
    """(N,) the smaller singular value of each 2×2 of J (N, 2, 2) over the larger (0 for a null one), in
    closed form: σ² = (S ± √(S² − 4 det²)) / 2 with S the sum of the squared entries."""
    a, b, c, d = J[:, 0, 0], J[:, 0, 1], J[:, 1, 0], J[:, 1, 1]
    total = a * a + b * b + c * c + d * d
    det = np.abs(a * d - b * c)
    spread = np.sqrt(np.maximum(total * total - 4 * det * det, 0.0))
    larger = np.sqrt(0.5 * (total + spread))
    return np.where(larger > 1e-12, det / np.maximum(larger * larger, 1e-24), 0.0)


def view_steepness(H_ground_from_image: np.ndarray, shape: tuple[int, int], step_px: int = 16) -> np.ndarray:
    """(H, W) float32: the sine of the view's elevation over the ground at each pixel, from the
    homography alone: a pixel's ground footprint is stretched along the line of sight by
    1 / sin(elevation) (the ratio of the singular values of d ground / d pixel); at least 1e-3."""
    h, w = shape
    xs, ys = np.meshgrid(np.arange(0, w + step_px, step_px, dtype=np.float64),
                         np.arange(0, h + step_px, step_px, dtype=np.float64))
    J = ground_per_pixel(np.asarray(H_ground_from_image, np.float64), np.column_stack([xs.ravel(), ys.ravel()]))
    coarse = _singular_ratio(J).reshape(xs.shape).astype(np.float32)
    fine = cv2.resize(coarse, (xs.shape[1] * step_px, xs.shape[0] * step_px), interpolation=cv2.INTER_LINEAR)
    return np.maximum(fine[:h, :w], 1e-3)


STEEPNESS_STEP = 8
"""Cells between the points where :func:`cell_steepness` evaluates the view's steepness (it is smooth)."""


def cell_steepness(H_ground_from_image: np.ndarray, G_ground_from_raster: np.ndarray,
                   box: tuple[int, int, int, int], step: int = STEEPNESS_STEP) -> np.ndarray:
    """(rows, cols) float32 over the raster cells of ``box`` (u0, v0, u1, v1): the sine of the view's
    elevation at each cell, as :func:`view_steepness` gives it at the pixel that sees the cell, from the
    homography alone (evaluated every ``step`` cells, interpolated between); at least 1e-3."""
    u0, v0, u1, v1 = box
    # cv2.resize puts coarse sample k at fine k * step + (step - 1) / 2: the samples are taken there
    centre = (step - 1) / 2
    us = u0 + centre + np.arange(0, -(-(u1 - u0) // step), dtype=np.float64) * step
    vs = v0 + centre + np.arange(0, -(-(v1 - v0) // step), dtype=np.float64) * step
    uu, vv = np.meshgrid(us, vs)
    ground = np.column_stack([uu.ravel(), vv.ravel(), np.ones(uu.size)]) @ G_ground_from_raster.T
    pixels = ground @ np.linalg.inv(H_ground_from_image).T
    with np.errstate(divide="ignore", invalid="ignore"):
        pixels = pixels[:, :2] / pixels[:, 2:]
        coarse = _singular_ratio(ground_per_pixel(H_ground_from_image, np.nan_to_num(pixels)))
    coarse = np.nan_to_num(coarse, nan=1e-3).reshape(uu.shape).astype(np.float32)
    fine = cv2.resize(coarse, (len(us) * step, len(vs) * step), interpolation=cv2.INTER_LINEAR)
    return np.maximum(fine[:v1 - v0, :u1 - u0], 1e-3)


FILL_SHIFT = 4
"""Polygons are filled with vertices in sixteenths of a (fine) cell."""


def _filled(rings: list[np.ndarray], shape: tuple[int, int]) -> np.ndarray:
    """(rows, cols) bool: the cells near the rings (K, 2) (u, v), even-odd: OpenCV fills a cell whose centre is
    inside or within half a cell of an edge (a view's edge, where half a cell does not matter)."""
    out = np.zeros(shape, np.uint8)
    polygons = [np.round(ring * (1 << FILL_SHIFT)).astype(np.int32) for ring in rings if len(ring) >= 3]
    if polygons:
        cv2.fillPoly(out, polygons, 1, lineType=cv2.LINE_8, shift=FILL_SHIFT)
    return out.astype(bool)


def _shrunk(convex: np.ndarray, by: float) -> np.ndarray:
    """A convex polygon (K, 2) with every edge moved ``by`` inwards (its vertices where the moved edges meet);
    (0, 2) when nothing is left."""
    ring = convex if _signed_area(convex) > 0 else convex[::-1]
    edges = np.roll(ring, -1, axis=0) - ring
    lengths = np.linalg.norm(edges, axis=1)
    keep = lengths > 1e-9
    ring, edges, lengths = ring[keep], edges[keep], lengths[keep]
    if len(ring) < 3:
        return np.zeros((0, 2))
    inward = np.column_stack([-edges[:, 1], edges[:, 0]]) / lengths[:, None]   # left of each edge (counter-clockwise)
    starts = ring + by * inward
    out = []
    for i in range(len(ring)):
        j = (i - 1) % len(ring)                      # the edge before i meets edge i at vertex i
        a, da, b, db = starts[j], edges[j], starts[i], edges[i]
        cross = da[0] * db[1] - da[1] * db[0]
        if abs(cross) < 1e-12:
            out.append(b)
            continue
        t = ((b - a)[0] * db[1] - (b - a)[1] * db[0]) / cross
        out.append(a + t * da)
    shrunk = np.array(out)
    return shrunk if _signed_area(shrunk) > 0 else np.zeros((0, 2))


def _signed_area(ring: np.ndarray) -> float:
    x, y = ring[:, 0], ring[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def _centres_inside(rings: list[np.ndarray], shape: tuple[int, int]) -> np.ndarray:
    """(rows, cols) bool: the cells whose centre lies inside the rings (K, 2) (u, v), even-odd, within a sixth
    of a cell: filled three times finer over the rings' box, each cell read at its centre's fine cell (so a
    speck smaller than a cell between the centres is not a cell on fire, as when a mask is sampled at them)."""
    out = np.zeros(shape, bool)
    rings = [ring for ring in rings if len(ring) >= 3]
    if not rings:
        return out
    points = np.vstack(rings)
    u0, v0 = np.maximum(np.floor(points.min(axis=0)).astype(int), 0)
    u1, v1 = np.minimum(np.ceil(points.max(axis=0)).astype(int) + 1, (shape[1], shape[0]))
    if u1 <= u0 or v1 <= v0:
        return out
    fine = _filled([(ring - (u0, v0)) * 3 + 1 for ring in rings], (3 * (v1 - v0), 3 * (u1 - u0)))
    out[v0:v1, u0:u1] = fine[1::3, 1::3]
    return out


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


@dataclass(frozen=True)
class Withheld:
    """A region the sources' vote put on fire that the evidence does not carry: ``status`` is
    ``"unconfirmed"`` (fire to the eye of too few UAVs, no infrared camera has seen it hot) or
    ``"rejected"`` (an infrared camera saw it cold, or DACLE rejected the alarm there: ``alarm_id``);
    ``ring_enu_m`` (N, 2) its exterior, east, north."""

    status: str
    reason: str
    ring_enu_m: np.ndarray
    area_m2: float
    alarm_id: str | None = None


@dataclass(frozen=True)
class RuledOut:
    """Where DACLE rejected an alarm (or, ``pending``, is still confirming it) at ``since_s`` (seconds of
    the map) and why: ``cells`` (rows, cols) bool of the raster window ``box``. An infrared camera seeing
    a cell fire-hot after ``since_s`` lets it back in (the look on which DACLE confirms or re-opens)."""

    cells: np.ndarray
    box: tuple[slice, slice]
    since_s: float
    reason: str
    pending: bool = False


class _Judgement(NamedTuple):
    voted: np.ndarray       # (rows, cols) bool: the sources' vote
    eyes: np.ndarray        # (rows, cols) int16: how many sources saw fire there
    ruled_out: np.ndarray   # (rows, cols) bool: held out by DACLE's verdicts
    carried: np.ndarray     # (rows, cols) bool: the vote the evidence carries
    burnt: np.ndarray       # (rows, cols) bool: that, opened


MAX_RULED_OUT = 256
"""DACLE's held alarms kept (rejected or not yet confirmed; the oldest are forgotten beyond this)."""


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
                 smooth_m: float = 2.0, veto_s: float = 30.0, visual_quorum: int = 2,
                 grow_from_evidence: bool = True) -> None:
        self.grid = grid
        self.grow_from_evidence = grow_from_evidence
        self.smooth_m = smooth_m
        self.active_s = active_s
        self.flaming_reach_m = flaming_reach_m
        self.veto_s = veto_s
        self.visual_quorum = visual_quorum
        self.layers: dict[str, Layer] = {}
        self.visual_first_s = np.full(grid.shape, np.inf, np.float32)   # first seen on fire by a visual camera
        self.hot_first_s = np.full(grid.shape, np.inf, np.float32)      # first seen fire-hot by an infrared one
        self.hot_last_s = np.full(grid.shape, -np.inf, np.float32)      # last seen fire-hot
        self.ruled_out: dict[str, RuledOut] = {}      # DACLE's rejected and not yet confirmed alarms, by id
        self.vetoed = np.zeros(grid.shape, bool)      # seen cold by an infrared camera soon after a visual claim
        self._judged: dict[float, _Judgement] = {}    # of the reports since the last observation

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
        return self._take(box, on_fire, steep, t_s, source, flaming, infrared)

    def add_outlines(self, view_enu_m: np.ndarray, fire_outlines_enu_m: list[np.ndarray],
                     H_ground_from_image: np.ndarray, t_s: float, source: str = "", flaming: bool = True,
                     infrared: bool = False) -> int:
        """As :meth:`add`, from what the frame shows and its fire, already on the ground: ``view_enu_m``
        (K, 2), the ground in view, and ``fire_outlines_enu_m`` the outlines of its fire (holes among them,
        even-odd), both east, north m; nothing decoded or warped (the view's steepness at each cell comes
        from the homography, on a grid of ``STEEPNESS_STEP`` cells)."""
        if len(view_enu_m) < 3:
            return 0
        def to_raster(points_enu_m: np.ndarray) -> np.ndarray:      # held within ±1e6 cells (the horizon)
            return np.clip(self.grid.to_raster(points_enu_m), -1e6, 1e6)

        view = to_raster(view_enu_m)
        rows, cols = self.grid.shape
        u0, v0 = np.maximum(np.floor(view.min(axis=0)).astype(int), 0)
        u1, v1 = np.minimum(np.ceil(view.max(axis=0)).astype(int) + 1, (cols, rows))
        if u1 <= u0 or v1 <= v0:
            return 0
        origin = np.array([u0, v0], np.float64)
        size = (v1 - v0, u1 - u0)
        in_view = _filled([_shrunk(view - origin, 0.5)], size)    # OpenCV's half cell outside, taken back
        on_fire = _centres_inside([to_raster(ring) - origin for ring in fire_outlines_enu_m], size) & in_view
        steep = cell_steepness(np.asarray(H_ground_from_image, np.float64), self.grid.G_ground_from_raster,
                               (u0, v0, u1, v1))
        steep[~in_view] = 0.0
        return self._take((u0, v0, u1, v1), on_fire, steep, t_s, source, flaming, infrared)

    def _take(self, box: tuple[int, int, int, int], on_fire: np.ndarray, steep: np.ndarray, t_s: float,
              source: str, flaming: bool, infrared: bool) -> int:
        """Put one observation's cells of ``box`` (u0, v0, u1, v1) on the map: ``on_fire`` (rows, cols) bool
        and ``steep`` (rows, cols) float32, the view's steepness where the cell is in view, else 0."""
        u0, v0, u1, v1 = box
        in_view = steep > 0
        layer = self.layer(source)
        self._judged.clear()
        window = np.s_[v0:v1, u0:u1]
        clear, first, flaming_s, viewed, steepness = (a[window] for a in (
            layer.clear_s, layer.first_s, layer.flaming_s, layer.viewed_s, layer.steepness))
        copy_where(steep, in_view, steepness)
        set_where(clear, t_s, in_view & ~on_fire)
        copy_where(np.minimum(viewed, t_s), in_view, viewed)
        copy_where(np.minimum(first, t_s), on_fire, first)
        if flaming:
            set_where(flaming_s, t_s, on_fire)
        visual_first, hot_first, hot_last, vetoed = (a[window] for a in (
            self.visual_first_s, self.hot_first_s, self.hot_last_s, self.vetoed))
        if infrared:
            copy_where(np.minimum(hot_first, t_s), on_fire, hot_first)
            copy_where(np.maximum(hot_last, t_s), on_fire, hot_last)
            set_where(vetoed.view(np.uint8), 0, on_fire)
            cold = in_view & ~on_fire & (visual_first <= t_s) & (t_s <= visual_first + self.veto_s)
            if self.veto_s > 0:
                set_where(vetoed.view(np.uint8), 1, cold & ~(hot_first <= t_s))
        else:
            copy_where(np.minimum(visual_first, t_s), on_fire, visual_first)
        return int(np.count_nonzero(on_fire))

    def add_points(self, points_enu_m: np.ndarray, t_s: float, source: str = "") -> int:
        """Put ground points (N, 2) on fire at ``t_s`` (flame bases: the front itself, which the flames
        standing on it hide from the camera); returns how many fell on the raster."""
        cells = self.grid.to_cells(points_enu_m)
        cells = cells[((cells >= 0) & (cells < self.grid.shape)).all(axis=1)]
        v, u = cells[:, 0], cells[:, 1]
        layer = self.layer(source)
        self._judged.clear()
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
        steeper view. Of that vote, the cells the evidence carries (:meth:`judge`)."""
        return self.judge(t_s).burnt

    def judge(self, t_s: float) -> _Judgement:
        """The vote at ``t_s`` and what the evidence makes of it: a voted cell burns where an infrared
        camera saw it fire-hot, or where ``visual_quorum`` sources saw fire and no infrared camera saw it
        cold (``vetoed``); with ``grow_from_evidence``, also any voted cell that touches such fire (fire
        spreads from fire: the edge one UAV alone sees goes with the fire behind it, and ground an
        infrared camera once saw cold burns when that fire reaches it; an isolated thing of fire colour
        does not); never where DACLE rejected an alarm or is still confirming one (unless an infrared
        camera saw it hot since). A report asks for the same times several times: the answer is kept
        until the next observation or ruling."""
        if t_s not in self._judged:
            voted, eyes = self._vote(t_s)
            ruled_out = self._ruled_out()
            hot = self.hot_first_s <= t_s
            agreed = (eyes >= self.visual_quorum) & ~self.vetoed       # fire to the eye alone: several, never cold
            carried = voted & (hot | agreed) & ~ruled_out
            if self.grow_from_evidence and carried.any():
                count, labels = cv2.connectedComponents((voted & ~ruled_out).astype(np.uint8), connectivity=8)
                touching = np.zeros(count, bool)
                touching[labels[carried]] = True                # never the background: carried is claimed
                carried = touching[labels]
            burnt = cv2.morphologyEx(carried.astype(np.uint8), cv2.MORPH_OPEN, SMOOTH) > 0
            self._judged[t_s] = _Judgement(voted, eyes, ruled_out, carried, burnt)
        return self._judged[t_s]

    def _vote(self, t_s: float) -> tuple[np.ndarray, np.ndarray]:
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
        return voted, fire

    # -- DACLE's verdicts -------------------------------------------------------

    def rule_out(self, alarm_id: str, outline_enu_m: np.ndarray, since_s: float, reason: str,
                 margin_m: float = 2.0, pending: bool = False) -> None:
        """Hold the ground of a rejected alarm (``pending``: one DACLE is still confirming) out of the
        fire: inside its outline (N, 2) east, north m (around its points, when fewer than three),
        widened by ``margin_m``."""
        rows, cols = self.grid.shape
        canvas = np.zeros((rows, cols), np.uint8)
        cells = self.grid.to_cells(np.asarray(outline_enu_m, np.float64).reshape(-1, 2))[:, ::-1].astype(np.int32)
        if len(cells) >= 3:
            cv2.fillPoly(canvas, [cells], 1)
        else:
            for u, v in cells:
                cv2.circle(canvas, (int(u), int(v)), 0, 1, -1)
        reach = 2 * int(np.ceil(margin_m / self.grid.resolution_m)) + 1
        canvas = cv2.dilate(canvas, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (reach, reach)))
        v, u = np.nonzero(canvas)
        self.rule_in(alarm_id)
        if not len(v):
            return                                                  # off the raster
        box = np.s_[v.min():v.max() + 1, u.min():u.max() + 1]
        self.ruled_out[alarm_id] = RuledOut(canvas[box] > 0, box, since_s, reason, pending)
        while len(self.ruled_out) > MAX_RULED_OUT:
            del self.ruled_out[min(self.ruled_out, key=lambda key: self.ruled_out[key].since_s)]

    def rule_in(self, alarm_id: str) -> None:
        """Forget DACLE's hold on ``alarm_id`` (it confirmed it)."""
        self.ruled_out.pop(alarm_id, None)
        self._judged.clear()

    def _held(self, ruling: RuledOut) -> np.ndarray:
        """The cells of a ruling's window (bool) it still holds out: those no infrared camera saw hot since."""
        return ruling.cells & ~(self.hot_last_s[ruling.box] > ruling.since_s)

    def _ruled_out(self) -> np.ndarray:
        """Cells (rows, cols) bool held out by DACLE's verdicts."""
        out = np.zeros(self.grid.shape, bool)
        for ruling in self.ruled_out.values():
            out[ruling.box] |= self._held(ruling)
        return out

    def withheld(self, t_s: float, min_area_m2: float = 1.0, most: int = 32) -> list[Withheld]:
        """The regions of at least ``min_area_m2`` that the vote put on fire at ``t_s`` and the evidence
        does not carry, largest first (at most ``most``), each with its status and reason."""
        judgement = self.judge(t_s)
        left = judgement.voted & ~judgement.carried
        cell_m2 = self.grid.resolution_m ** 2
        kinds: list[tuple[np.ndarray, str, str, str | None]] = []
        for alarm_id, ruling in self.ruled_out.items():
            verdict = ("unconfirmed", "is confirming") if ruling.pending else ("rejected", "rejected")
            held = np.zeros(self.grid.shape, bool)
            held[ruling.box] = self._held(ruling)
            kinds.append((judgement.voted & held, verdict[0],
                          f"DACLE {verdict[1]} alarm {alarm_id}: {ruling.reason}", alarm_id))
        free = ~judgement.ruled_out
        kinds.append((left & self.vetoed & free, "rejected",
                      f"an infrared camera saw it cold within {self.veto_s:g} s of its first sighting by eye", None))
        kinds.append((left & ~self.vetoed & (judgement.eyes < self.visual_quorum) & free, "unconfirmed", "", None))
        regions = []
        for cells, status, reason, alarm_id in kinds:
            for box, region in self._regions(cells, min_area_m2):
                if status == "unconfirmed" and alarm_id is None:
                    eyes = int(judgement.eyes[box][region].max())
                    reason = (f"fire to the eye of {eyes} UAV{'s' * (eyes != 1)} ({self.visual_quorum} needed); "
                              "no infrared camera has seen it fire-hot")
                regions.append(Withheld(status, reason, self._ring(box, region), float(region.sum()) * cell_m2,
                                        alarm_id))
        return sorted(regions, key=lambda r: -r.area_m2)[:most]

    def _regions(self, cells: np.ndarray, min_area_m2: float) -> list[tuple[tuple[slice, slice], np.ndarray]]:
        """The connected regions of ``cells`` (rows, cols) bool, opened, of at least ``min_area_m2``, largest
        first: each its raster window and its cells (bool) in that window."""
        opened = cv2.morphologyEx(cells.astype(np.uint8), cv2.MORPH_OPEN, SMOOTH)
        count, labels, stats, _ = cv2.connectedComponentsWithStats(opened, connectivity=8)
        min_cells = min_area_m2 / self.grid.resolution_m ** 2
        found = []
        for label in sorted(range(1, count), key=lambda k: -stats[k, cv2.CC_STAT_AREA]):
            if stats[label, cv2.CC_STAT_AREA] < min_cells:
                break
            u, v, w, h = (int(stats[label, k]) for k in (cv2.CC_STAT_LEFT, cv2.CC_STAT_TOP, cv2.CC_STAT_WIDTH,
                                                          cv2.CC_STAT_HEIGHT))
            box = np.s_[v:v + h, u:u + w]
            found.append((box, labels[box] == label))
        return found

    def _ring(self, box: tuple[slice, slice], region: np.ndarray) -> np.ndarray:
        """Exterior ring (N, 2) east, north, closed, of a region (bool) in the raster window ``box``."""
        contours, _ = cv2.findContours(region.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        ring = max(contours, key=cv2.contourArea)[:, 0, ::-1].astype(np.float64) + (box[0].start, box[1].start)
        return self.grid.to_ground(np.vstack([ring, ring[:1]]))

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

    def burnt_rings(self, t_s: float, min_area_m2: float = 1.0, most: int = 64) -> list[np.ndarray]:
        """Exterior rings (N, 2) east, north of the burnt regions of at least ``min_area_m2`` (the fire
        and any spot fire apart from it), largest first, at most ``most``."""
        return [self._ring(box, region) for box, region in self._regions(self.burnt(t_s), min_area_m2)[:most]]

    def burnt_polygon(self, t_s: float) -> np.ndarray:
        """Exterior ring (N, 2) east, north of the largest burnt region (empty when nothing burnt)."""
        rings = self.burnt_rings(t_s, 0.0, 1)
        return rings[0] if rings else np.zeros((0, 2))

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
