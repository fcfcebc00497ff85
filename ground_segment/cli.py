"""`comets report`: the fire-front report of a mission, from the store; `comets ems`: the Event
Monitoring Service.

Registered through the ``comets.commands`` entry point.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from bbcs import keys, messages as m
from bbcs.board import Blackboard
from bbcs.cli import options
from bbcs.errors import BlackboardError


def report(
    out: Annotated[Path, typer.Option("--out", help="Directory for the figure (PNG, SVG), GeoJSON and CSV.")],
    since: Annotated[str, typer.Option(help="Start of the period, in Zenoh time-range syntax: an RFC 3339 time "
                                            "or now(-2h).")] = "now(-24h)",
    connect: options.Connect = None, listen: options.Listen = None, mode: options.Mode = None,
    config: options.Config = None, mission: options.Mission = None,
) -> None:
    """Write the fire-front report of a mission: fronts every report period over the plot (PNG, SVG), the
    fronts and alarms as GeoJSON (QGIS opens it), the front metrics over time as CSV."""
    from ground_segment.reports import write_report

    settings = options.settings(mission=mission, connect=connect, listen=listen, mode=mode, config=config)
    try:
        with Blackboard(settings, component="report") as board:
            fronts = [e.message for e in board.get(f"{keys.front(settings.mission)}?_time=[{since}..]", m.FireFront)]
            alarms = [e.message for e in board.get(f"{keys.alarm(settings.mission, '*')}?_time=[{since}..]",
                                                   m.Alarm)]
    except BlackboardError as exc:
        raise options.fail(str(exc)) from None
    if not fronts:
        raise options.fail(f"no fire fronts under {keys.front(settings.mission)} since {since} "
                           "(is a store running, and EMS?)")
    files = write_report(fronts, alarms, out, settings.mission)
    typer.echo(f"{len(fronts)} fronts, {len({a.alarm_id for a in alarms})} alarms -> {out}")
    for path in (files.figure_png, files.figure_svg, files.fronts_geojson, files.alarms_geojson, files.metrics_csv):
        typer.echo(f"  {path}")


def ems(
    period: Annotated[float, typer.Option(help="Seconds of mission time between fronts.", min=1.0)] = 20.0,
    extent: Annotated[str, typer.Option(help="The ground the fire may cover: EAST_MIN,NORTH_MIN,EAST_MAX,NORTH_MAX "
                                             "in metres of the mission frame.")] = "-150,-150,250,250",
    resolution: Annotated[float, typer.Option(help="Cell size of the fire's ground raster, m.", min=0.05)] = 0.25,
    connect: options.Connect = None, listen: options.Listen = None, mode: options.Mode = None,
    config: options.Config = None, mission: options.Mission = None,
) -> None:
    """Fuse every UAV's fire observations into ems/front: front and burnt area (WGS84), rate of spread, flame
    height and length, fire base width, each with its 1-sigma, every period."""
    from bbcs.cli.roles import run_until_stopped
    from ground_segment.core.event_monitor import MonitorParams
    from ground_segment.ems import EmsConsumer

    try:
        bounds = tuple(float(v) for v in extent.split(","))
    except ValueError:
        bounds = ()
    if len(bounds) != 4 or not (bounds[2] > bounds[0] and bounds[3] > bounds[1]):
        raise typer.BadParameter("the extent is four comma-separated numbers EAST_MIN,NORTH_MIN,EAST_MAX,NORTH_MAX "
                                 "with each maximum above its minimum, e.g. -150,-150,250,250", param_hint="--extent")
    settings = options.settings(mission=mission, connect=connect, listen=listen, mode=mode, config=config)

    run_until_stopped(settings, "ems", lambda board: EmsConsumer(board, extent_m=bounds, resolution_m=resolution,
                                                               params=MonitorParams(period_s=period)), f"fusing {keys.fire(settings.mission, '*', '*')} into "
                                             f"{keys.front(settings.mission)} every {period:g} s (Ctrl-C to stop)")


def up_roles(choices: dict) -> list[tuple[str, str, list[str]]]:
    """The ground-segment consumers ``comets up`` starts: EMS."""
    return [("ground", "ems", ["ems"])]


def register(app: typer.Typer) -> None:
    app.command()(report)
    app.command()(ems)
