"""One evolution run: the paper's protocol (or CMA-ES) with outputs, checkpoints and resume.

:func:`evolve` runs a :class:`RunConfig` into a folder and writes there

* ``checkpoint.npz``, atomically (a temporary file, then ``os.replace``): the strategy's
  state (population, generator) and the run's history, after the first and the last
  generation, at most a second apart in between, and whenever the run is stopped
  (:mod:`tournaments.checkpoints`);
* ``history.csv`` with each checkpoint, its new rows appended (rewritten whole from the
  checkpoint on resume): generation, best, mean, median, worst, seconds;
* ``best.json``: the best individual of the last generation as a driver file
  (:func:`agents.save_driver`), with where and how it was trained in its ``meta``;
* ``summary.json``: the settings, the best fitness, wall time and car-steps;
* ``fitness.png`` (best and mean per generation) and ``trace.png`` (the best driver's path).

Randomness: the strategy's generator is seeded from ``(seed, 0, 0)`` and generation g's random
starts from ``(seed, 1, g)`` (:func:`tracks.seeds.seeded_rng`), so that a resumed run draws
exactly what an uninterrupted one would and the two agree bit for bit.
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import hashlib
import io
import json
import math
import os
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, NamedTuple

import numpy as np

import tracks as tracks_lib
from agents.base import Controller, Driver, plain_scalar
from agents.files import save_driver
from agents.registry import controller_from_options
from arena.params import ScoringMode
from arena.sim import StartMode
from tournaments.checkpoints import HistoryFile, PacedCheckpoint
from tournaments.cli import package_version, stops_held
from tournaments.config import (
    MAX_POPULATION,
    MAX_SIGMA0,
    MAX_STEPS,
    MAX_TRIALS,
    generation_genes_problem,
)
from tournaments.errors import UserError
from tournaments.evaluate import (
    EvalTask,
    Evaluator,
    Fitness,
    SerialEvaluator,
    default_scoring,
    evaluate,
    trace,
)
from tournaments.evolution import (
    CMAES,
    PAPER_FITNESS_NOISE,
    TruncationES,
    legal_genomes,
    load_state,
    new_strategy,
    state_array,
    state_scalar,
    strategy_from_state,
)
from tournaments.folders import CHECKPOINT, HISTORY, check_new, exclusive
from tournaments.progress import ProgressBar
from tracks.atomic import write_text_atomic
from tracks.files import UnreadableFileError, read_limited
from tracks.schema import short_repr
from tracks.seeds import seeded_rng

Algorithm = Literal["paper", "cmaes"]

#: File names inside a run's folder.
SUMMARY = "summary.json"
BEST = "best.json"
FITNESS_PLOT = "fitness.png"
TRACE_PLOT = "trace.png"
#: Columns of ``history.csv``.
HISTORY_COLUMNS = ("generation", "best", "mean", "median", "worst", "seconds")
#: The largest history file read, bytes (a row is under 200 bytes: a million generations).
MAX_HISTORY_BYTES = 200_000_000
#: Starts per individual and track under each regime (the paper: 1 fixed, mean of 3 random).
REGIME_TRIALS: dict[str, int] = {"fixed": 1, "random": 3}
#: :class:`RunConfig`'s fields that hold text, and those that hold integers.
_TEXT_FIELDS = ("kind", "regime", "algorithm", "scoring")
_INTEGER_FIELDS = ("generations", "population", "seed", "steps", "elite", "trials",
                   "test_trials")
#: Tags of the generators' seed sequences ``[seed, tag, generation]``.
_TAG_STRATEGY, _TAG_STARTS, _TAG_TEST, _TAG_TRACE, _TAG_SELECT = 0, 1, 2, 3, 4


@dataclass(frozen=True)
class RunConfig:
    """Everything that decides an evolution run (same config, same result, bit for bit)."""

    kind: str
    """Controller kind (a name of :mod:`agents.registry`)."""
    options: Mapping[str, Any] = field(default_factory=dict)
    """The kind's options (fields of its parameter dataclass); see :func:`resolve_options`."""
    tracks: tuple[str, ...] = ("classic",)
    """Bundled track names or track files; fitness is the mean over them."""
    regime: StartMode = "fixed"
    """``fixed`` starts (plus the tiny fitness noise) or ``random`` starts."""
    generations: int = 100
    """Generations to evolve (the paper: 100)."""
    population: int = 100
    """Individuals per generation (the paper: 100)."""
    seed: int = 0
    """Seed of every random draw of the run."""
    algorithm: Algorithm = "paper"
    """``paper``: truncation selection with elitism (section 2.3); ``cmaes``: CMA-ES."""
    scoring: ScoringMode | None = None
    """``paper`` or ``gates``; None chooses :func:`default_scoring` of the tracks."""
    steps: int = 500
    """Steps of a fitness trial (the paper: 500)."""
    elite: int = 2
    """Individuals kept unmutated by the paper's algorithm (the paper: 2)."""
    trials: int | None = None
    """Starts per individual and track; None: 1 fixed, 3 random (the paper)."""
    fitness_noise: float | None = None
    """Ranking noise; None: :data:`PAPER_FITNESS_NOISE` under the fixed regime, 0 random."""
    test_trials: int = 100
    """Random starts the final best driver is tested on under the random regime."""
    sigma0: float = 3.0
    """CMA-ES only: initial step size in units of the kind's mutation (0.1 per weight), so 3
    is 0.3 a weight. A network of zero weights outputs "neutral, centre" until its outputs pass
    +-0.3; from 1 (one paper mutation) a run starts on that plateau of fitness 0, which the
    flat-fitness rule of :class:`tournaments.evolution.CMAES` steps out of."""
    start: tuple[float, ...] | None = None
    """The genome evolution starts from (a saved driver's, ``racearena evolve --start``): the
    whole first generation of the paper's algorithm, CMA-ES's first mean; None: the kind's
    initial population (zero weights)."""

    def __post_init__(self) -> None:
        self._check_types()
        if not self.kind:
            raise ValueError("controller kind must be a name")
        if not self.tracks:
            raise ValueError("tracks: at least one track is needed")
        if self.regime not in REGIME_TRIALS:
            raise ValueError("regime must be 'fixed' or 'random', not "
                             f"{short_repr(self.regime)}")
        if self.algorithm not in ("paper", "cmaes"):
            raise ValueError("algorithm must be 'paper' or 'cmaes', not "
                             f"{short_repr(self.algorithm)}")
        if self.generations < 1:
            raise ValueError(f"generations must be >= 1, got {self.generations}")
        if not 3 <= self.population <= MAX_POPULATION:
            raise ValueError(f"population must be 3..{MAX_POPULATION}, got {self.population}")
        if self.seed < 0:
            raise ValueError(f"seed must be >= 0, got {self.seed}")
        if not 1 <= self.steps <= MAX_STEPS:
            raise ValueError(f"steps must be 1..{MAX_STEPS}, got {self.steps}")
        if not 0 <= self.elite <= (self.population + 1) // 2:
            raise ValueError("elite must lie in 0..ceil(population / 2)")
        if self.trials is not None and not 1 <= self.trials <= MAX_TRIALS:
            raise ValueError(f"trials must be 1..{MAX_TRIALS}, got {self.trials}")
        if self.fitness_noise is not None and not self.fitness_noise >= 0.0:
            raise ValueError("fitness noise must be >= 0")
        if not 0.0 < self.sigma0 <= MAX_SIGMA0:
            raise ValueError(f"sigma0 must be in (0, {MAX_SIGMA0:g}], got {self.sigma0}")
        if not 1 <= self.test_trials <= MAX_TRIALS:
            raise ValueError(f"test trials must be 1..{MAX_TRIALS}, got {self.test_trials}")
        if self.scoring is None:
            object.__setattr__(self, "scoring", default_scoring(self.tracks))
        elif self.scoring not in ("paper", "gates"):
            raise ValueError(f"scoring must be 'paper' or 'gates', not {short_repr(self.scoring)}")
        object.__setattr__(self, "tracks", tuple(self.tracks))
        object.__setattr__(self, "options", dict(self.options))

    def _check_types(self) -> None:
        """Refuse a field of the wrong type (a count that is not an integer, a name that is
        not text), as an edited checkpoint may hold; numpy scalars become Python ones."""
        for f in dataclasses.fields(self):
            name, value = f.name, getattr(self, f.name)
            if value is None and name in ("trials", "fitness_noise", "scoring", "start"):
                continue
            if name in _TEXT_FIELDS:
                if not isinstance(value, str):
                    raise ValueError(f"{name} must be text, got {short_repr(value)}")
            elif name == "tracks":
                if not (isinstance(value, list | tuple)
                        and all(isinstance(t, str) for t in value)):
                    raise ValueError(f"tracks must be a list of names, got {short_repr(value)}")
            elif name == "options":
                if not (isinstance(value, Mapping) and all(isinstance(k, str) for k in value)):
                    raise ValueError(f"options must be a mapping of names, got {short_repr(value)}")
            elif name == "start":
                if not (isinstance(value, list | tuple | np.ndarray) and all(
                        isinstance(v, int | float | np.integer | np.floating)
                        and not isinstance(v, bool) and math.isfinite(v) for v in value)):
                    raise ValueError("start must be a list of finite numbers (a genome)")
                object.__setattr__(self, name, tuple(float(v) for v in value))
            elif name in _INTEGER_FIELDS:
                try:
                    object.__setattr__(self, name, plain_scalar(value, int))
                except TypeError:
                    raise ValueError(f"{name} must be an integer, got "
                                     f"{short_repr(value)}") from None
            else:  # fitness_noise, sigma0
                try:
                    object.__setattr__(self, name, plain_scalar(value, float))
                except (TypeError, OverflowError):
                    raise ValueError(f"{name} must be a real number, got "
                                     f"{short_repr(value)}") from None

    @property
    def scoring_mode(self) -> ScoringMode:
        """The scoring mode (resolved)."""
        return "paper" if self.scoring == "paper" else "gates"

    @property
    def n_trials(self) -> int:
        """Starts per individual and track."""
        return self.trials if self.trials is not None else REGIME_TRIALS[self.regime]

    @property
    def noise(self) -> float:
        """The ranking noise magnitude."""
        if self.fitness_noise is not None:
            return self.fitness_noise
        return PAPER_FITNESS_NOISE if self.regime == "fixed" else 0.0

    def to_json(self) -> dict[str, Any]:
        """A JSON-ready dict (field name -> value)."""
        data = dataclasses.asdict(self)
        data["tracks"] = list(self.tracks)
        data["options"] = dict(self.options)
        data["start"] = None if self.start is None else list(self.start)
        return data

    @classmethod
    def from_json(cls, data: Any) -> RunConfig:
        """The config :meth:`to_json` wrote (a field it lacks takes its default).

        Raises:
            ValueError: ``data`` is not such a config: not a mapping, an unknown field, or a
                field :class:`RunConfig` refuses.
        """
        if not isinstance(data, Mapping):
            raise ValueError(f"expected a mapping of fields, got {data!r:.60}")
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(str(k) for k in data if k not in names)
        if unknown:
            raise ValueError(f"unknown field {short_repr(unknown[0])}")
        if "kind" not in data:
            raise ValueError("the field 'kind' is missing")
        values = dict(data)
        if isinstance(values.get("tracks"), list):
            values["tracks"] = tuple(values["tracks"])
        return cls(**values)


