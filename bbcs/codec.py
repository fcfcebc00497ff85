"""Payload codec: message model ⇄ msgpack bytes, typed by the target model.

A payload is a msgpack map ``{"_schema": name, "_v": version, <fields>}``.
Fixed matrices are nested lists; variable arrays use the ndarray extension
(type code :data:`NDARRAY_EXT`):

    ext data = u8 len(dtype) | dtype (ASCII numpy str, e.g. "<f8")
             | u8 ndim | ndim × u32 little-endian dims | raw C-order bytes

Byte fields (encoded images) are msgpack ``bin``; decoding hands them out
without a further copy, and ndarray extensions decode to read-only views of
the payload. The Zenoh encoding ``application/msgpack;<schema>@<v>`` repeats
the schema so a generic client can pick the decoder before unpacking. The
full format is in ``docs/payload.md``.
"""

from __future__ import annotations

import functools
import struct
from typing import Any, TypeVar, overload

import msgpack
import numpy as np
from pydantic import BaseModel, ValidationError

from bbcs.errors import (
    InvalidMessage,
    MalformedPayload,
    PayloadTooLarge,
    SchemaMismatch,
    UnknownSchema,
    UnsupportedVersion,
)
from bbcs.arrays import NDARRAY_MARK
from bbcs.images import DEFAULT_MAX_IMAGE_PIXELS
from bbcs.messages import BY_SCHEMA, Message

NDARRAY_EXT = 1
MSGPACK = "application/msgpack"
DEFAULT_MAX_PAYLOAD_BYTES = 16 * 1024 * 1024
"""Default size limit: a 1920×1080 RGB frame as PNG is at most about 6.3 MB."""

_ALLOWED_DTYPES = frozenset({"<f8", "<f4", "<i8", "<i4", "<i2", "|i1", "<u8", "<u4", "<u2", "|u1", "|b1"})

M = TypeVar("M", bound=Message)


def encoding_of(model: type[Message]) -> str:
    """Zenoh encoding string of a model's payloads, e.g. ``application/msgpack;Telemetry@1``."""
    return f"{MSGPACK};{model.schema_name}@{model.schema_version}"


def _pack_array(array: np.ndarray) -> msgpack.ExtType:
    array = np.ascontiguousarray(array)
    if array.dtype.byteorder == ">":
        array = array.astype(array.dtype.newbyteorder("<"))
    dtype = array.dtype.str.encode("ascii")
    header = struct.pack(f"<B{len(dtype)}sB{array.ndim}I", len(dtype), dtype, array.ndim, *array.shape)
    return msgpack.ExtType(NDARRAY_EXT, header + array.data.tobytes())


def _default(value: object) -> object:
    if isinstance(value, np.ndarray):
        return _pack_array(value)
    if isinstance(value, BaseModel):  # nested models (Track, Task, Estimate): their fields
        return value.__dict__
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"cannot encode {type(value).__name__}")


def _ext_hook(code: int, data: bytes) -> object:
    if code != NDARRAY_EXT:
        raise MalformedPayload(f"unknown msgpack extension type {code}")
    try:
        n = data[0]
        dtype = data[1:1 + n].decode("ascii")
        ndim = data[1 + n]
        offset = 2 + n + 4 * ndim
        shape = struct.unpack_from(f"<{ndim}I", data, 2 + n)
    except (IndexError, struct.error, UnicodeDecodeError) as exc:
        raise MalformedPayload(f"truncated ndarray extension: {exc}") from None
    if dtype not in _ALLOWED_DTYPES:
        raise MalformedPayload(f"ndarray extension has unsupported dtype {dtype!r}")
    count = int(np.prod(shape, dtype=np.int64))
    if len(data) - offset != count * np.dtype(dtype).itemsize:
        raise MalformedPayload(f"ndarray extension of shape {shape} {dtype} has {len(data) - offset} bytes")
    return np.frombuffer(data, dtype=dtype, count=count, offset=offset).reshape(shape)


def encode(message: Message) -> bytes:
    """Encode a message as its msgpack payload."""
    # The validated field values themselves: tuples, str enums, bytes and arrays all
    # pack as they are, which spares the copy model_dump() would make.
    body = {"_schema": message.schema_name, "_v": message.schema_version}
    body.update(message.__dict__)
    return msgpack.packb(body, default=_default, use_bin_type=True)


def unpack(payload: bytes | bytearray | memoryview, *, max_bytes: int = DEFAULT_MAX_PAYLOAD_BYTES) -> dict:
    """Unpack a payload into its map (with ``_schema`` and ``_v``), unvalidated."""
    if len(payload) > max_bytes:
        raise PayloadTooLarge(f"payload of {len(payload)} bytes is over the {max_bytes}-byte limit")
    try:
        body = msgpack.unpackb(payload, ext_hook=_ext_hook, raw=False, strict_map_key=True)
    except MalformedPayload:
        raise
    except (msgpack.ExtraData, msgpack.FormatError, msgpack.StackError, ValueError, TypeError) as exc:
        raise MalformedPayload(f"not a msgpack payload: {exc}") from None
    if not isinstance(body, dict):
        raise MalformedPayload(f"payload is a msgpack {type(body).__name__}, not a map")
    schema, version = body.get("_schema"), body.get("_v")
    if not isinstance(schema, str) or not isinstance(version, int) or isinstance(version, bool):
        raise MalformedPayload("payload map lacks a string '_schema' and an integer '_v'")
    return body


