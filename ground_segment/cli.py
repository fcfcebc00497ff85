"""`comets report`: the fire-front report of a mission, from the store; `comets ems`: the Event
Monitoring Service; `comets dacle run|alarms`: alarm confirmation and the alarms in the store;
`comets tms run|export`: the terrain map and its GeoTIFF.

Registered through the ``comets.commands`` entry point.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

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
    from bbcs.files import FileRefused, output_folder
    from ground_segment.reports import write_report

    settings = options.settings(mission=mission, connect=connect, listen=listen, mode=mode, config=config)
    try:
        out = output_folder(out, create=False)          # checked now, made once there is something to write
    except FileRefused as exc:
        raise options.fail(f"--out {exc}", 2) from None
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


dacle_app = typer.Typer(help="DACLE: fire alarms confirmed or rejected by a second UAV's look, and located.",
                        no_args_is_help=True)


@dacle_app.command("alarms")
def dacle_alarms(
    history: Annotated[str | None, typer.Option(help="Show every stored state of this alarm instead.")] = None,
    since: Annotated[str, typer.Option(help="Start of the period (Zenoh time-range syntax).")] = "now(-24h)",
    connect: options.Connect = None, listen: options.Listen = None, mode: options.Mode = None,
    config: options.Config = None, mission: options.Mission = None,
) -> None:
    """List the mission's alarms from the store, each in its latest state (or one alarm's whole history)."""
    from ground_segment.reports import alarm_history, alarm_table

    settings = options.settings(mission=mission, connect=connect, listen=listen, mode=mode, config=config)
    selector = keys.alarm(settings.mission, history if history is not None else "*")
    try:
        with Blackboard(settings, component="dacle-alarms") as board:
            alarms = [e.message for e in board.get(f"{selector}?_time=[{since}..]", m.Alarm)]
    except (BlackboardError, ValueError) as exc:
        raise options.fail(str(exc)) from None
    if not alarms:
        raise options.fail(f"no alarms under {selector} since {since} (is a store running, and DACLE?)")
    typer.echo(alarm_history(alarms) if history is not None else alarm_table(alarms))


tms_app = typer.Typer(help="TMS: the terrain map (a mosaic of the UAVs' geo-referenced frames) and its GeoTIFF.",
                      no_args_is_help=True)


@tms_app.command("export")
def tms_export(
    out: Annotated[Path, typer.Option("--out", help="The file to write: .tif (GeoTIFF) or .png (with .pgw and .prj "
                                                    "beside it), in UTM.")],
    connect: options.Connect = None, listen: options.Listen = None, mode: options.Mode = None,
    config: options.Config = None, mission: options.Mission = None,
) -> None:
    """Write the latest terrain map of the mission as a GeoTIFF (or PNG with world file) that QGIS opens."""
    from ground_segment.gis_export import WRITERS, export

    if out.suffix.lower() not in WRITERS:
        raise typer.BadParameter(f"{out.name}: write a .tif (GeoTIFF) or a .png (with a world file)", param_hint="--out")
    from bbcs.files import FileRefused, output_file
    try:
        out = output_file(out)
    except FileRefused as exc:
        raise options.fail(f"--out {exc}", 2) from None
    settings = options.settings(mission=mission, connect=connect, listen=listen, mode=mode, config=config)
    try:
        with Blackboard(settings, component="tms-export") as board:
            maps = board.get(keys.terrain_map(settings.mission), m.TerrainMap)
    except BlackboardError as exc:
        raise options.fail(str(exc)) from None
    if not maps:
        raise options.fail(f"no terrain map under {keys.terrain_map(settings.mission)} (is a store running, and TMS?)")
    terrain = maps[-1].message
    try:
        geo = export(terrain, out)
    except (ValueError, OSError) as exc:
        raise options.fail(str(exc)) from None
    seen = float((geo.rgba[..., 3] > 0).mean())
    typer.echo(f"{out}: {terrain.width_px}x{terrain.height_px} px of {terrain.resolution_m_per_px:g} m, EPSG:{geo.epsg}, "
               f"{seen:.0%} seen, {terrain.frames} frames (affine fit within {geo.fit_error_m * 1000:.1f} mm)")


consumers_app = typer.Typer(help="The blackboard consumers installed (entry-point group comets.consumers).",
                            no_args_is_help=True)


@consumers_app.command("list")
def consumers_list() -> None:
    """List every consumer offered by the installed packages: its API version, what it reads and writes, where
    it comes from, and why it cannot be used if it cannot."""
    from ground_segment.consumer import discover
    from service_layer.plugins import listing

    found = discover()
    if not found:
        raise options.fail("no consumers installed (entry-point group comets.consumers)")
    typer.echo("\n".join(listing(found)))


def station(
    consumer: Annotated[list[str] | None, typer.Option("--consumer", help="A consumer to run (repeatable); all the "
                                                                        "usable ones when not given.")] = None,
    set_: Annotated[Optional[list[str]], typer.Option(
        "--set", help="A declared parameter, NAME.FIELD=VALUE, e.g. ems.period_s=10 (repeatable; "
                      "`comets services params NAME` lists them).")] = None,
    connect: options.Connect = None, listen: options.Listen = None, mode: options.Mode = None,
    config: options.Config = None, mission: options.Mission = None,
) -> None:
    """Run blackboard consumers in one process (EMS, DACLE, TMS, yours), each isolated: one that fails to load or
    raises is reported under errors/station and the others go on."""
    from bbcs.cli.roles import run_until_stopped
    from ground_segment.consumer import discover
    from service_layer.host import Host
    from service_layer.plugins import parameters_of

    found = discover()
    names = consumer or [d.name for d in found if d.plugin is not None]
    try:
        params = parameters_of(set_ or [], found, names)
    except ValueError as exc:
        raise options.fail(str(exc), 2) from None
    settings = options.settings(mission=mission, connect=connect, listen=listen, mode=mode, config=config)
    component = names[0] if len(names) == 1 else "station"
    run_until_stopped(settings, component, lambda board: Host(board, found, names, what="consumer",
                                                              presence=("station", "station"), params=params),
                      f"station running {', '.join(names) or 'no consumer'} (Ctrl-C to stop)")


def command(
    uav: Annotated[str, typer.Argument(help="The UAV, e.g. heron.")],
    verb: Annotated[str, typer.Argument(help="gimbal, look_at, goto, hold or return.")],
    camera: Annotated[str | None, typer.Option(help="The camera (gimbal, look_at); the UAV's first by default.")] = None,
    pan: Annotated[float | None, typer.Option(help="gimbal: pan from the heading, deg.")] = None,
    tilt: Annotated[float | None, typer.Option(help="gimbal: tilt, deg (negative looks down).")] = None,
    target: Annotated[str | None, typer.Option(help="look_at, goto: EAST,NORTH,UP in metres of the mission frame.")] = None,
    dwell: Annotated[float | None, typer.Option(help="look_at: look this long (s), then go back to the task.")] = None,
    wait: Annotated[float, typer.Option(help="Seconds to wait for the UAV's acknowledgement.", min=0.1)] = 10.0,
    connect: options.Connect = None, listen: options.Listen = None, mode: options.Mode = None,
    config: options.Config = None, mission: options.Mission = None,
) -> None:
    """Send a command to a UAV and wait for its acknowledgement (applied, with what was done, or rejected, with
    why). Exit 1 when rejected, 3 when no acknowledgement came in time."""
    import time
    import uuid

    from pydantic import ValidationError

    from bbcs.codec import validation_summary
    from ground_segment.control import send_command
    from ground_segment.errors import NobodyListens

    position = None
    if target is not None:
        try:
            position = tuple(float(v) for v in target.split(","))
        except ValueError:
            position = ()
        if len(position) != 3:
            raise typer.BadParameter("the target is EAST,NORTH,UP in metres, e.g. 50,50,0", param_hint="--target")
    try:
        message = m.Command(stamp_ns=time.time_ns(), uav=uav, verb=verb, command_id=f"cli-{uuid.uuid4().hex[:12]}",
                            issuer="cli", camera=camera, pan_deg=pan, tilt_deg=tilt, target_enu_m=position, dwell_s=dwell)
    except ValidationError as exc:
        raise typer.BadParameter(validation_summary(exc)) from None
    settings = options.settings(mission=mission, connect=connect, listen=listen, mode=mode, config=config)
    try:
        with Blackboard(settings, component="command") as board:
            sent = send_command(board, message, wait)
    except NobodyListens as exc:
        raise options.fail(str(exc), code=3) from None
    except BlackboardError as exc:
        raise options.fail(str(exc)) from None
    if not sent.stored_in:
        typer.secho(f"warning: no store has {message.command_id} on disk (is a store running?)", err=True,
                    fg=typer.colors.YELLOW)
    answer = sent.ack
    if answer is not None:
        typer.echo(f"{uav} {answer.status.value} {message.verb.value} ({message.command_id}): {answer.reason}")
        if answer.status is m.AckStatus.REJECTED:
            raise typer.Exit(1)
        return
    raise options.fail(f"no acknowledgement from {uav} within {wait:g} s", code=3)


def status(
    once: Annotated[bool, typer.Option("--once", help="Listen for --interval seconds, print the table once, exit.")] = False,
    interval: Annotated[float, typer.Option(help="Seconds between tables.", min=0.2)] = 2.0,
    connect: options.Connect = None, listen: options.Listen = None, mode: options.Mode = None,
    config: options.Config = None, mission: options.Mission = None,
) -> None:
    """Every UAV's status, live: presence and link, position, heading, battery, mode, telemetry rate, each
    camera's frame rate and latency from exposure to arrival here; and which services are present."""
    import signal
    import sys
    import threading

    from ground_segment.monitor import FleetWatch

    settings = options.settings(mission=mission, connect=connect, listen=listen, mode=mode, config=config)
    stop = threading.Event()
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    try:
        with Blackboard(settings, component="status") as board, FleetWatch(board) as watch:
            while not stop.wait(interval):
                table = watch.table()
                if once:
                    typer.echo(table)
                    return
                typer.echo(("\033[H\033[J" if sys.stdout.isatty() else "") + table + "\n", nl=False)
    except BlackboardError as exc:
        raise options.fail(str(exc)) from None


