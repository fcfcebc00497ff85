"""`comets access init`: the users, passwords and rules a router enforces (:mod:`bbcs.access`)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from bbcs import keys
from bbcs.access import write_access
from bbcs.cli import options

app = typer.Typer(help="Users, passwords and access rules for the router.", no_args_is_help=True)


@app.command()
def init(
    out: Annotated[Path, typer.Option(help="Folder to write (created, readable by you only).")],
    uav: Annotated[list[str], typer.Option(help="A UAV of the fleet (repeatable).")],
    mission: options.Mission = None,
    force: Annotated[bool, typer.Option(help="Replace the users and passwords already in the folder.")] = False,
) -> None:
    """Create a user and password per UAV and per role (aiip, ground, store, world, admin), and the rules:
    each UAV writes only under its own uav/<uav>/ keys and receives only its own commands."""
    if (out / "credentials.txt").exists() and not force:
        raise options.fail(f"{out} already holds users (--force replaces them and their passwords)", 2)
    mission = mission or "demo"
    try:
        for name in [mission, *uav]:
            keys.validate_segment(name)
    except ValueError as exc:
        raise options.fail(str(exc).splitlines()[0], 2) from None
    passwords = write_access(out, mission, uav)
    typer.echo(f"wrote {out}/credentials.txt and access.json for mission {mission}: "
               f"`comets router --access {out}` enforces them")
    typer.echo("each process takes its user's file, e.g. `env $(cat " + str(out / "uav-karma.env") + ") comets agent ...`:")
    for user in passwords:
        typer.echo(f"  {user:12s} {out / (user + '.env')}")
