"""Stages 1 and 2: the generalist and the specialists, evolutions run in lock step, each
checkpointed as it goes (:mod:`tournaments.checkpoints`) and ended by a final selection."""

from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

import tracks as tracks_lib
from agents.base import Controller, Driver
from agents.files import load_driver, save_driver
from agents.registry import controller_from_options
from tournaments.backends import Backend
from tournaments.batch import evaluate_groups
from tournaments.checkpoints import HistoryFile, PacedCheckpoint
from tournaments.cli import stops_held
from tournaments.config import TournamentConfig
from tournaments.errors import UserError
from tournaments.evaluate import EvalTask, Fitness
from tournaments.evolution import (
    CMAES,
    TruncationES,
    legal_genomes,
    load_state,
    new_strategy,
    state_array,
    state_scalar,
    strategy_from_state,
)
from tournaments.progress import ProgressBar
from tournaments.stages.common import (
    CHECKPOINT,
    DRIVERS_DIR,
    GENERALIST,
    HISTORY,
    SELECTION,
    STAGE_HISTORY_COLUMNS,
    TAG_SELECT,
    TAG_STARTS,
    TAG_STRATEGY,
    FloatArray,
    Log,
    TrackSet,
    scoring_mode,
    write_json,
)
from tournaments.wording import plural
from tracks.seeds import seeded_rng


def read_checkpoint(path: Path) -> dict[str, Any]:
    """The state in an evolution's checkpoint ``path``.

    Raises:
        UserError: the file cannot be read or is no such state (one line naming it).
    """
    try:
        return load_state(path)
    except (OSError, KeyError, TypeError, ValueError, OverflowError, RecursionError) as err:
        raise UserError(f"{path}: not a readable checkpoint ({err})") from None


@dataclass(frozen=True)
class EvolutionSpec:
    """One evolution run of the tournament (the generalist, a specialist or a control)."""

    label: str
    """Its name: ``generalist``, ``specialist-<track>`` or ``scratch-<track>``."""
    index: int
    """Its number in the seed sequences."""
    options: Mapping[str, Any]
    """Options of the sensor controller (``evolve_sensors`` included)."""
    tracks: tuple[str, ...]
    """Track entries of its fitness (the incremental scheme's order)."""
    incremental: bool
    """Add tracks one by one as the best reaches ``threshold``."""
    threshold: float
    """Laps at which the next track is added."""
    algorithm: str
    """``cmaes`` or ``paper``."""
    population: int
    """Individuals per generation."""
    generations: int
    """Generations to evolve."""
    trials: int
    """Random starts per individual and track."""
    steps: int
    """Steps of a trial."""
    sigma0: float
    """CMA-ES initial step size, mutation units."""
    finalists: int
    """Top individuals of the last generation in the final selection."""
    selection_trials: int
    """Random starts per track of the final selection."""
    scoring: str
    """``gates`` or ``paper``."""
    seed: int
    """The tournament's seed."""
    start: FloatArray | None = field(default=None, compare=False)
    """(G,) the genome evolution starts from (None: the controller's initial one; the final
    selection calls it ``generalist``)."""