def plan(
    mission_file: Annotated[Path, typer.Argument(help="The mission file (YAML): area, targets, UAVs and roles.")],
    dry_run: Annotated[bool, typer.Option("--dry-run", help="Print the plan; do not publish it.")] = False,
    wait: Annotated[float, typer.Option(help="Seconds to wait for a store to have the plan on disk.", min=0.1)] = 10.0,
    connect: options.Connect = None, listen: options.Listen = None, mode: options.Mode = None,
    config: options.Config = None, mission: options.Mission = None,
) -> None:
    """Plan a mission: one task per UAV that fits the vehicle (the airship's survey loop, the helicopters'
    close views, the teleoperated one's instructions), published as mission/plan for the agents to fly."""
    import time

    from bbcs.files import FileRefused, read_document
    from ground_segment.core.planning import plan as make_plan, read_mission
    from ground_segment.errors import PlanError

    try:
        data = read_document(mission_file)
        the_plan = make_plan(read_mission(data if isinstance(data, dict) else {}))
    except FileRefused as exc:
        raise options.fail(str(exc), code=2) from None
    except PlanError as exc:
        raise options.fail(f"{mission_file.name}: {exc}", code=2) from None
    the_plan = the_plan.model_copy(update={"stamp_ns": time.time_ns()})
    for task in the_plan.tasks:
        where = " -> ".join(f"({e:.0f}, {n:.0f}, {u:.0f})" for e, n, u in task.waypoints_enu_m)
        typer.echo(f"{task.uav:8} {task.role:10} {where}" + (f"\n{'':19} {task.instructions}" if task.instructions else ""))
    if dry_run:
        return
    settings = options.settings(mission=mission or the_plan.mission, connect=connect, listen=listen, mode=mode,
                                config=config)
    from bbcs.durable import NotDurable, put_durable

    key = keys.plan(settings.mission)
    try:
        with Blackboard(settings, component="planner") as board:
            stores = put_durable(board, key, the_plan, timeout=wait)
    except NotDurable as exc:
        raise options.fail(f"published {key} to the agents, but it is not on disk: {exc}") from None
    except BlackboardError as exc:
        raise options.fail(str(exc)) from None
    typer.echo(f"published {key}: {len(the_plan.tasks)} tasks (on disk in {', '.join(stores)})")


