"""`comets up`: the whole system on one machine, behind one command.

It starts the embedded router (in this process) and a store, runs what the
``comets.prepare`` entry points ask for first (``(label, argv)`` pairs: the image
kernels' compilation, which on a first start takes longer than a role's
readiness wait), then starts the roles that other packages contribute through
the ``comets.up`` entry points (each a function of the command's choices
returning ``(role, name, argv)`` triples: the UAV agents of ``--scenario``, ...),
waits until each is present on the blackboard (a role still working, its CPU
time growing, is given up to three times the wait; one that exits is reported
at once), prints where to look (the dashboard's URL among it), and stops
everything on Ctrl-C, SIGINT or SIGTERM. A role that fails later is started
again (``bbcs.cli.launch.RESTARTS`` times in ten minutes; meanwhile an image
service's other instances take its UAVs); the mission ends only when one fails
more often than that. In a terminal it then redraws the live
status tables of the ``comets.status`` entry points (the fleet) every
STATUS_EVERY_S.
"""

from __future__ import annotations

import logging
import os
import signal
import sys
import threading
import time
from collections import Counter
from importlib.metadata import entry_points
from pathlib import Path
from typing import Annotated, Optional

import typer

from bbcs.board import Blackboard
from bbcs.cli import options
from bbcs.endpoints import PortInUse, check_listen
from bbcs.errors import BlackboardError
from bbcs.cli.launch import CORES_ENV, Supervisor
from bbcs.cli.roles import SIGNAL_CHECK_S
from bbcs.router import Router
from bbcs.settings import ZenohSettings


log = logging.getLogger(__name__)

MAX_WORKERS = 8
"""The most instances of each image service ``comets up --workers`` starts on one machine."""
STATUS_EVERY_S = 2.0
"""Seconds between redraws of the live status table (in a terminal only)."""


def contributed_roles(choices: dict) -> list[tuple[str, str, list[str]]]:
    """Roles from the ``comets.up`` entry points; one that fails is logged and skipped, but a ``--set`` a
    plug-in refuses (``options.SettingRefused``) is the user's to mend: said, and nothing starts."""
    roles = []
    for ep in entry_points(group="comets.up"):
        try:
            roles.extend(ep.load()(choices))
        except options.SettingRefused as exc:
            raise options.fail(str(exc), 2) from None
        except Exception as exc:
            log.error("comets.up plug-in %s failed: %s", ep.name, exc)
            typer.secho(f"warning: {ep.name} roles not started: {exc}", err=True, fg=typer.colors.YELLOW)
    return roles


def check_settings(choices: dict) -> None:
    """Fail, before anything starts, on a ``--set`` that a plug-in refuses or that no role's command line
    carries (each plug-in passes on those of its own). The roles made to see it are not started: those are
    made after the preparations, when the world's epoch is taken."""
    passed = {argv[i + 1] for _, _, argv in contributed_roles(choices) for i, arg in enumerate(argv[:-1])
              if arg == "--set"}
    unclaimed = [setting for setting in choices["set"] if setting not in passed]
    if unclaimed:
        raise options.fail(f"--set {unclaimed[0]!r}: no role comets up starts runs "
                           f"{unclaimed[0].partition('.')[0]!r} (`comets services list`)", 2)


def preparations(choices: dict) -> list[tuple[str, list[str]]]:
    """What the ``comets.prepare`` entry points ask to run before the roles: (label, argv) each."""
    steps = []
    for ep in entry_points(group="comets.prepare"):
        try:
            steps.extend(ep.load()(choices))
        except Exception as exc:
            log.error("comets.prepare plug-in %s failed: %s", ep.name, exc)
    return steps


def wait_ready(board: Blackboard, role: str, name: str, child, timeout: float) -> str | None:
    """Wait until ``alive/<role>/<name>`` is present; why not when it does not come: the child exited, or it
    was idle past ``timeout`` (a child still working, its CPU time growing, gets up to three times that)."""
    arrived = threading.Event()
    watcher = board.watch_presence(lambda r, n, alive: alive and (r, n) == (role, name) and arrived.set(), role)
    started = time.monotonic()
    deadline, cpu = started + timeout, child.cpu_s()
    try:
        while not arrived.wait(1.0):
            if child.process.poll() is not None:
                return f"{role} {name} exited with code {child.process.returncode} before it came up"
            now, used = time.monotonic(), child.cpu_s()
            if used - cpu > 0.2:                         # busy (loading, compiling): more time, within bounds
                deadline = min(max(deadline, now + timeout / 4), started + 3 * timeout)
            cpu = used
            if now > deadline:
                return f"{role} {name} did not come up within {now - started:.0f} s"
        return None
    finally:
        board.disown(watcher)


