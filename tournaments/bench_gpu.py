"""Time trials on a CUDA device (:mod:`arena.gpu`) beside the same on the CPU.

``python -m tournaments.bench_gpu [OUT.json] [--quick]`` (what ``scripts/gpu_bench.sh`` runs)
measures the GPU at 10^4 to 10^6 cars (:attr:`GpuBenchConfig.sizes`) and the compiled CPU
trials (:func:`tournaments.bench.batch_series`) at 10^4 and 10^5 cars
(:attr:`GpuBenchConfig.cpu_sizes`), on the cars of ``racearena bench``'s sampled trials
(sensor-based drivers on ``classic``, paper scoring), and writes one JSON object. Without a
usable CUDA device it says why (:func:`arena.gpu.unavailable_reason`) and measures the CPU
alone; a GPU measurement that fails is written down as ``gpu_error`` and the CPU measured
all the same, so the file is always written.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
import traceback
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

import tracks as tracks_lib
from arena import gpu, make_world
from arena.kernels import I_STEPS
from arena.programs import drive, trial_args
from arena.sim import state_from_rows
from arena.state import CarState, World
from tournaments.bench import (
    Batch,
    BenchConfig,
    TrialSample,
    batch_series,
    numba_threads,
    rates_of,
    sample_trials,
    tile_batch,
    time_trial,
)
from tournaments.bench_limit import machine_info
from tournaments.evaluate import Device
from tracks.atomic import write_text_atomic

GPU_KEYS = ("gpu_time_trial_car_steps_per_second_by_batch", "gpu_time_trials_by_batch",
            "gpu_evaluation_car_steps_per_second_by_drivers", "gpu_evaluations")
"""The device's figures in :func:`run`'s JSON: null where they were not measured."""


@dataclass(frozen=True)
class GpuBenchConfig:
    """Sizes of the GPU measurement (the defaults take a few minutes on one H100)."""

    sizes: tuple[int, ...] = (10_000, 100_000, 1_000_000)
    """Cars per batch."""
    steps: int = 100
    """Steps timed from every snapshot of the sampled trials."""
    min_seconds: float = 2.0
    """Least kernel time timed per batch (the pass over the snapshots is repeated)."""
    check_cars: int = 1000
    """Cars of each batch compared with the CPU core after the same steps."""
    cpu_sizes: tuple[int, ...] = (10_000, 100_000)
    """Cars per batch of the CPU series beside it (the CPU at 10^6 cars takes minutes)."""
    evaluation_drivers: tuple[int, ...] = (100, 10_000)
    """Drivers of the whole evaluations timed (``racearena bench``'s headline, 3 random
    starts of 500 steps each, at these populations), on the device and on the CPU."""
    evaluation_repeats: int = 3
    """Evaluations timed at each population."""
    budget_seconds: float = 240.0
    """Most seconds of the GPU series: a batch that the rate of the one before predicts would
    end beyond it is skipped (and said so), so that a slow device leaves its smaller batches'
    figures rather than none."""

    @classmethod
    def quick(cls) -> GpuBenchConfig:
        """Tiny sizes: every code path in seconds (the tests)."""
        return cls(sizes=(3, 5), steps=4, min_seconds=0.0, check_cars=2, cpu_sizes=(3,),
                   evaluation_drivers=(2,), evaluation_repeats=1)


@dataclass(frozen=True)
class Runner:
    """How a batch runs: its inputs placed, the kernel launched, its end awaited."""

    place: Callable[[Batch, CarState, int], tuple[Any, ...]]
    launch: Callable[[tuple[Any, ...], int], tuple[Any, Any, Any]]
    wait: Callable[[], None]
    fetch: Callable[[Any], np.ndarray]
    device: Device
    """``cuda`` for the device (whole evaluations are timed there too), ``cpu`` for the host."""


def device_runner() -> Runner:
    """The CUDA device through :mod:`arena.gpu`."""
    from numba import cuda

    def place(batch: Batch, state: CarState, steps: int) -> tuple[Any, ...]:
        return gpu.device_args(batch.world, state, batch.program, batch.individual,
                               batch.angles, batch.reaches, steps)

    return Runner(place=place, launch=gpu.launch, wait=cuda.synchronize,
                  fetch=lambda a: a.copy_to_host(), device="cuda")


def host_runner() -> Runner:
    """The kernel's source run on the host (:func:`arena.gpu.run_on_host`): the benchmark's
    code paths without a device, for the tests."""

    def place(batch: Batch, state: CarState, steps: int) -> tuple[Any, ...]:
        common, drivers, cars, starts = trial_args(batch.world, state, batch.program,
                                                   batch.individual, batch.angles,
                                                   batch.reaches, steps)
        return (*common, *drivers, *cars, *starts)

    return Runner(place=place, launch=gpu.run_on_host, wait=lambda: None,
                  fetch=np.asarray, device="cpu")


def gpu_rate(batch: Batch, config: GpuBenchConfig, runner: Runner) -> dict[str, Any]:
    """Car-steps per second of a batch on the device, and its agreement with the CPU core.

    From every snapshot the batch runs ``config.steps`` steps. Timed: the kernel alone (its
    inputs already on the device, to the end of the last car), the pass over the snapshots
    repeated until ``min_seconds``; and one pass end to end (inputs copied to the device and
    the results back, the first launch's compile excluded).

    (Each launch allocates its output blocks on the device, inside the kernel's time: about
    140 bytes a car, small beside the trial's work.)

    Returns:
        ``{"cars", "steps", "repeats", "kernel_seconds", "car_steps_per_second"`` (kernel),
        ``"end_to_end_seconds", "end_to_end_car_steps_per_second", "checked_cars",
        "progress_max_abs_difference", "progress_median_abs_difference",
        "same_checkpoints_fraction"`` (the first ``check_cars`` cars after ``steps`` steps
        from the first snapshot, against :func:`arena.programs.drive`)``}``.
    """
    n = batch.world.n_cars
    steps = config.steps
    runner.wait()
    runner.launch(runner.place(batch, batch.states[0], 1), n)  # compile, first-call costs
    runner.wait()
    placed = [runner.place(batch, state, steps) for state in batch.states]
    runner.wait()
    repeats = 0
    kernel = 0.0
    while repeats == 0 or kernel < config.min_seconds:
        start = time.perf_counter()
        for args in placed:
            runner.launch(args, n)
        runner.wait()
        kernel += time.perf_counter() - start
        repeats += 1
    start = time.perf_counter()
    ends = []
    work = 0  # car-steps simulated by a pass (cars at a fixed point stop early), as each repeat
    for state in batch.states:
        out = runner.launch(runner.place(batch, state, steps), n)
        rows = [runner.fetch(a) for a in out]
        ends.append(state_from_rows(state, rows[0], rows[1], rows[2], state.step + steps))
        work += int(rows[1][I_STEPS].sum())
    end_to_end = time.perf_counter() - start
    checked = min(n, config.check_cars)
    pick = np.arange(checked)
    first = batch.states[0].select(pick)
    cpu = drive(_world_of(batch, checked), first, batch.program, batch.individual[:checked],
                batch.angles[:checked], batch.reaches[:checked], steps)
    on_device = ends[0].select(pick)
    diff = np.abs(on_device.progress - cpu.progress)
    return {
        "cars": n,
        "steps": steps * len(batch.states),
        "repeats": repeats,
        "kernel_seconds": kernel,
        "car_steps_per_second": work * repeats / max(kernel, 1e-12),
        "end_to_end_seconds": end_to_end,
        "end_to_end_car_steps_per_second": work / max(end_to_end, 1e-12),
        "checked_cars": checked,
        "progress_max_abs_difference": float(diff.max()),
        "progress_median_abs_difference": float(np.median(diff)),
        "same_checkpoints_fraction": float(np.mean(
            on_device.checkpoints_passed == cpu.checkpoints_passed)),
    }


def _world_of(batch: Batch, n_cars: int) -> World:
    """The world of the batch's first ``n_cars`` cars (the same tracks and parameters)."""
    return make_world(list(batch.world.tracks), track_id=batch.world.track_id[:n_cars],
                      params=batch.world.params)


def gpu_series(sample: TrialSample, config: GpuBenchConfig, runner: Runner
               ) -> dict[str, dict[str, Any]]:
    """:func:`gpu_rate` at every size of ``config.sizes``, keyed by the size as text; a size
    that the kernel rate of the size before predicts would end past ``config.budget_seconds``
    is ``{"cars", "skipped"}`` instead (its two timed passes, at that rate)."""
    started = time.perf_counter()
    out: dict[str, dict[str, Any]] = {}
    rate = None
    for n in config.sizes:
        work = n * config.steps * len(sample.states)  # a pass: every snapshot's steps
        if rate is not None:
            predicted = 2.0 * work / rate
            if time.perf_counter() - started + predicted > config.budget_seconds:
                out[str(n)] = {"cars": n, "skipped": f"about {predicted:.0f} s predicted, "
                               f"past the budget of {config.budget_seconds:g} s"}
                continue
        out[str(n)] = gpu_rate(tile_batch(sample, n), config, runner)
        rate = out[str(n)]["car_steps_per_second"]
    return out


def _device_name() -> str | None:
    """The device's name; None without one, or where even asking fails (a driver error)."""
    try:
        return gpu.device_name()
    except Exception:  # the measurement reports the device's failure itself
        return None


def evaluations(config: GpuBenchConfig, bench: BenchConfig, device: Device
                ) -> dict[str, dict[str, Any]]:
    """:func:`tournaments.bench.time_trial` (a whole evaluation through
    :func:`tournaments.evaluate.evaluate`) at each of ``config.evaluation_drivers`` drivers
    on ``device``, keyed by the drivers as text (the first evaluation's compile untimed)."""
    out = {}
    for drivers in config.evaluation_drivers:
        sized = dataclasses.replace(bench, n_drivers=drivers, headline_batch=3 * drivers,
                                    headline_repeats=1)
        time_trial(sized, device)  # compile, first-call costs
        out[str(drivers)] = time_trial(
            dataclasses.replace(sized, headline_repeats=config.evaluation_repeats), device)
    return out


def _versions() -> dict[str, Any]:
    """numba's and numba-cuda's versions, and the CUDA driver's and runtime's where a device
    answers (what decides whether the kernel compiles there)."""
    from importlib import metadata

    found: dict[str, Any] = {}
    for package in ("numba", "numba-cuda"):
        try:
            found[package] = metadata.version(package)
        except metadata.PackageNotFoundError:
            found[package] = None
    try:
        from numba import cuda

        found["cuda_driver"] = list(cuda.cudadrv.driver.driver.get_version())
        found["cuda_runtime"] = list(cuda.runtime.get_version())
    except Exception:  # no device, or a numba without these: the versions above stand
        pass
    return found


def run(config: GpuBenchConfig, bench: BenchConfig, runner: Runner | None = None,
        save: Callable[[dict[str, Any]], object] | None = None) -> dict[str, Any]:
    """The GPU series (when a device is there, or ``runner`` is given) and the CPU series
    beside it, as one JSON-ready dict, given to ``save`` as each part ends (so that a run
    stopped at its time limit keeps what it measured)."""
    started = time.perf_counter()
    keep = save or (lambda result: None)
    sample = sample_trials([tracks_lib.load("classic")], bench.n_drivers,
                           max(1, bench.headline_batch // bench.n_drivers), bench, "paper")
    if runner is None and gpu.available():
        runner = device_runner()
    result: dict[str, Any] = {
        "machine": machine_info(),
        "versions": _versions(),
        "cuda_available": gpu.available(),
        "cuda_device": _device_name(),
        "config": {"sizes": list(config.sizes), "steps": config.steps,
                   "check_cars": config.check_cars, "cpu_sizes": list(config.cpu_sizes),
                   "budget_seconds": config.budget_seconds},
        **dict.fromkeys(GPU_KEYS),
    }
    keep(result)
    if runner is not None:
        try:
            series = gpu_series(sample, config, runner)
            result["gpu_time_trial_car_steps_per_second_by_batch"] = rates_of(series)
            result["gpu_time_trials_by_batch"] = series
            keep(result)
            if runner.device == "cuda":
                gpu_eval = evaluations(config, bench, "cuda")
                result["gpu_evaluation_car_steps_per_second_by_drivers"] = rates_of(gpu_eval)
                result["gpu_evaluations"] = gpu_eval
        except Exception as e:  # a compile or launch failure: the CPU series still come
            first = (str(e).strip().splitlines() or [""])[0]
            result["gpu_error"] = f"{type(e).__name__}: {first}"[:500]
            result["gpu_traceback"] = traceback.format_exc()[-20_000:]  # numba's whole say
    else:
        result["note"] = f"{gpu.unavailable_reason() or 'no CUDA device'}: CPU figures only"
    keep(result)
    cpu = batch_series(sample, config.cpu_sizes, bench)
    with numba_threads(1):
        cpu_1 = batch_series(sample, config.cpu_sizes, bench)
    result["cpu_time_trial_car_steps_per_second_by_batch"] = rates_of(cpu)
    result["cpu_time_trial_car_steps_per_second_by_batch_1_thread"] = rates_of(cpu_1)
    result["cpu_time_trials_by_batch"] = cpu
    keep(result)
    cpu_eval = evaluations(config, bench, "cpu")
    result["cpu_evaluation_car_steps_per_second_by_drivers"] = rates_of(cpu_eval)
    result["cpu_evaluations"] = cpu_eval
    result["seconds"] = time.perf_counter() - started
    keep(result)
    return result


def main(argv: Sequence[str] | None = None) -> int:
    """Write :func:`run`'s JSON to the given path (default ``gpu_bench.json``); exit status 1
    where the GPU measurement failed (the file written all the same)."""
    parser = argparse.ArgumentParser(prog="python -m tournaments.bench_gpu",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("out", nargs="?", default="gpu_bench.json")
    parser.add_argument("--quick", action="store_true", help="tiny sizes (seconds)")
    parser.add_argument("--require-gpu", action="store_true",
                        help="exit status 1 where no CUDA device is usable (the file written "
                             "all the same): on the GPU machine, a missing device is a failure")
    args = parser.parse_args(argv)
    config = GpuBenchConfig.quick() if args.quick else GpuBenchConfig()
    bench = BenchConfig.quick() if args.quick else BenchConfig()
    print(f"bench_gpu: CUDA device: {_device_name() or gpu.unavailable_reason()}; "
          f"{_versions()}", file=sys.stderr)
    result = run(config, bench,  # the file rewritten whole as each part ends
                 save=lambda r: write_text_atomic(args.out, json.dumps(r, indent=2) + "\n"))
    if "gpu_error" in result:
        print(result.get("gpu_traceback", ""), file=sys.stderr)
        print(f"bench_gpu: the GPU measurement failed: {result['gpu_error']}", file=sys.stderr)
    for cars, row in (result["gpu_time_trials_by_batch"] or {}).items():
        if "skipped" in row:
            print(f"bench_gpu: GPU {cars} cars skipped: {row['skipped']}", file=sys.stderr)
    rates = result["gpu_time_trial_car_steps_per_second_by_batch"] or {}
    for cars, rate in rates.items():
        print(f"bench_gpu: GPU {cars} cars: {rate / 1e6:.1f} M car-steps/s", file=sys.stderr)
    for cars, rate in result["cpu_time_trial_car_steps_per_second_by_batch"].items():
        print(f"bench_gpu: CPU {cars} cars: {rate / 1e6:.2f} M car-steps/s", file=sys.stderr)
    for key in ("gpu_evaluation_car_steps_per_second_by_drivers",
                "cpu_evaluation_car_steps_per_second_by_drivers"):
        for drivers, rate in (result.get(key) or {}).items():
            print(f"bench_gpu: {key[:3].upper()} evaluation of {drivers} drivers x 3 starts: "
                  f"{rate / 1e6:.2f} M car-steps/s", file=sys.stderr)
    print(f"bench_gpu: wrote {args.out}", file=sys.stderr)
    if args.require_gpu and not result["cuda_available"]:
        print(f"bench_gpu: no CUDA device ({result.get('note')}), and --require-gpu",
              file=sys.stderr)
        return 1
    return 1 if "gpu_error" in result else 0


if __name__ == "__main__":
    sys.exit(main())
