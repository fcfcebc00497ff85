"""Scenarios: YAML files read into pydantic models.

``load_scenario("gestosa_g520")`` reads ``scenarios/gestosa_g520.yaml``
(shipped with the package); a path reads any file. A bad file raises
:class:`~uav_agents.errors.ScenarioError` naming the file and the field.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from bbcs.files import FileRefused, read_document
from bbcs.messages import Landmark, UavKind

from uav_agents.errors import ScenarioError

SCENARIO_DIR = Path(__file__).resolve().parent / "scenarios"
MAX_TERRAIN_PIXELS = 40_000_000
"""The largest ground texture a scenario may ask for (its extent over its resolution): a 400 m square at
0.1 m is 16 M pixels; building the texture takes about 16 bytes a pixel for a moment."""
MAX_HEIGHT_M = 10_000.0
"""No vehicle of a scenario starts or flies higher above the ground datum."""

Finite = Annotated[float, Field(allow_inf_nan=False)]
Positive = Annotated[float, Field(gt=0, allow_inf_nan=False)]
NonNeg = Annotated[float, Field(ge=0, allow_inf_nan=False)]
Vec3 = tuple[Finite, Finite, Finite]
Vec2 = tuple[Finite, Finite]
Name = Annotated[str, Field(pattern=r"^[a-z0-9_-]+$")]
Grade = Annotated[float, Field(ge=-1, le=1, allow_inf_nan=False)]
"""A slope: metres up per metre (at most 45 degrees)."""


class Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class Origin(Strict):
    lat_deg: Annotated[float, Field(ge=-90, le=90)]
    lon_deg: Annotated[float, Field(ge=-180, le=180)]
    alt_m: Finite = 0.0


class TerrainSpec(Strict):
    extent_m: tuple[Finite, Finite, Finite, Finite]
    """(east_min, north_min, east_max, north_max) in metres."""
    resolution_m_per_px: Positive = 0.1
    image: Path | None = None
    """An orthophoto over the extent; procedural texture when absent."""
    slope: tuple[Grade, Grade] = (0.0, 0.0)
    """The ground is the plane up = slope · (east, north) (metres up per metre east and north): level, or a
    hillside; the fire runs faster uphill."""
    ground_k: Annotated[float, Field(ge=200.0, le=340.0)] = 295.0
    """The ground's mean temperature (K) to the infrared cameras."""
    ground_contrast_k: Annotated[float, Field(ge=0.0, le=60.0)] = 12.0
    """How much warmer the darkest ground is than the brightest (K): sun-baked bare soil runs tens of
    kelvin above grass in the shade."""

    def height_at(self, east_m: float, north_m: float) -> float:
        return self.slope[0] * east_m + self.slope[1] * north_m

    @model_validator(mode="after")
    def _ordered(self) -> TerrainSpec:
        e0, n0, e1, n1 = self.extent_m
        if e1 <= e0 or n1 <= n0:
            raise ValueError("extent_m must be (east_min, north_min, east_max, north_max) with max > min")
        pixels = (e1 - e0) / self.resolution_m_per_px * (n1 - n0) / self.resolution_m_per_px
        if pixels > MAX_TERRAIN_PIXELS:
            raise ValueError(f"the terrain would be {pixels:.3g} texture pixels ({e1 - e0:g} x {n1 - n0:g} m at "
                             f"{self.resolution_m_per_px:g} m); at most {MAX_TERRAIN_PIXELS:.3g}: coarsen "
                             "resolution_m_per_px or shrink extent_m")
        return self

    def contains(self, east_m: float, north_m: float) -> bool:
        e0, n0, e1, n1 = self.extent_m
        return e0 <= east_m <= e1 and n0 <= north_m <= n1


class SpotFire(Strict):
    """A spot fire: an ember landing ahead of the front at ``time_s`` and burning outwards from ``enu_m``."""

    enu_m: tuple[Finite, Finite]
    time_s: NonNeg


