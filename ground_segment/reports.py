"""The fire-front report: the front's evolution as a figure, the fronts and alarms as GeoJSON, the
front metrics as CSV (from ``ems/front`` and ``dacle/alarm/*`` messages, however obtained).

The figure follows the COMETS papers': every front over the plot, one line per report time,
labelled in seconds since the first, metres east and north on both axes (of a local tangent plane
at the south-west corner of the fronts, or at a given origin), PNG and SVG. GeoJSON is RFC 7946: WGS84, (lon, lat)
order, one Feature per front (MultiLineString, with the time and metrics as properties), per
burnt area (Polygon: the fire and each spot fire apart from it) and per fire-like region EMS withheld
from the front (Polygon, ``kind`` "withheld", with its ``status``, unconfirmed or rejected, and the
``reason``), one Point per alarm. The figure draws the last front's withheld regions, hatched. The CSV
has one row per front.
"""

from __future__ import annotations

import csv
import json
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from bbcs import messages as m
from bbcs.files import output_folder
from geometry.geodesy import LocalFrame

METRICS = ("rate_of_spread_mps", "flame_length_m", "flame_height_m", "base_width_m")


def iso_time(stamp_ns: int) -> str:
    return datetime.fromtimestamp(stamp_ns / 1e9, tz=timezone.utc).isoformat().replace("+00:00", "Z")


def _ring(points: np.ndarray) -> list[list[float]]:
    """A closed GeoJSON ring from (N, 2) lon, lat points."""
    ring = [[float(x), float(y)] for x, y in points]
    return ring + ring[:1] if ring and ring[0] != ring[-1] else ring


def metric_fields(front: m.FireFront) -> dict[str, float | None]:
    """Each metric's value and 1-σ (``<name>`` and ``<name>_sigma``; None when not measured)."""
    fields = {}
    for name in METRICS:
        estimate = getattr(front, name)
        fields[name], fields[f"{name}_sigma"] = (estimate.value, estimate.sigma) if estimate else (None, None)
    return fields


def fronts_geojson(fronts: list[m.FireFront]) -> dict:
    """A FeatureCollection of the fronts (MultiLineString), burnt areas and withheld regions (Polygon)."""
    features = []
    for front in fronts:
        properties = {"time": iso_time(front.stamp_ns), "stamp_ns": front.stamp_ns, "uavs": list(front.uavs),
                      **metric_fields(front)}
        lines = [[[float(x), float(y)] for x, y in line] for line in front.front_lonlat_deg if len(line) >= 2]
        if lines:
            features.append({"type": "Feature", "geometry": {"type": "MultiLineString", "coordinates": lines},
                             "properties": {"kind": "front", **properties}})
        for ring in (front.burnt_lonlat_deg, *front.other_burnt_lonlat_deg):
            if len(ring) >= 3:
                features.append({"type": "Feature", "geometry": {"type": "Polygon", "coordinates": [_ring(ring)]},
                                 "properties": {"kind": "burnt", "time": properties["time"],
                                                "stamp_ns": front.stamp_ns}})
        for region in front.withheld:
            features.append({"type": "Feature",
                             "geometry": {"type": "Polygon", "coordinates": [_ring(region.outline_lonlat_deg)]},
                             "properties": {"kind": "withheld", "status": region.status.value, "reason": region.reason,
                                            "alarm_id": region.alarm_id, "area_m2": round(region.area_m2, 2),
                                            "time": properties["time"], "stamp_ns": front.stamp_ns}})
    return {"type": "FeatureCollection", "features": features}


def latest_alarms(alarms: list[m.Alarm]) -> list[m.Alarm]:
    """Each alarm's latest state, in the order they were first detected."""
    latest: dict[str, m.Alarm] = {}
    for alarm in sorted(alarms, key=lambda a: a.stamp_ns):
        latest[alarm.alarm_id] = alarm
    return sorted(latest.values(), key=lambda a: (a.first_detected_ns, a.alarm_id))


def alarm_table(alarms: list[m.Alarm]) -> str:
    """A text table of each alarm's latest state: where, how sure, who saw it, when, why."""
    rows = [f"{'alarm':24} {'state':10} {'lat':>10} {'lon':>10} {'1-sigma m':>9} {'detected (UTC)':20} "
            f"{'confirmed after':>15}  seen by; reason"]
    for a in latest_alarms(alarms):
        sigma = float(np.sqrt(max(np.linalg.eigvalsh(np.asarray(a.cov_m2)).max(), 0.0)))
        after = f"{(a.confirmed_ns - a.first_detected_ns) / 1e9:.1f} s" if a.confirmed_ns is not None else "-"
        rows.append(f"{a.alarm_id:24} {a.state.value:10} {a.lat_deg:10.6f} {a.lon_deg:10.6f} {sigma:9.1f} "
                    f"{iso_time(a.first_detected_ns)[:19]:20} {after:>15}  {', '.join(a.uavs) or '-'}; {a.reason}")
    return "\n".join(rows)