def dashboard(
    host: Annotated[str, typer.Option(help="Address to listen on; 0.0.0.0 opens it to the network (then "
                                      "commands need the token it prints in its address).")] = "127.0.0.1",
    port: Annotated[int, typer.Option(help="TCP port to listen on.", min=1, max=65535)] = 8080,
    allow_host: Annotated[Optional[list[str]], typer.Option(
        help="Another name browsers reach it by (repeatable): Host and Origin headers must name it.")] = None,
    token: Annotated[Optional[str], typer.Option(
        envvar="COMETS_DASHBOARD_TOKEN", help="The commands' token beyond loopback (default: a new random one).",
        show_envvar=True)] = None,
    connect: options.Connect = None, listen: options.Listen = None, mode: options.Mode = None,
    config: options.Config = None, mission: options.Mission = None,
) -> None:
    """Serve the web dashboard: the map (terrain mosaic, UAVs, tracks, alarms, fire front and its history),
    each camera's raw and stabilised video, the fleet's status, commands and the latency from exposure."""
    from bbcs.cli.roles import run_until_stopped
    from bbcs.endpoints import PortInUse
    from ground_segment.dashboard.server import DashboardServer

    settings = options.settings(mission=mission, connect=connect, listen=listen, mode=mode, config=config)
    started: list[DashboardServer] = []

    def serve(board: Blackboard) -> DashboardServer:
        started.append(DashboardServer(board, host, port, allow_hosts=tuple(allow_host or ()), token=token))
        typer.echo(f"dashboard on {started[0].url} (Ctrl-C to stop)", err=True)
        return started[0]
    run_until_stopped(settings, "dashboard", serve, "", errors=(PortInUse,))


