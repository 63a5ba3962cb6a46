"""Fitness of a whole population on one or more tracks, in one batch on the arena's core.

Every evaluation is a set of time trials: ``n`` individuals x ``trials`` starts x ``T`` tracks
cars, all in one :class:`arena.World` with collisions off, so every car drives its own race,
and the whole trial runs in one compiled call (:func:`arena.programs.drive`, the cars
spread over numba's threads).
Car ``c`` of the batch is individual ``c // (trials * T)``, trial ``(c // T) % trials`` and
track ``c % T``. Each car carries its individual's wall sensors; the controller's driver program
(:meth:`agents.Controller.program`) chooses every car's action at every step.

Fitness is progress (checkpoints passed plus the fraction of the way to the next one) after
``steps`` steps, the mean over trials and tracks. :attr:`Fitness.per_track` keeps the mean over
trials per track, and :attr:`Fitness.per_track_laps` the same divided by the track's
checkpoints per lap (laps), so that long tracks with many checkpoints do not dominate a
multi-track fitness.

Random starts are common random numbers: trial ``k`` on track ``t`` starts every individual
from the same pose (the track's pole slot moved by offsets drawn uniformly within the track's
``randomize`` ranges), drawn from the ``rng`` passed in. Individuals are ranked on equal
terms, and a batch of N individuals equals N batches of one given the same ``rng`` state.

For other backends (process pools, clusters) evaluations are described as plain data
(:class:`EvalTask`: controller kind and options, genomes, track names, seeds) and run by an
:class:`Evaluator`; :class:`SerialEvaluator` runs them one after another in this process.
"""

from __future__ import annotations

import dataclasses
import functools
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal, Protocol

import numpy as np
from numpy.typing import NDArray

import tracks as tracks_lib
from agents.base import Controller, FloatArray, Genomes
from agents.registry import controller_from_options
from arena import ScoringParams, SimParams, make_world, observe, reset, step
from arena.params import ScoringMode, whole_number
from arena.programs import drive
from arena.sim import StartMode
from arena.state import CarState, World
from tracks.seeds import seeded_rng

Device = Literal["cpu", "cuda"]

#: Steps of a fitness trial (the paper: 500).
DEFAULT_STEPS = 500


@dataclass(frozen=True, eq=False)
class Fitness:
    """Fitness of n individuals on T tracks over K trials each."""

    fitness: FloatArray
    """(n,) mean progress over trials and tracks, checkpoints."""
    per_track: FloatArray
    """(n, T) mean progress over trials on each track, checkpoints."""
    per_track_laps: FloatArray
    """(n, T) ``per_track`` divided by each track's checkpoints per lap: laps."""
    per_trial: FloatArray
    """(n, K, T) progress of every trial, checkpoints."""
    car_steps: int
    """Car-steps simulated: cars x steps, less the steps skipped of cars at a fixed point (at
    rest, driven by a program that reads no step number; ``steps_out`` of
    :func:`arena.programs.drive`)."""

    @property
    def laps(self) -> FloatArray:
        """(n,) mean laps over tracks: each track weighs the same whatever its checkpoints."""
        result: FloatArray = self.per_track_laps.mean(axis=1)
        return result


@dataclass(frozen=True, eq=False)
class Trace:
    """Per-step positions of K cars driven by one individual (for trace pictures)."""

    xy: FloatArray
    """(steps + 1, K, 2) car centres from the start to the last step, units."""
    heading: FloatArray
    """(steps + 1, K) headings, rad."""
    progress: FloatArray
    """(K,) progress at the end, checkpoints."""
    wall_hits: NDArray[np.int64]
    """(K,) wall contacts begun during the trial."""


def sim_params(scoring: ScoringMode) -> SimParams:
    """Time-trial simulation parameters: the default car, collisions off, ``scoring``."""
    return SimParams(scoring=ScoringParams(mode=scoring), collisions=False)


def start_poses(
    world: World, track_of_car: NDArray[np.int64], offsets: FloatArray | None
) -> FloatArray:
    """(N, 3) start poses x, y (units), heading (rad): the pole slot of each car's track, moved
    by ``offsets (N, 3)`` in [0, 1) scaled into the track's ``randomize`` ranges (None: fixed).
    """
    base = world.start_poses[track_of_car, 0].copy()
    if offsets is not None:
        lo = world.randomize[track_of_car, :, 0]
        hi = world.randomize[track_of_car, :, 1]
        base += lo + offsets * (hi - lo)
    return base


