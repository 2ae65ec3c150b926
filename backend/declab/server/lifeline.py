"""Worker processes end with the server that started them.

A local worker is a ``spawn``-ed process: before it can run anything of ours it
imports what its initializer needs. :func:`declab.server.worker.worker_init`
lives in a module that loads pandas, pyarrow and the simulation (seconds), so a
server killed during start-up used to leave its workers running for those
seconds. The pool's initializer is therefore :func:`init_worker`, in this
small module (it loads only the settings' pydantic), which ties the process to
its parent first and only then imports the rest:

* on Linux, ``prctl(PR_SET_PDEATHSIG, SIGKILL)``: the kernel kills the worker
  the moment its parent dies, whatever the worker is doing (a long import or a
  compile included). The signal is tied to the parent *thread* that started
  the process; the dispatcher starts workers only from threads that live as
  long as the pool (the server's main or lifespan thread, the dispatcher
  thread), and stops the pool before those end;
* everywhere, a watchdog thread that checks the parent's pid every
  :data:`WATCH_INTERVAL_S` and ends the process (also after a parent death in
  the window before the ``prctl`` call).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import signal
import sys
import threading
import time

__all__ = ["WATCH_INTERVAL_S", "guard", "init_worker"]

#: Seconds between the watchdog's checks of the parent.
WATCH_INTERVAL_S = 0.2

#: ``PR_SET_PDEATHSIG`` of ``<linux/prctl.h>``.
_PR_SET_PDEATHSIG = 1

_guarded: int | None = None


def _set_parent_death_signal() -> bool:
    """Ask the kernel to SIGKILL this process when its parent dies (Linux only)."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        return int(libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)) == 0
    except (OSError, AttributeError):
        return False


def guard(parent_pid: int) -> None:
    """End this process as soon as ``parent_pid`` (its parent) is gone.

    Idempotent; exits at once (status 3) when the parent is already gone.
    """
    global _guarded
    if _guarded == parent_pid:
        return
    _guarded = parent_pid
    _set_parent_death_signal()
    if os.getppid() != parent_pid:  # died before the signal was armed
        os._exit(3)

    def watch() -> None:
        while True:
            time.sleep(WATCH_INTERVAL_S)
            if os.getppid() != parent_pid:
                os._exit(3)

    threading.Thread(target=watch, name="declab-parent-watchdog", daemon=True).start()


def init_worker(parent_pid: int, warm: bool = True) -> None:
    """The local pool's initializer: :func:`guard` first, then
    :func:`declab.server.worker.worker_init` (the heavy imports)."""
    guard(parent_pid)
    from declab.server.worker import worker_init

    worker_init(parent_pid, warm)
