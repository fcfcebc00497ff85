"""`comets bb`: look at and write the blackboard from a shell.

Output is one JSON object a line: ``{"key", "schema", "time_ns", "stamp",
"value"}``; bytes (encoded images) are base64. ``--raw`` prints the payload
undecoded (base64) with its encoding, for payloads a reader refused.
"""

from __future__ import annotations

import base64
import json
import signal
import sys
import threading
from datetime import datetime, timezone
from typing import Annotated, Optional

import typer
import zenoh
from pydantic import ValidationError

from bbcs import keys
from bbcs.board import Blackboard, Entry, now_ns, timestamp_ns
from bbcs.cli import options
from bbcs.cli.roles import wait_for_signal, wait_for_stop_signal
from bbcs.codec import validation_summary
from bbcs.delivery import Callback
from bbcs.errors import BlackboardError
from bbcs.extensions import SCHEMAS as EXTENSION_SCHEMAS, UndeclaredExtension, load_installed
from bbcs.files import MAX_DOCUMENT_BYTES, FileRefused, parse_json
from bbcs.messages import BY_SCHEMA

app = typer.Typer(help="Look at and write the blackboard: ls, get, sub, put.", no_args_is_help=True)

Selector = Annotated[Optional[str], typer.Argument(
    help="Key expression, e.g. 'comets/demo/uav/*/telemetry'; add '?_time=[now(-1m)..]' for history.")]
Raw = Annotated[bool, typer.Option("--raw", help="Print payloads undecoded (base64) with their encoding.")]
Timeout = Annotated[float, typer.Option(help="Seconds to wait for answers.", min=0.1)]


def _stamp(time_ns: int) -> str:
    moment = datetime.fromtimestamp(time_ns / 1e9, tz=timezone.utc)
    return moment.isoformat(timespec="microseconds").replace("+00:00", "Z")


def entry_line(entry: Entry) -> str:
    """One JSON line; a plug-in's payload whose schema is not installed here keeps its own schema name, with
    ``"installed": false``."""
    message = entry.message
    line = {"key": entry.key, "schema": message.schema_name, "time_ns": entry.time_ns, "stamp": _stamp(entry.time_ns)}
    if isinstance(message, UndeclaredExtension):
        line.update(schema=message.declared_schema, installed=False,
                    value={"stamp_ns": message.stamp_ns, **message.fields})
    else:
        line["value"] = message.model_dump(mode="json")
    return json.dumps(line)


def raw_line(sample: zenoh.Sample) -> str:
    t = timestamp_ns(sample)
    return json.dumps({"key": str(sample.key_expr), "encoding": str(sample.encoding), "time_ns": t,
                       "stamp": _stamp(t), "payload_b64": base64.b64encode(sample.payload.to_bytes()).decode()})


def _open(mission, connect, listen, mode, config) -> Blackboard:
    settings = options.settings(mission=mission, connect=connect, listen=listen, mode=mode, config=config)
    load_installed()                                   # the plug-ins' schemas, to decode what they publish
    try:
        return Blackboard(settings, component="cli").open()
    except BlackboardError as exc:
        raise options.fail(str(exc)) from None


def _selector(board: Blackboard, selector: str | None) -> str:
    selector = selector or keys.mission_root(board.mission)
    try:
        return keys.validate_selector(selector)
    except BlackboardError as exc:
        board.close()
        raise options.fail(str(exc), 2) from None


@app.command("ls")
def ls(
    selector: Selector = None,
    long: Annotated[bool, typer.Option("--long", "-L", help="Also print schema and time.")] = False,
    timeout: Timeout = 5.0,
    connect: options.Connect = None, listen: options.Listen = None, mode: options.Mode = None,
    config: options.Config = None, mission: options.Mission = None,
) -> None:
    """List the keys present (default: the whole mission)."""
    with _open(mission, connect, listen, mode, config) as board:
        for entry in sorted(board.get(_selector(board, selector), timeout=timeout), key=lambda e: e.key):
            typer.echo(f"{entry.key}\t{entry.message.schema_name}\t{_stamp(entry.time_ns)}" if long else entry.key)


