"""The consumer plug-in API, version 1: how a consumer of the blackboard is written, found and run.

A consumer is a class with

- ``name`` (a key segment: ``[a-z0-9_-]+``), ``reads`` and ``writes``: key expressions under
  ``comets/<mission>/`` (``"aiip/*/*/fire"``), what it subscribes to and what it publishes;
- ``api_version``: the version of this API it was written for (``API_VERSION`` or older);
- a constructor taking the :class:`~bbcs.board.Blackboard` (other arguments with defaults);
- ``run()``, which blocks until ``stop()`` is called (from another thread).

Subclassing :class:`Consumer` gives all of that: override :meth:`Consumer.handle` and the layer hands it
every message of ``reads`` in arrival order, none dropped; :meth:`Consumer.setup` and
:meth:`Consumer.teardown` run before and after. :meth:`Consumer.put_record` writes a record that must not
be lost (acknowledged by a store's disk, :mod:`bbcs.durable`). A consumer is a
:class:`~service_layer.service.StreamService` whose messages all go to ``handle`` in order (``ordered``);
one may also be any other kind of StreamService (TMS pairs frames with geo-references).
DACLE, EMS and TMS are consumers.

A package offers its consumers through the entry-point group ``comets.consumers``
(``[project.entry-points."comets.consumers"] name = "package.module:Class"``). :func:`discover`
lists them, with the reason for each that cannot be used (it does not import, it is not a consumer,
its API is newer); ``comets consumers list`` prints that, and ``comets station --consumer NAME`` runs
them, each isolated (:mod:`service_layer.host`).
"""

from __future__ import annotations

import logging
from typing import Annotated, ClassVar

from pydantic import AfterValidator

from service_layer import plugins
from service_layer.plugins import Discovered
from service_layer.service import API_VERSION, StreamService

log = logging.getLogger(__name__)
ENTRY_POINT_GROUP = plugins.CONSUMERS


def _ordered(extent: tuple[float, float, float, float]) -> tuple[float, float, float, float]:
    if not (extent[2] > extent[0] and extent[3] > extent[1]):
        raise ValueError("an extent is east min, north min, east max, north max, each maximum above its minimum")
    return extent


Extent = Annotated[tuple[float, float, float, float], AfterValidator(_ordered)]
"""The ground a consumer covers: (east min, north min, east max, north max), m in the mission frame."""


class Consumer(StreamService):
    """Base of a consumer: every message of ``reads`` to :meth:`handle`, in arrival order, none dropped (camera
    info and telemetry are kept as their streams' latest as they arrive, and handed on too). A configuration
    of the one execution model (:mod:`service_layer.service`: ``ordered``), not a second loop."""

    role = "consumer"
    ordered: ClassVar[bool] = True
    backlog: ClassVar[int] = 4096
    """Messages that may wait for :meth:`handle`; when full, the readers wait (a slow consumer holds its
    writers back rather than lose a record)."""


def check(candidate) -> str | None:
    """Why an object is not a consumer this API can run, or None."""
    return plugins.check(candidate, "consumer", API_VERSION)


def discover() -> list[Discovered]:
    """Every consumer offered under ``comets.consumers``, loaded; each that cannot be used says why."""
    return plugins.discover(ENTRY_POINT_GROUP, "consumer", API_VERSION)
