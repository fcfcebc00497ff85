"""The worker loop of the services that follow the stabiliser: one motion at a time, in order."""

from __future__ import annotations

import logging
from collections import Counter
from collections.abc import Callable

from bbcs import messages as m
from bbcs.delivery import Buffer

log = logging.getLogger(__name__)


def process_each(motions: Buffer[m.FrameMotion], process: Callable[[m.FrameMotion], object], skipped: Counter,
                 what: str) -> None:
    """Call ``process`` on every motion until the buffer closes; an exception on one frame is logged and
    counted in ``skipped``, never fatal."""
    while (motion := motions.pop()) is not None:
        try:
            process(motion)
        except Exception:
            log.exception("%s of %s/%s frame %d failed", what, motion.uav, motion.camera, motion.seq)
            skipped["internal error (see the log)"] += 1
