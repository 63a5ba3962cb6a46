"""A tournament, stage by stage: generalist -> specialists -> evaluation -> races -> standings
-> report, each stage checkpointed in the tournament's folder.

Stages (``docs/tournaments.md`` has the details):

1. **Generalist**: sensor drivers, wall sensors frozen, fitness = mean laps over the training
   tracks in use (progress / checkpoints per lap, so every track weighs the same), random
   starts, ``gates`` scoring; tracks added one by one (``incremental``) or all at once.
2. **Specialists**: per training track, evolution on that track alone from the generalist with
   the sensors evolving; and from-scratch specialists with the same budget as the control.
   Evolutions run in lock step, one evaluation task per run and generation.
3. **Evaluation**: every driver on every track, common random starts ->
   ``evaluation.json`` (laps).
4. **Races**: per track, a solo qualifying lap sets the grid, then the heats of the schedule
   (:mod:`tournaments.schedule`) with collisions, one task per track.
5. **Standings**: ratings and points (:mod:`tournaments.ratings`) -> ``standings.json/.md``.
6. **Report**: ``report.html`` (:mod:`tournaments.report`).

Checkpoints: every evolution writes its strategy state after every generation; each driver
file, evaluation of a driver and track of races is written once done (atomically). A resumed
tournament skips what is on disk and continues the rest, and since every random draw comes
from ``SeedSequence([seed, stage tag, run, generation])`` the result is the same, bit for bit,
whether it was interrupted or not and on whatever backend.
"""

from __future__ import annotations

import json
import math
import os
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

import tracks as tracks_lib
from agents.atomic import write_text_atomic
from agents.base import Controller, Driver
from agents.files import DriverFileError, load_driver, save_driver
from agents.registry import controller_from_options
from tournaments import config as config_lib
from tournaments.backends import Backend, SerialBackend
from tournaments.batch import evaluate_groups
from tournaments.config import ConfigError, TournamentConfig
from tournaments.errors import UserError
from tournaments.evaluate import EvalTask, Fitness, task_rng
from tournaments.evolution import CMAES, TruncationES, load_state, save_state, strategy_from_state
from tournaments.progress import ProgressBar
from tournaments.qualifying import (
    EntrantSpec,
    HeatsTask,
    QualifyingTask,
    qualify,
    run_heats,
)
from tournaments.race import SCRIPTED
from tournaments.ratings import Placing, RaceRecord, markdown, standings
from tournaments.schedule import summary, track_schedule

FloatArray = NDArray[np.float64]

#: The stages, in order.
STAGES = ("generalist", "specialists", "evaluation", "races", "standings", "report")
#: File names in the tournament's folder.
CONFIG_FILE = "config.json"
EVALUATION_FILE = "evaluation.json"
STANDINGS_FILE = "standings.json"
STANDINGS_MD = "standings.md"
REPORT_FILE = "report.html"
SUMMARY_FILE = "summary.json"
DRIVERS_DIR = "drivers"
RACES_DIR = "races"
REPLAYS_DIR = "replays"
CHECKPOINT = "checkpoint.npz"
HISTORY = "history.csv"
#: Columns of an evolution's ``history.csv``.
HISTORY_COLUMNS = ("generation", "tracks", "best", "mean", "median", "worst", "seconds")
#: The name of the evolved generalist and the baseline in standings.
GENERALIST = "generalist"
BASELINE = SCRIPTED
#: Tags of the seed sequences ``[seed, tag, ...]``, one per kind of random draw.
TAG_STRATEGY, TAG_STARTS, TAG_SELECT, TAG_EVAL, TAG_SCHEDULE, TAG_BOOTSTRAP = range(6)


def _write_text(path: Path, text: str) -> None:
    """Write a file atomically (a temporary file, then ``os.replace``)."""
    write_text_atomic(path, text)


def _write_json(path: Path, data: Any) -> None:
    _write_text(path, json.dumps(data, indent=1, allow_nan=False) + "\n")


def _read_json(path: Path) -> Any:
    return json.loads(path.read_text(encoding="utf-8"))


