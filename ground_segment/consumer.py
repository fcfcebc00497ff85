"""The consumer plug-in API, version 1: how a consumer of the blackboard is written, found and run.

A consumer is a class with

- ``name`` (a key segment: ``[a-z0-9_-]+``), ``reads`` and ``writes``: key expressions under
  ``comets/<mission>/`` (``"aiip/*/*/fire"``), what it subscribes to and what it publishes;
- ``api_version``: the version of this API it was written for (``API_VERSION`` or older);
- a constructor taking the :class:`~bbcs.board.Blackboard` (other arguments with defaults);
- ``run()``, which blocks until ``stop()`` is called (from another thread).

Subclassing :class:`Consumer` gives all of that: override :meth:`Consumer.handle` and the base class
subscribes to every ``reads`` (FIFO: nothing dropped) and hands each message over in arrival order;
:meth:`Consumer.setup` and :meth:`Consumer.teardown` run before and after. :meth:`Consumer.put_record`
writes a record that must not be lost (acknowledged by a store's disk, :mod:`bbcs.durable`). A consumer
is a :class:`~service_layer.service.StreamService` whose messages all go to ``handle`` in one queue; a
consumer may also subclass ``StreamService`` itself (TMS does, to pair frames with geo-references).
DACLE, EMS and TMS are consumers.

A package offers its consumers through the entry-point group ``comets.consumers``
(``[project.entry-points."comets.consumers"] name = "package.module:Class"``). :func:`discover`
lists them, with the reason for each that cannot be used (it does not import, it is not a consumer,
its API is newer); ``comets consumers list`` prints that, and ``comets station --consumer NAME`` runs
them, each isolated (:mod:`service_layer.host`).
"""

from __future__ import annotations

import queue
import logging
from typing import ClassVar

from bbcs.delivery import Callback
from service_layer import plugins
from service_layer.plugins import Discovered
from service_layer.service import StreamService

log = logging.getLogger(__name__)
API_VERSION = 1
ENTRY_POINT_GROUP = plugins.CONSUMERS


class Consumer(StreamService):
    """Base of a consumer: subscribe to ``reads``, hand each message to :meth:`handle`, in arrival order
    (camera info and telemetry are kept as their streams' latest as they arrive, and handed on too)."""

    role = "consumer"
    queue_size: ClassVar[int] = 4096

    def setup(self) -> None:
        """Called once before the first message (subscribe to more, declare what you need)."""

    def handle(self, key: str, message) -> None:
        """One message of ``reads``, with its full key; raise to report it as failed (the station goes on)."""
        raise NotImplementedError(f"{type(self).__name__} reads {self.reads} but does not handle them")

    def _intake(self, inbox: queue.Queue, entry) -> None:
        self.keep(entry.message)
        inbox.put(entry)

    def run(self) -> None:
        inbox: queue.Queue = queue.Queue(self.queue_size)       # bounded: a slow consumer holds its writers back
        for selector in self.selectors():
            self.board.subscribe(selector, None, Callback(lambda entry: self._intake(inbox, entry)))
        self.setup()
        if self.needs_mission_frame:
            self.mission.start(follow_telemetry=not self.reads_telemetry)
        self.board.declare_presence(self.role, self.name)
        try:
            while not self.stopping:
                try:
                    entry = inbox.get(timeout=0.5)
                except queue.Empty:
                    continue
                self.handle(entry.key, entry.message)
        finally:
            self.teardown()
            self.finish_records()
        log.info("%s: %s", self.name, self.summary())


def check(candidate) -> str | None:
    """Why an object is not a consumer this API can run, or None."""
    return plugins.check(candidate, "consumer", API_VERSION)


def discover() -> list[Discovered]:
    """Every consumer offered under ``comets.consumers``, loaded; each that cannot be used says why."""
    return plugins.discover(ENTRY_POINT_GROUP, "consumer", API_VERSION)
