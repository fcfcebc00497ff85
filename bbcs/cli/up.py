"""`comets up`: the whole system on one machine, behind one command.

For now it starts the embedded router (in this process) and a store, waits
until the store is present on the blackboard, prints where to look, and stops
everything on Ctrl-C, SIGINT or SIGTERM.
"""

from __future__ import annotations

import signal
import threading
from pathlib import Path
from typing import Annotated, Optional

import typer

from bbcs.board import Blackboard
from bbcs.cli import options
from bbcs.errors import BlackboardError
from bbcs.launch import Supervisor
from bbcs.router import Router
from bbcs.settings import ZenohSettings


def local_endpoint(listen: str) -> str:
    """Where a process on this machine reaches a router listening on ``listen``."""
    for wildcard in ("0.0.0.0", "[::]"):
        listen = listen.replace(wildcard, "127.0.0.1")
    return listen


def up(
    data: Annotated[Optional[Path], typer.Option("--data", help="Directory of the store's database.")] = None,
    ready_timeout: Annotated[float, typer.Option(help="Seconds to wait for each role to be present.")] = 30.0,
    connect: options.Connect = None,
    listen: options.Listen = None,
    mode: options.Mode = None,
    config: options.Config = None,
    mission: options.Mission = None,
) -> None:
    """Start the router and the store on this machine; Ctrl-C stops them.

    The embedded router listens on ``-l`` (default tcp/127.0.0.1:7447) and may
    join other routers with ``-e``.
    """
    if mode not in (None, "router"):
        raise options.fail("comets up embeds the router: its mode is router", 2)
    settings = options.settings(mission=mission, connect=connect, listen=listen, mode="router", config=config,
                                data_dir=data)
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
                                   settings.mission, "-e", endpoint)
            with Blackboard(client, component="up") as board:
                if not board.wait_for_presence("store", "store", ready_timeout):
                    raise options.fail(f"the store did not come up within {ready_timeout:.0f} s")
                _print_welcome(settings.mission, endpoint, settings.data_dir, store.process.pid)
                wake.wait()
                if not interrupted.is_set():
                    raise options.fail(f"{', '.join(c.name for c in children.failed())} stopped; shutting down")
    except BlackboardError as exc:
        raise options.fail(str(exc)) from None
    typer.echo("stopped", err=True)


def _print_welcome(mission: str, endpoint: str, data_dir: Path, store_pid: int) -> None:
    typer.echo(
        f"COMETS-Z blackboard is up (mission {mission})\n"
        f"  router  {endpoint}\n"
        f"  store   {data_dir} (pid {store_pid})\n"
        f"Try, in another terminal:\n"
        f"  .venv/bin/comets bb put comets/{mission}/mission/status --schema MissionStatus "
        f"--json '{{\"mission\": \"{mission}\", \"state\": \"running\"}}'\n"
        f"  .venv/bin/comets bb ls\n"
        f"  .venv/bin/comets bb get 'comets/{mission}/**'\n"
        f"  .venv/bin/comets bb sub 'comets/{mission}/**'\n"
        f"Ctrl-C stops everything."
    )
