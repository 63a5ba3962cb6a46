"""The machine under ``racearena bench`` and what it could do at best.

:func:`machine_info` names the machine; :func:`memory_bandwidth` and :func:`flop_rates`
measure it; :func:`work_per_car_step` counts the floating-point operations and bytes of one
time-trial car-step from the code (``docs/performance.md`` shows the arithmetic), and
:func:`machine_limit` divides the one by the other.
"""

from __future__ import annotations

import contextlib
import math
import os
import platform
import threading
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numba
import numpy as np

import tracks as tracks_lib
from arena import make_world, reset
from arena.state import array_fields
from arena.walls import car_outline, wall_corners
from tournaments.cli import package_version
from tracks.compiled import CompiledTrack

if TYPE_CHECKING:
    from tournaments.bench import BenchConfig, TrialSample

#: Floating-point operations charged for one transcendental function (sin, cos, atan2, tanh,
#: the square root of hypot), the usual cost of a vectorised polynomial evaluation.
TRANSCENDENTAL_FLOPS = 20


# --- the machine ------------------------------------------------------------------------------


def _cpu_model() -> str:
    with contextlib.suppress(OSError), open("/proc/cpuinfo", encoding="utf-8") as f:
        for line in f:
            if line.lower().startswith("model name"):
                return line.split(":", 1)[1].strip()
    return platform.processor() or platform.machine()


def _threading_layer() -> str:
    try:
        return str(numba.threading_layer())
    except ValueError:  # no parallel kernel has run yet
        return "not started"


def machine_info() -> dict[str, Any]:
    """CPU model, cores, load, the versions of Python, numpy, numba and torch, and numba's
    threads (the compiled time trials and races run on them) and threading layer."""
    from tournaments.warmup import usable_cores

    usable = usable_cores()
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else math.nan
    return {
        "cpu": _cpu_model(),
        "cores": os.cpu_count(),
        "usable_cores": usable,
        "load_average_1min": load,
        "platform": platform.platform(),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "numba": numba.__version__,
        "numba_threads": numba.get_num_threads(),
        "numba_threading_layer": _threading_layer(),
        "torch": package_version("torch"),
        "racearena": package_version(),
    }


def _best_time(fn: Callable[[], Any], repeats: int) -> float:
    best = math.inf
    for _ in range(repeats):
        started = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - started)
    return best


