"""`comets router` and `comets store`: the blackboard's own roles."""

from __future__ import annotations

import logging
import signal
import threading
from pathlib import Path
from typing import Annotated, Optional

import typer

from bbcs.board import Blackboard
from bbcs.cli import options
from bbcs.errors import BlackboardError
from bbcs.extensions import load_installed
from bbcs.router import Router
from bbcs.store import Store

log = logging.getLogger(__name__)


SIGNAL_CHECK_S = 0.5
"""How often a waiting main thread wakes: a signal delivered to another thread (Zenoh's) is handled only
when the main thread runs, and a wait without a timeout would never see it."""


def wait_for_signal(done: threading.Event) -> None:
    """Block the main thread until ``done`` is set (by a signal handler, say), waking to let handlers run."""
    while not done.wait(SIGNAL_CHECK_S):
        pass


def wait_for_stop_signal() -> None:
    """Block until SIGINT or SIGTERM."""
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    wait_for_signal(stop)


def run_until_stopped(settings, component: str, make, banner: str | None,
                      errors: tuple[type[Exception], ...] = ()) -> None:
    """Open the blackboard as ``component``, build a runner with ``make(board)`` (anything with ``run``
    and ``stop``), and run it on a thread until it is done or SIGINT/SIGTERM stops it. A BlackboardError
    (or one of ``errors``), from ``make`` or from the run, is a clean failure with its message; anything
    else the run raises, one line (the traceback in the log at DEBUG) and exit status 1."""
    failed: list[BaseException] = []

    def work(runner) -> None:
        try:
            runner.run()
        except BaseException as exc:        # reported by the main thread, which owns the exit status
            failed.append(exc)
    try:
        with Blackboard(settings, component=component) as board:
            runner = make(board)
            for sig in (signal.SIGINT, signal.SIGTERM):
                signal.signal(sig, lambda *_: runner.stop())
            if banner:
                typer.echo(banner, err=True)
            worker = threading.Thread(target=work, args=(runner,), name=component)
            worker.start()
            while worker.is_alive():
                worker.join(0.5)   # the main thread stays free for signals
    except (BlackboardError, *errors) as exc:
        raise options.fail(str(exc)) from None
    if failed:
        exc = failed[0]
        if isinstance(exc, (BlackboardError, *errors)):
            raise options.fail(str(exc)) from None
        log.debug("%s failed", component, exc_info=exc)
        raise options.fail(f"{component} stopped: {type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}"
                           " (COMETS_LOG=DEBUG shows where)") from None


def router(
    connect: options.Connect = None,
    listen: options.Listen = None,
    mode: options.Mode = None,
    config: options.Config = None,
    mission: options.Mission = None,
    name: Annotated[str, typer.Option(help="Name of this router in presence.")] = "router",
    access: Annotated[Optional[Path], typer.Option(
        help="Folder of users and rules (comets access init): authenticate every client, filter what it may do.",
        exists=True, file_okay=False)] = None,
    tls: Annotated[Optional[Path], typer.Option(
        help="Folder of certificates (comets certs) for tls/ endpoints, clients' certificates checked.",
        exists=True, file_okay=False)] = None,
) -> None:
    """Run an embedded Zenoh router (default: listen on tcp/127.0.0.1:7447); --connect links it to other
    routers (a mesh across hosts)."""
    settings = options.settings(mission=mission, connect=connect, listen=listen, mode=mode or "router",
                                config=config, access=access, tls=tls)
    try:
        with Router(settings, name=name) as hub:
            typer.echo(f"router {name} listening on {', '.join(hub.endpoints)} (Ctrl-C to stop)", err=True)
            wait_for_stop_signal()
    except BlackboardError as exc:
        raise options.fail(str(exc)) from None


def store(
    data: options.DataDir = None,
    name: Annotated[str, typer.Option(help="Name of this store (several may run).")] = "store",
    history: Annotated[int, typer.Option(help="Samples kept per key.", min=1)] = 1000,
    frame_history: Annotated[int, typer.Option(help="Samples kept per image key.", min=1)] = 50,
    frame_interval: Annotated[float, typer.Option(help="Seconds between two samples of a camera's stream written "
                                                  "to disk (0: every frame); the latest is always kept.",
                                                  min=0.0, max=3600.0)] = 1.0,
    fsync: Annotated[bool, typer.Option(help="Commit with fsync: survives power loss, slower.")] = False,
    max_error_keys: Annotated[int, typer.Option(help="Components whose error reports it keeps (errors/<component>); "
                                                "reports of more are refused.", min=1)] = 256,
    error_history: Annotated[int, typer.Option(help="Samples kept per errors/ key.", min=1)] = 100,
    max_keys: Annotated[int, typer.Option(help="Keys kept per mission; samples of more keys are refused.",
                                          min=1)] = 20_000,
    max_missions: Annotated[int, typer.Option(help="Missions kept; samples of more are refused.", min=1)] = 64,
    queue_mb: Annotated[int, typer.Option(help="MiB of accepted samples that may wait for the disk (while it fails: "
                                          "beyond, samples are kept in memory only and counted).", min=1)] = 256,
    connect: options.Connect = None,
    listen: options.Listen = None,
    mode: options.Mode = None,
    config: options.Config = None,
    mission: options.Mission = None,
) -> None:
    """Run a store: the blackboard's memory, answering get for any selector."""
    settings = options.settings(mission=mission, connect=connect, listen=listen, mode=mode, config=config,
                                data_dir=data)
    load_installed()                             # the plug-ins' schemas: what they publish is validated
    try:
        with Blackboard(settings, component=name) as board, \
                Store(board, settings.data_dir, name=name, history=history, bulky_history=frame_history,
                      fsync=fsync, max_error_keys=max_error_keys, error_history=error_history, max_keys=max_keys,
                      max_missions=max_missions, queue_bytes=queue_mb * 2**20,
                      frame_interval_s=frame_interval) as memory:
            typer.echo(f"store {name}: {len(memory.db.known_keys())} keys in {memory.db.path} (Ctrl-C to stop)",
                       err=True)
            wait_for_stop_signal()
    except BlackboardError as exc:
        raise options.fail(str(exc)) from None