class FireSpec(Strict):
    plot_m: tuple[Finite, Finite, Finite, Finite]
    """The burnable plot (east_min, north_min, east_max, north_max), metres."""
    fuel: str = "shrub"
    wind_speed_mps: NonNeg = 2.0
    wind_from_deg: Finite = 270.0
    ignition_line_m: tuple[tuple[Finite, Finite], tuple[Finite, Finite]]
    ignition_time_s: NonNeg = 10.0
    report_period_s: Positive = 20.0
    spot_fires: list[SpotFire] = Field(default_factory=list, max_length=32)

    @model_validator(mode="after")
    def _inside_plot(self) -> FireSpec:
        e0, n0, e1, n1 = self.plot_m
        if e1 <= e0 or n1 <= n0:
            raise ValueError("plot_m must be (east_min, north_min, east_max, north_max) with max > min")
        for east, north in self.ignition_line_m:
            if not (e0 <= east <= e1 and n0 <= north <= n1):
                raise ValueError(f"ignition_line_m: ({east:g}, {north:g}) is outside the plot {list(self.plot_m)}")
        for spot in self.spot_fires:
            east, north = spot.enu_m
            if not (e0 <= east <= e1 and n0 <= north <= n1):
                raise ValueError(f"spot_fires: ({east:g}, {north:g}) is outside the plot {list(self.plot_m)}")
            if spot.time_s < self.ignition_time_s:
                raise ValueError(f"spot_fires: one lands at {spot.time_s:g} s, before the ignition at "
                                 f"{self.ignition_time_s:g} s")
        return self


class CameraSpec(Strict):
    name: Name
    channel: Literal["visual", "ir"]
    width_px: Annotated[int, Field(gt=0, le=4096)] = 640
    height_px: Annotated[int, Field(gt=0, le=4096)] = 480
    hfov_deg: Annotated[float, Field(gt=1, lt=170)] = 60.0
    frame_hz: Annotated[float, Field(ge=0.1, le=30)] = 5.0
    jpeg_quality: Annotated[int, Field(ge=10, le=100)] = 85
    noise_sigma: NonNeg = 2.0
    pan_deg: Finite = 0.0
    tilt_deg: Annotated[float, Field(ge=-90, le=90)] = -90.0
    has_pan_tilt: bool = False
    pan_limits_deg: tuple[Finite, Finite] = (-170.0, 170.0)
    tilt_limits_deg: tuple[Finite, Finite] = (-90.0, 0.0)
    max_rate_dps: NonNeg = 30.0
    vibration_deg: NonNeg = 0.0
    """1-σ rotation of the camera about its optical centre at each frame."""
    look_at_enu_m: Vec3 | None = None
    """Keep the camera aimed at this ground point (needs has_pan_tilt)."""

    @model_validator(mode="after")
    def _aim_needs_gimbal(self) -> CameraSpec:
        if self.look_at_enu_m is not None and not self.has_pan_tilt:
            raise ValueError("look_at_enu_m needs has_pan_tilt: true")
        return self


class NoiseModel(Strict):
    gps_sigma_gm_m: Vec3 = (1.5, 1.5, 3.0)
    gps_tau_s: Positive = 60.0
    gps_sigma_white_m: Vec3 = (0.3, 0.3, 0.6)
    attitude_sigma_deg: Vec3 = (0.3, 0.3, 1.0)
    velocity_sigma_mps: NonNeg = 0.1


class VehicleSpec(Strict):
    name: Name
    kind: UavKind
    start_enu_m: Vec3
    waypoints_enu_m: list[Vec3] = Field(default_factory=list)
    telemetry_hz: Annotated[float, Field(ge=10, le=50)] = 20.0
    radius_m: Positive = 1.5
    noise: NoiseModel = Field(default_factory=NoiseModel)
    cameras: list[CameraSpec] = Field(min_length=1)

    @model_validator(mode="after")
    def _above_ground(self) -> VehicleSpec:
        for where, point in self.points():
            if not 0 < point[2] <= MAX_HEIGHT_M:
                raise ValueError(f"{where}: altitude must be above the ground and at most {MAX_HEIGHT_M:g} m "
                                 f"(0 < up <= {MAX_HEIGHT_M:g}), got {point[2]:g}")
        return self

    def points(self) -> list[tuple[str, tuple[float, float, float]]]:
        """(field, point) of its start and waypoints."""
        return [("start_enu_m", self.start_enu_m)] + \
            [(f"waypoints_enu_m.{i}", p) for i, p in enumerate(self.waypoints_enu_m)]


