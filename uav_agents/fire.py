"""The fire of a scenario at any time, from ForeFire's arrival-time map.

From the engine (:mod:`uav_agents.fire_engine`): the arrival time of the
front at every cell of the plot. From it: the burning band (arrived less
than the residence time ago), the burnt area, the front line, the rate of
spread (1 / |grad arrival|); from the rate of spread, Byram's fireline
intensity ``I = h w R`` (kW/m), Byram's flame length ``L = 0.0775 I^0.46``
(m), the flame's tilt in the wind ``tan θ = 1.4 U / sqrt(g L)`` (Nelson and
Adkins) and its height ``L cos θ``; and a temperature field for the infrared
channel.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import cv2
import numpy as np

from geometry.outline import outline_runs
from uav_agents.errors import ScenarioError
from uav_agents.fire_engine import SpreadInputs, arrival_map
from uav_agents.scenario import FireSpec

FUEL_INDEX = {"shrub": 141, "grass": 111, "litter": 121}
"""Scenario fuel names → rows of ForeFire's standard Rothermel fuel table."""

HEAT_CONTENT_KJ_KG = 18_000.0
FUEL_LOAD_KG_M2 = {"shrub": 1.8, "grass": 0.5, "litter": 1.0}
FRONT_BAND_S = 4.0
"""The front is the cells reached in this long before now, s."""
RESIDENCE_S = 40.0
FLAME_K = 1200.0
EMBER_K = 700.0
COOLING_S = 90.0
G = 9.81


@dataclass(frozen=True)
class FrontMetrics:
    """Fire behaviour along the front at one time (medians over front cells)."""

    rate_of_spread_mps: float
    intensity_kw_m: float
    flame_length_m: float
    flame_height_m: float
    flame_tilt_deg: float


