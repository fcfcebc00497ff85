"""The fire follows the ForeFire engine: front speed, derived behaviour, temperatures."""

import numpy as np
import pytest

from uav_agents.fire import FLAME_K, Fire, behaviour
from uav_agents.scenario import load_scenario


@pytest.fixture(scope="module")
def fire():
    scenario = load_scenario("gestosa_g520")
    return Fire(scenario.fire, scenario.duration_s)


def head_east_m(fire, t_s, north_m=50.0):
    """Easternmost burnt point on the row at north_m."""
    row = int(round((fire.spec.plot_m[3] - north_m) / fire.resolution_m - 0.5))
    burnt = np.nonzero(fire.burnt(t_s)[row])[0]
    return fire.spec.plot_m[0] + (burnt.max() + 0.5) * fire.resolution_m


def test_front_advances_at_the_engines_rate(fire):
    engine = float(np.median(fire.engine_head_speed_mps))
    assert 0.05 < engine < 2.0                         # a shrub fire in a light wind
    advance = (head_east_m(fire, 300) - head_east_m(fire, 100)) / 200.0
    assert advance == pytest.approx(engine, rel=0.1)
    # and the rate of spread derived from the arrival map says the same
    assert fire.metrics(200).rate_of_spread_mps == pytest.approx(engine, rel=0.15)


def test_the_front_runs_downwind_from_the_ignition_line(fire):
    assert fire.burnt(5).sum() == 0                    # before the ignition at 10 s
    assert head_east_m(fire, 60) < head_east_m(fire, 200) < head_east_m(fire, 400)
    lines = fire.front_lines(200)
    assert lines and max(line[:, 0].max() for line in lines) == pytest.approx(head_east_m(fire, 200), abs=1.0)
    step = fire.resolution_m * np.sqrt(2) + 1e-9          # each line runs cell to cell, never across the plot
    assert all(np.linalg.norm(np.diff(line, axis=0), axis=1).max() <= step for line in lines)
    polygon = fire.burnt_polygon(200)
    assert polygon[:, 0].min() < 5.0 and polygon[:, 0].max() == pytest.approx(head_east_m(fire, 200), abs=1.0)


def test_byram_relations():
    b = behaviour(0.2, "shrub", wind_mps=2.5)
    assert b.intensity_kw_m == pytest.approx(18_000 * 1.8 * 0.2)
    assert b.flame_length_m == pytest.approx(0.0775 * b.intensity_kw_m ** 0.46)
    assert 0 < b.flame_height_m < b.flame_length_m
    calm = behaviour(0.2, "shrub", wind_mps=0.0)
    assert calm.flame_height_m == pytest.approx(calm.flame_length_m)


def test_temperatures_peak_in_the_flames_and_cool_behind(fire):
    temps = fire.temperature_k(300, 295.0)
    since = 300 - fire.arrival_s
    assert temps[np.isinf(fire.arrival_s)].max() == pytest.approx(295.0)
    assert temps[(since >= 0) & (since < 2)].min() > 0.95 * FLAME_K
    old = temps[since > 200]
    assert old.size and old.max() < 400


def test_concurrent_processes_share_one_engine_run(tmp_path):
    """Four processes asking for the same spread at once: one ForeFire run, one cache file, same map."""
    import os
    import subprocess
    import sys
    code = ("from uav_agents.fire_engine import SpreadInputs, arrival_map; import hashlib; "
            "a, _ = arrival_map(SpreadInputs(plot_m=(0, 0, 40, 40), wind_u_mps=2.0, wind_v_mps=0.0, fuel_index=141, "
            "ignition_line_m=((2, 5), (2, 35)), ignition_time_s=0, duration_s=60)); "
            "print(hashlib.sha256(a.tobytes()).hexdigest())")
    env = {**os.environ, "COMETS_CACHE": str(tmp_path)}
    procs = [subprocess.Popen([sys.executable, "-c", code], env=env, stdout=subprocess.PIPE, text=True)
             for _ in range(4)]
    digests = {p.communicate(timeout=300)[0].strip() for p in procs}
    assert all(p.returncode == 0 for p in procs)
    assert len(digests) == 1 and len(next(iter(digests))) == 64
    assert len(list(tmp_path.glob("fire-*.npz"))) == 1


def test_a_fire_on_a_hillside_runs_faster_uphill():
    """No wind, an east-west ignition line across the middle of a plot that rises 30 % to the north: the
    engine's Rothermel slope factor drives the front up the hill faster than down it."""
    from uav_agents.scenario import FireSpec

    spec = FireSpec(plot_m=(0, 0, 100, 100), wind_speed_mps=0.0, ignition_line_m=((40, 50), (60, 50)),
                    ignition_time_s=0.0)
    for slope, ratio in (((0.0, 0.3), (1.5, 20.0)), ((0.0, 0.0), (0.8, 1.25))):
        burnt = Fire(spec, 240.0, slope=slope).burnt(240.0)
        rows = np.nonzero(burnt[:, int(50 / 0.25)])[0]                 # the burnt cells of the column east = 50
        north_m, south_m = 100 - rows.min() * 0.25 - 50, 50 - (100 - (rows.max() + 1) * 0.25)
        assert south_m > 0.5 and ratio[0] < north_m / south_m < ratio[1], (slope, north_m, south_m)