def resolve_options(config: RunConfig, loaded: Sequence[tracks_lib.Track]) -> RunConfig:
    """The config with the options that follow from the tracks and steps filled in.

    A force field covers the first track's extent (``width``, ``height``); an action sequence
    is as long as a trial (``length``) and the open-loop network's time input runs over a
    trial (``horizon``). Options given explicitly are kept.
    """
    options = dict(config.options)
    if config.kind == "force-field":
        options.setdefault("width", float(loaded[0].size[0]))
        options.setdefault("height", float(loaded[0].size[1]))
    elif config.kind == "action-sequence":
        options.setdefault("length", config.steps)
        if "max_changes" not in options:
            options["max_changes"] = min(100, int(options["length"]))
    elif config.kind == "open-loop":
        options.setdefault("horizon", config.steps)
    return dataclasses.replace(config, options=options)


def make_controller(config: RunConfig) -> Controller:
    """The run's controller."""
    return controller_from_options(config.kind, dict(config.options))


#: The largest start gene CMA-ES takes, in units of the kind's mutation step: its updates
#: square the genes' deviations, which beyond about 1e154 overflow to infinity.
MAX_CMAES_START = 1e150


def start_genome(config: RunConfig, controller: Controller) -> np.ndarray | None:
    """The run's ``start`` as a ``(G,)`` genome of ``controller`` (None without one).

    Raises:
        ValueError: ``start: ...``: not as many genes as the controller's, a gene outside its
            legal range, or (CMA-ES) a gene beyond :data:`MAX_CMAES_START` mutation steps.
    """
    if config.start is None:
        return None
    start = np.array(config.start, dtype=np.float64)
    if start.shape != (controller.genome_size,):
        raise ValueError(f"start: {start.size} genes, but a {controller.kind} driver of "
                         f"these options has {controller.genome_size}")
    if not legal_genomes(controller, start[None]):
        raise ValueError("start: a gene lies outside its legal range")
    if config.algorithm == "cmaes":
        limit = MAX_CMAES_START * controller.gene_scale()  # frozen genes (scale 0) aside
        beyond = np.flatnonzero((limit > 0) & ~(np.abs(start) <= limit))
        if beyond.size:
            i = int(beyond[0])
            raise ValueError(f"start: gene {i} is {start[i]:.3g}, beyond the {limit[i]:.3g} "
                             f"({MAX_CMAES_START:g} mutation steps) that CMA-ES's arithmetic "
                             "takes; use --algorithm paper")
    return start


