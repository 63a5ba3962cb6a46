"""The set-up of the worker processes of the process pools.

This module imports the standard library only, so that a spawned worker reads it at once and
ignores Ctrl-C before it imports anything slow (numba takes a second); once set up, a worker
leaves at once on Ctrl-C. Either way no worker prints a traceback: the main process, which
the Ctrl-C reaches too, stops the pool.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading
import time
from collections.abc import Iterator
from typing import Any

from tournaments.errors import EXIT_INTERRUPTED

#: Seconds between a worker's checks that the process that started it is still there.
ORPHAN_CHECK_SECONDS = 1.0


def _exit_when_orphaned(parent: int) -> None:
    """Leave (status 1) once ``parent`` is no longer this process's parent: a main process
    killed outright (SIGKILL) cannot stop its pool, whose workers would compute on for ever."""
    while os.getppid() == parent:
        time.sleep(ORPHAN_CHECK_SECONDS)
    os._exit(1)


def single_thread() -> None:
    """Workers are the parallel unit: numba threads inside them (the compiled trials spread
    their cars over numba's threads) and torch's, where torch is imported, would compete for
    cores. (Nothing here imports torch, which takes seconds: only a tensor needs it.)"""
    import numba

    numba.set_num_threads(1)
    torch = sys.modules.get("torch")
    if torch is not None:
        torch.set_num_threads(1)


def _leave_quietly(signum: int, frame: Any) -> None:
    os._exit(EXIT_INTERRUPTED)


def quiet_on_interrupt() -> None:
    """A worker process's Ctrl-C handler: leave at once, without a traceback.

    Ctrl-C reaches every process of the terminal's group, the workers too, whose default
    KeyboardInterrupt prints a traceback each (and, raised inside ``multiprocessing``'s
    queues, can leave them half read). The worker leaves at once instead, running no more
    Python; the main process, interrupted too, stops the pool (a worker that ends alone, by
    another's signal, is reported by the backend as one line).
    """
    signal.signal(signal.SIGINT, _leave_quietly)


@contextlib.contextmanager
def ctrl_c_blocked() -> Iterator[None]:
    """Block SIGINT in this thread meanwhile: a worker process spawned from it starts with
    SIGINT blocked (a mask survives the exec), so that a Ctrl-C during its start-up, before
    :func:`start_worker` can leave quietly, waits for it instead of printing a traceback
    from inside ``multiprocessing``. This process still hears it, through its other
    threads or as soon as the block ends. Where signals cannot be blocked, nothing changes."""
    if not hasattr(signal, "pthread_sigmask"):
        yield
        return
    before = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, before)


def start_worker(parent: int) -> None:
    """A pool worker's set-up: a watch on the parent process (pid ``parent``), one numba (and
    torch) thread, then a quiet Ctrl-C.

    Ctrl-C is ignored while the set-up imports numba: ``concurrent.futures`` logs
    any exception of a worker's set-up with its traceback. The main process, interrupted,
    then stops the worker as soon as its set-up is over. A worker whose SIGINT came ignored
    (the main process started with ``cmd &`` from a script, under ``trap '' INT``, by a
    scheduler) keeps ignoring it, as the main process does: a Ctrl-C to the group then stops
    neither.
    """
    inherited = signal.getsignal(signal.SIGINT)  # a spawned process inherits only SIG_IGN
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    threading.Thread(target=_exit_when_orphaned, args=(parent,), daemon=True,
                     name="racearena-orphan-watch").start()
    single_thread()
    if inherited is not signal.SIG_IGN:
        quiet_on_interrupt()
    if hasattr(signal, "pthread_sigmask"):  # a Ctrl-C held since the spawn arrives now
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
