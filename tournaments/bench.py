"""``racearena bench``: throughput of the simulator, beside a hand-written baseline and the limit.

Every figure is measured in this process (and, for the process pool, its workers), on this
machine, with wall-clock time (``time.perf_counter``), the figure a user sees; beside it, each
carries the same rate per CPU second of this process (``time.process_time``, all threads), which
a busy shared machine disturbs less. ``docs/performance.md`` says what each figure measures and
records them.

The headline figures time the compiled path: a controller's driver program
(:meth:`agents.Controller.program`) run for many steps in one call of
:func:`arena.programs.drive` (time trials: the cars spread over numba's threads; races: the
races spread). Beside them, the step loop (:func:`arena.observe`, the bound policy's ``act``,
:func:`arena.step`, one call each a step) is timed on the same cars, and both must end in the
same state bit for bit (``matches_step_loop``).

* time trials: one fitness evaluation (:func:`tournaments.evaluate.evaluate`) of a paper-style
  generation, 100 sensor-based drivers x 3 random starts, 500 steps, world building included;
* the series by batch size and by the number of tracks in one batch: the same drivers timed on
  cars in the middle of their trials (:func:`sample_trials` runs whole trials once and keeps
  snapshots; every batch is tiled from them, so each size sees the same mix of straights,
  corners and walls), compiled and step loop;
* the same evaluations through the process-pool backend on every core
  (:class:`tournaments.backends.ProcessBackend`, one numba thread a worker), beside the serial
  backend;
* races: many 8-car races in one batch, collisions and opponent sensors on, the race variant of
  the sensor driver driving, compiled and step loop;
* the PettingZoo environment with 4 cars and random actions;
* the paper's protocol: one 100 x 100 evolution of the sensor driver on ``classic`` with fixed
  starts, through :func:`tournaments.run.evolve`, beside the paper's 262 seconds;
* the time trials, races and protocol again on one numba thread (keys ``*_1_thread``);
* the hand-written baseline (:mod:`tournaments.naive`): the same time trials, one car at a
  time in plain Python, so every figure has its ratio to it;
* memory per car at 10,000 cars (tracemalloc peak of one compiled step, and of one step of the
  loop);
* the machine's limit: memory bandwidth, floating-point rates and numpy's cost per call,
  measured here, over the work of one car-step counted from the code
  (:mod:`tournaments.bench_limit`); the table it prints is :mod:`tournaments.bench_table`'s.

Drivers: :func:`bench_genomes` builds a population like one in the middle of an evolution run
(a hand-set network that drives towards the next checkpoint and brakes before walls, plus one
gaussian mutation of 0.2 per gene): they drive, corner and touch walls, as evolved drivers do.
"""

from __future__ import annotations

import contextlib
import copy
import cProfile
import io
import math
import os
import pstats
import tempfile
import time
import tracemalloc
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, fields
from typing import Any

import numba
import numpy as np
from numpy.typing import NDArray

import tracks as tracks_lib
from agents.base import FloatArray
from agents.registry import make_controller
from agents.sensor_driver import SensorDriver
from arena import SimParams, make_world, observe, reset, step
from arena.env import parallel_env
from arena.params import ScoringMode
from arena.programs import PolicyProgram, drive
from arena.state import CarState, World
from arena.vector_env import vector_env
from arena.walls import BROAD_MARGIN_CELLS, CONTACT_SKIN, sdf_nearest
from tournaments.bench_limit import machine_info, machine_limit
from tournaments.evaluate import (
    Device,
    EvalTask,
    evaluate,
    sim_params,
    start_poses,
)
from tournaments.naive import Car, NaiveSim, NaiveTrack, drivers_from_genomes

#: The paper's time for one 100 x 100 evolution of sensor-based drivers (4 min 22 s, Java 1.4.2
#: on a 933 MHz iBook G4; its discussion section), seconds.
PAPER_PROTOCOL_SECONDS = 262.0
#: Targets on the 2-core reference machine.
TARGETS = {
    "time_trial_car_steps_per_second": 3.0e6,
    "race_car_steps_per_second": 1.0e6,
    "env_steps_per_second": 1.0e4,
    "paper_protocol_speedup": 100.0,
}