@overload
def decode(payload: bytes | bytearray | memoryview, model: type[M], *, max_bytes: int = ...,
           max_image_pixels: int = ...) -> M: ...
@overload
def decode(payload: bytes | bytearray | memoryview, model: None = None, *, max_bytes: int = ...,
           max_image_pixels: int = ...) -> Message: ...


def decode(payload, model=None, *, max_bytes=DEFAULT_MAX_PAYLOAD_BYTES, max_image_pixels=DEFAULT_MAX_IMAGE_PIXELS):
    """Decode a payload into ``model`` (or into the model its ``_schema`` names).

    Images it carries must declare, in their headers, the size the message states and at most
    ``max_image_pixels`` (nothing is decoded to check it). Raises a :class:`~bbcs.errors.CodecError`
    subclass naming what is wrong.
    """
    body = unpack(payload, max_bytes=max_bytes)
    return from_body(body, model, max_image_pixels=max_image_pixels)


def from_body(body: dict, model: type[M] | None = None, *, max_image_pixels: int = DEFAULT_MAX_IMAGE_PIXELS,
              schemas: dict[str, type[Message]] = BY_SCHEMA) -> M | Message:
    """Validate an unpacked payload map into its message model (among ``schemas``: the key space's own)."""
    schema, version = body.pop("_schema"), body.pop("_v")
    cls = schemas.get(schema)
    if cls is None:
        raise UnknownSchema(f"unknown schema {schema!r}")
    if model is not None and cls is not model:
        raise SchemaMismatch(f"expected a {model.schema_name} payload, got {schema}")
    body = _migrate(cls, version, body)
    try:
        return cls.model_validate(body, context={"max_image_pixels": max_image_pixels})
    except RecursionError:
        raise InvalidMessage(f"invalid {schema}: nested too deeply") from None
    except ValidationError as exc:
        raise InvalidMessage(f"invalid {schema}: {validation_summary(exc)}") from None


def _migrate(cls: type[Message], version: int, body: dict) -> dict:
    if version == cls.schema_version:
        return body
    if version > cls.schema_version or version < 1:
        raise UnsupportedVersion(f"{cls.schema_name} version {version} is not readable here "
                                 f"(this code reads up to version {cls.schema_version})")
    for old in range(version, cls.schema_version):
        step = cls.migrations.get(old)
        if step is None:
            raise UnsupportedVersion(f"{cls.schema_name} version {version} has no migration to {old + 1}")
        body = step(body)
    return body


def validation_summary(exc: ValidationError, limit: int = 3) -> str:
    parts = []
    for error in exc.errors()[:limit]:
        where = ".".join(str(p) for p in error["loc"]) or "message"
        parts.append(f"{where}: {error['msg']}")
    more = exc.error_count() - limit
    return "; ".join(parts) + (f" (and {more} more)" if more > 0 else "")


def schema_from_encoding(encoding: str) -> tuple[str, int] | None:
    """(schema, version) from a Zenoh encoding string, or None if it carries none."""
    prefix, _, schema = encoding.partition(";")
    if prefix != MSGPACK or "@" not in schema:
        return None
    name, _, version = schema.rpartition("@")
    return (name, int(version)) if version.isdigit() else None


@functools.cache
def payload_schema(model: type[Message]) -> dict:
    """The JSON schema of ``model``'s payloads as a plain msgpack library unpacks them: the model's fields
    (pydantic's schema) with ``_schema`` and ``_v``, encoded images as msgpack ``bin`` and variable arrays
    as the ndarray extension (neither a JSON type: their schema says what they are and does not
    constrain the type). A standard JSON-schema validator accepts every payload of the model."""
    schema = _as_packed(model.model_json_schema(mode="serialization"))
    schema["properties"] = {"_schema": {"const": model.schema_name}, "_v": {"const": model.schema_version},
                            **schema.get("properties", {})}
    schema["required"] = ["_schema", "_v", *schema.get("required", [])]
    return schema


def _as_packed(node: Any) -> Any:
    """A JSON-schema node with bytes and variable arrays as the payload carries them."""
    if isinstance(node, list):
        return [_as_packed(item) for item in node]
    if not isinstance(node, dict):
        return node
    if NDARRAY_MARK in node:
        return {"description": f"msgpack extension type {NDARRAY_EXT} (ndarray, docs/payload.md): "
                               f"{node[NDARRAY_MARK]}", NDARRAY_MARK: node[NDARRAY_MARK]}
    if node.get("type") == "string" and node.get("format") in ("base64", "base64url"):
        return {"description": "msgpack bin: the bytes as they are (an encoded image)",
                **{k: v for k, v in node.items() if k not in ("type", "format")}}
    return {key: _as_packed(value) for key, value in node.items()}
