"""A plug-in's blackboard: the host's, but writing only under the plug-in's own ``ext/<name>/`` keys.

A third party's image service (``comets services run NAME``) publishes its own results; it may read
everything, report refused input and declare its presence and instances, but a put or a publisher under
any other key is refused with AccessDenied, as the router refuses it under access control
(:mod:`bbcs.access`: the plug-in's own user, ``plugin-<name>``). Within one process this confines what the
blackboard's API does; a plug-in reaching for the Zenoh session itself is the router's to stop.
"""

from __future__ import annotations

from bbcs import keys
from bbcs.errors import AccessDenied


class ConfinedBoard:
    """``board`` for plug-in ``plugin``: every attribute is the board's, but :meth:`put` and :meth:`publisher`
    take keys under ``ext/<plugin>/``, error reports and its own instances' beats only."""

    def __init__(self, board, plugin: str) -> None:
        self._board = board
        self.plugin = plugin
        self.refused = 0

    def __getattr__(self, name: str):
        return getattr(self._board, name)

    def _check(self, key: str) -> None:
        parsed = self._board.parse_key(key)
        own = (parsed.kind is keys.KeyKind.EXT and parsed.parts["plugin"] == self.plugin) or \
            (parsed.kind is keys.KeyKind.BEAT and parsed.parts["name"] == self.plugin) or parsed.kind is keys.KeyKind.ERRORS
        if own:
            return
        self.refused += 1
        raise AccessDenied(f"plug-in {self.plugin!r} may write under ext/{self.plugin}/ only, not {key}")

    def put(self, key: str, message, **options):
        self._check(key)
        return self._board.put(key, message, **options)

    def publisher(self, key: str, model, **options):
        self._check(key)
        return self._board.publisher(key, model, **options)
