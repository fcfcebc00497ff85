"""The ground that cameras look at: a plane, or a terrain (an elevation grid), and where rays meet it.

Both are in the mission's local ENU frame (metres). A :class:`Plane` is ``up = up_m + slope · (east,
north)``; an :class:`Elevation` is a grid of heights (north up, ``NaN`` where there is no data) sampled
bilinearly. ``intersect`` finds, for rays from one camera centre, the first point where each meets the
ground within ``max_range_m`` (the horizontal distance), or says why not: at or above the horizon, beyond
the range, over a hole of the terrain model, off its edge.

Pure numpy. Reading elevation files (GeoTIFF, LAS/LAZ) is :mod:`geometry.dem`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from bbcs.messages import TerrainModel

DEFAULT_RANGE_M = 5000.0
"""How far (horizontally) a pixel's ground point may lie from the camera before it is refused."""

HIT, SKY, BEYOND, NO_DATA = 0, 1, 2, 3
"""Why a ray has (HIT) or has not a ground point."""
REASONS = {SKY: "looks at or above the horizon", BEYOND: "meets the ground beyond the range",
           NO_DATA: "meets the terrain where the terrain model has no data"}


@dataclass(frozen=True)
class Plane:
    """``up = up_m + slope[0] * east + slope[1] * north`` (slopes dimensionless: metres up per metre)."""

    up_m: float = 0.0
    slope: tuple[float, float] = (0.0, 0.0)

    def height_at(self, east_north_m: np.ndarray) -> np.ndarray:
        """Up (N,) m at ground points (N, 2)."""
        p = np.asarray(east_north_m, np.float64).reshape(-1, 2)
        return self.up_m + p[:, 0] * self.slope[0] + p[:, 1] * self.slope[1]

    @property
    def flat(self) -> bool:
        return self.slope == (0.0, 0.0)

    def intersect(self, origin_m: np.ndarray, directions: np.ndarray, max_range_m: float = DEFAULT_RANGE_M
                  ) -> tuple[np.ndarray, np.ndarray]:
        """Ground points (N, 3) where rays from ``origin_m`` (3,) along ``directions`` (N, 3) meet the plane
        (NaN where they do not), and why not (N,) (:data:`HIT`, :data:`SKY`, :data:`BEYOND`)."""
        o = np.asarray(origin_m, np.float64)
        d = np.asarray(directions, np.float64).reshape(-1, 3)
        normal = np.array([-self.slope[0], -self.slope[1], 1.0])       # up - slope · en = up_m
        height = o @ normal - self.up_m                                 # > 0: above the plane
        towards = d @ normal                                            # < 0: going down to it
        with np.errstate(divide="ignore", invalid="ignore"):
            t = -height / towards
        points = o + t[:, None] * d
        why = np.full(len(d), HIT)
        why[~(towards < -1e-9 * np.linalg.norm(d, axis=1)) | (t <= 0) | (height <= 0)] = SKY
        reach = np.linalg.norm(points[:, :2] - o[:2], axis=1)
        why[(why == HIT) & ~(reach <= max_range_m)] = BEYOND
        points[why != HIT] = np.nan
        return points, why

    def normal_at(self, east_north_m: np.ndarray) -> np.ndarray:
        """The ground's unit normal (N, 3) at ground points (N, 2)."""
        n = np.array([-self.slope[0], -self.slope[1], 1.0])
        return np.tile(n / np.linalg.norm(n), (len(np.asarray(east_north_m).reshape(-1, 2)), 1))