def make_strategy(config: RunConfig, controller: Controller) -> TruncationES | CMAES:
    """A fresh strategy of the run's algorithm, seeded from the run's seed.

    Raises:
        ValueError: a generation would hold more genes than
            :data:`tournaments.config.MAX_GENERATION_GENES` (checked before any is made), or
            a ``start`` genome that is not one of the controller's.
    """
    problem = generation_genes_problem(config.population, controller.genome_size,
                                       config.algorithm)
    if problem is not None:
        raise ValueError(f"population x genome size of {controller.kind}: {problem}")
    start = start_genome(config, controller)
    return new_strategy(controller, config.algorithm, population=config.population,
                        rng=seeded_rng((config.seed, _TAG_STRATEGY, 0)), start=start,
                        elite=config.elite, sigma0=config.sigma0, fitness_noise=config.noise)


def generation_task(config: RunConfig, genomes: np.ndarray, generation: int) -> EvalTask:
    """The evaluation of generation ``generation``'s population as plain data."""
    return EvalTask(
        kind=config.kind,
        options=dict(config.options),
        genomes=genomes,
        tracks=config.tracks,
        seed=(config.seed, _TAG_STARTS, generation),
        trials=config.n_trials,
        start=config.regime,
        steps=config.steps,
        scoring=config.scoring_mode,
    )


