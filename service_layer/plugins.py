"""Plug-ins found through entry points: the image services (``comets.services``) and the ground consumers
(``comets.consumers``), each checked against the API it claims, each that cannot be used with the reason.

A package offers a service with ``[project.entry-points."comets.services"] name = "package.module:Class"``;
the class is a :class:`~service_layer.service.StreamService` (or anything with ``name``, ``reads``,
``writes``, ``run`` and ``stop``, built from the blackboard alone).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from importlib.metadata import entry_points
from types import UnionType
from typing import Annotated, Union, get_args, get_origin

from pydantic import ValidationError

from bbcs import keys
from service_layer.service import API_VERSION

SERVICES = "comets.services"
CONSUMERS = "comets.consumers"


PROJECT = "comets-z"
"""The distribution whose services and consumers are the project's own; every other one's is a plug-in,
confined to its own ``ext/<name>/`` keys (:mod:`service_layer.confined`)."""


@dataclass(frozen=True)
class Discovered:
    """An entry point: its name, where it points, the class when it can be used, else why not, and whether
    it is the project's own (else a third party's plug-in)."""

    name: str
    target: str
    plugin: type | None
    problem: str | None = None
    own: bool = False


def confinement_problem(candidate) -> str | None:
    """Why a third party's service may not run as it is declared, or None: it writes, or declares schemas,
    outside its own ``ext/<name>/`` (a plug-in publishes its own results only)."""
    name = candidate.name
    foreign = [write for write in candidate.writes if not write.startswith(f"ext/{name}/")]
    if foreign:
        return f"a plug-in writes under ext/{name}/ only; it declares {', '.join(foreign)}"
    others = [schema.schema_name for schema in getattr(candidate, "schemas", ()) if getattr(schema, "plugin", None) != name]
    if others:
        return f"a plug-in declares schemas of its own ({name}.*) only; it declares {', '.join(others)}"
    return None


def check(candidate, what: str = "service", api_version: int = API_VERSION) -> str | None:
    """Why an object is not a ``what`` (service, consumer) of API ``api_version`` this code can run, or None."""
    if not isinstance(candidate, type):
        return f"it is a {type(candidate).__name__}, not a class"
    missing = [attribute for attribute in ("name", "reads", "writes", "run", "stop") if not hasattr(candidate, attribute)]
    if missing:
        return f"it lacks {', '.join(missing)}"
    version = getattr(candidate, "api_version", api_version)
    if not isinstance(version, int) or version > api_version:
        return f"it needs {what} API {version}; this is API {api_version}"
    try:
        keys.validate_segment(candidate.name, what=f"{what} name")
    except ValueError as exc:
        return str(exc).splitlines()[0]
    return None


def listing(found: list[Discovered], schemas_offered: set[str] = frozenset()) -> list[str]:
    """The lines ``comets services list`` and ``comets consumers list`` print: each plug-in's name, API version
    and origin, what it reads and writes and the schemas it declares (those not offered under
    ``comets.schemas`` said so), or why it cannot be used."""
    lines = []
    for d in found:
        if d.plugin is None:
            lines.append(f"{d.name:20} unusable  {d.target}: {d.problem}")
            continue
        c = d.plugin
        lines += [f"{d.name:20} api {getattr(c, 'api_version', API_VERSION)}     {d.target}",
                  f"{'':20} reads  {', '.join(c.reads) or '-'}", f"{'':20} writes {', '.join(c.writes) or '-'}"]
        declared = [s.schema_name for s in getattr(c, "schemas", ())]
        if declared:
            named = [n if n in schemas_offered else f"{n} (not offered under comets.schemas)" for n in declared]
            lines.append(f"{'':20} schemas {', '.join(named)}")
    return lines


def discover(group: str = SERVICES, what: str = "service", api_version: int = API_VERSION) -> list[Discovered]:
    """Every plug-in offered under the entry-point ``group``, loaded; each that cannot be used says why."""
    found = []
    for ep in sorted(entry_points(group=group), key=lambda e: e.name):
        try:
            candidate = ep.load()
        except Exception as exc:                      # a third party's import error must not stop the listing
            found.append(Discovered(ep.name, ep.value, None, f"does not load: {type(exc).__name__}: {exc}"))
            continue
        own = ep.dist is not None and ep.dist.name == PROJECT
        problem = check(candidate, what, api_version)
        if problem is None and what == "service" and not own:
            problem = confinement_problem(candidate)
        found.append(Discovered(ep.name, ep.value, None if problem else candidate, problem, own))
    return found


def _value(text: str):
    """A parameter's value as given on a command line: JSON when it reads as JSON (numbers, true, lists), a
    list of its parts when it has commas (an extent), else the text."""
    try:
        return json.loads(text)
    except ValueError:
        return text.split(",") if "," in text else text


def parameters_of(settings: list[str], found: list[Discovered], names: list[str]) -> dict[str, dict]:
    """The declared parameters of each of ``names`` from ``NAME.FIELD=VALUE`` settings, each checked against
    its service's ``Params``; ValueError saying which setting is wrong and why."""
    by_name = {d.name: d for d in found}
    chosen: dict[str, dict] = {name: {} for name in names}
    for setting in settings:
        target, equals, text = setting.partition("=")
        name, dot, field = target.partition(".")
        if not equals or not dot or not field:
            raise ValueError(f"--set {setting!r}: give NAME.FIELD=VALUE, e.g. fire.flame_model=flames.npz")
        if name not in chosen:
            raise ValueError(f"--set {setting!r}: {name} is not one of the services run ({', '.join(names)})")
        chosen[name][field] = _value(text)
    for name, values in chosen.items():
        plugin = by_name.get(name).plugin if name in by_name else None
        params = getattr(plugin, "Params", None)
        if params is None:
            if values:
                raise ValueError(f"--set {name}.*: {name} declares no parameters")
            continue
        try:
            chosen[name] = params(**values).model_dump()
        except ValidationError as exc:
            error = exc.errors()[0]
            field = ".".join(str(p) for p in error["loc"])
            raise ValueError(f"--set {name}.{field}: {error['msg']} (`comets services params {name}`)") from None
    return chosen


