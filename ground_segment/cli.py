"""`comets report`: the fire-front report of a mission, from the store.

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


def register(app: typer.Typer) -> None:
    app.command()(report)