@dataclass
class _Run:
    """The mutable bookkeeping of a run in progress (all of it goes into the checkpoint)."""

    history: list[list[float]]
    car_steps: int
    wall_seconds: float
    best_per_track: list[float]
    """Per-track fitness of the last generation's best, as evaluated."""
    track_sha256: list[str]
    """SHA-256 of each track's canonical text (:meth:`tracks.Track.to_yaml`), by the config's
    order: a resumed run must drive the same tracks."""
    started_in: str
    """The working folder the run started in, where relative track paths were read."""
    best_ever_per_track: list[float] = field(default_factory=list)
    """Per-track fitness of the best of every generation, as evaluated (empty in a run
    resumed from an older checkpoint, which did not keep it)."""
    device: str | None = None
    """Where its generations' trials ran (``cpu`` or ``cuda``; None in a run resumed from an
    older checkpoint, which did not keep it)."""


def _track_sha256(track: tracks_lib.Track) -> str:
    return hashlib.sha256(track.to_yaml().encode("utf-8")).hexdigest()


def read_history(path: str | os.PathLike[str]) -> np.ndarray:
    """``history.csv`` as an array ``(generations, 6)`` in :data:`HISTORY_COLUMNS` order.

    Raises:
        ValueError: ``PATH: reason`` in one line: not a regular file (a pipe, a directory,
            missing), or not a history file.
    """
    wrong = ValueError(f"{path}: not a history file (columns {', '.join(HISTORY_COLUMNS)})")
    try:
        raw = read_limited(path, "history file", MAX_HISTORY_BYTES)
    except UnreadableFileError as err:
        raise ValueError(f"{path}: {err}") from None
    try:
        rows = list(csv.reader(io.StringIO(raw.decode("utf-8"), newline="")))
    except (UnicodeDecodeError, csv.Error):
        raise wrong from None
    if not rows or tuple(rows[0]) != HISTORY_COLUMNS:
        raise wrong
    try:
        return np.array([[float(v) for v in row] for row in rows[1:]],
                        dtype=np.float64).reshape(-1, len(HISTORY_COLUMNS))
    except ValueError:  # a value that is not a number, or a row of other length
        raise wrong from None


class _Checkpoints:
    """Writes a run's checkpoint and ``history.csv`` when due (:mod:`tournaments.checkpoints`):
    after the first and the last generation, at most
    :data:`tournaments.checkpoints.CHECKPOINT_SECONDS` apart in between, and on :meth:`flush`
    (the run stopped)."""

    def __init__(self, folder: Path, config: RunConfig, run: _Run) -> None:
        self.config_json = config.to_json()
        self.run = run
        self.history = HistoryFile(folder / HISTORY, HISTORY_COLUMNS, 1)
        self.writer = PacedCheckpoint(folder / CHECKPOINT, self.history, "run_history")

    def generation_done(self, es: TruncationES | CMAES, last: bool) -> None:
        """Hold the state after the generation just told to ``es``; write it when due."""
        run = self.run
        state = es.state_dict()  # copies: later generations leave it as it is
        state["run_config"] = self.config_json
        state["run_car_steps"] = run.car_steps
        state["run_wall_seconds"] = run.wall_seconds
        state["run_best_per_track"] = np.asarray(run.best_per_track, dtype=np.float64)
        state["run_best_ever_per_track"] = np.asarray(run.best_ever_per_track,
                                                      dtype=np.float64)
        state["run_tracks"] = {"sha256": run.track_sha256, "started_in": run.started_in}
        if run.device is not None:
            state["run_device"] = run.device
        self.writer.hold(state, run.history, last)

    def stopped(self) -> None:
        """The run stopped: write the state held, if any, and the history file whole as the
        checkpoint has it."""
        self.writer.flush(whole=True)