def memory_bandwidth(n_bytes: int, threads: int) -> float:
    """Bytes per second read plus written by ``threads`` threads each copying an array of
    ``n_bytes`` (numpy releases the GIL for the copy), best of 5."""
    pairs = [(np.ones(n_bytes // 8), np.empty(n_bytes // 8)) for _ in range(threads)]

    def copy_all() -> None:
        workers = [threading.Thread(target=np.copyto, args=(b, a)) for a, b in pairs]
        for w in workers:
            w.start()
        for w in workers:
            w.join()

    copy_all()
    return 2.0 * threads * (n_bytes // 8) * 8 / _best_time(copy_all, 5)


def elementwise_pass(n: int, repeats: int) -> float:
    """Seconds of one numpy ``multiply`` of two float64 arrays of n into a third (best)."""
    x, y = np.random.default_rng(0).random((2, n))
    z = np.empty(n)

    def many() -> None:
        for _ in range(repeats):
            np.multiply(x, y, out=z)

    return _best_time(many, 3) / repeats


def flop_rates(config: BenchConfig) -> dict[str, float]:
    """Floating-point rates of this machine as numpy reaches them.

    Returns:
        ``blas_flops_per_second``: a float64 matrix product (all cores, vector FMA: near the
        machine's peak); ``numpy_elementwise_flops_per_second``: ``multiply`` of two float64
        arrays of 10,000 (in cache) into a third, one core; ``numpy_call_seconds``: one
        ufunc call on a single element (numpy's fixed cost per operation).
    """
    rng = np.random.default_rng(0)
    k = config.matmul_size
    a, b = rng.random((k, k)), rng.random((k, k))
    blas = 2.0 * k**3 / _best_time(lambda: a @ b, 3)
    n = 10_000
    return {
        "blas_flops_per_second": blas,
        "numpy_elementwise_flops_per_second": n / elementwise_pass(n, config.elementwise_repeats),
        "numpy_call_seconds": elementwise_pass(1, config.elementwise_repeats),
    }


# --- the work of a car-step -----------------------------------------------------------------------


def state_bytes_per_car(track: CompiledTrack) -> int:
    """Bytes of one car's :class:`arena.CarState` arrays, as the core holds them (float64
    and int64 fields 8 bytes, flags 1)."""
    state = reset(make_world(track, 1), np.random.default_rng(0))
    return sum(getattr(state, name).itemsize for name in array_fields())


def work_per_car_step(
    n_sensors: int,
    n_hidden: int,
    outline_points: int,
    wall_corners: int,
    near_wall_fraction: float,
    substeps_per_near_car: float,
    state_bytes: int,
) -> dict[str, Any]:
    """Floating-point operations and bytes of one time-trial car-step, counted from the code
    (``docs/performance.md`` shows the arithmetic); a transcendental counts
    :data:`TRANSCENDENTAL_FLOPS`.

    ``bytes_streamed`` is the least a fused implementation must move through memory: the
    car's state read and written, its network's weights and sensor table, its per-car world
    entries. ``bytes_gathered`` counts the cache lines of grid cells it touches (sensor
    samples, distance field, track position, aim points, and the outline's distance lookups
    near walls); the grids of a track (under 2 MB) stay in cache, so these cost latency, not
    bandwidth. A numpy implementation moves far more: every temporary array.

    Args:
        n_sensors: S wall sensors per car.
        n_hidden: H hidden neurons (inputs I = S + 3).
        outline_points: P points of the car's outline tested against the distance field.
        wall_corners: V convex wall corners of the track tested against the car.
        near_wall_fraction: fraction of car-steps that take the sub-stepped wall path.
        substeps_per_near_car: sub-steps (each with a contact test) of such a car.
        state_bytes: bytes of a car's state (:func:`state_bytes_per_car`).

    Returns:
        ``{"flops": {part: flops}, "bytes": {part: bytes}, "flops_total", "bytes_streamed",
        "bytes_gathered"}``.
    """
    t = TRANSCENDENTAL_FLOPS
    n_in = n_sensors + 3
    samples = 11 * n_sensors
    # One contact test (push_out): per outline point, rotation 6, bilinear distance and
    # gradient 30, weights and sums 6; per wall corner 14; the impulse 60; cos and sin.
    push_out = outline_points * 42 + wall_corners * 14 + 60 + 2 * t
    near = near_wall_fraction * substeps_per_near_car
    flops = {
        "dynamics": 40 + 2 * t,
        "move, broad phase": 20 + t,
        "walls, near (mean over all car-steps)": near * (20 + t + push_out),
        "scoring (paper) and arc": 60 + 3 * t,
        "wall sensors": n_sensors * (8 + 2 * t) + samples * 13,
        "aim, speed and newtonian inputs": 35 + 4 * t,
        "network": 2 * n_hidden * n_in + 2 * 2 * n_hidden + (n_hidden + 2) * t + 10,
    }
    line = 64  # bytes of a cache line
    streamed = {
        "state read and written": 2 * state_bytes,
        "network weights": (n_hidden * n_in + 2 * n_hidden) * 8,
        "sensor table": 2 * n_sensors * 8,
        "per-car world entries": 10 * 8,
    }
    gathered = {
        "sensor samples, distance, track position, aim points": (samples + 1 + 1 + 3) * line,
        "walls, near (mean over all car-steps)": near * outline_points * 2 * line,
    }
    return {
        "flops": flops,
        "bytes": {**streamed, **gathered},
        "flops_total": float(sum(flops.values())),
        "bytes_streamed": float(sum(streamed.values())),
        "bytes_gathered": float(sum(gathered.values())),
    }


def machine_limit(config: BenchConfig, sample: TrialSample, cores: int) -> dict[str, Any]:
    """What this machine could do at best, from measured rates over counted work.

    The compute bound divides the BLAS rate (all cores) by the flops of a car-step; the memory
    bound divides the memory bandwidth (all cores) by the bytes a car-step must stream. The
    limit is the smaller. The numpy bound divides the elementwise rate of one core, times the
    cores, by the same flops: numpy at its best, every operation over a whole batch in cache.
    """
    rates = flop_rates(config)
    bandwidth = memory_bandwidth(config.bandwidth_bytes, cores)
    track = tracks_lib.load("classic")
    work = work_per_car_step(
        n_sensors=sample.controller.n_wall_sensors,
        n_hidden=sample.controller.mlp.n_hidden,
        outline_points=int(car_outline(make_world(track.compiled, 1)).shape[0]),
        wall_corners=int(wall_corners(track.compiled).shape[0]),
        near_wall_fraction=sample.near_wall_fraction,
        substeps_per_near_car=sample.substeps_per_near_car,
        state_bytes=state_bytes_per_car(track.compiled),
    )
    compute = rates["blas_flops_per_second"] / work["flops_total"]
    memory_bound = bandwidth / work["bytes_streamed"]
    return {
        **rates,
        "memory_bandwidth_bytes_per_second": bandwidth,
        "bandwidth_threads": cores,
        "near_wall_fraction": sample.near_wall_fraction,
        "substeps_per_near_car": sample.substeps_per_near_car,
        "work": work,
        "compute_bound_car_steps_per_second": compute,
        "memory_bound_car_steps_per_second": memory_bound,
        "limit_car_steps_per_second": min(compute, memory_bound),
        "numpy_bound_car_steps_per_second": rates["numpy_elementwise_flops_per_second"] * cores
        / work["flops_total"],
    }


__all__ = [
    "TRANSCENDENTAL_FLOPS",
    "flop_rates",
    "machine_info",
    "machine_limit",
    "memory_bandwidth",
    "state_bytes_per_car",
    "work_per_car_step",
]