def passed_on(settings: list[str], names: list[str], group: str = SERVICES, what: str = "service") -> list[str]:
    """The command-line arguments (``--set NAME.FIELD=VALUE`` pairs) of those of ``settings`` that name one of
    ``names``, checked against their ``Params`` (the plug-ins are loaded only when some do):
    :class:`~bbcs.cli.options.SettingRefused` saying which is wrong."""
    from bbcs.cli.options import SettingRefused

    own = [setting for setting in settings if setting.partition(".")[0] in names]
    if own:
        try:
            parameters_of(own, discover(group, what), names)
        except ValueError as exc:
            raise SettingRefused(str(exc)) from None
    return [arg for setting in own for arg in ("--set", setting)]


def _type_name(kind) -> str:
    """A parameter's type as a user reads it: ``float``, ``Path or none``, ``tuple of float``."""
    origin, args = get_origin(kind), get_args(kind)
    if origin in (Union, UnionType):
        names = [_type_name(a) for a in args if a is not type(None)]
        return " or ".join(names) + (" or none" if type(None) in args else "")
    if origin is Annotated:
        return _type_name(args[0])
    if origin in (tuple, list):
        return f"{origin.__name__} of {_type_name(args[0])}" if args else origin.__name__
    return getattr(kind, "__name__", str(kind))


def parameter_lines(found: list[Discovered]) -> list[str]:
    """Each plug-in's declared parameters, a line each: NAME.FIELD type = default: what it is."""
    lines = []
    for d in found:
        params = getattr(d.plugin, "Params", None)
        fields = params.model_fields if params is not None else {}
        if not fields:
            lines.append(f"{d.name}: no parameters")
        for field, info in fields.items():
            kind = _type_name(info.annotation)
            lines.append(f"{d.name}.{field}  {kind} = {info.default!r}: {info.description or ''}".rstrip(": "))
    return lines