class Evolution:
    """A run in progress: its strategy, history and the tracks in use; checkpointed on disk."""

    def __init__(self, spec: EvolutionSpec, folder: Path) -> None:
        self.spec = spec
        self.folder = folder
        self.controller: Controller = controller_from_options("sensor", dict(spec.options))
        self.history: list[list[float]] = []
        self.active = 1 if spec.incremental else len(spec.tracks)
        self.car_steps = 0
        self.top = np.zeros((0, self.controller.genome_size))
        self.history_file = HistoryFile(folder / HISTORY, STAGE_HISTORY_COLUMNS, 2)
        self.writer = PacedCheckpoint(folder / CHECKPOINT, self.history_file, "job_history")
        path = folder / CHECKPOINT
        if path.is_file():
            self._load(path)
        else:
            self.es = self._fresh()

    def _fresh(self) -> TruncationES | CMAES:
        s = self.spec
        return new_strategy(self.controller, s.algorithm, population=s.population,
                            rng=seeded_rng((s.seed, TAG_STRATEGY, s.index)), start=s.start,
                            sigma0=s.sigma0)

    def _load(self, path: Path) -> None:
        state = read_checkpoint(path)
        try:
            self.es = strategy_from_state(self.controller, state, self.spec.population)
            history = state_array(state, "job_history", 2)
            self.active = state_scalar(state, "job_active", int)
            self.car_steps = state_scalar(state, "job_car_steps", int)
            self.top = state_array(state, "job_top", 2)
            if history.shape != (self.es.generation, len(STAGE_HISTORY_COLUMNS)):
                raise ValueError(f"job_history: shape {history.shape}, not the strategy's "
                                 f"{self.es.generation} generations of "
                                 f"{len(STAGE_HISTORY_COLUMNS)} figures")
            if self.top.shape[1:] != (self.controller.genome_size,):
                raise ValueError(f"job_top: shape {self.top.shape}, not (k, "
                                 f"{self.controller.genome_size})")
            self.history = history.tolist()
            n = len(self.spec.tracks)
            if not 1 <= self.active <= n:
                raise ValueError(f"job_active: {self.active} tracks, not 1..{n}")
            if self.car_steps < 0 or not np.isfinite(self.history).all():
                raise ValueError("job_car_steps or job_history: not a count or finite records")
            if not legal_genomes(self.controller, self.top):
                raise ValueError("job_top: a gene lies outside its legal range")
        except (KeyError, TypeError, ValueError, IndexError, OverflowError) as err:
            raise UserError(f"{path}: not a readable checkpoint ({err})") from None
        # The history file follows the checkpoint: a run stopped between writing the two,
        # after its last generation, is never saved again.
        self.history_file.rewrite(self.history)

    @property
    def done(self) -> bool:
        """Every generation has been evaluated."""
        return self.es.generation >= self.spec.generations

    def group(self) -> EvalTask:
        """The current generation's time trials (common random starts for all individuals)."""
        s = self.spec
        return EvalTask(kind="sensor", options=dict(s.options), genomes=self.es.ask(),
                        tracks=s.tracks[: self.active],
                        seed=(s.seed, TAG_STARTS, s.index, self.es.generation),
                        trials=s.trials, start="random", steps=s.steps,
                        scoring=scoring_mode(s.scoring))

    def tell(self, result: Fitness, seconds: float) -> None:
        """The fitness of the :meth:`group`; breeds the next generation and checkpoints."""
        genomes = self.es.ask()
        laps = result.laps
        self.car_steps += result.car_steps
        order = np.argsort(-laps, kind="stable")[: self.spec.finalists]
        self.top = genomes[order].copy()
        generation, used = self.es.generation, self.active
        self.es.tell(laps)
        self.history.append([float(generation), float(used), float(laps.max()),
                             float(laps.mean()), float(np.median(laps)), float(laps.min()),
                             seconds])
        if (self.spec.incremental and self.active < len(self.spec.tracks)
                and laps.max() >= self.spec.threshold):
            self.active += 1
        state = self.es.state_dict()  # copies: later generations leave it as it is
        state["job_active"] = self.active
        state["job_car_steps"] = self.car_steps
        state["job_top"] = self.top
        self.writer.hold(state, self.history, self.done)

    def stopped(self) -> None:
        """The run stopped: write the state of the latest generation, if not yet written, and
        the history file whole as the checkpoint has it (:mod:`tournaments.checkpoints`)."""
        self.writer.flush(whole=True)

    def _candidates(self) -> tuple[list[FloatArray], list[str]]:
        """The final selection's candidates without repeats, and their names: ``finalist 1``
        (the last generation's best) to ``finalist k``, ``best ever`` (of any generation) and
        the starting genome's (``generalist``); a genome that is two of them is named by
        both (``finalist 1 = best ever``)."""
        rows = [(f"finalist {k + 1}", g) for k, g in enumerate(self.top)]
        rows.append(("best ever", self.es.best_ever_genome))
        if self.spec.start is not None:
            rows.append(("generalist", np.asarray(self.spec.start)))
        unique: list[FloatArray] = []
        names: list[str] = []
        for name, r in rows:
            same = next((k for k, u in enumerate(unique) if np.array_equal(r, u)), None)
            if same is None:
                unique.append(np.asarray(r, dtype=np.float64))
                names.append(name)
            else:
                names[same] += f" = {name}"
        return unique, names

    def candidates(self) -> FloatArray:
        """(C, G) the final selection's candidates: the last generation's best, the best ever,
        and the starting genome, without repeats (:meth:`candidate_names` names them)."""
        return np.stack(self._candidates()[0])

    def candidate_names(self) -> list[str]:
        """(C,) the names of :meth:`candidates`, in their order (``finalist 1``, ...,
        ``best ever``, ``generalist``; ``finalist 1 = best ever`` for one genome that is
        both)."""
        return self._candidates()[1]

    def unchanged(self, genome: FloatArray) -> bool:
        """Whether ``genome`` is the one the run started from (the generalist, unchanged)."""
        return self.spec.start is not None and np.array_equal(genome, self.spec.start)

    def selection(self) -> EvalTask:
        """The final selection: every candidate on every track of the run, fresh starts."""
        s = self.spec
        return EvalTask(kind="sensor", options=dict(s.options), genomes=self.candidates(),
                        tracks=s.tracks, seed=(s.seed, TAG_SELECT, s.index),
                        trials=s.selection_trials, start="random", steps=s.steps,
                        scoring=scoring_mode(s.scoring))