def default_scoring(track_names: Sequence[str]) -> ScoringMode:
    """``paper`` when the only track is ``classic`` (the reproduction), ``gates`` otherwise."""
    return "paper" if tuple(track_names) == ("classic",) else "gates"


def _check_options(trials: int, start: str, steps: int, scoring: str, rng: object,
                   device: str = "cpu") -> None:
    if device not in ("cpu", "cuda"):
        raise ValueError(f"device must be 'cpu' or 'cuda', not {device!r}")
    whole_number(trials, "trials", 1)
    if start not in ("fixed", "random"):
        raise ValueError(f"start must be 'fixed' or 'random', not {start!r}")
    if start == "random" and not isinstance(rng, np.random.Generator):
        raise ValueError(f"rng: a numpy Generator (np.random.default_rng(seed)) for random "
                         f"starts, got {type(rng).__name__}")
    whole_number(steps, "steps")
    if scoring not in ("paper", "gates"):
        raise ValueError(f"scoring must be 'paper' or 'gates', not {scoring!r}")


def _genomes(controller: Controller, genomes: Genomes) -> FloatArray:
    """Genomes as a contiguous float64 array, checked to be ``(n, G)`` and finite."""
    g = np.ascontiguousarray(controller.genomes_array(genomes))
    finite = np.isfinite(g).all(axis=1)
    if not finite.all():  # the core would drive it, as the kernels decode a NaN, without a word
        raise ValueError(f"{controller.kind}: genome row {int(np.flatnonzero(~finite)[0])} "
                         "holds a NaN or infinite gene")
    return g


def _drive(
    controller: Controller,
    genomes: FloatArray,
    individual: NDArray[np.int64],
    world: World,
    state: CarState,
    steps: int,
    record: list[CarState] | None = None,
    device: Device = "cpu",
) -> tuple[CarState, int]:
    """Run ``steps`` steps of every car; car i is driven by genome row ``individual[i]``.

    Without ``record``, the whole trial runs in one compiled call
    (:func:`arena.programs.drive`, or :func:`arena.gpu.drive` on ``device="cuda"``); with it,
    one step at a time, appending each state. Both give the same states bit for bit on the CPU.

    Returns:
        The cars after the last step, and the car-steps simulated (the compiled call skips
        the steps of a car at a fixed point: ``steps_out`` of :func:`arena.programs.drive`).
    """
    angles, reaches = controller.sensor_spec(genomes)
    car_angles = np.ascontiguousarray(angles[individual])
    car_reaches = np.ascontiguousarray(reaches[individual])
    if record is None:
        program = controller.program(genomes)
        simulated = np.zeros(state.n_cars, np.int64)
        if device == "cuda":
            from arena import gpu  # numba's CUDA target, loaded only when asked for

            state = gpu.drive(world, state, program, individual, car_angles, car_reaches,
                              steps, steps_out=simulated)
        else:
            state = drive(world, state, program, individual, car_angles, car_reaches, steps,
                          steps_out=simulated)
        return state, int(simulated.sum())
    policy = controller.bind(genomes, individual)
    for _ in range(steps):
        obs = observe(world, state, car_angles, car_reaches)
        state = step(world, state, policy.act(obs))
        record.append(state)
    return state, state.n_cars * steps


_WORLDS: dict[tuple[Any, ...], tuple[tuple[tracks_lib.Track, ...], World]] = {}
_MAX_WORLDS = 8


def _time_trial_world(
    tracks: tuple[tracks_lib.Track, ...], copies: int, scoring: ScoringMode
) -> World:
    """The world of ``copies`` cars on each of ``tracks`` (car c on track ``c % T``), built
    once and kept (a world is read-only; an evolution asks for the same one every
    generation). The key holds the tracks by identity, and the entry keeps them alive."""
    key = (tuple(id(t) for t in tracks), copies, scoring)
    entry = _WORLDS.get(key)
    if entry is None:
        if len(_WORLDS) >= _MAX_WORLDS:
            _WORLDS.pop(next(iter(_WORLDS)))
        track_of_car = np.tile(np.arange(len(tracks), dtype=np.int64), copies)
        world = make_world(
            [t.compiled for t in tracks], track_id=track_of_car, params=sim_params(scoring)
        )
        entry = _WORLDS[key] = (tracks, world)
    return entry[1]