class _Log:
    """Stage messages on stderr (or nowhere)."""

    def __init__(self, enabled: bool) -> None:
        self.enabled = enabled

    def __call__(self, text: str) -> None:
        if self.enabled:
            print(f"tournament: {text}", file=sys.stderr, flush=True)

    def bar(self, total: int, label: str) -> ProgressBar | None:
        return ProgressBar(total, label=label) if self.enabled else None


# --- tracks ----------------------------------------------------------------------------------


@dataclass(frozen=True)
class TrackSet:
    """The tournament's tracks, loaded once: config entry -> track, by name."""

    entries: tuple[str, ...]
    """Config entries (bundled names or files) of training then held-out tracks."""
    names: tuple[str, ...]
    """The tracks' own names, the keys of every output."""
    training: tuple[str, ...]
    """Names of the training tracks."""
    heldout: tuple[str, ...]
    """Names of the held-out tracks."""
    raced: tuple[str, ...]
    """Names of the tracks raced on."""
    checkpoints: Mapping[str, int]
    """Checkpoints per lap of each track."""
    start_slots: Mapping[str, int]
    """Start slots of each track."""

    def entry(self, name: str) -> str:
        """The config entry (name or file) of a track."""
        return self.entries[self.names.index(name)]


def load_tracks(config: TournamentConfig, source: str = "") -> TrackSet:
    """Load and check every track of ``config``.

    Raises:
        ConfigError: a track cannot be loaded, two entries are the same track, or races name a
            track that is neither training nor held-out and cannot be loaded.
    """
    entries: list[str] = []
    names: list[str] = []
    checkpoints: dict[str, int] = {}
    slots: dict[str, int] = {}

    def add(entry: str, where: str) -> str:
        try:
            t = tracks_lib.load(entry)
        except tracks_lib.TrackError as err:
            raise ConfigError(source, where, str(err)) from None
        if t.name in names:
            if entries[names.index(t.name)] != entry:
                raise ConfigError(source, where, f"a second track named {t.name!r}")
            return t.name
        entries.append(entry)
        names.append(t.name)
        checkpoints[t.name] = len(t.compiled.aim_points)
        slots[t.name] = len(t.start)
        return t.name

    training = [add(e, f"tracks.training[{i}]") for i, e in enumerate(config.tracks.training)]
    heldout = [add(e, f"tracks.heldout[{i}]") for i, e in enumerate(config.tracks.heldout)]
    raced = [add(e, f"races.tracks[{i}]") for i, e in enumerate(config.race_tracks)]
    return TrackSet(tuple(entries), tuple(names), tuple(training), tuple(heldout),
                    tuple(raced), checkpoints, slots)