class Fire:
    """Arrival-time map of a scenario's fire and everything derived from it."""

    def __init__(self, spec: FireSpec, duration_s: float, *, resolution_m: float = 0.25,
                 slope: tuple[float, float] = (0.0, 0.0)) -> None:
        """``slope``: the ground's rise per metre east and north (the fire runs faster uphill)."""
        if spec.fuel not in FUEL_INDEX:
            raise ScenarioError("fire.fuel", f"unknown fuel {spec.fuel!r}; known: {', '.join(FUEL_INDEX)}")
        self.spec = spec
        self.resolution_m = resolution_m
        blowing_to = np.radians(spec.wind_from_deg + 180.0)
        self.wind_enu_mps = np.array([np.sin(blowing_to), np.cos(blowing_to)]) * spec.wind_speed_mps
        inputs = SpreadInputs(plot_m=spec.plot_m, wind_u_mps=float(self.wind_enu_mps[0]),
                              wind_v_mps=float(self.wind_enu_mps[1]), fuel_index=FUEL_INDEX[spec.fuel],
                              ignition_line_m=spec.ignition_line_m, ignition_time_s=spec.ignition_time_s,
                              duration_s=duration_s, resolution_m=resolution_m,
                              slope=(float(slope[0]), float(slope[1])))
        self.arrival_s, self.engine_head_speed_mps = arrival_map(inputs)
        self.ros_mps = self._rate_of_spread()
        if spec.spot_fires:
            self.arrival_s = self._with_spot_fires(spec.spot_fires)
            self.ros_mps = self._rate_of_spread()

    def _with_spot_fires(self, spots) -> np.ndarray:
        """The arrival times with each spot fire burning outwards from where it landed at the main fire's
        brisk rate of spread (the 90th percentile of its cells': a young spot fire runs as a head fire
        would), until the main fire reaches the ground first. Ground the main fire never reaches stays
        unburnt."""
        arrival = self.arrival_s.copy()
        rows, cols = arrival.shape
        v, u = np.mgrid[0:rows, 0:cols]
        ground = self.grid_to_ground(np.column_stack([u.ravel(), v.ravel()])).reshape(rows, cols, 2)
        spreading = self.ros_mps[self.ros_mps > 0]
        speed = float(np.percentile(spreading, 90)) if spreading.size else 0.1
        for spot in spots:
            spotted = spot.time_s + np.linalg.norm(ground - np.asarray(spot.enu_m), axis=2) / speed
            np.minimum(arrival, np.where(np.isfinite(arrival), spotted, np.inf), out=arrival)
        return arrival

    # -- geometry -------------------------------------------------------------

    @property
    def G_ground_from_grid(self) -> np.ndarray:
        """3×3 map of grid pixels (u, v, 1) to ground (east, north, 1)."""
        e0, _, _, n1 = self.spec.plot_m
        r = self.resolution_m
        return np.array([[r, 0.0, e0 + 0.5 * r], [0.0, -r, n1 - 0.5 * r], [0.0, 0.0, 1.0]])

    def grid_to_ground(self, uv: np.ndarray) -> np.ndarray:
        pts = np.column_stack([uv, np.ones(len(uv))]) @ self.G_ground_from_grid.T
        return pts[:, :2]

    def ground_to_grid(self, east_north_m: np.ndarray) -> np.ndarray:
        pts = np.column_stack([east_north_m, np.ones(len(east_north_m))]) @ np.linalg.inv(self.G_ground_from_grid).T
        return pts[:, :2]

    # -- state at a time ----------------------------------------------------

    def burnt(self, t_s: float) -> np.ndarray:
        """Boolean grid: the front has passed (burning or burnt)."""
        return self.arrival_s <= t_s

    def burning(self, t_s: float) -> np.ndarray:
        return (self.arrival_s <= t_s) & (self.arrival_s > t_s - RESIDENCE_S)

    def front_lines(self, t_s: float) -> list[np.ndarray]:
        """The front at t: polylines (N, 2) east, north of the burnt area's outline inside the plot
        (the outline along the plot's edge left out, each run inside it a line of its own)."""
        mask = self.burnt(t_s)
        inner = np.zeros_like(mask)
        inner[1:-1, 1:-1] = True
        return [self.grid_to_ground(uv) for uv in outline_runs(mask, inner, min_points=2)]

    def burnt_polygon(self, t_s: float) -> np.ndarray | None:
        """Exterior ring (N, 2) east, north of the largest burnt region, or None."""
        mask = self.burnt(t_s).astype(np.uint8)
        contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        if not contours:
            return None
        biggest = max(contours, key=cv2.contourArea)
        return self.grid_to_ground(biggest[:, 0, :].astype(np.float64))

    def distance_to_burnt(self, point_enu_m, t_s: float) -> float:
        """Metres from a ground point (east, north) to the nearest cell the fire has reached by ``t_s``
        (inf before it has reached any)."""
        cells = np.argwhere(self.burnt(t_s))
        if len(cells) == 0:
            return float("inf")
        ground = self.grid_to_ground(cells[:, ::-1].astype(np.float64))
        return float(np.linalg.norm(ground - np.asarray(point_enu_m, np.float64), axis=1).min())

    def active_front(self, t_s: float, active_s: float = 10.0) -> np.ndarray:
        """Points (N, 2) east, north along the burnt area's outline where the fire arrived within
        ``active_s`` (the plot's surroundings count as unburnt): the truth for an estimated front."""
        pad = 2
        arrival = np.pad(self.arrival_s, pad, constant_values=np.inf)
        burnt = arrival <= t_s
        beside_unburnt = cv2.dilate((~burnt).astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
        runs = outline_runs(burnt, burnt & (arrival >= t_s - active_s) & beside_unburnt, min_points=2)
        return self.grid_to_ground(np.vstack(runs) - pad) if runs else np.zeros((0, 2))

    def advance(self, points_enu_m: np.ndarray, t_s: float, window_s: float) -> np.ndarray:
        """(N,) metres from each point to the area burnt ``window_s`` before ``t_s`` (the front's advance
        over the window, at points on the front at t); NaN before anything had burnt."""
        pad = int(np.ceil(50.0 / self.resolution_m))
        before = np.pad(self.arrival_s <= t_s - window_s, pad)
        if not before.any():
            return np.full(len(points_enu_m), np.nan)
        distance = cv2.distanceTransform((~before).astype(np.uint8), cv2.DIST_L2, 5) * self.resolution_m
        cells = np.round(self.ground_to_grid(points_enu_m)).astype(int) + pad
        cells = np.clip(cells, 0, np.array(before.shape)[::-1] - 1)
        return distance[cells[:, 1], cells[:, 0]]

    def front_cells(self, t_s: float) -> np.ndarray:
        """Grid indices (N, 2) as (row, col), in row-major order, of the cells the front crossed in the last
        step (arrival in (t − 4 s, t]): read from the cells sorted by arrival (the map is fixed once made), not
        from a pass over the whole grid for every frame rendered."""
        order, arrivals = self._by_arrival
        first, last = np.searchsorted(arrivals, [t_s - FRONT_BAND_S - 0.01, t_s + 0.01], side="right")
        times = arrivals[first:last]                # then the band's own test, in the map's precision
        flat = np.sort(order[first:last][(times <= t_s) & (times > t_s - FRONT_BAND_S)])
        return np.column_stack(np.unravel_index(flat, self.arrival_s.shape))

    @functools.cached_property
    def _by_arrival(self) -> tuple[np.ndarray, np.ndarray]:
        """(flat indices of the cells that burn, sorted by arrival; their arrival times, s)."""
        flat = self.arrival_s.ravel()
        burning = np.flatnonzero(np.isfinite(flat))
        order = burning[np.argsort(flat[burning], kind="stable")]
        return order, flat[order]

    # -- behaviour ------------------------------------------------------------

    def _rate_of_spread(self) -> np.ndarray:
        finite = np.isfinite(self.arrival_s)
        if not finite.any():
            return np.zeros_like(self.arrival_s)
        filled = np.where(finite, self.arrival_s, self.arrival_s[finite].max()).astype(np.float64)
        smooth = cv2.GaussianBlur(filled, (0, 0), 2.0)
        gy, gx = np.gradient(smooth, self.resolution_m)
        with np.errstate(divide="ignore"):
            ros = 1.0 / np.hypot(gx, gy)
        ros[~finite | ~np.isfinite(ros)] = 0.0
        return ros.astype(np.float32)

    def metrics(self, t_s: float, cells: np.ndarray | None = None) -> FrontMetrics | None:
        """Fire behaviour along the front at t (None before ignition or after burn-out);
        ``cells`` are :meth:`front_cells` of t when the caller has them already."""
        cells = self.front_cells(t_s) if cells is None else cells
        if len(cells) == 0:
            return None
        ros = float(np.median(self.ros_mps[cells[:, 0], cells[:, 1]]))
        return behaviour(ros, self.spec.fuel, float(np.linalg.norm(self.wind_enu_mps)))

    def temperature_k(self, t_s: float, ambient_k: np.ndarray | float) -> np.ndarray:
        """Ground temperature over the grid: flames, then embers cooling after the front."""
        since = t_s - self.arrival_s
        temps = np.broadcast_to(np.asarray(ambient_k, np.float32), self.arrival_s.shape).copy()
        burning = (since >= 0) & (since < RESIDENCE_S)
        cooling = since >= RESIDENCE_S
        temps[burning] = FLAME_K - (FLAME_K - EMBER_K) * (since[burning] / RESIDENCE_S)
        excess = (EMBER_K - temps[cooling]) * np.exp(-(since[cooling] - RESIDENCE_S) / COOLING_S)
        temps[cooling] += excess
        return temps


def behaviour(ros_mps: float, fuel: str, wind_mps: float) -> FrontMetrics:
    """Byram intensity and flame length, flame tilt and height, for a rate of spread."""
    intensity = HEAT_CONTENT_KJ_KG * FUEL_LOAD_KG_M2.get(fuel, 1.0) * ros_mps
    length = 0.0775 * intensity ** 0.46 if intensity > 0 else 0.0
    tilt = np.degrees(np.arctan(1.4 * wind_mps / np.sqrt(G * length))) if length > 0 else 0.0
    return FrontMetrics(ros_mps, intensity, length, length * float(np.cos(np.radians(tilt))), float(tilt))