def _evolve(runs: Sequence[Evolution], backend: Backend, bar: ProgressBar | None) -> None:
    """Advance every run to its last generation, one generation of all runs per round."""
    done = sum(r.es.generation for r in runs)
    try:
        while True:
            active = [r for r in runs if not r.done]
            if not active:
                return
            started = time.perf_counter()
            results = evaluate_groups(backend, [r.group() for r in active])
            seconds = (time.perf_counter() - started) / len(active)
            for r, fit in zip(active, results, strict=True):
                r.tell(fit, seconds)
            done += len(active)
            if bar is not None:
                best = max(r.history[-1][2] for r in active)
                bar.update(done, best=best)
    except BaseException:
        # Whatever stopped the runs (Ctrl-C, SIGTERM, an error), the generations they
        # finished are kept; a failure to write them leaves the first error to be seen.
        with stops_held():
            for r in runs:
                with contextlib.suppress(Exception):
                    r.stopped()
        raise


def _finish(runs: Sequence[Evolution], backend: Backend, out: Path,
            meta: Callable[[Evolution], dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """The final selection of every run, and its driver file ``drivers/<label>.json``."""
    todo = [r for r in runs if not (out / DRIVERS_DIR / f"{r.spec.label}.json").is_file()]
    results = evaluate_groups(backend, [r.selection() for r in todo])
    for r, fit in zip(todo, results, strict=True):
        laps = fit.laps
        winner = int(np.argmax(laps))
        genome = r.candidates()[winner]
        names = r.candidate_names()
        kept = {} if r.spec.start is None else {"unchanged": r.unchanged(genome)}
        info = {
            **meta(r),
            "scoring": scoring_mode(r.spec.scoring),  # racearena race warns under another
            "selection_laps": float(laps[winner]),
            "candidates": len(laps),
            "selected": names[winner],
            **kept,
            "generations": r.es.generation,
            "tracks_in_use": [r.spec.tracks[i] for i in range(r.active)],
        }
        write_json(r.folder / SELECTION, {
            "candidates": names, "laps": laps.tolist(), "winner": winner,
            "selected": names[winner], **kept, "car_steps": fit.car_steps})
        (out / DRIVERS_DIR).mkdir(parents=True, exist_ok=True)
        save_driver(Driver(r.controller, genome, info), out / DRIVERS_DIR / f"{r.spec.label}.json")
    return {r.spec.label: load_driver(out / DRIVERS_DIR / f"{r.spec.label}.json").meta
            for r in runs}


def _spec(config: TournamentConfig, label: str, index: int, stage: Any, tracks: Sequence[str],
          *, incremental: bool, evolve_sensors: bool, sigma0: float,
          start: FloatArray | None) -> EvolutionSpec:
    options = {**config.driver, "evolve_sensors": evolve_sensors}
    return EvolutionSpec(
        label=label, index=index, options=options, tracks=tuple(tracks),
        incremental=incremental, threshold=getattr(stage, "threshold", math.inf),
        algorithm=stage.algorithm, population=stage.population,
        generations=stage.generations, trials=stage.trials, steps=stage.steps,
        sigma0=sigma0, finalists=stage.finalists,
        selection_trials=stage.selection_trials, scoring=config.scoring, seed=config.seed,
        start=start,
    )


def generalist_stage(config: TournamentConfig, ts: TrackSet, out: Path, backend: Backend,
                     log: Log) -> Driver:
    """Stage 1: the generalist, ``drivers/generalist.json``."""
    g = config.generalist
    spec = _spec(config, GENERALIST, 0, g, config.tracks.training,
                 incremental=g.scheme == "incremental", evolve_sensors=False, sigma0=g.sigma0,
                 start=None)
    path = out / DRIVERS_DIR / f"{GENERALIST}.json"
    if not path.is_file():
        run = Evolution(spec, out / GENERALIST)
        bar = log.bar(g.generations, "generalist")
        try:
            _evolve([run], backend, bar)
        finally:
            if bar is not None:
                bar.close()
        _finish([run], backend, out, lambda r: {"role": "generalist",
                                                "tracks": list(ts.training)})
    return load_driver(path)


def specialist_stage(config: TournamentConfig, ts: TrackSet, out: Path, backend: Backend,
                     log: Log, generalist: Driver) -> dict[str, Driver]:
    """Stage 2: ``drivers/specialist-<track>.json`` (and ``scratch-<track>.json``)."""
    s = config.specialists
    specs: list[EvolutionSpec] = []
    for k, (name, entry) in enumerate(zip(ts.training, config.tracks.training, strict=True)):
        specs.append(_spec(config, f"specialist-{name}", 1 + k, s, (entry,), incremental=False,
                           evolve_sensors=True, sigma0=s.sigma0,
                           start=generalist.genome.copy()))
        if s.scratch:
            specs.append(_spec(config, f"scratch-{name}", 1 + len(ts.training) + k, s,
                               (entry,), incremental=False, evolve_sensors=True,
                               sigma0=s.scratch_sigma0, start=None))
    todo = [sp for sp in specs if not (out / DRIVERS_DIR / f"{sp.label}.json").is_file()]
    if todo:
        runs = [Evolution(sp, out / "specialists" / sp.label) for sp in todo]
        total = s.generations * len(runs)
        bar = log.bar(total, f"specialists ({plural(len(runs), 'run')})")
        try:
            _evolve(runs, backend, bar)
        finally:
            if bar is not None:
                bar.close()

        def meta(r: Evolution) -> dict[str, Any]:
            role = "specialist" if r.spec.label.startswith("specialist-") else "scratch"
            return {"role": role, "tracks": [tracks_lib.load(r.spec.tracks[0]).name],
                    "from": "generalist" if role == "specialist" else "zeros"}

        _finish(runs, backend, out, meta)
    return {sp.label: load_driver(out / DRIVERS_DIR / f"{sp.label}.json") for sp in specs}