def alarm_history(alarms: list[m.Alarm]) -> str:
    """One line per stored state of an alarm, oldest first."""
    return "\n".join(f"{iso_time(a.stamp_ns)}  {a.state.value:10} {a.lat_deg:.6f} {a.lon_deg:.6f}  "
                     f"{', '.join(a.uavs) or '-'}; {a.reason}" for a in sorted(alarms, key=lambda a: a.stamp_ns))


def alarms_geojson(alarms: list[m.Alarm]) -> dict:
    """A FeatureCollection of alarm Points (their latest state each)."""
    features = [{"type": "Feature", "geometry": {"type": "Point", "coordinates": [a.lon_deg, a.lat_deg]},
                 "properties": {"alarm_id": a.alarm_id, "state": a.state.value, "time": iso_time(a.stamp_ns),
                                "first_detected": iso_time(a.first_detected_ns), "uavs": list(a.uavs),
                                "sigma_east_m": float(np.sqrt(a.cov_m2[0][0])),
                                "sigma_north_m": float(np.sqrt(a.cov_m2[1][1])), "reason": a.reason}}
                for a in latest_alarms(alarms)]
    return {"type": "FeatureCollection", "features": features}


def metrics_rows(fronts: list[m.FireFront]) -> list[dict]:
    """One row per front: its time and each metric's value and 1-σ."""
    rows = []
    for front in fronts:
        rows.append({"time": iso_time(front.stamp_ns), "stamp_ns": front.stamp_ns,
                     "seconds": (front.stamp_ns - fronts[0].stamp_ns) / 1e9, **metric_fields(front),
                     "uavs": " ".join(front.uavs)})
    return rows


def local_origin(fronts: list[m.FireFront]) -> LocalFrame:
    """A tangent plane at the south-west corner of every front and burnt area (so the axes start at 0)."""
    points = np.vstack([np.asarray(p) for f in fronts for p in (*f.front_lonlat_deg, f.burnt_lonlat_deg) if len(p)])
    lon, lat = points.min(axis=0)
    return LocalFrame(float(lat), float(lon))


def draw_evolution(fronts: list[m.FireFront], origin: LocalFrame, title: str):
    """The figure (matplotlib) of every front over the plot, metres on both axes."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import pyplot as plt

    figure, axes = plt.subplots(figsize=(7, 6), dpi=120)
    colours = plt.get_cmap("plasma")(np.linspace(0.05, 0.85, max(len(fronts), 2)))
    t0 = fronts[0].stamp_ns
    for colour, front in zip(colours, fronts):
        label = f"{(front.stamp_ns - t0) / 1e9:.0f} s"
        for i, line in enumerate(front.front_lonlat_deg):
            if len(line) < 2:
                continue
            xy = origin.ground_enu_m(line)
            axes.plot(xy[:, 0], xy[:, 1], color=colour, linewidth=1.6, label=label if i == 0 else None)
    for status, hatch in (("rejected", "xx"), ("unconfirmed", "..")):
        for i, region in enumerate(r for r in fronts[-1].withheld if r.status.value == status):
            xy = origin.ground_enu_m(region.outline_lonlat_deg)
            axes.fill(xy[:, 0], xy[:, 1], facecolor="none", edgecolor="0.45", hatch=hatch, linewidth=0.8,
                      label=f"withheld: {status}" if i == 0 else None)
    axes.set_xlabel("east (m)")
    axes.set_ylabel("north (m)")
    axes.set_aspect("equal", adjustable="datalim")
    axes.grid(True, linewidth=0.4, alpha=0.5)
    axes.set_title(title)
    if len(fronts) <= 20:
        axes.legend(title="front at", fontsize=8, loc="best")
    figure.tight_layout()
    return figure


@dataclass(frozen=True)
class ReportFiles:
    figure_png: Path
    figure_svg: Path
    fronts_geojson: Path
    alarms_geojson: Path
    metrics_csv: Path


def write_report(fronts: list[m.FireFront], alarms: list[m.Alarm], out: Path, mission: str,
                 origin: LocalFrame | None = None) -> ReportFiles:
    """Write the report's five files into the folder ``out`` (created, its parent must exist); ``fronts``
    must not be empty."""
    if not fronts:
        raise ValueError("no fire fronts to report")
    fronts = sorted(fronts, key=lambda f: f.stamp_ns)
    out = output_folder(out)
    files = ReportFiles(out / "front_evolution.png", out / "front_evolution.svg", out / "fronts.geojson",
                        out / "alarms.geojson", out / "front_metrics.csv")
    figure = draw_evolution(fronts, origin or local_origin(fronts),
                            f"Fire front, mission {mission}, from "
                            f"{datetime.fromtimestamp(fronts[0].stamp_ns / 1e9, tz=timezone.utc):%Y-%m-%d %H:%M:%S} UTC")
    figure.savefig(files.figure_png)
    figure.savefig(files.figure_svg)
    files.fronts_geojson.write_text(json.dumps(fronts_geojson(fronts)))
    files.alarms_geojson.write_text(json.dumps(alarms_geojson(alarms)))
    rows = metrics_rows(fronts)
    with files.metrics_csv.open("w", newline="") as stream:
        writer = csv.DictWriter(stream, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    return files