@dataclass(frozen=True)
class BenchConfig:
    """Sizes of every measurement (the defaults take a few minutes on 2 cores, most of it the
    paper's protocol)."""

    batch_sizes: tuple[int, ...] = (1, 10, 100, 300, 1000, 3000, 10000)
    """Cars per batch of the time-trial series."""
    headline_batch: int = 300
    """Cars of ``time_trial_car_steps_per_second``: a paper-style generation of
    ``n_drivers`` drivers x 3 random starts."""
    n_drivers: int = 100
    """Individuals of the population."""
    trial_steps: int = 500
    """Steps of a trial (the paper: 500): the headline evaluation and the sampled trials."""
    headline_repeats: int = 10
    """Headline evaluations timed (each about 0.1 s on 2 cores); the figure is their total
    car-steps over their total time."""
    snapshot_steps: tuple[int, ...] = (50, 150, 250, 350, 450)
    """Steps of the sampled trials at which snapshots are kept (each batch of the series is
    timed from every snapshot)."""
    window_car_steps: int = 100_000
    """Car-steps timed per batch of the series by the step loop (one pass over the snapshots);
    sets the steps timed from each snapshot."""
    compiled_car_steps: int = 1_000_000
    """Least car-steps timed per batch of the series by the compiled path (it repeats its pass
    over the snapshots until it has timed this many)."""
    max_window: int = 20
    """Most steps timed from one snapshot."""
    track_counts: tuple[int, ...] = (1, 4, 12)
    """Tracks in one batch for the series by tracks (``classic`` first, then by name)."""
    track_series_cars: int = 1200
    """Cars of every batch of the series by tracks."""
    track_sample_drivers: int = 25
    """Drivers of the sampled trials on every track (one start each)."""
    process_tasks_per_worker: int = 2
    """Evaluations per worker of the process-pool measurement (each a headline generation)."""
    process_steps: int = 200
    """Steps of each evaluation of the process-pool measurement."""
    race_track: str = "grand-prix"
    """Track of the races (it has 8 start slots)."""
    race_size: int = 8
    """Cars per race."""
    n_races: int = 125
    """Races in one batch."""
    race_steps: int = 200
    """Steps of the race measurement (from the grid)."""
    race_repeats: int = 5
    """Compiled race calls timed (each from the grid); the step loop runs once."""
    env_cars: int = 4
    """Cars of the PettingZoo environment."""
    env_steps: int = 3000
    """Calls of ``env.step`` timed (episodes of 500 steps, reset when they end)."""
    vector_envs: int = 256
    """Races of the vector env, of ``env_cars`` cars each."""
    vector_steps: int = 500
    """Calls of the vector env's ``step`` timed (one episode of 500 steps)."""
    protocol_generations: int = 100
    """Generations of the paper's protocol."""
    protocol_population: int = 100
    """Population of the paper's protocol."""
    protocol_steps: int = 500
    """Steps of a fitness trial of the paper's protocol."""
    naive_cars: int = 30
    """Cars of the hand-written baseline's time trials."""
    naive_steps: int = 200
    """Steps of the hand-written baseline's time trials (from the start)."""
    memory_cars: int = 10_000
    """Cars of the memory measurement."""
    bandwidth_bytes: int = 64 * 2**20
    """Size of each array copied to measure memory bandwidth, bytes (well beyond the caches)."""
    matmul_size: int = 1024
    """Side of the matrices multiplied to measure the BLAS floating-point rate."""
    elementwise_repeats: int = 500
    """Repetitions of the numpy operations that measure the elementwise rate and call cost."""
    seed: int = 0
    """Seed of every random draw (drivers, starts, random actions)."""

    @classmethod
    def quick(cls) -> BenchConfig:
        """Tiny sizes: every code path in seconds (the tests; the figures mean little)."""
        return cls(
            batch_sizes=(1, 7),
            headline_batch=6,
            n_drivers=3,
            trial_steps=8,
            headline_repeats=2,
            snapshot_steps=(2, 6),
            window_car_steps=40,
            compiled_car_steps=40,
            max_window=3,
            track_counts=(1, 2),
            track_series_cars=4,
            track_sample_drivers=1,
            process_tasks_per_worker=1,
            process_steps=3,
            n_races=2,
            race_steps=40,  # enough for car-to-car contacts (the compiled races' hard part)
            race_repeats=2,
            env_steps=20,
            vector_envs=2,
            vector_steps=10,
            protocol_generations=2,
            protocol_population=4,
            protocol_steps=5,
            naive_cars=2,
            naive_steps=5,
            memory_cars=50,
            bandwidth_bytes=2**20,
            matmul_size=64,
            elementwise_repeats=20,
        )


Progress = Callable[[str], None]


class Clock:
    """Wall-clock and CPU time (this process, every thread) of the blocks it times."""

    def __init__(self) -> None:
        self.seconds = 0.0
        self.cpu_seconds = 0.0

    @contextlib.contextmanager
    def timing(self) -> Iterator[None]:
        """Add the wall-clock and CPU time of the block."""
        wall, cpu = time.perf_counter(), time.process_time()
        try:
            yield
        finally:
            self.seconds += time.perf_counter() - wall
            self.cpu_seconds += time.process_time() - cpu

    def rates(self, work: float, name: str = "car_steps") -> dict[str, float]:
        """``{"seconds", "cpu_seconds", NAME_per_second, NAME_per_cpu_second}`` of ``work``."""
        return {
            "seconds": self.seconds,
            "cpu_seconds": self.cpu_seconds,
            f"{name}_per_second": work / max(self.seconds, 1e-12),
            f"{name}_per_cpu_second": work / max(self.cpu_seconds, 1e-12),
        }


@contextlib.contextmanager
def _stage(progress: Progress | None, name: str) -> Iterator[None]:
    if progress is not None:
        progress(name)
    yield


@contextlib.contextmanager
def numba_threads(n: int) -> Iterator[None]:
    """Run numba's parallel kernels on ``n`` threads inside the block, then restore the count.

    The compiled time trials and races (:func:`arena.programs.drive`) spread their cars or races
    over these threads; the step loop's kernels are serial and do not use them.
    """
    before = numba.get_num_threads()
    numba.set_num_threads(n)
    try:
        yield
    finally:
        numba.set_num_threads(before)


def same_state(a: CarState, b: CarState) -> bool:
    """Whether two states are equal bit for bit: every (N,) array field and the step."""
    return a.step == b.step and all(
        np.array_equal(getattr(a, f.name), getattr(b, f.name))
        for f in fields(CarState) if f.name != "step"
    )


# --- drivers -------------------------------------------------------------------------------