def evaluate(
    controller: Controller,
    genomes: Genomes,
    tracks: Sequence[tracks_lib.Track | str | os.PathLike[str]],
    *,
    trials: int = 1,
    start: StartMode = "fixed",
    steps: int = DEFAULT_STEPS,
    scoring: ScoringMode | None = None,
    rng: np.random.Generator,
    device: Device = "cpu",
) -> Fitness:
    """Fitness of every individual of ``genomes`` in one batch of time trials.

    Args:
        controller: the kind of every individual.
        genomes: (n, G) the population.
        tracks: the T tracks every individual drives on (a bundled name or a track file's
            path stands for its loaded track).
        trials: K starts per individual and track (the paper: 1 fixed, 3 random).
        start: ``"fixed"``: the track's pole slot; ``"random"``: the pole slot moved within the
            track's ``randomize`` ranges, the same K poses for every individual.
        steps: steps of each trial (the paper: 500).
        scoring: ``"paper"`` (aim points, the reproduction) or ``"gates"`` (along the track);
            None: :func:`default_scoring` of the tracks' names (``paper`` when the one
            track is named ``classic``, ``gates`` otherwise).
        rng: the source of the random starts (one draw of (K, T, 3) offsets; unused when
            ``start="fixed"``).
        device: ``"cuda"``: the trials run on the CUDA device (:mod:`arena.gpu`; the same
            rules, rounded by the device).

    Returns:
        The :class:`Fitness` of the n individuals.

    Raises:
        ValueError: bad shapes or options.
    """
    tracks = _loaded_tracks(tracks)
    if not tracks:
        raise ValueError("at least one track is needed")
    if scoring is None:
        scoring = default_scoring([t.name for t in tracks])
    _check_options(trials, start, steps, scoring, rng, device)
    g = _genomes(controller, genomes)
    n = g.shape[0]
    n_tracks = len(tracks)
    per_individual = trials * n_tracks
    individual = np.repeat(np.arange(n, dtype=np.int64), per_individual)
    track_of_car = np.tile(np.arange(n_tracks, dtype=np.int64), n * trials)
    world = _time_trial_world(tuple(tracks), n * trials, scoring)
    offsets = None
    if start == "random":
        drawn = rng.random((trials, n_tracks, 3))
        offsets = np.tile(drawn.reshape(per_individual, 3), (n, 1))
    poses = start_poses(world, track_of_car, offsets)
    state = reset(world, rng, start="fixed", poses=poses)
    state, car_steps = _drive(controller, g, individual, world, state, steps, device=device)
    progress = state.progress.reshape(n, trials, n_tracks)
    per_track = progress.mean(axis=1)
    checkpoints = np.array([len(t.compiled.aim_points) for t in tracks], dtype=np.float64)
    return Fitness(
        fitness=per_track.mean(axis=1),
        per_track=per_track,
        per_track_laps=per_track / checkpoints,
        per_trial=progress,
        car_steps=car_steps,
    )


def _loaded_tracks(tracks: Any) -> list[tracks_lib.Track]:
    """``evaluate``'s tracks, a bundled name or a track file's path standing for its loaded
    track (:func:`tracks.load`); anything else is refused by name.

    Raises:
        ValueError: a single name where a list belongs, or neither a track nor a name.
    """
    if isinstance(tracks, (str, os.PathLike)):
        raise ValueError(f"tracks: a list of tracks or names, got the single {tracks!r}; "
                         f"give [{str(tracks)!r}]")
    out = []
    for k, t in enumerate(tracks):
        if isinstance(t, (str, os.PathLike)):
            t = tracks_lib.load(t if isinstance(t, str) else os.fspath(t))
        elif not isinstance(t, tracks_lib.Track):
            raise ValueError(f"tracks[{k}]: a track (tracks.load(name)) or its name, got "
                             f"{type(t).__name__}")
        out.append(t)
    return out


