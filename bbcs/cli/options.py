"""The connection flags every role takes, as in the Zenoh examples."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from bbcs.errors import BlackboardError
from bbcs.settings import Settings, load_settings

Connect = Annotated[Optional[list[str]], typer.Option(
    "-e", "--connect", help="Zenoh endpoint to connect to (repeatable), e.g. tcp/127.0.0.1:7447.")]
Listen = Annotated[Optional[list[str]], typer.Option(
    "-l", "--listen", help="Zenoh endpoint to listen on (repeatable).")]
Mode = Annotated[Optional[str], typer.Option(
    "-m", "--mode", help="Zenoh mode: peer, client or router.")]
Config = Annotated[Optional[Path], typer.Option(
    "-c", "--config", help="Zenoh configuration file (JSON5); flags override it.", exists=True, dir_okay=False)]
DataDir = Annotated[Optional[Path], typer.Option("--data", help="Directory of the store's database "
                                                  "(default .comets/store).")]
Mission = Annotated[Optional[str], typer.Option(
    "--mission", help="Mission name: keys live under comets/<mission>/ (default: demo).")]


def settings(*, mission: str | None, connect: list[str] | None, listen: list[str] | None,
             mode: str | None, config: Path | None, **more) -> Settings:
    """Settings from the common flags (None: not given) and any extra flags."""
    try:
        return load_settings(mission=mission, connect=connect or None, listen=listen or None,
                             mode=mode, config_file=config, **more)
    except (ValueError, BlackboardError) as exc:
        raise typer.BadParameter(str(exc)) from None


class SettingRefused(ValueError):
    """A ``--set NAME.FIELD=VALUE`` that names no declared parameter or gives it a value it does not take."""


def fail(message: str, code: int = 1) -> typer.Exit:
    """Print an error for the user and return the Exit to raise."""
    typer.secho(f"error: {message}", err=True, fg=typer.colors.RED)
    return typer.Exit(code)
