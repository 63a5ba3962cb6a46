"""Compiling the races' kernels in a second process while a tournament compiles its trials'.

From an empty numba cache a first tournament spends most of its time compiling, one core at a
time: the generalist stage the time-trial kernel, the races stage the step loop's kernels with
car contacts (about 48 and 31 s of a 90 s first ``--quick`` run on the 2-core AMD machine).
Neither needs the other, so a tournament whose step kernel is not in the cache starts
:func:`start`: a background process that runs a tiny copy of its races (two cars, two steps,
the same track, controller options, scoring, collisions and replay recording) and so fills
the cache from the other core. The races stage waits for it (:func:`finish`), then loads the
kernels instead of compiling them. Results do not change: the process only compiles.

Nothing is shared but numba's cache, which numba writes atomically (a temporary file, then a
rename). With one usable core, a warm cache, or a backend that runs its races elsewhere (Ray),
nothing is started. The process is stopped if the tournament ends first, and leaves by
itself if the tournament's process is killed outright.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from collections.abc import Callable, Sequence
from typing import Any

#: The longest the races stage waits for the background compile, seconds (it takes about 30).
WAIT_SECONDS = 600.0


def usable_cores() -> int:
    """Cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not on Linux
        return os.cpu_count() or 1


#: What a command prints before a run that compiles the kernels (see :func:`first_run_note`).
FIRST_RUN_NOTE = ("compiling the simulator for this machine: the first run takes a minute or "
                  "two longer, later ones load it from numba's cache")


def cached(name: str) -> bool:
    """Whether numba's cache holds the kernel ``name`` of :mod:`arena.kernels` compiled from
    the current source (for any argument types); True where that cannot be told."""
    try:
        from arena import kernels

        return bool(getattr(kernels, name)._cache._cache_file._load_index())
    except Exception:  # numba's cache is laid out differently: assume it is warm
        return True


def races_compiled() -> bool:
    """Whether the races' step kernel is cached (:func:`cached`); nothing is started then."""
    return cached("step_kernel")


def first_run_note(*names: str) -> str | None:
    """:data:`FIRST_RUN_NOTE` where a kernel of ``names`` is not cached, else None."""
    return None if all(cached(n) for n in names) else FIRST_RUN_NOTE


def tiny_races(task: dict[str, Any]) -> None:
    """Run the tiny races that :func:`start` describes (in this process)."""
    import numpy as np

    from agents.registry import controller_from_options
    from tournaments.qualifying import EntrantSpec
    from tournaments.stages.common import BASELINE
    from tournaments.stages.races import TrackRacesTask, race_track

    options = dict(task["options"])
    genes = np.zeros(controller_from_options("sensor", options).genome_size)
    driver = EntrantSpec("warm-up", "sensor", options, genes)
    second = EntrantSpec(BASELINE) if task["baseline"] else EntrantSpec("warm-up-2", "sensor",
                                                                        options, genes)
    race_track(TrackRacesTask(
        track=task["track"], entrants=(driver, second), heat_size=2, grids=tuple(task["grids"]),
        laps=1, steps=2, qualifying_steps=2, collisions=bool(task["collisions"]),
        scoring=str(task["scoring"]), seed=(0,), record=bool(task["record"]),
    ))


def start(task: dict[str, Any]) -> subprocess.Popen[bytes] | None:
    """Start the background compile of the races ``task`` describes, where it helps.

    Args:
        task: ``{"track", "options", "baseline", "grids", "collisions", "scoring",
            "record"}``: the first raced track's entry, the sensor controller's options,
            whether the scripted baseline races, the grid modes, and the races' settings.

    Returns:
        The process, or None where nothing was started (one core, or a warm cache).
    """
    if usable_cores() < 2 or races_compiled():
        return None
    env = {**os.environ, "NUMBA_NUM_THREADS": "1"}
    return subprocess.Popen(
        [sys.executable, "-m", "tournaments.warmup", str(os.getpid()), json.dumps(task)],
        stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env,
    )


def finish(process: subprocess.Popen[bytes] | None, timeout: float = WAIT_SECONDS,
           log: Callable[[str], None] | None = None) -> None:
    """Wait for the background compile to end (stopping it after ``timeout`` s); ``log``
    says so when it is still running."""
    if process is None:
        return
    if log is not None and process.poll() is None:
        log("waiting for the races' simulator to finish compiling (first run on this machine)")
    try:
        process.wait(timeout)
    except subprocess.TimeoutExpired:
        stop(process)


def stop(process: subprocess.Popen[bytes] | None) -> None:
    """End the background compile now, if it still runs."""
    if process is not None and process.poll() is None:
        process.kill()
        process.wait()


def main(argv: Sequence[str]) -> int:
    """``python -m tournaments.warmup PARENT_PID TASK_JSON``: run :func:`tiny_races`, set up
    as a pool's worker is (:func:`tournaments.workers.start_worker`): it leaves quietly on
    Ctrl-C, and within a second of its tournament's process (``PARENT_PID``) being killed
    outright, even before it started."""
    from tournaments.workers import start_worker

    start_worker(int(argv[0]))
    tiny_races(json.loads(argv[1]))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
