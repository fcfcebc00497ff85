"""The ``comets`` command.

The blackboard's own roles (``router``, ``store``, ``bb``, ``up``) are built
in; the other packages add theirs through the entry-point group
``comets.commands`` (each entry is a ``register(app)`` callable). A command
plug-in that fails to load is logged and skipped, never fatal.
"""

from __future__ import annotations

import logging
import os
from importlib.metadata import entry_points

import typer

from bbcs.cli import access, bb, certs, recordings, roles, up
from bbcs.cli.launch import stop_with_parent

log = logging.getLogger("comets")

app = typer.Typer(help="COMETS-Z: multi-UAV fire monitoring on a Zenoh blackboard.", no_args_is_help=True,
                  pretty_exceptions_enable=False)
app.command()(roles.router)
app.command()(roles.store)
app.command()(up.up)
app.add_typer(bb.app, name="bb")
app.add_typer(access.app, name="access")
app.command()(certs.certs)
app.command()(recordings.record)
app.command()(recordings.replay)
app.command()(access.secrets)


def _load_plugins() -> None:
    for ep in entry_points(group="comets.commands"):
        try:
            ep.load()(app)
        except Exception as exc:
            log.error("command plug-in %s (%s) failed to load: %s", ep.name, ep.value, exc)


def main() -> None:
    logging.basicConfig(level=os.environ.get("COMETS_LOG", "WARNING").upper(),
                        format="%(asctime)s %(name)s %(levelname)s: %(message)s")
    stop_with_parent()                               # a child of comets up ends with it
    _load_plugins()
    app()


if __name__ == "__main__":
    main()
