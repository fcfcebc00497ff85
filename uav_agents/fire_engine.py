"""Fire spread computed by the ForeFire engine (``pip install forefire``).

ForeFire keeps one simulation per process (a second ``ForeFire()`` shares
the first one's domain), so the spread is computed in a child process and
stored as an arrival-time map, cached on disk by the hash of its inputs:
every agent and the world of a scenario read the same map.

Run directly, this module is that child: ``python -m uav_agents.fire_engine
SPEC.json OUT.npz``.

The map: ``arrival_s`` (rows north to south, columns west to east) over the
plot at ``resolution_m``, the first time each cell was inside a front
(``inf`` where the fire never came), and ``head_speed_mps``, the engine's own
largest front-node speed at each output step, for checking.
"""

from __future__ import annotations

import fcntl
import hashlib
import json
import os
import re
import subprocess
import sys
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from uav_agents.errors import AgentError

ENGINE_VERSION = 2
_LOC = re.compile(r"FireFront\[|loc=\(([^)]*)\);vel=\(([^)]*)\)")


@dataclass(frozen=True)
class SpreadInputs:
    """Everything the spread depends on."""

    plot_m: tuple[float, float, float, float]
    wind_u_mps: float             # towards east
    wind_v_mps: float             # towards north
    fuel_index: int
    ignition_line_m: tuple[tuple[float, float], tuple[float, float]]
    ignition_time_s: float
    duration_s: float
    resolution_m: float = 0.25
    step_s: float = 2.0
    slope: tuple[float, float] = (0.0, 0.0)   # the ground rises this much per metre east and north

    def digest(self) -> str:
        text = json.dumps({"v": ENGINE_VERSION, **asdict(self)}, sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:16]


def cache_dir() -> Path:
    return Path(os.environ.get("COMETS_CACHE", Path.home() / ".cache" / "comets-z"))


def arrival_map(inputs: SpreadInputs) -> tuple[np.ndarray, np.ndarray]:
    """(arrival_s (H, W), head_speed_mps (steps,)) for these inputs, computed once."""
    path = cache_dir() / f"fire-{inputs.digest()}.npz"
    if not path.exists():
        path.parent.mkdir(parents=True, exist_ok=True)
        with open(path.with_suffix(".lock"), "w") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)     # one process computes; the others wait, then read
            if not path.exists():
                _compute(inputs, path)
    with np.load(path) as data:
        return data["arrival_s"], data["head_speed_mps"]


def _compute(inputs: SpreadInputs, path: Path) -> None:
    spec = path.with_suffix(f".{os.getpid()}.json")
    partial = path.with_suffix(f".{os.getpid()}.partial.npz")
    try:
        spec.write_text(json.dumps(asdict(inputs)))
        done = subprocess.run([sys.executable, "-m", "uav_agents.fire_engine", str(spec), str(partial)],
                              capture_output=True, text=True, timeout=1800)
        if done.returncode != 0:
            raise AgentError(f"the ForeFire run failed: {done.stderr[-2000:]}")
        os.replace(partial, path)                # atomic: readers see all or nothing
    finally:
        spec.unlink(missing_ok=True)
        partial.unlink(missing_ok=True)


def _fronts(printed: str) -> tuple[list[np.ndarray], float]:
    """Polygons (each (N, 2) east, north) of the printed fronts, and the largest node speed."""
    polygons, current, speed = [], None, 0.0
    for match in _LOC.finditer(printed):
        if match.group(1) is None:          # a new FireFront starts
            current = []
            polygons.append(current)
            continue
        x, y = (float(v) for v in match.group(1).split(",")[:2])
        vx, vy = (float(v) for v in match.group(2).split(",")[:2])
        if np.isfinite([x, y, vx, vy]).all():
            current.append((x, y))
            speed = max(speed, float(np.hypot(vx, vy)))
    return [np.array(p) for p in polygons if len(p) >= 3], speed