def foxglove(
    host: Annotated[str, typer.Option(help="Address to listen on (the server only sends; beyond loopback anyone "
                                      "who reaches it sees the mission).")] = "127.0.0.1",
    port: Annotated[int, typer.Option(help="TCP port (Foxglove's default: 8765).", min=1, max=65535)] = 8765,
    max_clients: Annotated[int, typer.Option(help="Clients served at once (more are refused).", min=1,
                                             max=256)] = 16,
    client_mb: Annotated[float, typer.Option(help="MiB of messages that may wait for one client (beyond, its oldest "
                                             "images are dropped).", min=0.5, max=256)] = 8.0,
    allow_origin: Annotated[Optional[list[str]], typer.Option(
        help="A web page (origin) allowed to connect beside Foxglove's own app.")] = None,
    connect: options.Connect = None, listen: options.Listen = None, mode: options.Mode = None,
    config: options.Config = None, mission: options.Mission = None,
) -> None:
    """Serve the mission live to Foxglove (its WebSocket protocol, its schemas): every camera, each UAV's pose,
    trail and fix, the fire front on the map, alarms, tracks and telemetry (docs/foxglove.md). Each client's
    waiting messages are bounded, and one that stops reading is closed."""
    from bbcs.cli.roles import run_until_stopped
    from bbcs.endpoints import PortInUse, check_listen
    from ground_segment.foxglove_bridge import FoxgloveBridge

    try:
        check_listen(host, port, flag="--port")
    except PortInUse as exc:
        raise options.fail(str(exc), 2) from None
    settings = options.settings(mission=mission, connect=connect, listen=listen, mode=mode, config=config)
    from ground_segment.foxglove_server import FOXGLOVE_ORIGINS

    def make(board):
        return FoxgloveBridge(board, host=host, port=port, max_clients=max_clients,
                              client_bytes=int(client_mb * 2**20), origins=[*FOXGLOVE_ORIGINS, *(allow_origin or [])])
    run_until_stopped(settings, "foxglove", make,
                      f"foxglove on ws://{host}:{port}: in Foxglove, Open connection > Foxglove WebSocket (Ctrl-C to "
                      "stop)")


def up_roles(choices: dict) -> list[tuple[str, str, list[str]]]:
    """What of the ground segment ``comets up`` starts: EMS, DACLE and TMS in the station's process
    (``choices["isolate"]``: one each), with the ``choices["set"]`` parameters of its consumers, and the dashboard
    on ``choices["dashboard_port"]`` unless it is None."""
    from service_layer.plugins import CONSUMERS, passed_on

    names = ["ems", "dacle", "tms"]
    settings = choices.get("set", [])
    if choices.get("isolate"):
        roles = [("ground", name, ["station", "--consumer", name, *passed_on(settings, [name], CONSUMERS, "consumer")])
                 for name in names]
    else:
        roles = [("station", "station", ["station", *(arg for name in names for arg in ("--consumer", name)),
                                         *passed_on(settings, names, CONSUMERS, "consumer")])]
    if choices.get("dashboard_port") is not None:
        roles.append(("station", "dashboard", ["dashboard", "--port", str(choices["dashboard_port"])]))
    return roles


def register(app: typer.Typer) -> None:
    app.command()(report)
    app.add_typer(dacle_app, name="dacle")
    app.add_typer(tms_app, name="tms")
    app.add_typer(consumers_app, name="consumers")
    app.command()(station)
    app.command()(command)
    app.command()(status)
    app.command()(plan)
    app.command()(dashboard)
    app.command()(foxglove)