def load_checkpoint(out: str | os.PathLike[str]) -> tuple[RunConfig, dict[str, Any]]:
    """The config and the raw state of the checkpoint in run folder ``out``, checked whole:
    the strategy and the run's records rebuild from it and agree with the config.

    Raises:
        FileNotFoundError: there is no checkpoint.
        ValueError: the checkpoint cannot be read or does not hold such a run (the message
            names the file).
    """
    config, state, _ = _read_checkpoint(Path(out))
    return config, state


def _checkpoint_of(folder: Path) -> Path:
    """The checkpoint of run folder ``folder``.

    Raises:
        FileNotFoundError: there is none.
    """
    path = folder / CHECKPOINT
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no checkpoint to resume from")
    return path


class _NotAnEvolveCheckpoint(ValueError):
    """An archive that is not a checkpoint of an evolution run at all (another ``.npz``)."""


def _evolve_state(path: Path) -> dict[str, Any]:
    """The state :func:`_save_checkpoint` wrote to ``path``.

    Raises:
        _NotAnEvolveCheckpoint: the archive lacks what every such checkpoint holds (a race
            replay, a tournament stage's checkpoint, another program's ``.npz``).
        OSError, ValueError: :func:`load_state`'s.
    """
    try:
        state = load_state(path)
    except KeyError as err:  # the entries every strategy state has (__json__, kind, ...)
        missing = err.args[0] if err.args else "?"
        raise _NotAnEvolveCheckpoint(
            f"not a checkpoint of racearena evolve (it has no {missing} entry; another .npz "
            "file, such as a race replay?)") from None
    if "run_config" not in state:
        raise _NotAnEvolveCheckpoint(
            "not a checkpoint of racearena evolve (it has no run_config entry; the state of "
            "another kind of run, such as a tournament stage's?)")
    return state


def _read_checkpoint(
    folder: Path,
) -> tuple[RunConfig, dict[str, Any], _Restored]:
    """:func:`load_checkpoint`, with the run rebuilt: its controller, strategy, records and
    tracks (each refused, naming the checkpoint, where it is not the track the run started
    on)."""
    path = _checkpoint_of(folder)
    try:
        state = _evolve_state(path)
        try:
            config = RunConfig.from_json(state["run_config"])
        except ValueError as err:
            raise ValueError(f"run_config: {err}") from None
        controller = make_controller(config)
        es = strategy_from_state(controller, state, config.population)
        started = state.get("run_tracks", {})  # absent from the checkpoints of older versions
        if not (isinstance(started, dict) and isinstance(started.get("sha256", []), list)
                and all(isinstance(h, str) for h in started.get("sha256", []))
                and isinstance(started.get("started_in", ""), str)):
            raise ValueError("run_tracks: not the fingerprints and folder of the run's tracks")
        history = state_array(state, "run_history", 2)
        best_per_track = state_array(state, "run_best_per_track", 1)
        best_ever_per_track = (state_array(state, "run_best_ever_per_track", 1)
                               if "run_best_ever_per_track" in state else np.zeros(0))
        if history.shape[1:] != (len(HISTORY_COLUMNS),):
            raise ValueError(f"run_history: shape {history.shape}, not (k, "
                             f"{len(HISTORY_COLUMNS)})")
        for name, figures in (("run_best_per_track", best_per_track),
                              ("run_best_ever_per_track", best_ever_per_track)):
            if figures.size not in (0, len(config.tracks)):
                raise ValueError(f"{name}: {figures.size} figures for "
                                 f"{len(config.tracks)} tracks")
        run = _Run(
            history=history.tolist(),
            car_steps=state_scalar(state, "run_car_steps", int),
            wall_seconds=state_scalar(state, "run_wall_seconds", float),
            best_per_track=best_per_track.tolist(),
            track_sha256=list(started.get("sha256", [])),
            started_in=started.get("started_in", os.getcwd()),
            best_ever_per_track=best_ever_per_track.tolist(),
            device=(state_scalar(state, "run_device", str) if "run_device" in state
                    else None),
        )
        if run.device not in (None, "cpu", "cuda"):
            raise ValueError(f"run_device: {short_repr(run.device)} is neither 'cpu' nor 'cuda'")
        if len(run.history) != es.generation:
            raise ValueError(f"run_history: {len(run.history)} generations, not the "
                             f"strategy's {es.generation}")
        if es.generation > config.generations:
            raise ValueError(f"run_config: generations {config.generations} is fewer than the "
                             f"{es.generation} the strategy has run")
        if not (np.isfinite(history).all() and np.isfinite(best_per_track).all()
                and np.isfinite(best_ever_per_track).all()):
            raise ValueError("run_history, run_best_per_track or run_best_ever_per_track: "
                             "holds a NaN or infinite value")
        if not (run.car_steps >= 0 and 0.0 <= run.wall_seconds < math.inf):
            raise ValueError("run_car_steps or run_wall_seconds: not a count or a time")
        if run.track_sha256 and len(run.track_sha256) != len(config.tracks):
            raise ValueError(f"run_tracks: {len(run.track_sha256)} fingerprints for "
                             f"{len(config.tracks)} tracks")
    except _NotAnEvolveCheckpoint as err:
        raise ValueError(f"{path}: {err}") from None
    except KeyError as err:
        raise ValueError(f"{path}: not a readable checkpoint (the field "
                         f"{short_repr(err.args[0])} is missing)") from None
    except (OSError, TypeError, ValueError, IndexError, AttributeError,
            OverflowError, RecursionError) as err:
        raise ValueError(f"{path}: not a readable checkpoint ({err})") from None
    elsewhere = os.path.abspath(run.started_in) != os.getcwd()
    hint = f"; the run started in {run.started_in}: resume it from there" if elsewhere else ""
    loaded = []
    for i, name in enumerate(config.tracks):
        try:
            track = tracks_lib.load(name)
        except tracks_lib.TrackError as err:
            raise ValueError(f"{path}: tracks[{i}]: {err}{hint}") from None
        if run.track_sha256 and _track_sha256(track) != run.track_sha256[i]:
            why = ("the file changed, or another file of that name" if
                   tracks_lib.names_a_file(name) else "the bundled track changed since")
            raise ValueError(f"{path}: tracks[{i}]: {short_repr(name)} is not the track the "
                             f"run started on ({why}){hint}")
        loaded.append(track)
    return config, state, _Restored(controller, es, run, loaded)


