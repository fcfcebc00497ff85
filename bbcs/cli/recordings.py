"""`comets record` and `comets replay`: a mission to an MCAP file and back (:mod:`bbcs.recording`)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from bbcs import keys
from bbcs.cli import options
from bbcs.cli.roles import run_until_stopped
from bbcs.files import FileRefused, output_file
from bbcs.recording import SOURCES, Reading, Recorder, RecordingFileError, Replayer


def record(
    out: Annotated[Path, typer.Option("--out", help="The MCAP file to write (replaced if it exists).")],
    selectors: Annotated[Optional[list[str]], typer.Argument(
        help="Key expressions under the mission to record (default: everything, **).")] = None,
    duration: Annotated[Optional[float], typer.Option(help="Seconds to record (default: until Ctrl-C).",
                                                      min=0.1)] = None,
    foxglove: Annotated[bool, typer.Option("--foxglove/--no-foxglove",
                                           help="Add channels in Foxglove's schemas (images, location fixes, the "
                                                "front as GeoJSON), so that Foxglove opens the file as it is.")] = True,
    connect: options.Connect = None, listen: options.Listen = None, mode: options.Mode = None,
    config: options.Config = None, mission: options.Mission = None,
) -> None:
    """Record what the blackboard carries into an MCAP file: one channel per key (the blackboard's msgpack
    payloads with their schemas), and Foxglove's."""
    try:
        path = output_file(out)
    except FileRefused as exc:
        raise options.fail(f"--out {exc}", 2) from None
    settings = options.settings(mission=mission, connect=connect, listen=listen, mode=mode, config=config)
    root = keys.mission_root(settings.mission)[:-2]
    try:
        chosen = [keys.validate_selector(f"{root}{s.strip('/')}") for s in (selectors or ["**"])]
    except ValueError as exc:
        raise options.fail(str(exc), 2) from None
    run_until_stopped(settings, "recorder", lambda board: Recorder(board, path, chosen, duration_s=duration,
                                                                   foxglove=foxglove),
                      f"recording {', '.join(chosen)} to {path} (Ctrl-C to stop)")


def replay(
    file: Annotated[Path, typer.Argument(help="An MCAP file `comets record` wrote.", exists=True, dir_okay=False)],
    speed: Annotated[float, typer.Option(help="How much faster than it was recorded.", min=0.01, max=100)] = 1.0,
    everything: Annotated[bool, typer.Option("--all", help="Put back every key, the results too (default: the "
                                             f"sources' only: {', '.join(sorted(k.value for k in SOURCES))}; "
                                             "never commands, acknowledgements, plans or status).")] = False,
    connect: options.Connect = None, listen: options.Listen = None, mode: options.Mode = None,
    config: options.Config = None, mission: options.Mission = None,
) -> None:
    """Put a recorded mission back on the blackboard with its original timing, for the AIIP and the ground
    segment to run on it again."""
    try:
        reading = Reading(file)                 # the file first: a file that is not a recording says so at once
    except (OSError, RecordingFileError) as exc:
        raise options.fail(str(exc), 2) from None
    settings = options.settings(mission=mission, connect=connect, listen=listen, mode=mode, config=config)

    def make(board):
        return Replayer(board, reading, speed=speed, kinds=None if everything else SOURCES)
    run_until_stopped(settings, "replayer", make, f"replaying {file} at {speed:g}x (Ctrl-C to stop)",
                      errors=(RecordingFileError,))