class DecoySpec(Strict):
    """A false-alarm source on the ground: a sun-heated rock (hot in infrared, dull in visual), a red
    vehicle (fire-coloured, barely warm) or sun glint on water (fire-coloured, cold)."""

    name: Name
    kind: Literal["hot_rock", "red_vehicle", "glint"]
    enu_m: Vec2
    radius_m: Positive = 1.5


class Scenario(Strict):
    name: Name
    seed: int = 0
    duration_s: Positive = 600.0
    origin: Origin
    terrain: TerrainSpec
    fire: FireSpec | None = None
    vehicles: list[VehicleSpec] = Field(min_length=1)
    landmarks: list[Landmark] = Field(default_factory=list)   # markers painted on the ground (ground control)
    decoys: list[DecoySpec] = Field(default_factory=list)     # false-alarm sources painted on the ground
    alarm_confirm_within_s: Positive = 30.0   # a real fire's alarm must be confirmed this soon after its detection

    @model_validator(mode="after")
    def _unique_names(self) -> Scenario:
        names = [v.name for v in self.vehicles]
        if len(set(names)) != len(names):
            raise ValueError(f"vehicle names must be unique: {names}")
        return self

    @model_validator(mode="after")
    def _on_the_terrain(self) -> Scenario:
        """The fire, the vehicles' paths, the markers and the decoys lie over the terrain, the vehicles above it."""
        terrain = self.terrain
        for v in self.vehicles:
            for field_name, (east, north, up) in v.points():
                if up <= terrain.height_at(east, north):
                    raise ValueError(f"vehicles.{v.name}.{field_name}: ({east:g}, {north:g}, {up:g}) m is not above the "
                                     f"ground there (up {terrain.height_at(east, north):g} m)")
        where_what = [(f"vehicles.{v.name}.{field}", p[:2]) for v in self.vehicles for field, p in v.points()]
        where_what += [(f"decoys.{d.name}", d.enu_m) for d in self.decoys]
        where_what += [(f"landmarks.{m.name}", m.enu_m) for m in self.landmarks if m.enu_m is not None]
        if self.fire is not None:
            e0, n0, e1, n1 = self.fire.plot_m
            where_what += [("fire.plot_m", (e0, n0)), ("fire.plot_m", (e1, n1))]
        for where, (east, north) in where_what:
            if not terrain.contains(east, north):
                raise ValueError(f"{where}: ({east:g}, {north:g}) m is outside the terrain {list(terrain.extent_m)}")
        return self

    def vehicle(self, name: str) -> VehicleSpec:
        for spec in self.vehicles:
            if spec.name == name:
                return spec
        raise ScenarioError(f"scenario {self.name}", f"no vehicle {name!r}; it has "
                            f"{', '.join(v.name for v in self.vehicles)}")


def scenario_path(name_or_path: str | Path) -> Path:
    path = Path(name_or_path)
    if path.suffix in (".yaml", ".yml") or path.exists():
        return path
    return SCENARIO_DIR / f"{name_or_path}.yaml"


def available() -> list[str]:
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.yaml"))


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Read a scenario by name (shipped) or path, with errors naming file and field."""
    path = scenario_path(name_or_path)
    if not path.exists():
        raise ScenarioError(str(path), f"no such scenario; shipped ones: {', '.join(available())}")
    try:
        data = read_document(path)
    except FileRefused as exc:
        raise ScenarioError("scenario", str(exc)) from None
    if not isinstance(data, dict):
        raise ScenarioError(str(path), "a scenario is a YAML mapping")
    try:
        scenario = Scenario.model_validate(data)
    except ValidationError as exc:
        first = exc.errors()[0]
        where = ".".join(str(p) for p in first["loc"]) or "scenario"
        raise ScenarioError(f"{path}: {where}", first["msg"].removeprefix("Value error, ")) from None
    if scenario.terrain.image is not None and not scenario.terrain.image.is_absolute():
        scenario = scenario.model_copy(update={"terrain": scenario.terrain.model_copy(
            update={"image": path.parent / scenario.terrain.image})})
    return scenario
