"""`comets certs`: a development authority and certificates for mutual TLS (:mod:`bbcs.cli.certificates`)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from bbcs.access import users
from bbcs.cli import options
from bbcs.cli.certificates import make_certificates
from bbcs.files import FileRefused, output_folder


def certs(
    out: Annotated[Path, typer.Option(help="Folder to write (its authority is reused when there).")],
    host: Annotated[list[str], typer.Option(help="A host name or address clients reach the router by "
                                                 "(repeatable).")] = ["localhost", "127.0.0.1"],
    uav: Annotated[list[str], typer.Option(help="A UAV: a certificate for it and one per role "
                                                "(aiip, ground, store, world, admin); repeatable.")] = [],
    client: Annotated[list[str], typer.Option(help="Another client certificate to make (repeatable).")] = [],
    days: Annotated[int, typer.Option(help="Days the certificates are valid.", min=1)] = 365,
) -> None:
    """Create a development certificate authority (ca.pem) and, signed by it, the router's certificate for
    --host and a client certificate per user: links between hosts then use tls/ endpoints, both sides checked."""
    try:
        out = output_folder(out)
    except FileRefused as exc:
        raise options.fail(f"--out {exc}", 2) from None
    names = [*users(uav), *client]
    written = make_certificates(out, routers={"router": host}, clients=names, days=days)
    typer.echo(f"wrote {len(written)} files in {out}: the router's certificate for {', '.join(host)}, "
               f"clients {', '.join(names)}")
    typer.echo(f"use them with COMETS_ZENOH__TLS={out} (and COMETS_ZENOH__TLS_NAME when the name is not the user) "
               "and tls/HOST:7447 endpoints")