# --- evolution runs --------------------------------------------------------------------------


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
    """(G,) the genome evolution starts from (None: the controller's initial one)."""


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
        path = folder / CHECKPOINT
        if path.is_file():
            self._load(path)
        else:
            self.es = self._fresh()

    def _fresh(self) -> TruncationES | CMAES:
        s = self.spec
        rng = task_rng((s.seed, TAG_STRATEGY, s.index))
        if s.algorithm == "cmaes":
            return CMAES(self.controller, population=s.population, rng=rng, sigma0=s.sigma0,
                         mean=s.start)
        initial = None if s.start is None else np.tile(s.start, (s.population, 1))
        return TruncationES(self.controller, population=s.population, elite=2, rng=rng,
                            initial=initial)

    def _load(self, path: Path) -> None:
        try:
            state = load_state(path)
            self.es = strategy_from_state(self.controller, state)
            self.history = np.asarray(state["job_history"]).reshape(
                -1, len(HISTORY_COLUMNS)).tolist()
            self.active = int(state["job_active"])
            self.car_steps = int(state["job_car_steps"])
            self.top = np.asarray(state["job_top"], dtype=np.float64).reshape(
                -1, self.controller.genome_size)
        except (OSError, KeyError, TypeError, ValueError) as err:
            raise UserError(f"{path}: not a readable checkpoint ({err})") from None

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
                        scoring=_scoring(s.scoring))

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
        self.save()

    def save(self) -> None:
        """Write the checkpoint and the history (atomically)."""
        self.folder.mkdir(parents=True, exist_ok=True)
        state = self.es.state_dict()
        state["job_history"] = np.asarray(self.history, dtype=np.float64).reshape(
            -1, len(HISTORY_COLUMNS))
        state["job_active"] = self.active
        state["job_car_steps"] = self.car_steps
        state["job_top"] = self.top
        save_state(state, self.folder / CHECKPOINT)
        lines = [",".join(HISTORY_COLUMNS)]
        for row in self.history:
            lines.append(",".join([str(int(row[0])), str(int(row[1]))]
                                  + [repr(v) for v in row[2:]]))
        _write_text(self.folder / HISTORY, "\n".join(lines) + "\n")

    def candidates(self) -> FloatArray:
        """(C, G) the final selection's candidates: the last generation's best, the best ever,
        and the starting genome, without repeats."""
        rows = [*self.top, self.es.best_ever_genome]
        if self.spec.start is not None:
            rows.append(np.asarray(self.spec.start))
        unique: list[FloatArray] = []
        for r in rows:
            if not any(np.array_equal(r, u) for u in unique):
                unique.append(np.asarray(r, dtype=np.float64))
        return np.stack(unique)

    def selection(self) -> EvalTask:
        """The final selection: every candidate on every track of the run, fresh starts."""
        s = self.spec
        return EvalTask(kind="sensor", options=dict(s.options), genomes=self.candidates(),
                        tracks=s.tracks, seed=(s.seed, TAG_SELECT, s.index),
                        trials=s.selection_trials, start="random", steps=s.steps,
                        scoring=_scoring(s.scoring))


def _scoring(name: str) -> Any:
    return "paper" if name == "paper" else "gates"


def _evolve(
    runs: Sequence[Evolution], backend: Backend, bar: ProgressBar | None, total: int
) -> None:
    """Advance every run to its last generation, one generation of all runs per round."""
    done = sum(r.es.generation for r in runs)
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


