"""Errors raised by the blackboard.

The hierarchy::

    BlackboardError
    ├── InvalidKeyError            a key or selector outside the key space
    ├── CodecError                 a payload that cannot become a message
    │   ├── MalformedPayload       not msgpack, or not a map with _schema/_v
    │   ├── UnknownSchema          a _schema nobody registered
    │   ├── UnsupportedVersion     a _v newer (or older) than this code reads
    │   ├── SchemaMismatch         a valid message of another schema than expected
    │   ├── InvalidMessage         fields that fail validation (NaN, shapes, ...)
    │   └── PayloadTooLarge        over the configured size limit
    ├── AccessDenied               a put the router would drop: outside the user's rights
    ├── SessionError               Zenoh could not open or use the session
    └── StoreError                 the on-disk store could not be opened, read or written
        └── StoreFull              its disk (or its database's bound) is full

Every error carries the context needed to act on it (the key, the schema, the
field); third-party errors are translated at the boundary with ``raise ... from``.
"""

from __future__ import annotations


class BlackboardError(Exception):
    """Base of every error raised by :mod:`bbcs`."""


class InvalidKeyError(BlackboardError, ValueError):
    """A key or selector that is not part of the COMETS key space.

    ``str(error)`` shows the key with a caret line under the bad part.
    """

    def __init__(self, key: str, reason: str, start: int = 0, length: int = 0) -> None:
        self.key = key
        self.reason = reason
        self.start = start
        self.length = length
        caret = " " * start + "^" * max(1, length)
        super().__init__(f"invalid key {key!r}: {reason}\n    {key}\n    {caret}")


class CodecError(BlackboardError, ValueError):
    """A payload that cannot be turned into the expected message.

    ``kind`` is a short stable word used to count rejections by reason.
    """

    kind = "codec"


class MalformedPayload(CodecError):
    kind = "malformed"


class UnknownSchema(CodecError):
    kind = "unknown_schema"


class UnsupportedVersion(CodecError):
    kind = "unsupported_version"


class SchemaMismatch(CodecError):
    kind = "wrong_schema"


class InvalidMessage(CodecError):
    kind = "invalid"


class PayloadTooLarge(CodecError):
    kind = "too_large"


class AccessDenied(BlackboardError, PermissionError):
    """A write outside the rights of the user this process joined as (``bbcs.access``): the router
    would drop it without a word, so the client refuses it first."""


class SessionError(BlackboardError, RuntimeError):
    """The Zenoh session could not be opened or used."""


class StoreError(BlackboardError, RuntimeError):
    """The store's on-disk database could not be opened, read or written."""


class StoreFull(StoreError):
    """A write the store's disk had no room for (SQLite's "database or disk is full"); it succeeds again
    once space returns."""
