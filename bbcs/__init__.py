"""BBCS: the COMETS blackboard on a Zenoh key space.

The public API: :class:`Blackboard` (put, get, subscribe, presence), the
delivery policies :class:`Fifo`, :class:`Ring` and :class:`Callback`, the key
builders in :mod:`bbcs.keys`, the models in :mod:`bbcs.messages`, and
:func:`load_settings`.

Names that need Zenoh are imported on first use, so that code needing only
the models and the codec (the image-processing core) never loads Zenoh.
"""

from importlib import import_module

_LAZY = {
    "Blackboard": "bbcs.board", "Entry": "bbcs.board", "Publication": "bbcs.board",
    "Subscription": "bbcs.board", "Callback": "bbcs.delivery", "Fifo": "bbcs.delivery",
    "Ring": "bbcs.delivery", "Settings": "bbcs.settings", "load_settings": "bbcs.settings",
    "keys": "bbcs.keys", "messages": "bbcs.messages", "codec": "bbcs.codec",
}

__all__ = sorted(_LAZY)


def __getattr__(name: str):
    if name in _LAZY:
        return getattr(import_module(_LAZY[name]), name) if name not in ("keys", "messages", "codec") \
            else import_module(_LAZY[name])
    raise AttributeError(f"module 'bbcs' has no attribute {name!r}")