def status_watchers(board: Blackboard) -> list:
    """Live status tables from the ``comets.status`` entry points (each built on ``board``, with ``table()``
    and ``close()``); one that fails is logged and skipped. Closed with the board."""
    watchers = []
    for ep in entry_points(group="comets.status"):
        try:
            watchers.append(board.own(ep.load()(board)))
        except Exception as exc:
            log.error("comets.status plug-in %s failed: %s", ep.name, exc)
    return watchers


def _redraw_status(watchers: list, shown: int) -> int:
    """Print the status tables over the ``shown`` lines printed last time; the lines printed now."""
    text = "\n".join(watcher.table() for watcher in watchers)
    typer.echo((f"\033[{shown}F\033[J" if shown else "\n") + text)
    return text.count("\n") + 1


def local_endpoint(listen: str) -> str:
    """Where a process on this machine reaches a router listening on ``listen``."""
    for wildcard in ("0.0.0.0", "[::]"):
        listen = listen.replace(wildcard, "127.0.0.1")
    return listen


def up(
    data: options.DataDir = None,
    scenario: Annotated[str, typer.Option(help="Scenario whose UAVs to run.")] = "gestosa_g520",
    speed: Annotated[Optional[float], typer.Option(help="Simulated seconds per wall-clock second.")] = None,
    duration: Annotated[Optional[float], typer.Option(help="Simulated seconds to run.")] = None,
    ready_timeout: Annotated[float, typer.Option(help="Seconds to wait for each role to be present (one still busy "
                                                      "starting gets up to three times this).")] = 60.0,
    workers: Annotated[int, typer.Option(help="Instances of the image services (they share the UAVs' streams).",
                                         min=1, max=MAX_WORKERS)] = 1,
    isolate: Annotated[bool, typer.Option("--isolate/--co-host", help="One process per image service and per "
                                          "consumer (default: the image services in one process, the consumers "
                                          "in the station's, each frame decoded once).")] = False,
    cores: Annotated[Optional[int], typer.Option(help="Cores the mission may use on this host (default: all; "
                                                      "COMETS_CORES): the image services' workers and every "
                                                      "process's native pools are sized from it.", min=1,
                                                 max=256)] = None,
    connect: options.Connect = None,
    listen: options.Listen = None,
    mode: options.Mode = None,
    config: options.Config = None,
    mission: options.Mission = None,
    dashboard: Annotated[bool, typer.Option("--dashboard/--no-dashboard",
                                            help="Serve the web dashboard (--no-dashboard runs headless).")] = True,
    dashboard_port: Annotated[int, typer.Option(help="The dashboard's port on 127.0.0.1.", min=1, max=65535)] = 8080,
    set_: Annotated[Optional[list[str]], typer.Option(
        "--set", help="A declared parameter of a service or consumer it runs, NAME.FIELD=VALUE, e.g. "
                      "tms.min_interval_s=0.5 (repeatable; `comets services params` lists them).")] = None,
) -> None:
    """Start router, store, world, UAV agents, AIIP services, ground segment and dashboard on this machine;
    Ctrl-C stops them all.

    The embedded router listens on ``-l`` (default tcp/127.0.0.1:7447) and may
    join other routers with ``-e``.
    """
    if mode not in (None, "router"):
        raise options.fail("comets up embeds the router: its mode is router", 2)
    settings = options.settings(mission=mission, connect=connect, listen=listen, mode="router", config=config,
                                data_dir=data)
    try:
        settings.zenoh.to_config(default_mode="router")     # a bad -c file is said first, whatever else is wrong
    except BlackboardError as exc:
        raise options.fail(str(exc), 2) from None
    if dashboard:
        try:
            check_listen("127.0.0.1", dashboard_port, flag="--dashboard-port (or run headless with --no-dashboard)")
        except PortInUse as exc:
            raise options.fail(str(exc), 2) from None
    choices = {"scenario": scenario, "speed": speed, "duration": duration, "workers": workers,
               "isolate": isolate, "dashboard_port": dashboard_port if dashboard else None, "set": list(set_ or [])}
    if choices["set"]:
        check_settings(choices)                          # said before anything starts
    if cores is not None:                                # the children read it: their workers and pools
        os.environ[CORES_ENV] = str(cores)
    wake = threading.Event()
    interrupted = threading.Event()

    def on_signal(*_: object) -> None:
        interrupted.set()
        wake.set()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, on_signal)
    try:
        with Router(settings) as hub, Supervisor(exited=wake) as children:
            endpoint = local_endpoint(hub.endpoints[0])
            client = settings.model_copy(update={"zenoh": ZenohSettings(mode="client", connect=[endpoint])})
            store = children.start("store", "store", "--data", str(settings.data_dir), "--mission",
                                   settings.mission, "-e", endpoint, stage=STORE_STAGE)
            common = ["--mission", settings.mission, "-e", endpoint]
            for label, argv in preparations(choices):
                typer.echo(f"{label} ...", err=True)
                if children.run_once(*argv, interrupted=interrupted) is None:
                    raise options.fail("interrupted", 130)
            roles = contributed_roles(choices)           # after the preparations: the world's epoch is taken now
            started = [(role, name, children.start(label, *argv, *common, stage=stop_stage(role)))
                       for label, (role, name, argv) in zip(labels(roles), roles)]
            with Blackboard(client, component="up") as board:
                for role, name, child in [("store", "store", store), *started]:
                    problem = wait_ready(board, role, name, child, ready_timeout)
                    if problem is not None:
                        raise options.fail(problem)
                url = (f"http://127.0.0.1:{dashboard_port}/"
                       if any(role == "station" and name == "dashboard" for role, name, _ in started) else None)
                _print_welcome(settings.mission, endpoint, settings.data_dir, store.process.pid,
                               [(child.name, child.process.pid) for _, _, child in started], url)
                finished: set[str] = set()
                watchers = status_watchers(board) if sys.stdout.isatty() else []
                shown = 0                                         # lines of the status table on the screen
                while True:
                    if not wake.wait(STATUS_EVERY_S if watchers else SIGNAL_CHECK_S):   # awake for signals
                        if watchers:
                            shown = _redraw_status(watchers, shown)
                        continue
                    wake.clear()
                    if interrupted.is_set():
                        break
                    for child in [c for c in children.failed() if c.process.returncode != 0]:
                        code = child.process.returncode
                        if not children.may_restart(child):
                            raise options.fail(f"{child.name} stopped (code {code}) {len(child.restarts) + 1} times; "
                                               "shutting down")
                        children.restart(child)
                        typer.echo(f"{child.name} stopped (code {code}); started again", err=True)
                        shown = 0
                    if store.process.poll() == 0:
                        raise options.fail("the store stopped; shutting down")
                    for child in children.failed():          # ended by themselves, successfully
                        if child.name not in finished:
                            finished.add(child.name)
                            typer.echo(f"{child.name} finished; the rest stays up (Ctrl-C to stop)", err=True)
                            shown = 0                             # the table goes on below the message
    except BlackboardError as exc:
        raise options.fail(str(exc)) from None
    typer.echo("stopped", err=True)