class _Restored(NamedTuple):
    controller: Controller
    es: TruncationES | CMAES
    run: _Run
    tracks: list[tracks_lib.Track]


def _row(generation: int, fitness: np.ndarray, seconds: float) -> list[float]:
    return [
        float(generation),
        float(fitness.max()),
        float(fitness.mean()),
        float(np.median(fitness)),
        float(fitness.min()),
        seconds,
    ]


def evolve(
    config: RunConfig,
    out: str | os.PathLike[str],
    *,
    resume: bool = False,
    evaluator: Evaluator | None = None,
    progress: bool = True,
    on_generation: Callable[[int], None] | None = None,
) -> dict[str, Any]:
    """Run (or continue) an evolution into folder ``out``; returns the summary.

    Args:
        config: the run. With ``resume``, the checkpoint's config is used instead, with
            ``config.generations`` if that is larger (a run can be extended).
        out: the run's folder (created if needed).
        resume: continue from ``out/checkpoint.npz`` (an interrupted run finishes exactly as
            an uninterrupted one would have).
        evaluator: the backend (default :class:`SerialEvaluator`).
        progress: draw a progress bar on stderr.
        on_generation: called with the number of generations done after each generation
            (its checkpoint is written when due, :mod:`tournaments.checkpoints`).

    Raises:
        FileNotFoundError: ``resume`` without a checkpoint.
        ValueError: bad settings or an unreadable checkpoint; tracks.TrackError for a bad
            track file.
        UserError: a new run in a folder that is not empty, or another process writing to
            the folder (:mod:`tournaments.folders`); a resumed run whose generations ran on
            the other device (the CPU or the CUDA device, ``evaluator.device``).
    """
    folder = Path(out)
    evaluator = evaluator or SerialEvaluator()
    device = getattr(evaluator, "device", "cpu")
    if resume:
        _checkpoint_of(folder)  # at once: no folder is made (or locked) for a missing run
    else:
        check_new(folder, CHECKPOINT, "run")  # before the tracks are read
        loaded = [tracks_lib.load(name) for name in config.tracks]
        config = resolve_options(config, loaded)
        controller = make_controller(config)
        es = make_strategy(config, controller)
        run = _Run(history=[], car_steps=0, wall_seconds=0.0, best_per_track=[],
                   track_sha256=[_track_sha256(t) for t in loaded], started_in=os.getcwd(),
                   device=device)
    # One process at a time writes the run; a resumed one reads its checkpoint under the lock.
    with exclusive(folder, None if resume else (CHECKPOINT, "run")):
        if resume:
            stored, _, (controller, es, run, loaded) = _read_checkpoint(folder)
            _check_device(folder, run, device)
            if config.generations > stored.generations:
                stored = dataclasses.replace(stored, generations=config.generations)
            config = stored
        checkpoints = _Checkpoints(folder, config, run)
        if resume:  # as checkpointed
            checkpoints.history.rewrite(run.history)
        bar = None
        if progress:
            names = "+".join(config.tracks)
            label = f"{config.kind} {names} {config.regime} seed {config.seed}"
            bar = ProgressBar(config.generations, label=label)
        try:
            while es.generation < config.generations:
                started = time.perf_counter()
                generation = es.generation
                genomes = es.ask()
                task = generation_task(config, genomes, generation)
                fitness: Fitness = evaluator.evaluate([task])[0]
                best_ever = es.best_ever_fitness
                es.tell(fitness.fitness)
                best = int(np.argmax(fitness.fitness))
                run.best_per_track = fitness.per_track[best].tolist()
                if es.best_ever_fitness > best_ever:
                    run.best_ever_per_track = run.best_per_track
                run.car_steps += fitness.car_steps
                seconds = time.perf_counter() - started
                run.wall_seconds += seconds
                run.history.append(_row(generation, fitness.fitness, seconds))
                checkpoints.generation_done(es, last=es.generation >= config.generations)
                if bar is not None:
                    bar.update(es.generation, best=es.best_fitness, mean=run.history[-1][2])
                if on_generation is not None:
                    on_generation(es.generation)
        except BaseException:
            # Whatever stopped the run (Ctrl-C, SIGTERM, an error), the generations it
            # finished are kept; a failure to write them leaves the first error to be seen.
            with stops_held(), contextlib.suppress(Exception):
                checkpoints.stopped()
            raise
        finally:
            if bar is not None:
                bar.close()
        return _finish(folder, config, controller, es, run, loaded, device)