@dataclass(frozen=True)
class Elevation:
    """Heights ``up_m`` (H, W) float32 over a north-up grid: cell (row, col) centred at ``east = east_min_m
    + (col + 0.5) * resolution_m``, ``north = north_max_m - (row + 0.5) * resolution_m``; NaN: no data.
    ``source`` says where it came from (a file, a scenario)."""

    up_m: np.ndarray
    east_min_m: float
    north_max_m: float
    resolution_m: float
    source: str = ""
    _finite: float = field(default=0.0, init=False, repr=False)       # the highest height
    _steepest: float = field(default=0.0, init=False, repr=False)     # the steepest slope between cells
    _nearest_known: np.ndarray = field(default=None, init=False, repr=False)   # (H, W): the nearest data's height

    def __post_init__(self) -> None:
        if self.up_m.ndim != 2 or min(self.up_m.shape) < 2:
            raise ValueError(f"{self.source or 'elevation'}: the grid must be at least 2 x 2 cells")
        if not self.resolution_m > 0:
            raise ValueError(f"{self.source or 'elevation'}: the resolution must be positive")
        finite = np.isfinite(self.up_m)
        if not finite.any():
            raise ValueError(f"{self.source or 'elevation'}: no cell has a height")
        object.__setattr__(self, "_finite", float(np.nanmax(self.up_m)))
        with np.errstate(invalid="ignore"):
            slopes = [np.abs(np.diff(self.up_m, axis=a)) for a in (0, 1)]
            diagonal = np.abs(self.up_m[1:, 1:] - self.up_m[:-1, :-1]) / np.sqrt(2)
        steepest = max(float(np.nanmax(x)) if np.isfinite(x).any() else 0.0 for x in (*slopes, diagonal))
        object.__setattr__(self, "_steepest", steepest / self.resolution_m + 1e-3)
        object.__setattr__(self, "_nearest_known", _nearest_known(self.up_m, finite))

    @property
    def extent_m(self) -> tuple[float, float, float, float]:
        """(east_min, north_min, east_max, north_max) of the grid's cells."""
        h, w = self.up_m.shape
        return (self.east_min_m, self.north_max_m - h * self.resolution_m,
                self.east_min_m + w * self.resolution_m, self.north_max_m)

    def height_at(self, east_north_m: np.ndarray) -> np.ndarray:
        """Up (N,) m at ground points (N, 2), bilinear between cell centres; NaN off the grid or next to
        a cell without data."""
        p = np.asarray(east_north_m, np.float64).reshape(-1, 2)
        h, w = self.up_m.shape
        col = (p[:, 0] - self.east_min_m) / self.resolution_m - 0.5
        row = (self.north_max_m - p[:, 1]) / self.resolution_m - 0.5
        inside = (col >= 0) & (col <= w - 1) & (row >= 0) & (row <= h - 1)
        c0 = np.clip(np.floor(col), 0, w - 2).astype(int)
        r0 = np.clip(np.floor(row), 0, h - 2).astype(int)
        fc, fr = np.clip(col - c0, 0, 1), np.clip(row - r0, 0, 1)
        z = self.up_m
        value = ((1 - fr) * ((1 - fc) * z[r0, c0] + fc * z[r0, c0 + 1])
                 + fr * ((1 - fc) * z[r0 + 1, c0] + fc * z[r0 + 1, c0 + 1]))
        value[~inside] = np.nan
        return value

    def normal_at(self, east_north_m: np.ndarray) -> np.ndarray:
        """The terrain's unit normal (N, 3) at ground points (N, 2), from the heights a cell apart."""
        p = np.asarray(east_north_m, np.float64).reshape(-1, 2)
        r = self.resolution_m
        de = (self.height_at(p + [r, 0]) - self.height_at(p - [r, 0])) / (2 * r)
        dn = (self.height_at(p + [0, r]) - self.height_at(p - [0, r])) / (2 * r)
        n = np.column_stack([-de, -dn, np.ones(len(p))])
        return n / np.linalg.norm(n, axis=1, keepdims=True)

    def intersect(self, origin_m: np.ndarray, directions: np.ndarray, max_range_m: float = DEFAULT_RANGE_M
                  ) -> tuple[np.ndarray, np.ndarray]:
        """As :meth:`Plane.intersect`, on the terrain. Each ray advances by the largest step that cannot
        cross the terrain: its height above the ground over how fast the two may close (the ray's descent
        per metre plus the steepest slope of the grid); the step that first goes below the ground is
        bisected to a millimetre. A ray passes over a hole while it is higher than the nearest
        ground with data (photogrammetry leaves water without points, and water lies no higher than its
        shore); NO_DATA where it comes down into a hole, or leaves the grid, first."""
        o = np.asarray(origin_m, np.float64)
        d = np.asarray(directions, np.float64).reshape(-1, 3)
        n = len(d)
        points = np.full((n, 3), np.nan)
        why = np.full(n, BEYOND)
        below_origin = self.height_at(o[None, :2])[0]
        if np.isfinite(below_origin) and o[2] <= below_origin:
            why[:] = SKY                                       # the camera is under the terrain
            return points, why
        horizontal = np.linalg.norm(d[:, :2], axis=1)
        vertical = horizontal <= 1e-9 * np.linalg.norm(d, axis=1)
        per_m = np.where(vertical, 0.0, 1.0 / np.maximum(horizontal, 1e-12))   # ray parameter per horizontal metre
        descent = np.where(vertical, 0.0, -d[:, 2] * per_m)                       # metres down per horizontal metre
        for i in np.flatnonzero(vertical):                     # straight down (or up): where it meets, if at all
            ground = below_origin
            if d[i, 2] < 0 and np.isfinite(ground):
                points[i], why[i] = (o[0], o[1], ground), HIT
            else:
                why[i] = SKY if d[i, 2] >= 0 else NO_DATA
        active = ~vertical
        distance = np.zeros(n)
        previous = np.zeros(n)
        floor = 0.25 * self.resolution_m
        for _ in range(100_000):
            if not active.any():
                break
            at = o + (distance * per_m)[:, None] * d
            ground = self.height_at(at[:, :2])
            unknown = ~np.isfinite(ground)
            ground = np.where(unknown, self._ceiling_at(at[:, :2]), ground)
            hole = active & unknown & ((at[:, 2] <= ground) | ~self._covers(at[:, :2]))
            why[hole] = NO_DATA                                # low enough over a hole to meet what it hides
            active &= ~hole
            hit = active & (at[:, 2] <= ground)
            if hit.any():
                points[hit] = self._bisect(o, d[hit], previous[hit] * per_m[hit], distance[hit] * per_m[hit])
                why[hit] = HIT
            active &= ~hit
            climbing_away = active & (descent <= 0) & (at[:, 2] > self._finite)
            why[climbing_away] = SKY                           # level or rising, above every height: never meets it
            active &= ~climbing_away
            done = active & (distance >= max_range_m)
            why[done] = np.where(descent[done] > 0, BEYOND, SKY)
            active &= ~done
            gap = np.where(active, at[:, 2] - ground, 0.0)
            step = np.maximum(gap / (np.maximum(descent, 0.0) + self._steepest), floor)
            previous = np.where(active, distance, previous)
            distance = np.where(active, np.minimum(distance + step, np.maximum(max_range_m, distance)), distance)
        return points, why

    def _ceiling_at(self, east_north_m: np.ndarray) -> np.ndarray:
        """(N,) the height of the cell with data nearest each ground point (N, 2)'s cell."""
        h, w = self.up_m.shape
        p = np.asarray(east_north_m).reshape(-1, 2)
        col = np.clip(np.floor((p[:, 0] - self.east_min_m) / self.resolution_m), 0, w - 1).astype(int)
        row = np.clip(np.floor((self.north_max_m - p[:, 1]) / self.resolution_m), 0, h - 1).astype(int)
        return self._nearest_known[row, col]

    def _covers(self, east_north_m: np.ndarray) -> np.ndarray:
        """(N,) bool: ground points (N, 2) within the grid's extent."""
        e0, n0, e1, n1 = self.extent_m
        p = np.asarray(east_north_m).reshape(-1, 2)
        return (p[:, 0] >= e0) & (p[:, 0] <= e1) & (p[:, 1] >= n0) & (p[:, 1] <= n1)

    def _bisect(self, o: np.ndarray, d: np.ndarray, t_above: np.ndarray, t_below: np.ndarray) -> np.ndarray:
        """Where rays (N, 3) from ``o`` cross the terrain between parameters ``t_above`` and ``t_below`` (N,),
        to a millimetre: points (N, 3)."""
        t_above, t_below = t_above.copy(), t_below.copy()
        length = np.linalg.norm(d, axis=1)
        for _ in range(60):
            if ((t_below - t_above) * length < 1e-3).all():
                break
            mid = 0.5 * (t_above + t_below)
            p = o + mid[:, None] * d
            ground = self.height_at(p[:, :2])
            under = np.isfinite(ground) & (p[:, 2] <= ground)
            t_below = np.where(under, mid, t_below)
            t_above = np.where(under, t_above, mid)
        return o + t_below[:, None] * d