def _finish(runs: Sequence[Evolution], backend: Backend, out: Path,
            meta: Callable[[Evolution], dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """The final selection of every run, and its driver file ``drivers/<label>.json``."""
    todo = [r for r in runs if not (out / DRIVERS_DIR / f"{r.spec.label}.json").is_file()]
    results = evaluate_groups(backend, [r.selection() for r in todo])
    for r, fit in zip(todo, results, strict=True):
        laps = fit.laps
        winner = int(np.argmax(laps))
        genome = r.candidates()[winner]
        info = {
            **meta(r),
            "selection_laps": float(laps[winner]),
            "candidates": len(laps),
            "generations": r.es.generation,
            "tracks_in_use": [r.spec.tracks[i] for i in range(r.active)],
        }
        _write_json(r.folder / "selection.json", {"laps": laps.tolist(), "winner": winner,
                                                  "car_steps": fit.car_steps})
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
                     log: _Log) -> Driver:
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
            _evolve([run], backend, bar, g.generations)
        finally:
            if bar is not None:
                bar.close()
        _finish([run], backend, out, lambda r: {"role": "generalist",
                                                "tracks": list(ts.training)})
    return load_driver(path)


def specialist_stage(config: TournamentConfig, ts: TrackSet, out: Path, backend: Backend,
                     log: _Log, generalist: Driver) -> dict[str, Driver]:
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
        bar = log.bar(total, f"specialists ({len(runs)} runs)")
        try:
            _evolve(runs, backend, bar, total)
        finally:
            if bar is not None:
                bar.close()

        def meta(r: Evolution) -> dict[str, Any]:
            role = "specialist" if r.spec.label.startswith("specialist-") else "scratch"
            return {"role": role, "tracks": [tracks_lib.load(r.spec.tracks[0]).name],
                    "from": "generalist" if role == "specialist" else "zeros"}

        _finish(runs, backend, out, meta)
    return {sp.label: load_driver(out / DRIVERS_DIR / f"{sp.label}.json") for sp in specs}


# --- evaluation ------------------------------------------------------------------------------


def _stats(values: FloatArray) -> dict[str, float | int]:
    v = np.asarray(values, dtype=np.float64).reshape(-1)
    n = int(v.size)
    std = float(v.std(ddof=1)) if n > 1 else 0.0
    return {"mean": float(v.mean()), "std": std, "sem": std / math.sqrt(n) if n else 0.0,
            "min": float(v.min()), "max": float(v.max()), "n": n,
            "completed": float(np.mean(v >= 1.0)) if n else 0.0}


def evaluation_stage(config: TournamentConfig, ts: TrackSet, out: Path, backend: Backend,
                     log: _Log, drivers: Mapping[str, Driver]) -> dict[str, Any]:
    """Stage 3: every driver on every track -> ``evaluation.json``."""
    e = config.evaluation
    folder = out / "evaluation"
    names = list(drivers)
    todo = [n for n in names if not (folder / f"{n}.json").is_file()]
    groups = [
        EvalTask(kind=drivers[n].kind, options=drivers[n].controller.options(),
                 genomes=drivers[n].genome[None], tracks=ts.entries,
                 seed=(config.seed, TAG_EVAL), trials=e.trials, start="random",
                 steps=e.steps, scoring=_scoring(config.scoring))
        for n in todo
    ]
    log(f"evaluation: {len(names)} drivers x {len(ts.names)} tracks x {e.trials} starts")
    bar = log.bar(1, "evaluation") if todo else None

    def tick(done: int, total: int) -> None:
        if bar is not None:
            bar.total = total
            bar.update(done)

    try:
        results = evaluate_groups(backend, groups, on_task=tick)
    finally:
        if bar is not None:
            bar.close()
    checkpoints = np.array([ts.checkpoints[t] for t in ts.names], dtype=np.float64)
    for n, fit in zip(todo, results, strict=True):
        per_trial = fit.per_trial[0] / checkpoints
        _write_json(folder / f"{n}.json", {
            "laps": {t: per_trial[:, j].tolist() for j, t in enumerate(ts.names)},
            "car_steps": fit.car_steps,
        })
    laps = {n: _read_json(folder / f"{n}.json")["laps"] for n in names}
    car_steps = sum(int(_read_json(folder / f"{n}.json")["car_steps"]) for n in names)
    table = {n: {t: _stats(np.asarray(laps[n][t])) for t in ts.names} for n in names}
    specialists = [n for n in names if n.startswith("specialist-")]
    scratch = [n for n in names if n.startswith("scratch-")]

    def pooled(group: Sequence[str], track: str) -> dict[str, float | int] | None:
        if not group:
            return None
        return _stats(np.concatenate([np.asarray(laps[n][track]) for n in group]))

    training = {}
    for t in ts.training:
        row: dict[str, Any] = {"generalist": table[GENERALIST][t]}
        if f"specialist-{t}" in table:
            row["specialist"] = table[f"specialist-{t}"][t]
        if f"scratch-{t}" in table:
            row["scratch"] = table[f"scratch-{t}"][t]
        training[t] = row
    heldout = {}
    for t in ts.heldout:
        row = {"generalist": table[GENERALIST][t]}
        for key, group in (("specialist", specialists), ("scratch", scratch)):
            p = pooled(group, t)
            if p is not None:
                row[key] = p
                row[f"{key}_best"] = max((table[n][t] for n in group), key=lambda s: s["mean"])
        heldout[t] = row
    data = {
        "unit": "laps: progress (checkpoints passed plus the fraction of the way to the next) "
                "divided by the track's checkpoints per lap, after `steps` steps",
        "steps": e.steps,
        "trials": e.trials,
        "start": "random (the same starts for every driver)",
        "tracks": training,
        "heldout": heldout,
        "drivers": table,
        "claims": claims(training, heldout),
        "car_steps": car_steps,
    }
    _write_json(out / EVALUATION_FILE, data)
    return data


def claims(training: Mapping[str, Any], heldout: Mapping[str, Any]) -> dict[str, Any]:
    """What the tournament is meant to show, checked against the evaluation's means."""
    wins = [t for t, r in training.items()
            if "specialist" in r and r["specialist"]["mean"] > r["generalist"]["mean"]]
    compared = [t for t, r in training.items() if "specialist" in r]
    beats = {t: r["generalist"]["mean"] > r["scratch"]["mean"]
             for t, r in heldout.items() if "scratch" in r}
    laps = {t: r["generalist"]["mean"] for t, r in heldout.items()}
    completed = {t: r["generalist"]["completed"] for t, r in heldout.items()}
    fraction = len(wins) / len(compared) if compared else None
    return {
        "specialist_beats_generalist": {
            "tracks": wins, "of": len(compared), "fraction": fraction,
            "holds": fraction is not None and fraction >= 0.75,
        },
        "generalist_beats_scratch_on_heldout": {
            "tracks": beats, "holds": bool(beats) and all(beats.values()),
        },
        "generalist_laps_on_heldout": {
            "laps": laps, "completed": completed,
            "holds": bool(laps) and all(v >= 1.0 for v in laps.values()),
        },
    }


# --- races -----------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class TrackRacesTask:
    """Qualifying, schedule and races of one track, as plain data for a backend."""

    track: str
    """The track's entry (bundled name or file)."""
    entrants: tuple[EntrantSpec, ...]
    """Everyone racing."""
    heat_size: int
    """Most cars per race."""
    grids: tuple[str, ...]
    """Grid orders of each heat."""
    laps: int
    """Laps of a race."""
    steps: int
    """Step limit of a race."""
    qualifying_steps: int
    """Step limit of the qualifying lap."""
    collisions: bool
    """Cars are solid to each other."""
    scoring: str
    """``gates`` or ``paper``."""
    seed: tuple[int, ...]
    """Entropy of the track's schedule shuffle."""
    record: bool = True
    """Record one race (the first with entrant 0 in it) for a replay."""


def race_track(task: TrackRacesTask) -> dict[str, Any]:
    """Qualify, schedule and race one track; JSON-ready results plus the replay's states."""
    q = qualify(QualifyingTask(task.track, task.entrants, steps=task.qualifying_steps,
                               scoring=_scoring(task.scoring)))
    names = [e.name for e in task.entrants]
    schedule = track_schedule(q.track, q.order, task.heat_size, task.grids, task_rng(task.seed))
    record = next((k for k, r in enumerate(schedule) if 0 in r.grid), 0) if task.record else None
    heats = run_heats(HeatsTask(
        track=task.track, entrants=task.entrants, grids=tuple(r.grid for r in schedule),
        laps=task.laps, steps=task.steps, scoring=_scoring(task.scoring),
        collisions=task.collisions, record=record,
    ))
    races = [
        {**sr.to_json(names), **res.to_json(),
         "results": [{**c.to_json(), "grid": c.grid} for c in res.results]}
        for sr, res in zip(schedule, heats.races, strict=True)
    ]
    car_steps = sum(len(sr.grid) * res.steps for sr, res in zip(schedule, heats.races,
                                                                 strict=True))
    return {
        "track": q.track,
        "qualifying": q.to_json(),
        "schedule": dict(summary(schedule, names)),
        "races": races,
        "recorded": record,
        "replay": heats.replay,
        "car_steps": car_steps,
    }


def entrants(config: TournamentConfig, drivers: Mapping[str, Driver]) -> list[EntrantSpec]:
    """Everyone racing: the generalist, the specialists, (the controls,) saved drivers, the
    baseline.

    Raises:
        UserError: a saved driver file cannot be read (one line naming the file).
    """
    out = [EntrantSpec.from_driver(n, d) for n, d in drivers.items()
           if not n.startswith("scratch-") or config.races.scratch]
    taken = {e.name for e in out} | {BASELINE}
    for path in config.races.drivers:
        try:
            d = load_driver(path)
        except DriverFileError as err:
            raise UserError(" ".join(str(err).splitlines())) from None
        base = Path(path).stem
        name, k = base, 2
        while name in taken:
            name, k = f"{base}#{k}", k + 1
        taken.add(name)
        out.append(EntrantSpec.from_driver(name, d))
    if config.races.baseline:
        out.append(EntrantSpec(BASELINE))
    return out


def check_races(config: TournamentConfig, ts: TrackSet, source: str = CONFIG_FILE) -> int:
    """Check before any work that the races can be run; returns the number of entrants.

    Raises:
        ConfigError: fewer than 2 entrants, or heats larger than a raced track's grid.
        UserError: a saved driver file cannot be read.
    """
    for path in config.races.drivers:
        try:
            load_driver(path)
        except DriverFileError as err:
            raise UserError(" ".join(str(err).splitlines())) from None
    r = config.races
    n = (1 + len(ts.training) * (2 if r.scratch and config.specialists.scratch else 1)
         + len(r.drivers) + int(r.baseline))
    if n < 2:
        raise ConfigError(source, "races", f"{n} entrant; races need at least 2")
    size = min(r.heat_size, n)
    for t in ts.raced:
        if size > ts.start_slots[t]:
            raise ConfigError(source, "races.heat_size",
                              f"{size} cars, but track {t!r} has only {ts.start_slots[t]} "
                              "start slots")
    return n


def races_stage(config: TournamentConfig, ts: TrackSet, out: Path, backend: Backend, log: _Log,
                field: Sequence[EntrantSpec]) -> list[dict[str, Any]]:
    """Stage 4: qualifying and races per track -> ``races/<track>.json``, replays."""
    r = config.races
    if len(field) != check_races(config, ts):  # pragma: no cover - the two counts agree
        raise ValueError("the entrants differ from the configuration's")
    folder = out / RACES_DIR
    todo = [t for t in ts.raced if not (folder / f"{t}.json").is_file()]
    tasks = [
        TrackRacesTask(
            track=ts.entry(t), entrants=tuple(field), heat_size=r.heat_size, grids=r.grids,
            laps=r.laps, steps=r.laps * r.steps_per_lap, qualifying_steps=r.qualifying_steps,
            collisions=r.collisions, scoring=config.scoring,
            seed=(config.seed, TAG_SCHEDULE, ts.names.index(t)), record=config.report.replays,
        )
        for t in todo
    ]
    bar = log.bar(len(ts.raced), "races")
    done = len(ts.raced) - len(todo)
    try:
        for t, result in zip(todo, backend.imap(race_track, tasks), strict=True):
            replay = result.pop("replay")
            if replay is not None:
                _save_replay(out / REPLAYS_DIR / f"{t}.npz", ts.entry(t), result, replay, r.laps)
            _write_json(folder / f"{t}.json", result)
            done += 1
            if bar is not None:
                bar.update(done)
    finally:
        if bar is not None:
            bar.close()
    return [_read_json(folder / f"{t}.json") for t in ts.raced]


def _save_replay(path: Path, entry: str, result: Mapping[str, Any], states: NDArray[Any],
                 laps: int) -> None:
    from arena.replay import FIELDS, FORMAT, VERSION, Replay

    track = tracks_lib.load(entry)
    race = result["races"][result["recorded"]]
    header = {
        "format": FORMAT, "version": VERSION, "track": track.name,
        "track_yaml": track.to_yaml(), "drivers": list(race["grid"]), "laps": laps,
        "fields": list(FIELDS), "steps": int(states.shape[0]) - 1,
        "meta": {"heat": race["heat"], "grid_mode": race["grid_mode"]},
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp.npz")
    Replay(header, np.asarray(states, dtype=np.float32), track).save(tmp)
    os.replace(tmp, path)


def race_records(track_results: Sequence[Mapping[str, Any]], ts: TrackSet) -> list[RaceRecord]:
    """The races of every track, in schedule order, as rating input (progress in laps)."""
    records = []
    for tr in track_results:
        cp = ts.checkpoints[tr["track"]]
        for race in tr["races"]:
            records.append(RaceRecord(tr["track"], tuple(
                Placing(driver=c["driver"], rank=int(c["rank"]), progress=c["progress"] / cp,
                        finished=c["finish_step"] is not None, wall_hits=int(c["wall_hits"]),
                        car_hits=int(c["car_hits"]))
                for c in race["results"])))
    return records


def standings_stage(config: TournamentConfig, ts: TrackSet, out: Path, log: _Log,
                    names: Sequence[str], track_results: Sequence[Mapping[str, Any]]
                    ) -> dict[str, Any]:
    """Stage 5: ``standings.json`` and ``standings.md``."""
    s = config.standings
    log(f"standings of {sum(len(t['races']) for t in track_results)} races "
        f"({s.bootstrap} bootstrap resamples)")
    data = standings(race_records(track_results, ts), names, points=s.points,
                     bootstrap=s.bootstrap, confidence=s.confidence,
                     rng=task_rng((config.seed, TAG_BOOTSTRAP)))
    data["tracks"] = list(ts.raced)
    _write_json(out / STANDINGS_FILE, data)
    _write_text(out / STANDINGS_MD, markdown(data, f"Standings: {config.name}"))
    return data


# --- the whole tournament --------------------------------------------------------------------


def prepare(config: TournamentConfig, out: str | os.PathLike[str], *, resume: bool = False
            ) -> TournamentConfig:
    """The config to run in folder ``out``: written there for a new tournament; for a resumed
    one read from there (and ``config``, when given, must agree with it).

    Raises:
        UserError: a new tournament in a folder that holds one, a resumed one without it, or a
            resumed one with a different configuration.
    """
    folder = Path(out)
    path = folder / CONFIG_FILE
    if resume:
        if not path.is_file():
            raise UserError(f"{folder}: no tournament to resume ({CONFIG_FILE} missing)")
        try:
            stored = config_lib.from_data(_read_json(path), str(path))
        except ValueError as err:
            raise UserError(" ".join(str(err).splitlines())) from None
        return stored
    if path.exists():
        raise UserError(f"{folder}: already holds a tournament; continue it with --resume "
                        f"{folder} or choose another --out")
    folder.mkdir(parents=True, exist_ok=True)
    _write_json(path, config.to_json())
    return config


def run_tournament(
    config: TournamentConfig,
    out: str | os.PathLike[str],
    *,
    resume: bool = False,
    backend: Backend | None = None,
    progress: bool = True,
    stop_after: str | None = None,
    source: str | None = None,
) -> dict[str, Any]:
    """Run (or continue) a tournament into folder ``out``; returns ``summary.json``'s data.

    Args:
        config: the tournament (with ``resume``, the stored one is used; see :func:`prepare`).
        out: the tournament's folder.
        resume: continue the tournament in ``out``; what is on disk is kept, the result is
            the one an uninterrupted run gives.
        backend: where evaluations and races run (default: :class:`SerialBackend`).
        progress: stage messages and progress bars on stderr.
        stop_after: end after this stage (one of :data:`STAGES`; for tests and partial runs).
        source: what error messages call the configuration (default: ``DIR/config.json``).

    Raises:
        UserError: bad configuration, tracks, driver files or folder (one line); a new
            tournament's tracks and entrants are checked before anything is written.
    """
    folder = Path(out)
    if stop_after is not None and stop_after not in STAGES:
        raise ValueError(f"stop_after must be one of {', '.join(STAGES)}")
    if resume:
        config = prepare(config, folder, resume=True)
    where = source or str(folder / CONFIG_FILE)
    ts = load_tracks(config, where)
    check_races(config, ts, where)
    if not resume:
        prepare(config, folder)
    backend = backend if backend is not None else SerialBackend()
    log = _Log(progress)
    timings: dict[str, float] = {}
    previous = _read_json(folder / SUMMARY_FILE) if (folder / SUMMARY_FILE).is_file() else {}

    def timed(name: str, fn: Callable[[], Any]) -> Any:
        log(f"stage {STAGES.index(name) + 1}/{len(STAGES)}: {name}")
        begun = time.perf_counter()
        value = fn()
        timings[name] = time.perf_counter() - begun
        return value

    def stop(name: str) -> bool:
        return stop_after == name

    started = time.perf_counter()
    generalist = timed("generalist", lambda: generalist_stage(config, ts, folder, backend, log))
    drivers: dict[str, Driver] = {GENERALIST: generalist}
    result: dict[str, Any] = {}
    if not stop("generalist"):
        drivers.update(timed("specialists", lambda: specialist_stage(
            config, ts, folder, backend, log, generalist)))
    if stop_after not in ("generalist", "specialists"):
        result["evaluation"] = timed("evaluation", lambda: evaluation_stage(
            config, ts, folder, backend, log, drivers))
    field: list[EntrantSpec] = []
    if stop_after not in ("generalist", "specialists", "evaluation"):
        field = entrants(config, drivers)
        track_results = timed("races", lambda: races_stage(config, ts, folder, backend, log,
                                                           field))
        if not stop("races"):
            result["standings"] = timed("standings", lambda: standings_stage(
                config, ts, folder, log, [e.name for e in field], track_results))
        if stop_after not in ("races", "standings"):
            from tournaments.report import write_report

            # The report shows the summary, which then gains the report's own time.
            _write_json(folder / SUMMARY_FILE, _summary(
                config, folder, ts, backend, timings, previous,
                time.perf_counter() - started, drivers))
            timed("report", lambda: write_report(folder, log=log))
    wall = time.perf_counter() - started
    summary_data = _summary(config, folder, ts, backend, timings, previous, wall, drivers)
    _write_json(folder / SUMMARY_FILE, summary_data)
    log(f"done in {wall:.0f} s; outputs in {folder}")
    return summary_data


def _summary(config: TournamentConfig, folder: Path, ts: TrackSet, backend: Backend,
             timings: Mapping[str, float], previous: Mapping[str, Any], wall: float,
             drivers: Mapping[str, Driver]) -> dict[str, Any]:
    """``summary.json``: timings per stage (summed over resumed sessions), car-steps, claims."""
    seconds = dict(previous.get("stage_seconds", {}))
    for k, v in timings.items():
        seconds[k] = seconds.get(k, 0.0) + v
    car_steps = {"evolution": 0, "evaluation": 0, "races": 0}
    for label in drivers:
        sub = GENERALIST if label == GENERALIST else f"specialists/{label}"
        path = folder / sub / CHECKPOINT
        if path.is_file():
            car_steps["evolution"] += int(load_state(path)["job_car_steps"])
        if (folder / sub / "selection.json").is_file():
            car_steps["evolution"] += int(_read_json(folder / sub / "selection.json")
                                          ["car_steps"])
    if (folder / EVALUATION_FILE).is_file():
        evaluation = _read_json(folder / EVALUATION_FILE)
        car_steps["evaluation"] = int(evaluation["car_steps"])
        claims_data = evaluation["claims"]
    else:
        claims_data = None
    for t in ts.raced:
        path = folder / RACES_DIR / f"{t}.json"
        if path.is_file():
            car_steps["races"] += int(_read_json(path)["car_steps"])
    total = float(sum(seconds.values()))
    return {
        "name": config.name,
        "seed": config.seed,
        "backend": backend.name,
        "workers": backend.workers,
        "wall_seconds": float(previous.get("wall_seconds", 0.0)) + wall,
        "stage_seconds": seconds,
        "car_steps": car_steps,
        "car_steps_per_second": (sum(car_steps.values()) / total) if total > 0 else None,
        "drivers": sorted(drivers),
        "claims": claims_data,
        "outputs": {
            "evaluation": EVALUATION_FILE, "standings": STANDINGS_FILE,
            "standings_md": STANDINGS_MD, "report": REPORT_FILE,
            "drivers": sorted(f"{DRIVERS_DIR}/{n}.json" for n in drivers),
        },
    }


__all__ = [
    "BASELINE",
    "GENERALIST",
    "HISTORY_COLUMNS",
    "STAGES",
    "EvolutionSpec",
    "TrackRacesTask",
    "TrackSet",
    "check_races",
    "claims",
    "entrants",
    "evaluation_stage",
    "generalist_stage",
    "load_tracks",
    "prepare",
    "race_records",
    "race_track",
    "races_stage",
    "run_tournament",
    "specialist_stage",
    "standings_stage",
]