def _check_device(folder: Path, run: _Run, device: str) -> None:
    """A resumed run's trials run where its first generations ran: the CUDA device rounds
    otherwise than the CPU, so a run continued on the other would be neither's.

    Raises:
        UserError: the run's generations so far ran on the other one.
    """
    if run.device is None or run.device == device or not run.history:
        return
    backend = {"cpu": "serial", "cuda": "cuda"}
    raise UserError(
        f"{folder}: its {len(run.history)} generations so far ran on the {run.device.upper()} "
        f"and these would run on the {device.upper()}, which rounds otherwise: resume it with "
        f"--backend {backend.get(run.device, run.device)} (the same seed gives the same run "
        "only on one), or start a new run")


def _finish(
    folder: Path,
    config: RunConfig,
    controller: Controller,
    es: TruncationES | CMAES,
    run: _Run,
    loaded: Sequence[tracks_lib.Track],
    device: str = "cpu",
) -> dict[str, Any]:
    """Write best driver, pictures and summary of a finished run (``device``: where the
    generations' trials ran; the final test runs on the CPU); the history is written with
    each checkpoint."""
    history = np.asarray(run.history, dtype=np.float64).reshape(-1, len(HISTORY_COLUMNS))
    choice = _final_choice(config, controller, es, run, loaded)
    genome = choice.genome
    test = _test_fitness(config, controller, genome, loaded)
    meta = {
        "tracks": list(config.tracks),
        "regime": config.regime,
        "scoring": config.scoring_mode,
        "fitness": choice.fitness,
        "test_fitness": test,
        "seed": config.seed,
        "generation": es.generation - 1,
        "algorithm": config.algorithm,
        "population": config.population,
        "steps": config.steps,
        "start": "initial" if config.start is None else "genome",
    }
    driver = Driver(controller, genome, meta)
    save_driver(driver, folder / BEST)

    from tournaments import plots  # matplotlib is only needed once a run is done

    title = f"{config.kind} on {'+'.join(config.tracks)}, {config.regime} starts"
    plots.fitness_plot(history[:, 1], history[:, 2], folder / FITNESS_PLOT, title=title)
    shown = trace(
        controller,
        genome,
        loaded[0],
        trials=config.n_trials,
        start=config.regime,
        steps=config.steps,
        scoring=config.scoring_mode,
        rng=seeded_rng((config.seed, _TAG_TRACE, 0)),
    )
    plots.trace_picture(
        loaded[0],
        shown.xy,
        folder / TRACE_PLOT,
        title=f"{title}: progress {', '.join(f'{p:.2f}' for p in shown.progress)}",
    )
    wall = run.wall_seconds
    summary = {
        "controller": config.kind,
        "options": dict(config.options),
        "tracks": list(config.tracks),
        "regime": config.regime,
        "generations": config.generations,
        "population": config.population,
        "seed": config.seed,
        "algorithm": config.algorithm,
        "scoring": config.scoring_mode,
        "steps": config.steps,
        "trials": config.n_trials,
        "start": "initial" if config.start is None else "genome",
        "best_fitness": choice.fitness,
        "best_per_track": dict(zip(config.tracks, choice.per_track, strict=True)),
        "best_from": choice.source,
        "best_ever_fitness": es.best_ever_fitness,
        "final_mean_fitness": float(history[-1, 2]),
        "test_fitness": test,
        "test_trials": config.test_trials if config.regime == "random" else 1,
        "wall_seconds": wall,
        "car_steps": run.car_steps,
        "car_steps_per_second": run.car_steps / wall if wall > 0 else math.inf,
        "device": device,
        "racearena": package_version(),
        "best_driver": BEST,  # names in the run's folder, wherever it was run from
        "history": HISTORY,
    }
    if choice.selection is not None:
        summary["final_selection"] = choice.selection
    if config.algorithm == "cmaes":
        summary["sigma0"] = config.sigma0
    write_text_atomic(folder / SUMMARY, json.dumps(summary, indent=2) + "\n")
    return summary


