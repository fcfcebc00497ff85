"""The fire on a ground raster, from every observation: the burnt area, the active front and its rate
of spread (the core of the Event Monitoring Service).

Each observation (a fire mask and its frame's ground homography) is warped onto a raster of the
ground (ENU metres, ``resolution_m`` cells). A cell remembers when it was first seen on fire and
when last, and when it was last seen in view without fire; the burnt area at t is every cell
first seen on fire by t; the active front is where cells the fire reached within ``active_s``
meet ground seen unburnt within ``active_s`` (not the edge of a camera's view, nor an edge where
the fire stopped). The rate of spread at a front cell is its distance to the burnt area of
``dt_s`` earlier divided by ``dt_s`` (the front's advance along its normal).

Pure numpy/OpenCV.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np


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


class FireMap:
    """What the observations have shown of the fire on ``grid``."""

    def __init__(self, grid: GroundGrid, active_s: float = 10.0) -> None:
        self.grid = grid
        self.active_s = active_s
        self.first_s = np.full(grid.shape, np.inf, np.float32)     # first seen on fire
        self.last_s = np.full(grid.shape, -np.inf, np.float32)     # last seen on fire
        self.clear_s = np.full(grid.shape, -np.inf, np.float32)    # last seen in view and not on fire
        self.viewed_s = np.full(grid.shape, np.inf, np.float32)    # first seen in view at all

    def add(self, mask: np.ndarray, H_ground_from_image: np.ndarray, t_s: float) -> int:
        """Add one observation: ``mask`` (H, W) bool of fire pixels; returns the cells it put on fire."""
        rows, cols = self.grid.shape
        H = np.linalg.inv(self.grid.G_ground_from_raster) @ np.asarray(H_ground_from_image, np.float64)
        on_fire = cv2.warpPerspective(mask.astype(np.uint8), H, (cols, rows), flags=cv2.INTER_NEAREST) > 0
        in_view = cv2.warpPerspective(np.ones(mask.shape, np.uint8), H, (cols, rows), flags=cv2.INTER_NEAREST) > 0
        self.clear_s[in_view & ~on_fire] = t_s
        self.viewed_s[in_view] = np.minimum(self.viewed_s[in_view], t_s)
        self.first_s[on_fire] = np.minimum(self.first_s[on_fire], t_s)
        self.last_s[on_fire] = np.maximum(self.last_s[on_fire], t_s)
        return int(on_fire.sum())

    def burnt(self, t_s: float) -> np.ndarray:
        """Cells (rows, cols) bool first seen on fire by ``t_s``."""
        return self.first_s <= t_s

    def front_cells(self, t_s: float) -> np.ndarray:
        """(N, 2) (row, column) of the active front at ``t_s``: cells the fire reached within ``active_s``
        next to ground seen unburnt within ``active_s`` (not the edge of what a camera saw, nor an edge
        where the fire stopped: the plot's boundary, a break)."""
        burnt = self.burnt(t_s)
        recent = t_s - self.active_s
        clear = ((self.clear_s >= recent) & ~burnt).astype(np.uint8)
        beside_clear = cv2.dilate(clear, np.ones((3, 3), np.uint8)) > 0
        return np.argwhere(burnt & (self.first_s >= recent) & beside_clear)

    def front_enu_m(self, t_s: float) -> np.ndarray:
        """(N, 2) east, north of the active front's cells."""
        return self.grid.to_ground(self.front_cells(t_s))

    def rate_of_spread(self, t_s: float, dt_s: float = 20.0) -> np.ndarray:
        """(N,) m/s at active front cells: the distance to the burnt area ``dt_s`` earlier / ``dt_s``, where
        that nearest earlier burnt ground was itself seen as front then (else the earlier front was out of
        view, and the distance would be to wherever the view began)."""
        cells = self.front_cells(t_s)
        earlier = self.front_cells(t_s - dt_s)
        before = self.burnt(t_s - dt_s)
        if len(cells) == 0 or len(earlier) == 0:
            return np.zeros(0)
        r = self.grid.resolution_m
        to_burnt = cv2.distanceTransform((~before).astype(np.uint8), cv2.DIST_L2, 5) * r
        line = np.full(self.grid.shape, 255, np.uint8)
        line[earlier[:, 0], earlier[:, 1]] = 0
        to_front = cv2.distanceTransform(line, cv2.DIST_L2, 5) * r
        d_burnt, d_front = (a[cells[:, 0], cells[:, 1]] for a in (to_burnt, to_front))
        return d_burnt[d_front <= d_burnt + 2 * r] / dt_s