def simulate(inputs: SpreadInputs) -> tuple[np.ndarray, np.ndarray]:
    """Run ForeFire (in this process) and rasterise its fronts into arrival times."""
    import cv2
    import pyforefire
    import pyforefire.helpers as fuels

    e0, n0, e1, n1 = inputs.plot_m
    margin = 80.0   # ForeFire does not propagate within ~35 m of its domain edge: keep the plot clear of it
    sw = (e0 - margin, n0 - margin)
    size = (e1 - e0 + 2 * margin, n1 - n0 + 2 * margin)
    ff = pyforefire.ForeFire()
    ff["spatialIncrement"] = 0.5
    ff["perimeterResolution"] = 1.0
    ff["minimalPropagativeFrontDepth"] = 5.0
    ff["propagationModel"] = "Rothermel"
    ff["fuelsTable"] = fuels.standardRothermelFuelTable()
    ff.execute(f"FireDomain[sw=({sw[0]},{sw[1]},0);ne=({sw[0] + size[0]},{sw[1] + size[1]},0);t=0]")
    if any(inputs.slope):           # the altitude layer first: ForeFire derives the slope from it for the model
        nx, ny = int(size[0] / 5), int(size[1] / 5)
        east = sw[0] + (np.arange(nx) + 0.5) * size[0] / nx
        north = sw[1] + (np.arange(ny) + 0.5) * size[1] / ny
        altitude = inputs.slope[0] * east[None, :] + inputs.slope[1] * north[:, None]   # [y, x] (ForeFire's order)
        ff.addScalarLayer("data", "altitude", sw[0], sw[1], 0, size[0], size[1], 0, altitude[None, None])
    ff.addLayer("propagation", "Rothermel", "propagationModel")
    cells = (int(size[1] / 5), int(size[0] / 5))
    fuel = np.zeros((1, 1) + cells)
    fuel[...] = inputs.fuel_index
    ff.addIndexLayer("table", "fuel", sw[0], sw[1], 0, size[0], size[1], 0, fuel)
    ff.addScalarLayer("data", "windU", sw[0], sw[1], 0, size[0], size[1], 0, np.full((1, 1, 2, 2), inputs.wind_u_mps))
    ff.addScalarLayer("data", "windV", sw[0], sw[1], 0, size[0], size[1], 0, np.full((1, 1, 2, 2), inputs.wind_v_mps))
    (ax, ay), (bx, by) = inputs.ignition_line_m
    n_points = max(2, int(np.hypot(bx - ax, by - ay) / 2.0) + 1)   # a point every 2 m: they merge into a line
    for s in np.linspace(0.0, 1.0, n_points):
        ff.execute(f"startFire[loc=({ax + s * (bx - ax)},{ay + s * (by - ay)},0);t=0]")
    res = inputs.resolution_m
    height, width = int(round((n1 - n0) / res)), int(round((e1 - e0) / res))
    arrival = np.full((height, width), np.inf, np.float32)
    speeds = []
    t = 0.0
    while t < inputs.duration_s - inputs.ignition_time_s:
        t += inputs.step_s
        ff.execute(f"step[dt={inputs.step_s}]")
        polygons, speed = _fronts(ff.execute("print[]"))
        speeds.append(speed)
        inside = np.zeros((height, width), np.uint8)
        for polygon in polygons:
            pixels = np.column_stack([(polygon[:, 0] - e0) / res - 0.5, (n1 - polygon[:, 1]) / res - 0.5])
            cv2.fillPoly(inside, [np.round(pixels * 8).astype(np.int32)], 1, cv2.LINE_8, shift=3)
        arrival[(inside > 0) & np.isinf(arrival)] = inputs.ignition_time_s + t
    return arrival, np.array(speeds, np.float32)


def main(argv: list[str]) -> int:
    spec_path, out_path = argv
    inputs = SpreadInputs(**json.loads(Path(spec_path).read_text()))
    arrival, speeds = simulate(inputs)
    with open(out_path, "wb") as out:
        np.savez_compressed(out, arrival_s=arrival, head_speed_mps=speeds)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
