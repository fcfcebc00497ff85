"""The fire-front report from a real store: figure, GeoJSON, CSV."""

import csv
import json
import subprocess
import sys
import time

import cv2
import numpy as np
import pymap3d

from bbcs import keys, messages as m, testing
from uav_agents.scenario import load_scenario
from uav_agents.world import World

ORIGIN = (40.1160, -8.2470)        # gestosa_g520's origin (lat, lon)


def truth_fronts(every_s: float = 20.0, until_s: float = 140.0) -> list[tuple[m.FireFront, list[np.ndarray]]]:
    """EMS-like fronts (WGS84) from the simulator's true fire every ``every_s``, with their ENU lines."""
    world = World(load_scenario("gestosa_g520"))
    start, out = time.time_ns(), []
    for t_s in np.arange(every_s, until_s + 1e-9, every_s):
        lines = world.fire.front_lines(float(t_s))
        burnt = world.fire.burnt_polygon(float(t_s))
        metrics = world.fire.metrics(float(t_s))

        def wgs84(enu):
            lat, lon, _ = pymap3d.enu2geodetic(enu[:, 0], enu[:, 1], np.zeros(len(enu)), *ORIGIN, 0.0)
            return np.column_stack([lon, lat])

        out.append((m.FireFront(
            stamp_ns=start + int(t_s * 1e9), front_lonlat_deg=[wgs84(line) for line in lines],
            burnt_lonlat_deg=wgs84(burnt), uavs=["marvin", "heron"],
            rate_of_spread_mps=m.Estimate(value=metrics.rate_of_spread_mps, sigma=0.02),
            flame_length_m=m.Estimate(value=metrics.flame_length_m, sigma=0.5),
            flame_height_m=m.Estimate(value=metrics.flame_height_m, sigma=0.5),
            base_width_m=m.Estimate(value=7.5, sigma=1.0)), lines))
    return out


def test_the_report_is_written_from_the_store(board, store_factory, endpoint, tmp_path):
    store_factory(board)
    fronts = truth_fronts()
    for front, _ in fronts:
        board.put(keys.front("demo"), front)
    alarm = m.Alarm(stamp_ns=time.time_ns(), alarm_id="a1", state=m.AlarmState.CONFIRMED,
                    position_enu_m=(30.0, 40.0, 0.0), lat_deg=40.11636, lon_deg=-8.24665,
                    cov_m2=((4.0, 0.0), (0.0, 9.0)), uavs=["marvin"], first_detected_ns=time.time_ns() - 10**9)
    board.put(keys.alarm("demo", "a1"), alarm)
    testing.wait_durable(board, "store", len(fronts) + 1)
    out = tmp_path / "report"
    done = subprocess.run([sys.executable, "-m", "bbcs", "report", "--mission", "demo", "--out", str(out),
                           "-e", endpoint], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert f"{len(fronts)} fronts, 1 alarms" in done.stdout

    collection = json.loads((out / "fronts.geojson").read_text())
    assert collection["type"] == "FeatureCollection"
    lines = [f for f in collection["features"] if f["properties"]["kind"] == "front"]
    burnt = [f for f in collection["features"] if f["properties"]["kind"] == "burnt"]
    assert len(lines) == len(fronts) and len(burnt) == len(fronts)
    for feature, (front, enu_lines) in zip(lines, fronts):
        assert feature["geometry"]["type"] == "MultiLineString"
        first = np.array(feature["geometry"]["coordinates"][0])          # (lon, lat), RFC 7946 order
        e, n, _ = pymap3d.geodetic2enu(first[:, 1], first[:, 0], np.zeros(len(first)), *ORIGIN, 0.0)
        assert np.abs(np.column_stack([e, n]) - enu_lines[0]).max() < 0.01
        assert feature["properties"]["rate_of_spread_mps"] == front.rate_of_spread_mps.value
    ring = burnt[0]["geometry"]["coordinates"][0]
    assert ring[0] == ring[-1] and len(ring) >= 4                        # a closed ring
    points = json.loads((out / "alarms.geojson").read_text())["features"]
    assert points[0]["geometry"]["coordinates"] == [alarm.lon_deg, alarm.lat_deg]
    assert points[0]["properties"]["state"] == "confirmed" and points[0]["properties"]["sigma_north_m"] == 3.0

    with (out / "front_metrics.csv").open() as stream:
        rows = list(csv.DictReader(stream))
    assert [float(r["seconds"]) for r in rows] == [20.0 * k for k in range(len(fronts))]
    assert [float(r["flame_height_m"]) for r in rows] == [f.flame_height_m.value for f, _ in fronts]

    figure = cv2.imread(str(out / "front_evolution.png"))
    assert figure is not None and figure.shape[0] > 400
    coloured = np.count_nonzero(np.ptp(figure.astype(int), axis=2) > 60)  # the fronts: coloured lines
    assert coloured > 2000
    assert (out / "front_evolution.svg").read_text().lstrip().startswith("<?xml")


def test_a_mission_without_fronts_is_a_clear_error(board, store_factory, endpoint, tmp_path):
    store_factory(board)
    done = subprocess.run([sys.executable, "-m", "bbcs", "report", "--mission", "demo", "--out",
                           str(tmp_path / "r"), "-e", endpoint], capture_output=True, text=True, timeout=120)
    assert done.returncode == 1 and "no fire fronts" in done.stderr
    assert not (tmp_path / "r").exists()


def test_the_report_shows_what_ems_withheld_as_such_with_the_reason(tmp_path):
    from ground_segment.reports import fronts_geojson, write_report

    front, _ = truth_fronts(until_s=40.0)[-1]
    square = np.array([[-8.2465, 40.1165], [-8.2464, 40.1165], [-8.2464, 40.1166], [-8.2465, 40.1166]])
    held = [m.WithheldRegion(status="rejected", reason="DACLE rejected alarm a1: not fire-hot", alarm_id="a1",
                             outline_lonlat_deg=square, area_m2=12.5),
            m.WithheldRegion(status="unconfirmed", reason="fire to the eye of 1 UAV (2 needed)",
                             outline_lonlat_deg=square + 0.001, area_m2=3.0)]
    front = front.model_copy(update={"withheld": held, "other_burnt_lonlat_deg": [square - 0.001]})
    features = fronts_geojson([front])["features"]
    withheld = [f["properties"] for f in features if f["properties"]["kind"] == "withheld"]
    assert [(p["status"], p["alarm_id"], p["area_m2"]) for p in withheld] == [("rejected", "a1", 12.5),
                                                                               ("unconfirmed", None, 3.0)]
    assert withheld[0]["reason"] == "DACLE rejected alarm a1: not fire-hot"
    burnt = [f["geometry"]["coordinates"][0] for f in features if f["properties"]["kind"] == "burnt"]
    assert len(burnt) == 2 and burnt[1][0] == list(square[0] - 0.001)        # the spot fire apart from the fire
    files = write_report([front], [], tmp_path / "report", "demo")
    svg = files.figure_svg.read_text()
    assert "withheld: rejected" in svg and "withheld: unconfirmed" in svg     # the legend of the hatched regions