def bench_genomes(controller: SensorDriver, n: int, rng: np.random.Generator) -> FloatArray:
    """A population of n sensor-based drivers that drive like a population mid-evolution.

    A hand-set network (hidden 0: the constant input; hidden 1: 3 x aim; hidden 2: 2 x the
    middle wall sensor - 0.2 x speed; drive = 2 h0 - 1.5 h2, steer = 2 h1) plus one gaussian
    mutation of 0.2 on every gene (weights and sensor genes), clipped into range.

    Args:
        controller: a sensor-based controller without biases, with at least 3 hidden neurons
            and the aim sensor.
        n: number of drivers.
        rng: the source of the mutations.

    Returns:
        (n, G) genomes.

    Raises:
        ValueError: a controller the hand-set network does not fit.
    """
    p = controller.params
    if p.biases or p.hidden < 3 or not p.aim_sensor:
        raise ValueError("bench drivers need a sensor controller without biases, with 3 or "
                         "more hidden neurons and the aim sensor")
    n_in, n_hidden = controller.n_inputs, controller.mlp.n_hidden
    s = controller.n_wall_sensors
    w1 = np.zeros((n_hidden, n_in))
    w1[0, 0] = 1.0
    w1[1, 2 + s] = 3.0
    w1[2, 1] = -0.2
    if s:
        w1[2, 2 + s // 2] = 2.0
    w2 = np.zeros((2, n_hidden))
    w2[0, 0], w2[0, 2], w2[1, 1] = 2.0, -1.5, 2.0
    base = controller.initial_population(1, rng)
    base[0, : w1.size] = w1.ravel()
    base[0, w1.size : w1.size + w2.size] = w2.ravel()
    genomes: FloatArray = controller.clip(base + rng.normal(0.0, 0.2, (n, controller.genome_size)))
    return genomes


def _sensor_controller(**options: Any) -> SensorDriver:
    controller = make_controller("sensor", **options)
    assert isinstance(controller, SensorDriver)
    return controller


def _warm_up() -> None:
    """One tiny evaluation, so that first-call costs (imports, caches) are not timed."""
    controller = _sensor_controller()
    rng = np.random.default_rng(0)
    evaluate(controller, bench_genomes(controller, 2, rng), [tracks_lib.load("classic")],
             steps=3, rng=rng)


# --- time trials ---------------------------------------------------------------------------


def time_trial(config: BenchConfig, device: Device = "cpu") -> dict[str, Any]:
    """Car-steps per second of a fitness evaluation of a paper-style generation.

    ``n_drivers`` bench drivers x ``headline_batch / n_drivers`` random starts on ``classic``,
    ``trial_steps`` steps, paper scoring, through :func:`tournaments.evaluate.evaluate` (the
    driver program, reset, and the whole trial in one :func:`arena.programs.drive` call on
    numba's threads, or :func:`arena.gpu.drive` with ``device="cuda"``; the world, which
    ``evaluate`` keeps, is built in the first repeat only), timed ``headline_repeats`` times
    from the same starts.

    Returns:
        ``{"cars", "drivers", "starts", "steps", "repeats", "seconds", "cpu_seconds",
        "car_steps_per_second", "car_steps_per_cpu_second"`` (over every repeat, of the
        car-steps simulated), ``"simulated_fraction"`` (of cars x steps x repeats: cars at a
        fixed point stop early), ``"car_steps_per_second_min", "car_steps_per_second_max"``
        (single repeats), ``"mean_progress"}``.
    """
    controller = _sensor_controller()
    rng = np.random.default_rng(config.seed)
    drivers = min(config.n_drivers, config.headline_batch)
    starts = max(1, config.headline_batch // drivers)
    genomes = bench_genomes(controller, drivers, rng)
    track = tracks_lib.load("classic")
    clock = Clock()
    singles: list[float] = []
    car_steps = 0
    progress = math.nan
    for _ in range(max(1, config.headline_repeats)):
        one = Clock()
        with one.timing():
            fit = evaluate(controller, genomes, [track], trials=starts, start="random",
                           steps=config.trial_steps, scoring="paper", rng=copy.deepcopy(rng),
                           device=device)
        clock.seconds += one.seconds
        clock.cpu_seconds += one.cpu_seconds
        singles.append(fit.car_steps / max(one.seconds, 1e-12))
        car_steps += fit.car_steps
        progress = float(fit.fitness.mean())
    return {
        "cars": drivers * starts,
        "drivers": drivers,
        "starts": starts,
        "steps": config.trial_steps,
        "repeats": len(singles),
        **clock.rates(car_steps),
        "simulated_fraction": car_steps / (drivers * starts * config.trial_steps * len(singles)),
        "car_steps_per_second_min": min(singles),
        "car_steps_per_second_max": max(singles),
        "mean_progress": progress,
    }


@dataclass(frozen=True, eq=False)
class TrialSample:
    """Snapshots of time trials, from which batches of any size are tiled. M sampled cars."""

    tracks: tuple[tracks_lib.Track, ...]
    """The tracks of the sampled trials (cars cycle through them: car c is on c % T)."""
    track_id: NDArray[np.int64]
    """(M,) track of each sampled car."""
    controller: SensorDriver
    """The drivers' controller."""
    genomes: FloatArray
    """(n, G) the drivers."""
    individual: NDArray[np.int64]
    """(M,) the driver of each sampled car."""
    scoring: ScoringMode
    """Scoring of the trials."""
    states: tuple[CarState, ...]
    """The cars at each of the snapshot steps."""
    near_wall_fraction: float
    """Fraction of car-steps of the trials within reach of a wall (the broad phase of
    :func:`arena.walls.move` sends them down the sub-stepped contact path)."""
    substeps_per_near_car: float
    """Mean sub-steps of such a car, ``ceil(point speed / max_substep_travel)``."""


def sample_trials(
    track_list: Sequence[tracks_lib.Track],
    drivers: int,
    starts: int,
    config: BenchConfig,
    scoring: ScoringMode,
) -> TrialSample:
    """Run whole time trials once (laid out as :func:`tournaments.evaluate.evaluate` lays them
    out: car c is driver ``c // (starts * T)`` on track ``c % T``, random starts shared by all
    drivers) and keep the cars at ``config.snapshot_steps``; count the broad-phase wall work.
    """
    controller = _sensor_controller()
    rng = np.random.default_rng(config.seed)
    genomes = bench_genomes(controller, drivers, rng)
    n_tracks = len(track_list)
    individual = np.repeat(np.arange(drivers, dtype=np.int64), starts * n_tracks)
    track_id = np.tile(np.arange(n_tracks, dtype=np.int64), drivers * starts)
    world = make_world([t.compiled for t in track_list], track_id=track_id,
                       params=sim_params(scoring))
    offsets = np.tile(rng.random((starts * n_tracks, 3)), (drivers, 1))
    state = reset(world, rng, poses=start_poses(world, track_id, offsets))
    angles, reaches = controller.sensor_spec(genomes)
    car_angles, car_reaches = angles[individual], reaches[individual]
    policy = controller.bind(genomes, individual)
    car = world.params.car
    reach = car.half_diagonal
    margin = reach + CONTACT_SKIN + BROAD_MARGIN_CELLS / world.car_inv_cell
    wanted = set(config.snapshot_steps)
    kept: list[CarState] = []
    near_total = 0
    substeps = 0.0
    for k in range(1, max(config.snapshot_steps) + 1):
        state = step(world, state, policy.act(observe(world, state, car_angles, car_reaches)))
        speed = np.hypot(state.vx, state.vy) + np.abs(state.omega) * reach
        near = sdf_nearest(world, slice(None), state.x, state.y) < margin + speed
        near_total += int(near.sum())
        substeps += float(np.ceil(speed[near] / car.max_substep_travel).sum())
        if k in wanted:
            kept.append(state)
    steps_run = max(config.snapshot_steps)
    return TrialSample(
        tracks=tuple(track_list),
        track_id=track_id,
        controller=controller,
        genomes=genomes,
        individual=individual,
        scoring=scoring,
        states=tuple(kept),
        near_wall_fraction=near_total / (world.n_cars * steps_run),
        substeps_per_near_car=substeps / max(near_total, 1),
    )


@dataclass(frozen=True, eq=False)
class Batch:
    """A batch of n cars tiled from a :class:`TrialSample`, ready to drive."""

    world: World
    """The batch's world (time trials)."""
    states: tuple[CarState, ...]
    """The batch at each snapshot."""
    angles: FloatArray
    """(n, S) each car's wall sensor angles, rad from the heading."""
    reaches: FloatArray
    """(n, S) each car's wall sensor reaches, units."""
    individual: NDArray[np.int64]
    """(n,) the driver (program row) of each car."""
    program: PolicyProgram
    """The drivers' program, built once per batch (the compiled path)."""
    policy: Any
    """The drivers bound to the cars (the step loop's ``act``)."""


def tile_batch(sample: TrialSample, n_cars: int, n_tracks: int | None = None) -> Batch:
    """``n_cars`` cars drawn in turn from the sampled cars on the first ``n_tracks`` tracks."""
    n_tracks = len(sample.tracks) if n_tracks is None else n_tracks
    pool = np.flatnonzero(sample.track_id < n_tracks)
    idx = pool[np.arange(n_cars) % pool.size]
    world = make_world([t.compiled for t in sample.tracks[:n_tracks]],
                       track_id=sample.track_id[idx], params=sim_params(sample.scoring))
    individual = np.ascontiguousarray(sample.individual[idx])
    angles, reaches = sample.controller.sensor_spec(sample.genomes)
    return Batch(
        world=world,
        states=tuple(s.select(idx) for s in sample.states),
        angles=np.ascontiguousarray(angles[individual]),
        reaches=np.ascontiguousarray(reaches[individual]),
        individual=individual,
        program=sample.controller.program(sample.genomes),
        policy=sample.controller.bind(sample.genomes, individual),
    )


def _drive(batch: Batch, state: CarState, steps: int,
           steps_out: NDArray[np.int64] | None = None) -> CarState:
    """``steps`` steps of the batch from ``state`` in one compiled call (``steps_out``: as
    :func:`arena.programs.drive`'s)."""
    return drive(batch.world, state, batch.program, batch.individual, batch.angles,
                 batch.reaches, steps, steps_out=steps_out)


def _step_loop(batch: Batch, state: CarState, steps: int) -> tuple[CarState, float, float]:
    """``steps`` steps of observe + act + step from ``state``.

    Returns:
        The state after the last step, then the wall-clock seconds of observe + step (the
        core) and of ``act`` (the driver program on one step's observation).
    """
    core = policy = 0.0  # wall clock only: a CPU clock read costs as much as a small step
    now = time.perf_counter
    for _ in range(steps):
        t0 = now()
        obs = observe(batch.world, state, batch.angles, batch.reaches)
        t1 = now()
        actions = batch.policy.act(obs)
        t2 = now()
        state = step(batch.world, state, actions)
        core += (t1 - t0) + (now() - t2)
        policy += t2 - t1
    return state, core, policy


def batch_rate(batch: Batch, config: BenchConfig) -> dict[str, Any]:
    """Car-steps per second of a batch, compiled and through the step loop.

    From every snapshot the batch runs ``window = window_car_steps / (cars x snapshots)`` steps
    (1 to ``max_window``): in one :func:`arena.programs.drive` call (the pass over the
    snapshots repeated until ``compiled_car_steps`` car-steps are timed), and as a loop of
    observe + act + step (one pass). One untimed step of each comes first (first-call
    costs: loading the cached kernels, starting numba's threads).

    Returns:
        ``{"cars", "steps"`` (timed steps of one pass), ``"repeats"`` (compiled passes),
        ``"seconds", "cpu_seconds", "car_steps_per_second", "car_steps_per_cpu_second"``
        (compiled, of the car-steps it simulated), ``"simulated_fraction"`` (of cars x steps x
        repeats: cars at a fixed point skip the rest of their window),
        ``"step_loop_seconds", "step_loop_cpu_seconds", "step_loop_car_steps_per_second",
        "step_loop_car_steps_per_cpu_second"``,
        ``"core_car_steps_per_second"`` (the loop's observe + step alone, wall clock),
        ``"policy_car_steps_per_second"`` (the loop's ``act`` alone), ``"matches_step_loop"``
        (both end every window in the same state, bit for bit)``}``.
    """
    n = batch.world.n_cars
    first = batch.states[0]
    _drive(batch, first, 1)
    _step_loop(batch, first, 1)
    window = int(np.clip(config.window_car_steps // (n * len(batch.states)), 1,
                         config.max_window))
    work = n * window * len(batch.states)
    repeats = max(1, -(-config.compiled_car_steps // work))
    compiled = Clock()
    ends: list[CarState] = []
    simulated = np.zeros(n, np.int64)
    compiled_work = 0  # less than repeats x work where cars at a fixed point stop early
    with compiled.timing():
        for _ in range(repeats):
            ends = []
            for state in batch.states:
                ends.append(_drive(batch, state, window, simulated))
                compiled_work += int(simulated.sum())
    loop = Clock()
    core = policy = 0.0
    matches = True
    for state, end in zip(batch.states, ends, strict=True):
        with loop.timing():
            looped, core_s, policy_s = _step_loop(batch, state, window)
        core, policy = core + core_s, policy + policy_s
        matches = matches and same_state(looped, end)
    loop_rates = loop.rates(work)
    return {
        "cars": n,
        "steps": window * len(batch.states),
        "repeats": repeats,
        **compiled.rates(compiled_work),
        "simulated_fraction": compiled_work / (work * repeats),
        **{f"step_loop_{k}": v for k, v in loop_rates.items()},
        "core_car_steps_per_second": work / max(core, 1e-12),
        "policy_car_steps_per_second": work / max(policy, 1e-12),
        "matches_step_loop": matches,
    }


def batch_series(
    sample: TrialSample, sizes: Sequence[int], config: BenchConfig
) -> dict[str, dict[str, Any]]:
    """:func:`batch_rate` at every batch size, keyed by the size as text."""
    return {str(n): batch_rate(tile_batch(sample, n), config) for n in sizes}


def _track_series(
    sample: TrialSample, counts: Sequence[int], config: BenchConfig
) -> dict[str, dict[str, Any]]:
    """:func:`batch_rate` of ``track_series_cars`` cars on the first c tracks, for each c."""
    return {str(c): batch_rate(tile_batch(sample, config.track_series_cars, c), config)
            for c in counts}


# --- the process pool -------------------------------------------------------------------------


def process_pool(config: BenchConfig, jobs: int) -> dict[str, Any]:
    """Evaluations of headline generations through the serial backend and through the
    process pool on ``jobs`` workers (``process_tasks_per_worker`` tasks a worker; the pool is
    started and warmed before timing).

    Returns:
        ``{"available", "jobs", "tasks", "cars_per_task", "steps", "serial_car_steps_per_second",
        "process_car_steps_per_second", "speedup"}``; ``{"available": False, "note"}`` without
        ``tournaments.backends``.
    """
    try:
        from tournaments.backends import ProcessBackend, SerialBackend
    except ImportError:
        return {"available": False, "note": "no process-pool backend (tournaments.backends)"}
    controller = _sensor_controller()
    rng = np.random.default_rng(config.seed)
    drivers = min(config.n_drivers, config.headline_batch)
    starts = max(1, config.headline_batch // drivers)
    genomes = bench_genomes(controller, drivers, rng)
    n_tasks = jobs * config.process_tasks_per_worker

    def task(k: int, steps: int) -> EvalTask:
        return EvalTask(kind="sensor", options={}, genomes=genomes, tracks=("classic",),
                        seed=(config.seed, k), trials=starts, start="random", steps=steps,
                        scoring="paper")

    tasks = [task(k, config.process_steps) for k in range(n_tasks)]
    started = time.perf_counter()
    car_steps = sum(f.car_steps for f in SerialBackend().evaluate(tasks))  # those simulated
    serial = car_steps / (time.perf_counter() - started)
    with ProcessBackend(jobs) as pool:
        pool.evaluate([task(k, 2) for k in range(jobs)])  # start and warm the workers
        started = time.perf_counter()
        pool.evaluate(tasks)
        parallel = car_steps / (time.perf_counter() - started)
    return {
        "available": True,
        "jobs": jobs,
        "tasks": n_tasks,
        "cars_per_task": drivers * starts,
        "steps": config.process_steps,
        "serial_car_steps_per_second": serial,
        "process_car_steps_per_second": parallel,
        "speedup": parallel / serial,
    }


# --- races ----------------------------------------------------------------------------------


def races(config: BenchConfig) -> dict[str, Any]:
    """Car-steps per second of many races in one batch, collisions and opponent sensors on,
    the race variant of the sensor driver (7 wall sensors, 2 opponents, 8 hidden) driving,
    from the grid for ``race_steps`` steps: in one :func:`arena.programs.drive` call (the
    races spread over numba's threads), then as a loop of observe (with the opponents) + act +
    step from the same grid. The compiled call is timed ``race_repeats`` times (each from the
    grid), the loop once; one untimed step of each comes first.

    Returns:
        ``{"cars", "races", "race_size", "track", "steps", "repeats", "seconds", "cpu_seconds",
        "car_steps_per_second", "car_steps_per_cpu_second"`` (compiled),
        ``"step_loop_seconds", "step_loop_cpu_seconds", "step_loop_car_steps_per_second",
        "step_loop_car_steps_per_cpu_second", "matches_step_loop"`` (both end in the same
        state, bit for bit), ``"car_hits_per_car", "wall_hits_per_car"`` (at the end)``}``.
    """
    track = tracks_lib.load(config.race_track)
    controller = _sensor_controller(hidden=8, n_wall_sensors=7, n_opponents=2)
    rng = np.random.default_rng(config.seed)
    n = config.n_races * config.race_size
    world = make_world(track.compiled, n, race_id=np.arange(n) // config.race_size,
                       params=SimParams(collisions=True))
    grid = reset(world, rng, slots=np.arange(n) % config.race_size)
    genomes = bench_genomes(controller, n, rng)
    angles, reaches = controller.sensor_spec(genomes)
    individual = np.arange(n, dtype=np.int64)
    program = controller.program(genomes)
    policy = controller.bind(genomes, individual)
    m = controller.params.n_opponents

    def loop(state: CarState, steps: int) -> CarState:
        for _ in range(steps):
            obs = observe(world, state, angles, reaches, m)
            state = step(world, state, policy.act(obs))
        return state

    drive(world, grid, program, individual, angles, reaches, 1)
    loop(grid, 1)
    compiled = Clock()
    repeats = max(1, config.race_repeats)
    with compiled.timing():
        for _ in range(repeats):
            state = drive(world, grid, program, individual, angles, reaches, config.race_steps)
    stepped = Clock()
    with stepped.timing():
        looped = loop(grid, config.race_steps)
    work = n * config.race_steps
    return {
        "cars": n,
        "races": config.n_races,
        "race_size": config.race_size,
        "track": track.name,
        "steps": config.race_steps,
        "repeats": repeats,
        **compiled.rates(work * repeats),
        **{f"step_loop_{k}": v for k, v in stepped.rates(work).items()},
        "matches_step_loop": same_state(state, looped),
        "car_hits_per_car": float(state.car_hits.mean()),
        "wall_hits_per_car": float(state.wall_hits.mean()),
    }


# --- the environment ------------------------------------------------------------------------


#: Steps of random actions :func:`_env_loop` draws at once.
ENV_ACTION_BLOCK = 500


def _env_loop(env: Any, rng: np.random.Generator, steps: int) -> int:
    """``steps`` calls of ``env.step`` with random discrete actions; returns the resets done.

    The actions are drawn :data:`ENV_ACTION_BLOCK` steps at a time, one for every car, and
    handed out as Python ints: one ``rng.integers`` call a step would add numpy's call
    overhead (about 8 us, a tenth of a step of 4 cars) to what is measured of the env.
    Agents live on a step take the first of that step's draws, in ``env.agents`` order.
    """
    resets = 0
    n_cars = len(env.possible_agents)
    block: list[list[int]] = []
    for t in range(steps):
        if not env.agents:
            env.reset()
            resets += 1
        if t % ENV_ACTION_BLOCK == 0:
            block = rng.integers(0, 9, (min(ENV_ACTION_BLOCK, steps - t), n_cars)).tolist()
        agents = env.agents
        env.step(dict(zip(agents, block[t % ENV_ACTION_BLOCK][: len(agents)], strict=True)))
    return resets


def env_steps(config: BenchConfig) -> dict[str, Any]:
    """Calls of ``env.step`` per second: the PettingZoo API, ``env_cars`` cars on ``classic``
    (collisions on), random actions; an episode of 500 steps is reset when it ends, and the
    resets are timed too. One untimed step comes first (its kernels' first call loads them
    from numba's cache, about 30 ms)."""
    env = parallel_env(track="classic", n_cars=config.env_cars)
    rng = np.random.default_rng(config.seed)
    env.reset(seed=config.seed)
    _env_loop(env, rng, 1)
    env.reset(seed=config.seed)
    clock = Clock()
    with clock.timing():
        resets = _env_loop(env, rng, config.env_steps)
    env.close()
    return {
        "cars": config.env_cars,
        "steps": config.env_steps,
        "resets": resets,
        **clock.rates(config.env_steps, "env_steps"),
        "car_steps_per_second": config.env_steps * config.env_cars / clock.seconds,
    }


def vector_env_steps(config: BenchConfig) -> dict[str, Any]:
    """Car-steps per second of :func:`arena.vector_env`: ``vector_envs`` races of ``env_cars``
    cars on ``classic`` (collisions on), random actions, ``vector_steps`` calls of ``step``
    (episodes of 500 steps, reset when they end, the resets timed too); one untimed step
    first."""
    env = vector_env(track="classic", n_envs=config.vector_envs, n_cars=config.env_cars)
    rng = np.random.default_rng(config.seed)
    shape = (config.vector_envs, config.env_cars)
    env.reset(seed=config.seed)
    env.step(rng.integers(0, 9, shape))
    env.reset(seed=config.seed)
    clock = Clock()
    ended = False
    with clock.timing():
        for _ in range(config.vector_steps):
            if ended:
                env.reset()
            _, _, terminations, truncations, _ = env.step(rng.integers(0, 9, shape))
            ended = bool(truncations.all() or terminations.all())
    car_steps = config.vector_steps * config.vector_envs * config.env_cars
    return {
        "races": config.vector_envs,
        "cars": config.env_cars,
        "steps": config.vector_steps,
        **clock.rates(config.vector_steps, "vector_steps"),
        **clock.rates(car_steps),
    }


# --- the paper's protocol -------------------------------------------------------------------


def paper_protocol(config: BenchConfig) -> dict[str, Any]:
    """One evolution of the sensor driver on ``classic``, fixed starts, through
    :func:`tournaments.run.evolve` (outputs written to a temporary folder).

    Returns:
        ``{"seconds"`` (the whole call: generations, best driver, pictures, summary),
        ``"evolution_seconds"`` (the generations alone, as the run records them),
        ``"generations", "population", "steps", "car_steps"`` (simulated),
        ``"trial_car_steps"`` (generations x population x steps: what a loop without the
        compiled trials' skip of cars at a fixed point simulates), ``"best_fitness"}``.
    """
    from tournaments.run import RunConfig, evolve

    run = RunConfig(kind="sensor", tracks=("classic",), regime="fixed",
                    generations=config.protocol_generations,
                    population=config.protocol_population, steps=config.protocol_steps,
                    seed=config.seed)
    with tempfile.TemporaryDirectory(prefix="racearena-bench-") as folder:
        clock = Clock()
        with clock.timing():
            summary = evolve(run, folder, progress=False)
    return {
        "seconds": clock.seconds,
        "cpu_seconds": clock.cpu_seconds,
        "evolution_seconds": float(summary["wall_seconds"]),
        "generations": run.generations,
        "population": run.population,
        "steps": run.steps,
        "car_steps": int(summary["car_steps"]),
        "trial_car_steps": run.generations * run.population * run.steps,
        "best_fitness": float(summary["best_fitness"]),
    }


# --- the hand-written baseline ----------------------------------------------------------------


def naive(config: BenchConfig) -> dict[str, Any]:
    """Car-steps per second of the hand-written baseline: time trials of the bench drivers on
    ``classic`` from random starts, paper scoring, one car at a time (:mod:`tournaments.naive`),
    sensing and deciding in plain Python too."""
    track = tracks_lib.load("classic")
    controller = _sensor_controller()
    rng = np.random.default_rng(config.seed)
    genomes = bench_genomes(controller, config.naive_cars, rng)
    angles, reaches = controller.sensor_spec(genomes)
    drivers = drivers_from_genomes(genomes, controller.n_inputs, controller.mlp.n_hidden,
                                   angles, reaches)
    naive_track = NaiveTrack(track.compiled)
    sim = NaiveSim(naive_track, scoring="paper")
    lo, hi = track.compiled.randomize[:, 0], track.compiled.randomize[:, 1]
    poses = track.compiled.start_poses[0] + lo + rng.random((config.naive_cars, 3)) * (hi - lo)
    cars = [Car(naive_track, *(float(v) for v in pose)) for pose in poses]
    clock = Clock()
    with clock.timing():
        sim.run(cars, drivers, config.naive_steps)
    return {
        "cars": config.naive_cars,
        "steps": config.naive_steps,
        **clock.rates(config.naive_cars * config.naive_steps),
        "mean_progress": float(np.mean([c.progress for c in cars])),
    }


# --- memory -----------------------------------------------------------------------------------


def _traced_peak(run: Callable[[], CarState]) -> tuple[int, CarState]:
    """``tracemalloc``'s peak during ``run()`` above what was allocated before, bytes, and the
    state it returns."""
    tracemalloc.start()
    try:
        base = tracemalloc.get_traced_memory()[0]
        tracemalloc.reset_peak()
        new = run()
        peak = tracemalloc.get_traced_memory()[1] - base
    finally:
        tracemalloc.stop()
    return peak, new


def memory(sample: TrialSample, config: BenchConfig) -> dict[str, Any]:
    """Peak memory of one step per car at ``memory_cars`` cars in the middle of their trials:
    ``tracemalloc``'s peak during one compiled step (:func:`arena.programs.drive`), and during
    one observe + act + step of the loop, above what was allocated before.

    ``tracemalloc`` sees numpy's allocations (the outputs, the new state, the observation),
    not those numba makes inside a kernel: the time-trial kernel's per-car scratch (a few
    arrays of the sensors' and network's sizes) lives only while its car is driven, one car
    per thread at a time. The live state and the world's per-car arrays are reported beside.

    Returns:
        ``{"cars", "method", "peak_bytes_per_car"`` (compiled),
        ``"step_loop_peak_bytes_per_car", "state_bytes_per_car", "world_bytes_per_car"}``.
    """
    batch = tile_batch(sample, config.memory_cars)
    state = batch.states[len(batch.states) // 2]
    _drive(batch, state, 1)  # first-call allocations (kernel loading) are not the step's
    peak, new = _traced_peak(lambda: _drive(batch, state, 1))
    loop_peak, _ = _traced_peak(lambda: _step_loop(batch, state, 1)[0])
    n = config.memory_cars
    world_bytes = sum(v.nbytes for v in vars(batch.world).values()
                      if isinstance(v, np.ndarray) and v.shape[:1] == (n,))
    state_bytes = sum(v.nbytes for v in vars(new).values() if isinstance(v, np.ndarray))
    return {
        "cars": n,
        "method": "tracemalloc peak of one compiled step (drive), and of one observe + act + "
        "step, above the memory before it",
        "peak_bytes_per_car": peak / n,
        "step_loop_peak_bytes_per_car": loop_peak / n,
        "state_bytes_per_car": state_bytes / n,
        "world_bytes_per_car": world_bytes / n,
    }


# --- profiles ---------------------------------------------------------------------------------


def _profile(run: Callable[[], Any], top: int) -> str:
    profiler = cProfile.Profile()
    profiler.enable()
    run()
    profiler.disable()
    out = io.StringIO()
    pstats.Stats(profiler, stream=out).sort_stats("tottime").print_stats(top)
    lines = [ln.replace(os.getcwd() + os.sep, "") for ln in out.getvalue().splitlines()]
    return "\n".join(ln for ln in lines if ln.strip())


def profile_batch(sample: TrialSample, n_cars: int, config: BenchConfig, top: int = 15) -> str:
    """cProfile of the step loop of :func:`batch_rate` at ``n_cars`` (observe + act + step
    from every snapshot; a compiled call is one opaque entry to a profiler): the ``top``
    functions by their own time (``tottime``), as pstats prints them."""
    batch = tile_batch(sample, n_cars)
    window = int(np.clip(config.window_car_steps // (n_cars * len(batch.states)), 1,
                         config.max_window))
    _step_loop(batch, batch.states[0], 1)

    def run() -> None:
        for state in batch.states:
            _step_loop(batch, state, window)

    return _profile(run, top)


def profile_env(config: BenchConfig, top: int = 15) -> str:
    """cProfile of the environment measurement's loop (``env_steps`` random steps)."""
    env = parallel_env(track="classic", n_cars=config.env_cars)
    env.reset(seed=config.seed)
    rng = np.random.default_rng(config.seed)
    return _profile(lambda: _env_loop(env, rng, config.env_steps), top)


# --- everything -------------------------------------------------------------------------------


def rates_of(rows: dict[str, dict[str, Any]], key: str = "car_steps_per_second"
             ) -> dict[str, float]:
    """``key`` of every row that measured it (a row skipped, without it, left out), by the
    row's name."""
    return {k: float(v[key]) for k, v in rows.items() if key in v}


def _ratios(result: dict[str, Any], naive_rate: float) -> dict[str, Any]:
    """Every throughput divided by the hand-written baseline's (car-steps per car-step); the
    protocol's: the time the baseline would need for its car-steps (all of them: it skips
    none) over the time it took."""
    out: dict[str, Any] = {}
    for key in ("time_trial_car_steps_per_second", "time_trial_car_steps_per_second_1_thread",
                "race_car_steps_per_second", "race_car_steps_per_second_1_thread",
                "race_step_loop_car_steps_per_second"):
        out[key] = result[key] / naive_rate
    for key in ("time_trial_car_steps_per_second_by_batch",
                "time_trial_car_steps_per_second_by_batch_1_thread",
                "time_trial_step_loop_car_steps_per_second_by_batch",
                "time_trial_car_steps_per_second_by_tracks",
                "time_trial_car_steps_per_second_by_tracks_1_thread"):
        out[key] = {k: v / naive_rate for k, v in result[key].items()}
    out["env_car_steps_per_second"] = result["env"]["car_steps_per_second"] / naive_rate
    out["vector_env_car_steps_per_second"] = (result["vector_env_car_steps_per_second"]
                                              / naive_rate)
    for key in ("paper_protocol", "paper_protocol_1_thread"):
        protocol = result[key]
        out[f"{key}_seconds"] = (protocol["trial_car_steps"] / naive_rate) / protocol["seconds"]
    pool = result["process_backend"]
    if pool.get("available"):
        out["process_car_steps_per_second"] = pool["process_car_steps_per_second"] / naive_rate
    return out


def _targets(result: dict[str, Any]) -> dict[str, Any]:
    """Each target of :data:`TARGETS` with its measured value and whether it is met; not
    judged (``met`` None) at sizes other than the bench's own (``--quick``), whose figures are
    not the ones the targets are for."""
    out = {}
    for key, target in TARGETS.items():
        value = float(result[key])
        met = None if result["quick"] else bool(value >= target)
        out[key] = {"target": target, "measured": value, "met": met}
    return out


def run_bench(
    config: BenchConfig | None = None,
    *,
    progress: Progress | None = None,
    profile: bool = False,
) -> dict[str, Any]:
    """Every measurement of the benchmark; the object ``racearena bench --json`` prints.

    Args:
        config: sizes (default :class:`BenchConfig`; :meth:`BenchConfig.quick` for tests).
        progress: called with the name of each stage as it starts.
        profile: add cProfile tables of the time trials' step loop at the headline batch
            and at ``memory_cars`` cars, and of the environment.

    Returns:
        A JSON-ready dict (``docs/performance.md`` lists its keys).
    """
    config = config or BenchConfig()
    started = time.perf_counter()
    info = machine_info()
    cores = int(info["usable_cores"])
    result: dict[str, Any] = {"quick": config != BenchConfig(), "machine": info}

    with _stage(progress, "hand-written baseline"):
        _warm_up()
        naive_result = naive(config)
    result["naive_car_steps_per_second"] = naive_result["car_steps_per_second"]
    result["naive"] = naive_result

    with _stage(progress, f"time trials, one evaluation of {config.headline_batch} cars"):
        headline = time_trial(config)
    result["time_trial_car_steps_per_second"] = headline["car_steps_per_second"]
    result["time_trial"] = headline

    classic = tracks_lib.load("classic")
    drivers = min(config.n_drivers, config.headline_batch)
    with _stage(progress, "time trials, sampling whole trials"):
        sample = sample_trials([classic], drivers, max(1, config.headline_batch // drivers),
                               config, "paper")
    sizes = sorted({*config.batch_sizes, config.headline_batch, config.memory_cars})
    with _stage(progress, f"time trials by batch size, {sizes[0]} to {sizes[-1]} cars"):
        by_batch = batch_series(sample, sizes, config)
    result["time_trial_car_steps_per_second_by_batch"] = rates_of(by_batch)
    result["time_trial_step_loop_car_steps_per_second_by_batch"] = rates_of(
        by_batch, "step_loop_car_steps_per_second")
    result["time_trials_by_batch"] = by_batch

    names = ["classic", *(n for n in tracks_lib.names() if n != "classic")]
    counts = [c for c in config.track_counts if c <= len(names)]
    with _stage(progress, f"time trials by tracks in one batch, {counts}"):
        loaded = [tracks_lib.load(n) for n in names[: max(counts)]]
        multi = sample_trials(loaded, config.track_sample_drivers, 1, config, "gates")
        by_tracks = _track_series(multi, counts, config)
    result["time_trial_car_steps_per_second_by_tracks"] = rates_of(by_tracks)
    result["time_trials_by_tracks"] = by_tracks

    with _stage(progress, f"time trials through the process pool, {cores} workers"):
        result["process_backend"] = process_pool(config, cores)

    with _stage(progress, "races"):
        race_result = races(config)
    result["race_car_steps_per_second"] = race_result["car_steps_per_second"]
    result["race_step_loop_car_steps_per_second"] = race_result["step_loop_car_steps_per_second"]
    result["race"] = race_result

    with _stage(progress, "environment"):
        env_result = env_steps(config)
    result["env_steps_per_second"] = env_result["env_steps_per_second"]
    result["env"] = env_result
    with _stage(progress, "vector env"):
        vector = vector_env_steps(config)
    result["vector_env_car_steps_per_second"] = vector["car_steps_per_second"]
    result["vector_env"] = vector

    with _stage(progress, "paper protocol"):
        protocol = paper_protocol(config)
    result["paper_protocol_seconds"] = protocol["seconds"]
    result["paper_protocol_paper_seconds"] = PAPER_PROTOCOL_SECONDS
    result["paper_protocol_speedup"] = PAPER_PROTOCOL_SECONDS / protocol["seconds"]
    result["paper_protocol"] = protocol

    with _stage(progress, "time trials, races and protocol on 1 numba thread"), \
            numba_threads(1):
        headline_1 = time_trial(config)
        by_batch_1 = batch_series(sample, sizes, config)
        by_tracks_1 = _track_series(multi, counts, config)
        race_1 = races(config)
        protocol_1 = paper_protocol(config)
    result["time_trial_car_steps_per_second_1_thread"] = headline_1["car_steps_per_second"]
    result["time_trial_1_thread"] = headline_1
    result["time_trial_car_steps_per_second_by_batch_1_thread"] = rates_of(by_batch_1)
    result["time_trials_by_batch_1_thread"] = by_batch_1
    result["time_trial_car_steps_per_second_by_tracks_1_thread"] = rates_of(by_tracks_1)
    result["time_trials_by_tracks_1_thread"] = by_tracks_1
    result["race_car_steps_per_second_1_thread"] = race_1["car_steps_per_second"]
    result["race_1_thread"] = race_1
    result["paper_protocol_seconds_1_thread"] = protocol_1["seconds"]
    result["paper_protocol_1_thread"] = protocol_1
    rows = [*by_batch.values(), *by_tracks.values(), race_result, *by_batch_1.values(),
            *by_tracks_1.values(), race_1]
    result["compiled_matches_step_loop"] = all(bool(r["matches_step_loop"]) for r in rows)

    with _stage(progress, "memory"):
        mem = memory(sample, config)
    result["peak_memory_bytes_per_car"] = mem["peak_bytes_per_car"]
    result["memory"] = mem

    with _stage(progress, "machine limit"):
        limit = machine_limit(config, sample, cores)
        best = max(by_batch.values(), key=lambda row: row["core_car_steps_per_second"])
        limit["fraction_of_limit"] = (
            result["time_trial_car_steps_per_second"] / limit["limit_car_steps_per_second"]
        )
        limit["best_core_car_steps_per_second"] = best["core_car_steps_per_second"]
        limit["best_core_cars"] = best["cars"]
        limit["core_fraction_of_limit"] = (
            best["core_car_steps_per_second"] / limit["limit_car_steps_per_second"]
        )
        fastest = max(by_batch.values(), key=lambda row: row["car_steps_per_second"])
        limit["best_car_steps_per_second"] = fastest["car_steps_per_second"]
        limit["best_cars"] = fastest["cars"]
        limit["best_fraction_of_limit"] = (
            fastest["car_steps_per_second"] / limit["limit_car_steps_per_second"]
        )
    result["limit"] = limit

    if profile:
        with _stage(progress, "profiles"):
            result["profile"] = {
                f"time trials, step loop, {n} cars": profile_batch(sample, n, config)
                for n in (config.headline_batch, config.memory_cars)
            }
            result["profile"][f"environment, {config.env_cars} cars"] = profile_env(config)

    result["ratio_to_naive"] = _ratios(result, result["naive_car_steps_per_second"])
    result["targets"] = _targets(result)
    end = machine_info()
    result["machine"]["load_average_1min_end"] = end["load_average_1min"]
    result["machine"]["numba_threading_layer"] = end["numba_threading_layer"]
    result["seconds"] = time.perf_counter() - started
    return result


__all__ = [
    "PAPER_PROTOCOL_SECONDS",
    "TARGETS",
    "Batch",
    "BenchConfig",
    "Clock",
    "TrialSample",
    "batch_rate",
    "batch_series",
    "bench_genomes",
    "env_steps",
    "memory",
    "naive",
    "numba_threads",
    "paper_protocol",
    "process_pool",
    "profile_batch",
    "profile_env",
    "races",
    "rates_of",
    "run_bench",
    "same_state",
    "sample_trials",
    "tile_batch",
    "time_trial",
    "vector_env_steps",
]