def trace(
    controller: Controller,
    genome: NDArray[Any],
    track: tracks_lib.Track,
    *,
    trials: int = 1,
    start: StartMode = "fixed",
    steps: int = DEFAULT_STEPS,
    scoring: ScoringMode | None = None,
    rng: np.random.Generator,
) -> Trace:
    """Where one individual drives on ``track``: the positions of ``trials`` cars every step.

    The starts are drawn exactly as :func:`evaluate` draws them (one track), so a trace with
    the same ``rng`` state shows the trials that fitness was measured on; ``scoring`` is as
    :func:`evaluate`'s (None: ``paper`` on ``classic``, ``gates`` elsewhere).
    """
    if scoring is None:
        scoring = default_scoring([track.name])
    _check_options(trials, start, steps, scoring, rng)
    g = _genomes(controller, np.asarray(genome, dtype=np.float64).reshape(1, -1))
    individual = np.zeros(trials, dtype=np.int64)
    track_of_car = np.zeros(trials, dtype=np.int64)
    world = make_world(track.compiled, track_id=track_of_car, params=sim_params(scoring))
    offsets = rng.random((trials, 3)) if start == "random" else None
    state = reset(world, rng, poses=start_poses(world, track_of_car, offsets))
    states = [state]
    final, _ = _drive(controller, g, individual, world, state, steps, record=states)
    return Trace(
        xy=np.stack([np.stack([s.x, s.y], axis=1) for s in states]),
        heading=np.stack([s.heading for s in states]),
        progress=final.progress.copy(),
        wall_hits=final.wall_hits.copy(),
    )


# --- plain-data tasks and backends -----------------------------------------------------------


@dataclass(frozen=True, eq=False)
class EvalTask:
    """One population evaluation as plain data, so any backend can ship it to a worker."""

    kind: str
    """Controller kind (a name of :mod:`agents.registry`)."""
    options: Mapping[str, Any]
    """The kind's options (fields of its parameter dataclass), JSON-ready."""
    genomes: FloatArray
    """(n, G) the population."""
    tracks: tuple[str, ...]
    """Bundled track names or paths to track files."""
    seed: tuple[int, ...]
    """Entropy of the random starts' generator (for example (run seed, tag, generation))."""
    trials: int = 1
    """Starts per individual and track."""
    start: StartMode = "fixed"
    """``fixed`` or ``random`` starts."""
    steps: int = DEFAULT_STEPS
    """Steps of each trial."""
    scoring: ScoringMode | None = None
    """``paper`` or ``gates``; None: :func:`default_scoring` of the loaded tracks' names."""
    device: Device = "cpu"
    """Where the trials run: ``cpu`` (the compiled core) or ``cuda`` (:mod:`arena.gpu`)."""

    @property
    def individuals(self) -> int:
        """n, the rows of :attr:`genomes`."""
        return int(np.asarray(self.genomes).shape[0])

    @property
    def cars(self) -> int:
        """Cars of the task's trials: individuals x trials x tracks."""
        return self.individuals * self.trials * len(self.tracks)

    def piece(self, a: int, b: int) -> EvalTask:
        """Individuals ``a:b`` with the same tracks, trials and starts (the same seed), so
        their fitness is rows ``a:b`` of the whole task's."""
        return dataclasses.replace(self, genomes=self.genomes[a:b])


@functools.lru_cache(maxsize=64)
def _load_track(name: str) -> tracks_lib.Track:
    return tracks_lib.load(name)


def _controller(kind: str, options: Mapping[str, Any]) -> Controller:
    return controller_from_options(kind, dict(options))


def run_task(task: EvalTask) -> Fitness:
    """Evaluate one task in this process (tracks are loaded once per process and cached)."""
    return evaluate(
        _controller(task.kind, task.options),
        task.genomes,
        [_load_track(name) for name in task.tracks],
        trials=task.trials,
        start=task.start,
        steps=task.steps,
        scoring=task.scoring,
        rng=seeded_rng(task.seed),
        device=task.device,
    )


class Evaluator(Protocol):
    """A backend that evaluates tasks; results come back in the order of the tasks."""

    def evaluate(self, tasks: Sequence[EvalTask]) -> list[Fitness]:
        """The fitness of each task, in order."""


class SerialEvaluator:
    """Runs every task in this process, one after another."""

    def evaluate(self, tasks: Sequence[EvalTask]) -> list[Fitness]:
        """The fitness of each task, in order."""
        return [run_task(task) for task in tasks]


__all__ = [
    "DEFAULT_STEPS",
    "Device",
    "EvalTask",
    "Evaluator",
    "Fitness",
    "SerialEvaluator",
    "Trace",
    "evaluate",
    "run_task",
    "sim_params",
    "start_poses",
    "trace",
]