Ground = Plane | Elevation


def _nearest_known(heights: np.ndarray, known: np.ndarray) -> np.ndarray:
    """(H, W): each cell's height, or in a hole the height of the nearest cell with one."""
    if known.all():
        return heights
    import cv2

    _, label = cv2.distanceTransformWithLabels((~known).astype(np.uint8), cv2.DIST_L2, 5,
                                               labelType=cv2.DIST_LABEL_PIXEL)
    return heights.ravel()[np.flatnonzero(known.ravel())][label - 1]     # labels: the known cells in raster order


def refusal(why: int, range_m: float = DEFAULT_RANGE_M) -> str:
    """Why a pixel has no ground point, for the person who asked."""
    text = REASONS[why]
    return f"{text} ({range_m:g} m)" if why == BEYOND else text


def fitted_plane(points_enu_m: np.ndarray) -> Plane:
    """The least-squares plane ``up = a + b east + c north`` through ground points (N, 3), N >= 3."""
    p = np.asarray(points_enu_m, np.float64).reshape(-1, 3)
    A = np.column_stack([np.ones(len(p)), p[:, 0], p[:, 1]])
    (a, b, c), *_ = np.linalg.lstsq(A, p[:, 2], rcond=None)
    return Plane(float(a), (float(b), float(c)))


def from_message(model: TerrainModel) -> Ground:
    """The ground a :class:`bbcs.messages.TerrainModel` describes."""
    if model.heights_m is None:
        return Plane(float(model.up_m), (float(model.slope[0]), float(model.slope[1])))
    return Elevation(np.asarray(model.heights_m, np.float32), float(model.east_min_m), float(model.north_max_m),
                     float(model.resolution_m), model.source)


def to_message(ground: Ground, stamp_ns: int, source: str = "") -> TerrainModel:
    """A :class:`bbcs.messages.TerrainModel` of a ground."""
    if isinstance(ground, Plane):
        return TerrainModel(stamp_ns=stamp_ns, up_m=ground.up_m, slope=ground.slope, source=source)
    return TerrainModel(stamp_ns=stamp_ns, heights_m=ground.up_m, east_min_m=ground.east_min_m,
                        north_max_m=ground.north_max_m, resolution_m=ground.resolution_m, source=source or ground.source)