@app.command("get")
def get(
    selector: Selector = None,
    raw: Raw = False,
    timeout: Timeout = 5.0,
    connect: options.Connect = None, listen: options.Listen = None, mode: options.Mode = None,
    config: options.Config = None, mission: options.Mission = None,
) -> None:
    """Print what the stores hold for a selector, one JSON object a line."""
    with _open(mission, connect, listen, mode, config) as board:
        selector = _selector(board, selector)
        found = 0
        if raw:
            for reply in board.session.get(selector, timeout=timeout):
                if reply.ok is not None:
                    typer.echo(raw_line(reply.ok))
                    found += 1
        else:
            refusals: list[str] = []
            for entry in board.get(selector, timeout=timeout, errors=refusals):
                typer.echo(entry_line(entry))
                found += 1
            for refusal in refusals:
                typer.echo(f"refused: {refusal}", err=True)
        if board.rejections.total:
            typer.echo(f"{board.rejections.total} payloads could not be decoded (see --raw)", err=True)
        if not found:
            raise options.fail(f"nothing is stored or answered under {selector}")


@app.command("sub")
def sub(
    selector: Selector = None,
    raw: Raw = False,
    count: Annotated[Optional[int], typer.Option(help="Stop after this many messages.", min=1)] = None,
    connect: options.Connect = None, listen: options.Listen = None, mode: options.Mode = None,
    config: options.Config = None, mission: options.Mission = None,
) -> None:
    """Stream what is published under a selector until Ctrl-C (or --count)."""
    with _open(mission, connect, listen, mode, config) as board:
        selector = _selector(board, selector)
        done = threading.Event()
        seen = [0]
        lock = threading.Lock()

        def emit(line: str) -> None:
            with lock:
                if done.is_set():
                    return
                print(line, flush=True)
                seen[0] += 1
                if count is not None and seen[0] >= count:
                    done.set()

        if raw:
            board.own(board.session.declare_subscriber(selector, lambda s: emit(raw_line(s))))
        else:
            board.subscribe(selector, delivery=Callback(lambda e: emit(entry_line(e))))
        typer.echo(f"subscribed to {selector}", err=True)
        if count is None:
            wait_for_stop_signal()
        else:
            signal.signal(signal.SIGINT, lambda *_: done.set())
            wait_for_signal(done)


@app.command("put")
def put(
    key: Annotated[str, typer.Argument(help="Concrete key, e.g. comets/demo/uav/karma/cmd/gimbal.")],
    schema: Annotated[str, typer.Option("--schema", help="Message schema, e.g. Command.")],
    json_text: Annotated[str, typer.Option("--json", help="The message as JSON ('-' reads stdin). "
                                           "stamp_ns defaults to now.")],
    connect: options.Connect = None, listen: options.Listen = None, mode: options.Mode = None,
    config: options.Config = None, mission: options.Mission = None,
) -> None:
    """Validate a message and write it under a key."""
    load_installed()
    model = BY_SCHEMA.get(schema) or EXTENSION_SCHEMAS.get(schema)
    if model is None:
        known = sorted(BY_SCHEMA) + sorted(EXTENSION_SCHEMAS)
        raise options.fail(f"unknown schema {schema!r}; known: {', '.join(known)}", 2)
    text = sys.stdin.read(MAX_DOCUMENT_BYTES + 1) if json_text == "-" else json_text
    if len(text) > MAX_DOCUMENT_BYTES:
        raise options.fail(f"--json is over {MAX_DOCUMENT_BYTES} characters", 2)
    try:
        fields = parse_json(text, what="--json")
    except FileRefused as exc:
        raise options.fail(str(exc), 2) from None
    if not isinstance(fields, dict):
        raise options.fail("--json must be a JSON object", 2)
    fields.setdefault("stamp_ns", now_ns())
    try:
        message = model.model_validate_json(json.dumps(fields))
    except ValidationError as exc:
        raise options.fail(f"invalid {schema}: {validation_summary(exc)}", 2) from None
    with _open(mission, connect, listen, mode, config) as board:
        try:
            board.put(key, message)
        except BlackboardError as exc:
            raise options.fail(str(exc), 2) from None
    typer.echo(f"put {schema} under {key}", err=True)
