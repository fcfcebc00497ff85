"""The extension key space: ``comets/<mission>/ext/<plugin>/...``, where a plug-in publishes result types of its own.

A plug-in declares its message schemas by subclassing :class:`ExtensionMessage` with its name in
``plugin``; the schema is then ``<plugin>.<ClassName>`` (version ``schema_version``, as for every
message) and may be written only under that plug-in's ``ext/<plugin>/`` keys. A package offers its
schemas under the entry-point group ``comets.schemas`` (``name = "module:SCHEMAS"``, a tuple of the
classes); :func:`load_installed` imports them, so that the store validates what it keeps and the ``bb``
tools decode it. Where a schema is not installed, an ``ext/`` payload is still kept and shown, as an
:class:`UndeclaredExtension` (its schema, version and fields as they came), after the checks every
payload passes (size, msgpack, a stamp) and the plug-in's own schema prefix.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from importlib.metadata import entry_points
from typing import Any, ClassVar

import numpy as np
from pydantic import Field

from bbcs import codec, keys
from bbcs.errors import MalformedPayload, SchemaMismatch
from bbcs.messages import Message

log = logging.getLogger(__name__)
ENTRY_POINT_GROUP = "comets.schemas"
SCHEMAS: dict[str, type[Message]] = {}
"""The extension schemas declared in this process, by name (``<plugin>.<ClassName>``)."""


class ExtensionMessage(Message):
    """Base of a plug-in's message: set ``plugin`` (a key segment, the plug-in's name)."""

    plugin: ClassVar[str] = ""

    @classmethod
    def __pydantic_init_subclass__(cls, **kwargs: Any) -> None:
        super().__pydantic_init_subclass__(**kwargs)
        keys.validate_segment(cls.plugin, what=f"{cls.__name__}.plugin")
        cls.schema_name = f"{cls.plugin}.{cls.__name__}"
        known = SCHEMAS.get(cls.schema_name)
        if known is not None and (known.__module__, known.__qualname__) != (cls.__module__, cls.__qualname__):
            raise TypeError(f"schema {cls.schema_name} is declared twice ({known.__module__} and {cls.__module__})")
        SCHEMAS[cls.schema_name] = cls


class UndeclaredExtension(Message):
    """An ``ext/`` payload whose schema is not installed here: its schema name and version, and its fields
    as msgpack gave them (arrays as nested lists)."""

    declared_schema: str
    declared_version: int
    fields: dict[str, Any] = Field(default_factory=dict)


def _plain(value):
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_plain(v) for v in value]
    return value


def check_write(key: keys.Key, model: type[Message]) -> None:
    """SchemaMismatch unless ``model`` is one of the plug-in's own schemas (``key`` an ``ext/`` key)."""
    plugin = key.parts["plugin"]
    if not (issubclass(model, ExtensionMessage) and model.plugin == plugin):
        raise SchemaMismatch(f"{key} is plug-in {plugin!r}'s: it takes {plugin}.* schemas, not {model.schema_name}")


def decode(key: keys.Key, payload: bytes, model: type[Message] | None, *, max_bytes: int,
           max_image_pixels: int) -> Message:
    """The message of a payload read under an ``ext/`` key: validated by its schema when it is installed
    here, else an :class:`UndeclaredExtension`; CodecError (SchemaMismatch for another plug-in's schema)."""
    body = codec.unpack(payload, max_bytes=max_bytes)
    schema, plugin = body["_schema"], key.parts["plugin"]
    if not schema.startswith(f"{plugin}."):
        raise SchemaMismatch(f"{key} is plug-in {plugin!r}'s: it carries {plugin}.* schemas, not {schema}")
    cls = SCHEMAS.get(schema)
    if model is not None and model is not cls:
        raise SchemaMismatch(f"expected a {model.schema_name} payload, got {schema}")
    if cls is not None:
        return codec.from_body(body, cls, max_image_pixels=max_image_pixels, schemas=SCHEMAS)
    del body["_schema"]
    version, stamp = body.pop("_v"), body.pop("stamp_ns", None)
    if not isinstance(stamp, int) or isinstance(stamp, bool) or stamp < 0:
        raise MalformedPayload(f"{schema} payload lacks a stamp_ns (a non-negative integer)")
    try:
        return UndeclaredExtension(stamp_ns=stamp, declared_schema=schema, declared_version=version,
                                   fields=_plain(body))
    except RecursionError:
        raise MalformedPayload(f"{schema} payload is nested too deeply") from None


@dataclass(frozen=True)
class Loaded:
    """An entry of ``comets.schemas``: its name, where it points, the schemas it declared, or why not."""

    name: str
    target: str
    schemas: tuple[str, ...] = ()
    problem: str | None = None


def load_installed() -> list[Loaded]:
    """Import every schema module offered under ``comets.schemas`` (once per process); each that cannot be
    used says why (it does not import, it is not a tuple of extension messages)."""
    found = []
    for ep in sorted(entry_points(group=ENTRY_POINT_GROUP), key=lambda e: e.name):
        try:
            declared = ep.load()
        except Exception as exc:                       # a third party's import error must not stop the others
            found.append(Loaded(ep.name, ep.value, problem=f"does not load: {type(exc).__name__}: {exc}"))
            log.warning("schemas %s (%s) do not load: %s", ep.name, ep.value, exc)
            continue
        items = declared if isinstance(declared, (tuple, list)) else (declared,)
        if not all(isinstance(c, type) and issubclass(c, ExtensionMessage) for c in items):
            found.append(Loaded(ep.name, ep.value, problem="it is not a tuple of ExtensionMessage classes"))
            continue
        found.append(Loaded(ep.name, ep.value, tuple(c.schema_name for c in items)))
    return found
