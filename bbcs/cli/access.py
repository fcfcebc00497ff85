"""`comets access init`: the users, passwords and rules a router enforces (:mod:`bbcs.access`)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from bbcs import keys
from bbcs.access import write_access
from bbcs.cli import options
from bbcs.files import FileRefused, output_folder

app = typer.Typer(help="Users, passwords and access rules for the router.", no_args_is_help=True)


PluginOpt = Annotated[Optional[list[str]], typer.Option(
    "--plugin", help="A plug-in image service (repeatable): a user of its own, plugin-<name>, confined to ext/<name>/.")]


def writable_folder(out: Path) -> Path:
    """``--out`` as a folder to write into (created when its parent exists); else exit 2."""
    try:
        return output_folder(out)
    except FileRefused as exc:
        raise options.fail(f"--out {exc}", 2) from None


def checked_names(mission: str | None, uavs: list[str], plugins: list[str] = ()) -> str:
    """The mission (default demo), once it, the UAVs' and the plug-ins' names are valid key segments; else
    exit 2."""
    mission = mission or "demo"
    try:
        for name in [mission, *uavs, *plugins]:
            keys.validate_segment(name)
    except ValueError as exc:
        raise options.fail(str(exc).splitlines()[0], 2) from None
    return mission


@app.command()
def init(
    out: Annotated[Path, typer.Option(help="Folder to write (created, readable by you only).")],
    uav: Annotated[list[str], typer.Option(help="A UAV of the fleet (repeatable).")],
    plugin: PluginOpt = None,
    mission: options.Mission = None,
    force: Annotated[bool, typer.Option(help="Replace the users and passwords already in the folder.")] = False,
) -> None:
    """Create a user and password per UAV and per role (aiip, ground, store, world, admin), and the rules:
    each UAV writes only under its own uav/<uav>/ keys and receives only its own commands."""
    out = writable_folder(out)
    if (out / "credentials.txt").exists() and not force:
        raise options.fail(f"{out} already holds users (--force replaces them and their passwords)", 2)
    mission = checked_names(mission, uav, plugin or [])
    passwords = write_access(out, mission, uav, plugin or [])
    typer.echo(f"wrote {out}/credentials.txt and access.json for mission {mission}: "
               f"`comets router --access {out}` enforces them")
    typer.echo("each process takes its user's file, e.g. `env $(cat " + str(out / "uav-karma.env") + ") comets agent ...`:")
    for user in passwords:
        typer.echo(f"  {user:12s} {out / (user + '.env')}")


def secrets(
    out: Annotated[Path, typer.Option(help="Folder to write: access/ (users, rules), certs/ (TLS), router.json5.")],
    uav: Annotated[list[str], typer.Option(help="A UAV of the fleet (repeatable).")],
    host: Annotated[list[str], typer.Option(help="A name or address clients reach the router by (repeatable).")] = [
        "router", "localhost", "127.0.0.1"],
    mounted_at: Annotated[str, typer.Option(help="Where the folder is seen by the router (the compose file "
                                                 "mounts it at /secrets).")] = "/secrets",
    listen: Annotated[str, typer.Option(help="The router's endpoint.")] = "tls/[::]:7447",
    plugin: PluginOpt = None,
    mission: options.Mission = None,
    force: Annotated[bool, typer.Option(help="Replace users, passwords and certificates already there.")] = False,
) -> None:
    """Everything a secured deployment needs (docker-compose.yml uses it): a user and password per UAV and
    role with the access rules, a certificate authority with the router's and every user's certificate,
    the Zenoh router's configuration (router.json5) that enforces both, and the dashboard's command token."""
    import secrets as random

    from bbcs.access import router_config, users, write_private
    from bbcs.cli.certificates import make_certificates

    out = writable_folder(out)
    if (out / "access" / "credentials.txt").exists() and not force:
        raise options.fail(f"{out} already holds secrets (--force replaces them)", 2)
    plugins = plugin or []
    mission = checked_names(mission, uav, plugins)
    write_access(out / "access", mission, uav, plugins)
    make_certificates(out / "certs", routers={"router": host}, clients=users(uav, plugins))
    config = router_config(access=f"{mounted_at}/access", certs=f"{mounted_at}/certs", listen=listen,
                           mission=mission, uavs=uav, plugins=plugins)
    (out / "router.json5").write_text(config)
    token = random.token_urlsafe(18)
    write_private(out / "access" / "dashboard.env", f"COMETS_DASHBOARD_TOKEN={token}\n")
    typer.echo(f"wrote {out}/access (users, rules), {out}/certs (authority, router, {len(users(uav, plugins))} users) and "
               f"{out}/router.json5 (the router, with its files under {mounted_at})")
    typer.echo(f"the dashboard's commands need its token ({out}/access/dashboard.env): open "
               f"http://127.0.0.1:8080/#token={token}")
