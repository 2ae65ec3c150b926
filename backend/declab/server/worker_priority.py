"""The store phase of an interactive job at a lower CPU priority (a per-thread nice on Linux).

Once a worker has published a run's preview (progress 1: the dashboard asks for
it and draws it) and its ``/traces`` block (a client may wait for it), what is
left of the job (the analysis, the run file's encoding, hash and fsync, the
catalog's metrics) is background work: only the run's record waits for it. On
cores shared with the browser that draws the preview and the server that sends
it, that work competes with the drawing for the CPU. :func:`run_low` runs it in
a thread whose niceness is raised by :data:`STORE_NICE` above the caller's:
where the cores are busy the scheduler gives the drawing the CPU first and the
store the rest; where a core is free the store runs at full speed (the
scheduler is work-conserving, so a store phase on an idle machine takes as long
as before). The threads that a store phase starts (the metrics, the hash:
:mod:`declab.server.run_writer`, :mod:`declab.store.atomic`) inherit its
niceness.

A thread may raise its own niceness but, without privilege, never lower it
again: the store threads stay low for their life and run nothing but store
phases (a small pool, so that concurrent jobs in one process, e.g. a Dask
worker of several threads, do not wait for each other); the job's own thread
(simulation, preview, ``/traces`` block) keeps the worker's priority. Where the
niceness is per process (not Linux), the store threads run at the caller's
priority. Never imports FastAPI.
"""

from __future__ import annotations

import contextlib
import os
import sys
import threading
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from typing import TypeVar

__all__ = ["STORE_NICE", "niceness", "run_low"]

#: How many nice steps the store phase of an interactive job runs below the
#: job's thread (clipped at 19). At +10 a busy core gives it about a tenth of
#: the time of a normal-priority task (CFS weights 110 against 1024), so under
#: load it still advances; it waits for the browser's drawing, not for a queue.
STORE_NICE = 10

#: The most store phases one process runs at once (one thread each).
MAX_STORE_THREADS = 8

_T = TypeVar("_T")

_pool: ThreadPoolExecutor | None = None
_pool_lock = threading.Lock()
_PER_THREAD = sys.platform.startswith("linux")  # nice is per thread (task) on Linux


def niceness() -> int | None:
    """The calling thread's nice value (Linux; ``None`` where it cannot be read per thread)."""
    if not _PER_THREAD:
        return None
    try:
        return os.getpriority(os.PRIO_PROCESS, threading.get_native_id())
    except OSError:
        return None


def _lower(steps: int) -> None:
    """Raise the calling thread's niceness by ``steps`` (at most to 19); a
    refusal leaves it as it is (the store then runs at the caller's priority)."""
    now = niceness()
    if now is None:
        return
    with contextlib.suppress(OSError):
        os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), min(19, now + steps))


def _store_pool() -> ThreadPoolExecutor:
    global _pool
    with _pool_lock:
        if _pool is None:
            # a store thread starts from the caller's niceness (the new thread
            # inherits it from the one that submits) and lowers itself once
            _pool = ThreadPoolExecutor(
                max_workers=MAX_STORE_THREADS,
                thread_name_prefix="declab-store",
                initializer=_lower,
                initargs=(STORE_NICE,),
            )
        return _pool


def _forget_pool() -> None:
    """A forked child has none of its parent's threads: it starts its own pool."""
    global _pool, _pool_lock
    _pool, _pool_lock = None, threading.Lock()


os.register_at_fork(after_in_child=_forget_pool)


def run_low(call: Callable[[], _T]) -> _T:
    """``call()`` in a store thread (niceness :data:`STORE_NICE` above the
    worker's), waiting for it: its result, or its exception raised here."""
    return _store_pool().submit(call).result()
