"""A host's cores as a budget: how many workers each process runs, and its native thread pools sized to that.

``comets up`` (or the user, ``COMETS_CORES``) says how many cores the host has for the mission (default:
``os.cpu_count()``). The image services' process gets the most (:func:`workers`): its executor's workers
run the matching, the geo-location and the fire segmentation, native code that releases the interpreter.
Every other process (the store, the simulator's agents, the ground station, the dashboard) does its work on
its own threads and gets one. Every process runs its native pools at one thread (OpenCV, BLAS and OpenMP
through threadpoolctl, numba): the parallelism is the workers', never a library's pool per call, so that a
dozen processes do not each start a thread per core and fight for two (:func:`size_native_pools`).
``comets up`` also puts :data:`bbcs.cli.launch.NATIVE_ENV` in its children's environment, so that the
pools are small from their first import.
"""

from __future__ import annotations

import logging
import os

from bbcs.cli.launch import CORES_ENV

log = logging.getLogger(__name__)


def cores() -> int:
    """The cores this host gives the mission: ``COMETS_CORES`` when set (a positive integer), else all."""
    given = os.environ.get(CORES_ENV, "")
    if given:
        try:
            value = int(given)
        except ValueError:
            raise ValueError(f"{CORES_ENV}={given!r}: a number of cores, e.g. 2") from None
        if value < 1:
            raise ValueError(f"{CORES_ENV}={given!r}: at least one core")
        return value
    return os.cpu_count() or 1


def workers(role: str, available: int | None = None) -> int:
    """The executor workers of a process of ``role``: the image services' as many as the cores up to two, then
    all but one (the simulator, the store and the ground station run beside them: on two cores the default
    mission keeps the load average under three with two workers, and serves every stream), every other role
    one."""
    available = available or cores()
    if role == "aiip":
        return available if available <= 2 else available - 1
    return 1


def size_native_pools(threads: int = 1) -> dict[str, int]:
    """Set OpenCV's, the BLAS' and OpenMP's (threadpoolctl) and numba's pools of this process to ``threads``;
    what was set (for the log)."""
    import cv2

    cv2.setNumThreads(threads)
    done = {"opencv": cv2.getNumThreads()}
    try:
        from threadpoolctl import threadpool_limits

        threadpool_limits(threads)
        done["blas/openmp"] = threads
    except ImportError:                                  # not installed: its libraries keep their defaults
        log.debug("threadpoolctl is not installed: BLAS keeps its pool")
    try:
        import numba

        numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
        done["numba"] = numba.get_num_threads()
    except ImportError:
        pass
    return done