class _Choice(NamedTuple):
    """The driver a finished run keeps (:func:`_final_choice`)."""

    genome: np.ndarray
    fitness: float
    """Its fitness as evaluated in its generation."""
    per_track: list[float]
    source: str
    """``"last generation"`` or ``"best ever"``."""
    selection: dict[str, Any] | None
    """The final selection's candidates and fresh fitness, where there was one."""


def _final_choice(
    config: RunConfig,
    controller: Controller,
    es: TruncationES | CMAES,
    run: _Run,
    loaded: Sequence[tracks_lib.Track],
) -> _Choice:
    """The driver a finished run keeps: the last generation's best, and with CMA-ES the
    better of it and the best of every generation on fresh starts.

    The paper's algorithm is elitist: its two best are kept unmutated and evaluated again
    each generation, so the last generation's best is the run's answer. CMA-ES keeps no
    individual from one generation to the next, so its best of all generations may be better
    than its last generation's; that score was the luckiest of many under random starts, so
    both are evaluated again, from the fixed start or on ``test_trials`` fresh random starts
    (seeded apart from the test's), and the better is kept (the last on a tie).
    """
    last = _Choice(es.best_genome, es.best_fitness, run.best_per_track, "last generation", None)
    if config.algorithm != "cmaes" or np.array_equal(es.best_genome, es.best_ever_genome):
        return last
    fit = _fresh(config, controller, np.stack([es.best_genome, es.best_ever_genome]), loaded,
                 _TAG_SELECT)
    selection = {
        "candidates": ["last generation", "best ever"],
        "fitness": [float(f) for f in fit.fitness],
        "trials": config.test_trials if config.regime == "random" else 1,
    }
    if not fit.fitness[1] > fit.fitness[0]:
        return last._replace(selection=selection)
    per_track = run.best_ever_per_track or fit.per_track[1].tolist()
    return _Choice(es.best_ever_genome, es.best_ever_fitness, per_track, "best ever", selection)


def _test_fitness(
    config: RunConfig,
    controller: Controller,
    genome: np.ndarray,
    loaded: Sequence[tracks_lib.Track],
) -> float:
    """Fitness of the final best driver without ranking noise: the fixed start, or the mean
    over :attr:`RunConfig.test_trials` fresh random starts."""
    return float(_fresh(config, controller, genome[None], loaded, _TAG_TEST).fitness[0])


def _fresh(config: RunConfig, controller: Controller, genomes: np.ndarray,
           loaded: Sequence[tracks_lib.Track], tag: int) -> Fitness:
    """``genomes`` (n, G) driven again without ranking noise: from the fixed start, or on
    :attr:`RunConfig.test_trials` random starts of their own (seed sequence ``tag``)."""
    random = config.regime == "random"
    return evaluate(
        controller,
        genomes,
        loaded,
        trials=config.test_trials if random else 1,
        start=config.regime,
        steps=config.steps,
        scoring=config.scoring_mode,
        rng=seeded_rng((config.seed, tag, 0)),
    )


__all__ = [
    "CHECKPOINT",
    "HISTORY_COLUMNS",
    "REGIME_TRIALS",
    "RunConfig",
    "default_scoring",
    "evolve",
    "generation_task",
    "load_checkpoint",
    "make_controller",
    "make_strategy",
    "read_history",
    "resolve_options",
]