def labels(roles: list[tuple[str, str, list[str]]]) -> list[str]:
    """Each role's name in the log and the welcome: "<role> <name>", numbered where a role runs several
    instances ("aiip fire 2")."""
    counts = Counter((role, name) for role, name, _ in roles)
    seen: Counter = Counter()
    names = []
    for role, name, _ in roles:
        seen[(role, name)] += 1
        names.append(f"{role} {name}" + (f" {seen[(role, name)]}" if counts[(role, name)] > 1 else ""))
    return names


STOP_ORDER = (("world", "agent"), ("aiip",))
"""Who stops first: the producers, then the image services; every other role (the ground segment) after
them, and the store last (:data:`STORE_STAGE`), so that the records put on the way reach its disk."""
STORE_STAGE = len(STOP_ORDER) + 1


def stop_stage(role: str) -> int:
    """When a role's process stops (lower first)."""
    return next((i for i, roles in enumerate(STOP_ORDER) if role in roles), len(STOP_ORDER))


def _print_welcome(mission: str, endpoint: str, data_dir: Path, store_pid: int,
                   others: list[tuple[str, int]], dashboard_url: str | None) -> None:
    roles = "".join(f"  {label:18s} pid {pid}\n" for label, pid in others)
    typer.echo(
        f"COMETS-Z is up (mission {mission})\n"
        + (f"  dashboard          {dashboard_url}\n" if dashboard_url else "")
        + f"  router             {endpoint}\n"
        f"  store              {data_dir} (pid {store_pid})\n"
        f"{roles}"
        f"Try, in another terminal:\n"
        f"  .venv/bin/comets bb put comets/{mission}/mission/status --schema MissionStatus "
        f"--json '{{\"mission\": \"{mission}\", \"state\": \"running\"}}'\n"
        f"  .venv/bin/comets bb ls\n"
        f"  .venv/bin/comets bb sub 'comets/{mission}/uav/*/telemetry'\n"
        f"  .venv/bin/comets bb get 'comets/{mission}/**'\n"
        f"  .venv/bin/comets bb sub 'comets/{mission}/**'\n"
        f"  .venv/bin/comets status                        # every UAV, live\n"
        f"  .venv/bin/comets dacle alarms                  # the fire alarms so far\n"
        f"  .venv/bin/comets tms export --out map.tif      # the terrain map, for QGIS\n"
        f"  .venv/bin/comets command heron look_at --target 50,50,0 --dwell 10\n"
        f"Ctrl-C stops everything."
    )
