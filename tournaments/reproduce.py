"""The paper's Table 1, reproduced: every controller row under both start regimes.

Each cell of the table is ``runs`` independent evolution runs (:func:`tournaments.run.evolve`)
of ``generations`` x ``population`` on ``classic`` with ``paper`` scoring; run k of every cell
has seed ``seed + k``. A run lives in ``OUT/runs/ROW/REGIME/seed-K/`` with its own checkpoint,
so an interrupted reproduction resumes run by run: finished runs are skipped, interrupted ones
continue from their last generation. Runs are independent, so ``jobs > 1`` spreads them over a
process pool (:class:`tournaments.backends.ProcessBackend`; each worker runs whole runs,
deterministically; a worker that is killed ends the reproduction with one line, and it
resumes from the runs' checkpoints).

Outputs in ``OUT``: ``table1.md`` (ours beside the paper's, per cell: mean ± standard
deviation over runs and the best run), ``table1.json`` (``{"rows": [{"controller",
"fixed", "randomized", "paper_fixed", "paper_randomized", "runs", ...}]}``), one curve picture
per row (mean over runs of the best fitness per generation, both regimes: the paper's Figures
2, 3, 4, 6, 9, 11, 12) and trace pictures of the best fixed-start driver of each row (Figures
5, 7 and 10 for force field, Newtonian and sensor-based).
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

import tracks as tracks_lib
from tournaments.backends import ProcessBackend
from tournaments.config import (
    MAX_POPULATION,
    MAX_SIGMA0,
    MAX_STEPS,
    generation_genes_problem,
)
from tournaments.errors import UserError
from tournaments.folders import exclusive
from tournaments.run import (
    BEST,
    CHECKPOINT,
    HISTORY,
    SUMMARY,
    Algorithm,
    RunConfig,
    evolve,
    load_checkpoint,
    make_controller,
    read_history,
    resolve_options,
)
from tournaments.stages.common import read_json
from tournaments.table1 import REGIMES, ROW_IDS, ROWS, Row, row
from tournaments.wording import plural
from tracks.atomic import write_text_atomic
from tracks.files import UnreadableFileError, read_limited, strict_json

#: The most runs of one cell (each run is a folder; the paper made 10).
MAX_RUNS = 10_000


@dataclass(frozen=True)
class TableConfig:
    """What a reproduction runs."""

    runs: int = 10
    """Runs per cell (the paper: 10)."""
    generations: int = 100
    """Generations per run (the paper: 100)."""
    population: int = 100
    """Individuals per generation (the paper: 100)."""
    rows: tuple[str, ...] = ROW_IDS
    """Rows to run, by id."""
    regimes: tuple[str, ...] = ("fixed", "random")
    """Regimes to run."""
    algorithm: Algorithm = "paper"
    """``paper`` or ``cmaes`` (rows with integer genes then fall back to ``paper``)."""
    seed: int = 0
    """Run k of every cell has seed ``seed + k``."""
    steps: int = 500
    """Steps of a fitness trial (the paper: 500)."""
    jobs: int = 1
    """Runs at a time (processes)."""
    track: str = "classic"
    """The track (the paper's arena)."""
    sigma0: float = 3.0
    """CMA-ES initial step size in mutation units (see :attr:`RunConfig.sigma0`)."""

    def __post_init__(self) -> None:
        if not 1 <= self.runs <= MAX_RUNS:
            raise ValueError(f"runs must be 1..{MAX_RUNS}, got {self.runs}")
        if self.generations < 1:
            raise ValueError(f"generations must be >= 1, got {self.generations}")
        if not 3 <= self.population <= MAX_POPULATION:  # the bounds of every run's RunConfig
            raise ValueError(f"population must be 3..{MAX_POPULATION}, got {self.population}")
        if not 1 <= self.steps <= MAX_STEPS:
            raise ValueError(f"steps must be 1..{MAX_STEPS}, got {self.steps}")
        if self.jobs < 1:
            raise ValueError(f"jobs must be >= 1, got {self.jobs}")
        if self.seed < 0:
            raise ValueError(f"seed must be >= 0, got {self.seed}")
        if not 0.0 < self.sigma0 <= MAX_SIGMA0:
            raise ValueError(f"sigma0 must be in (0, {MAX_SIGMA0:g}], got {self.sigma0}")
        for r in self.rows:
            row(r)
        if not self.rows or len(set(self.rows)) != len(self.rows):
            raise ValueError("rows: give each row once")
        bad = [r for r in self.regimes if r not in REGIMES]
        if bad or not self.regimes or len(set(self.regimes)) != len(self.regimes):
            raise ValueError(f"regimes: each of {', '.join(REGIMES)} at most once")


def _run_history(path: Path, generations: int) -> np.ndarray:
    """The best fitness of each generation of a finished run, ``(generations,)``.

    Raises:
        ValueError: the history is not that of a finished run, naming the file.
    """
    history = read_history(path)
    if history.shape[0] != generations:
        raise ValueError(f"{path}: holds {history.shape[0]} generations, not the run's "
                         f"{generations}; a damaged run")
    return history[:, 1]


@dataclass(frozen=True)
class RunSpec:
    """One run of the reproduction (plain data, sent to worker processes)."""

    row: str
    """Row id."""
    regime: str
    """``fixed`` or ``random``."""
    index: int
    """Run number within its cell, 0..runs-1."""
    config: RunConfig
    """The run."""
    folder: str
    """The run's folder."""


def cell_algorithm(r: Row, algorithm: Algorithm) -> Algorithm:
    """The algorithm a row runs with: CMA-ES does not apply to integer genes."""
    return "paper" if r.kind == "action-sequence" else algorithm


def run_specs(config: TableConfig, out: str | os.PathLike[str]) -> list[RunSpec]:
    """Every run of the reproduction, slowest rows first (so a pool finishes evenly)."""
    specs = []
    for row_id in config.rows:
        r = row(row_id)
        for regime in config.regimes:
            for k in range(config.runs):
                run = RunConfig(
                    kind=r.kind,
                    options=dict(r.options),
                    tracks=(config.track,),
                    regime="random" if regime == "random" else "fixed",
                    generations=config.generations,
                    population=config.population,
                    seed=config.seed + k,
                    algorithm=cell_algorithm(r, config.algorithm),
                    scoring="paper",
                    steps=config.steps,
                    sigma0=config.sigma0,
                )
                folder = Path(out) / "runs" / row_id / regime / f"seed-{config.seed + k}"
                specs.append(RunSpec(row_id, regime, k, run, str(folder)))
    order = {row_id: i for i, row_id in enumerate(ROW_IDS)}
    # Random starts cost three trials and sensor rows drive longest: start those first.
    specs.sort(key=lambda s: (s.regime != "random", -order[s.row], s.index))
    return specs


#: What a finished run's summary must hold for the table: its numbers.
_SUMMARY_NUMBERS = ("best_fitness", "test_fitness", "wall_seconds")


def _finished(spec: RunSpec) -> dict[str, Any] | None:
    """The run's summary if it has run all its generations with these settings, else None.

    Raises:
        UserError: the summary is damaged (not JSON, not an object, or without the numbers
            the table reads), one line naming the file and what is wrong.
    """
    path = Path(spec.folder) / SUMMARY
    if not path.is_file():
        return None
    damaged = "a damaged run summary (remove it and --resume finishes the run again)"
    try:
        summary = read_json(path)
    except UserError as err:  # read_json names tournament files; this is a run's
        raise UserError(str(err).replace("a damaged tournament file", damaged)) from None
    if not isinstance(summary, dict):
        raise UserError(f"{path}: holds a JSON {type(summary).__name__}, not an object; "
                        f"{damaged}")
    want = spec.config
    same = (
        summary.get("generations") == want.generations
        and summary.get("population") == want.population
        and summary.get("seed") == want.seed
        and summary.get("regime") == want.regime
        and summary.get("algorithm") == want.algorithm
        and summary.get("steps") == want.steps
        and summary.get("sigma0") == (want.sigma0 if want.algorithm == "cmaes" else None)
    )
    if not same:
        return None
    for key in _SUMMARY_NUMBERS:
        value = summary.get(key)
        if key not in summary:
            raise UserError(f"{path}: {key}: missing; {damaged}")
        if (isinstance(value, bool) or not isinstance(value, int | float)
                or not math.isfinite(value)):
            shown = repr(value) if isinstance(value, int | float) else type(value).__name__
            raise UserError(f"{path}: {key}: {shown} is not a finite number; {damaged}")
    return summary


def check_resumable(spec: RunSpec) -> None:
    """A run already in ``spec.folder`` must be the one ``spec`` asks for, or fewer of its
    generations (a resumed run extends them).

    Raises:
        UserError: one line naming the folder and the first setting that differs, or a file
            where the run's folder (or a folder above it, up to ``runs``) should be.
    """
    folder = Path(spec.folder)
    for path in (folder, *folder.parents[:3]):  # seed-K, REGIME, ROW, runs
        if path.exists() and not path.is_dir():
            raise UserError(f"{path}: not a folder, where the reproduction keeps its runs; "
                            "move it away or reproduce into another --out")
    if not (folder / CHECKPOINT).is_file():
        return
    try:
        stored, _ = load_checkpoint(spec.folder)
    except ValueError as err:
        raise UserError(str(err)) from None
    want = spec.config
    want = resolve_options(want, [tracks_lib.load(name) for name in want.tracks])
    for name in (f.name for f in dataclasses.fields(RunConfig)):
        have, asked = getattr(stored, name), getattr(want, name)
        if name == "generations" and have > asked:
            raise UserError(f"{spec.folder}: the run has {have} generations, more than the "
                            f"{asked} asked for; give the settings the reproduction was made "
                            "with, or reproduce into another --out")
        if name != "generations" and have != asked:
            raise UserError(f"{spec.folder}: the run was made with {name} {have!r}, not "
                            f"{asked!r}; give the settings the reproduction was made with, or "
                            "reproduce into another --out")


def run_one(spec: RunSpec) -> dict[str, Any]:
    """Run (or finish, or skip) one run; returns its summary (picklable, for worker processes)."""
    done = _finished(spec)
    if done is not None:
        return done
    resume = (Path(spec.folder) / CHECKPOINT).is_file()
    return evolve(spec.config, spec.folder, resume=resume, progress=False)


def _execute(
    specs: Sequence[RunSpec],
    jobs: int,
    log: Callable[[str], None],
    finished: dict[tuple[str, str, int], dict[str, Any]],
) -> dict[tuple[str, str, int], dict[str, Any]]:
    """Run the specs not in ``finished`` (the summaries of runs already done, by key)."""
    results = dict(finished)
    todo = [s for s in specs if (s.row, s.regime, s.index) not in results]
    if results:
        log(f"{len(results)} of {plural(len(specs), 'run')} already finished; {len(todo)} to go")
    started = time.perf_counter()

    def report(spec: RunSpec, summary: dict[str, Any]) -> None:
        results[(spec.row, spec.regime, spec.index)] = summary
        count = len(results)
        log(
            f"[{count}/{len(specs)}] {spec.row} {spec.regime} seed {spec.config.seed}: "
            f"best {summary['best_fitness']:.2f} ({summary['wall_seconds']:.0f} s; "
            f"{time.perf_counter() - started:.0f} s so far)"
        )

    if jobs <= 1 or len(todo) <= 1:
        for spec in todo:
            report(spec, run_one(spec))
        return results
    backend = ProcessBackend(jobs=min(jobs, len(todo)), option=f"--jobs {jobs}")
    with backend:
        for i, summary in backend.imap_unordered(run_one, todo):
            report(todo[i], summary)
    return results


def _stats(values: Sequence[float]) -> dict[str, float]:
    a = np.asarray(values, dtype=np.float64)
    return {
        "mean": float(a.mean()),
        "std": float(a.std(ddof=1)) if a.size > 1 else math.nan,  # one run: no spread
        "best": float(a.max()),
        "worst": float(a.min()),
    }


def table(
    config: TableConfig, results: dict[tuple[str, str, int], dict[str, Any]]
) -> dict[str, Any]:
    """``table1.json``'s content from the runs' summaries."""
    rows = []
    for row_id in config.rows:
        r = row(row_id)
        entry: dict[str, Any] = {
            "controller": r.id,
            "label": r.label,
            "kind": r.kind,
            "options": dict(r.options),
            "algorithm": cell_algorithm(r, config.algorithm),
        }
        for regime in config.regimes:
            column = REGIMES[regime]
            best = [results[(r.id, regime, k)]["best_fitness"] for k in range(config.runs)]
            test = [results[(r.id, regime, k)]["test_fitness"] for k in range(config.runs)]
            stats = _stats(best)
            entry[column] = stats["mean"]
            entry[f"{column}_std"] = None if math.isnan(stats["std"]) else stats["std"]
            entry[f"{column}_best"] = stats["best"]
            entry[f"{column}_worst"] = stats["worst"]
            entry[f"{column}_test"] = _stats(test)["mean"]
            entry[f"{column}_runs"] = best
        entry["paper_fixed"] = r.paper_fixed
        entry["paper_randomized"] = r.paper_randomized
        entry["runs"] = config.runs
        rows.append(entry)
    return {
        "rows": rows,
        "runs": config.runs,
        "generations": config.generations,
        "population": config.population,
        "steps": config.steps,
        "algorithm": config.algorithm,
        "seeds": [config.seed + k for k in range(config.runs)],
        "test_trials": max(int(s.get("test_trials", 1)) for s in results.values()),
        "track": config.track,
        "scoring": "paper",
        **({"sigma0": config.sigma0} if config.algorithm == "cmaes" else {}),
    }


def markdown(data: dict[str, Any]) -> str:
    """``table1.md``: ours (mean ± std over runs, best run in brackets) beside the paper's."""
    regimes = [c for c in ("fixed", "randomized") if any(c in r for r in data["rows"])]
    trials = data.get("test_trials", 100)
    header = ["Controller"]
    for column in regimes:
        header += [f"{column.capitalize()}: ours", f"{column.capitalize()}: paper"]
        if column == "randomized":
            header.insert(-1, f"Randomized: ours, {trials} fresh starts")
    lines = [
        f"Table 1 reproduced: mean best fitness of {plural(int(data['runs']), 'run')} of "
        f"{data['generations']} generations x {data['population']} individuals on "
        f"{data['track']} ({data['steps']} steps, {data['scoring']} scoring, algorithm "
        f"{data['algorithm']}"
        + (f", initial step {data['sigma0']:g} mutations" if "sigma0" in data else "")
        + "). Ours: mean ± standard deviation over runs [best run]"
        + (f"; fresh starts: each run's best driver driven again from {trials} new random "
           "starts, the mean over runs, without the luck of the 3 starts it was selected on"
           if "randomized" in regimes else "")
        + ".",
        "",
        "| " + " | ".join(header) + " |",
        "|" + "|".join(["---"] + ["---:"] * (len(header) - 1)) + "|",
    ]
    for r in data["rows"]:
        label = r["label"] + (" (paper algorithm)" if r["algorithm"] != data["algorithm"] else "")
        cells = [label]
        for column in regimes:
            std = r[column + "_std"]
            spread = "n/a" if std is None else f"{std:.2f}"
            ours = f"{r[column]:.2f} ± {spread} [{r[column + '_best']:.2f}]"
            cells += [ours, f"{r['paper_' + column]:.2f}"]
            if column == "randomized":
                cells.insert(-1, f"{r['randomized_test']:.2f}")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _pictures(
    config: TableConfig,
    specs: Sequence[RunSpec],
    results: dict[tuple[str, str, int], dict[str, Any]],
    out: Path,
) -> list[Path]:
    import agents
    import tracks
    from tournaments import plots
    from tournaments.evaluate import trace

    track = tracks.load(config.track)
    written = []
    folders = {(s.row, s.regime, s.index): Path(s.folder) for s in specs}
    for row_id in config.rows:
        r = row(row_id)
        curves = {}
        reference = {}
        for regime in config.regimes:
            histories = [
                _run_history(folders[(r.id, regime, k)] / HISTORY, config.generations)
                for k in range(config.runs)
            ]
            name = "fixed starts" if regime == "fixed" else "random starts"
            curves[name] = np.stack(histories)
            reference[name] = r.paper_fixed if regime == "fixed" else r.paper_randomized
        path = out / f"figure{r.figure}-{r.id}.png"
        title = f"{r.label}: best fitness, mean of {plural(config.runs, 'run')} (dashed: the paper)"
        written.append(plots.curves_plot(curves, path, title=title, reference=reference))
        regime = "fixed" if "fixed" in config.regimes else config.regimes[0]
        scores = [results[(r.id, regime, k)]["best_fitness"] for k in range(config.runs)]
        k_best = int(np.argmax(scores))
        driver = agents.load_driver(folders[(r.id, regime, k_best)] / BEST)
        run_config = next(
            s.config for s in specs if (s.row, s.regime, s.index) == (r.id, regime, k_best)
        )
        shown = trace(
            driver.controller,
            driver.genome,
            track,
            trials=1,
            start=run_config.regime,
            steps=config.steps,
            scoring="paper",
            rng=np.random.default_rng(config.seed),
        )
        stem = f"figure{r.trace_figure}-trace-{r.id}" if r.trace_figure else f"trace-{r.id}"
        written.append(
            plots.trace_picture(
                track,
                shown.xy,
                out / f"{stem}.png",
                title=f"{r.label}, {regime} starts, seed {run_config.seed}: "
                f"progress {float(shown.progress[0]):.2f}",
            )
        )
    return written


#: The file of a reproduction's settings (its :class:`TableConfig` but ``jobs``), which
#: ``--resume`` reads back.
SETTINGS_FILE = "settings.json"
#: The reproduced table, as a script reads it and as a person does.
TABLE_JSON, TABLE_MD = "table1.json", "table1.md"
#: Settings a resumed reproduction may change: more generations extend its runs.
RESUME_MAY_CHANGE = ("generations", "jobs")


def _settings(config: TableConfig) -> dict[str, Any]:
    return {f.name: list(v) if isinstance(v := getattr(config, f.name), tuple) else v
            for f in dataclasses.fields(config) if f.name != "jobs"}


def saved_settings(folder: str | os.PathLike[str]) -> TableConfig | None:
    """The settings a reproduction in ``folder`` was started with (``jobs`` 1), or None where it
    kept none (an older one).

    Raises:
        UserError: the settings file is damaged, naming it.
    """
    path = Path(folder) / SETTINGS_FILE
    if not path.exists():
        return None
    damaged = "a damaged reproduction file (remove it and give every option again)"
    try:
        doc = strict_json(read_limited(path, "settings file", 1_000_000).decode("utf-8"))
        if not isinstance(doc, dict):
            raise ValueError(f"holds a JSON {type(doc).__name__}, not an object")
        values: dict[str, Any] = {}
        for name, default in _settings(TableConfig()).items():
            value = doc.get(name)
            kind = (int, float) if isinstance(default, float) else type(default)
            if (not isinstance(value, kind) or isinstance(value, bool)
                    or (isinstance(value, list) and not all(isinstance(v, str) for v in value))):
                what = {int: "a whole number", float: "a number", str: "a text"}.get(
                    type(default), "a list of texts")
                raise ValueError(f"{name}: missing or not {what}")
            values[name] = tuple(value) if isinstance(value, list) else value
        config = TableConfig(**values)
        if config.algorithm not in ("paper", "cmaes"):
            raise ValueError(f"algorithm: {config.algorithm!r} is neither paper nor cmaes")
    except (UnreadableFileError, OSError, UnicodeDecodeError) as err:
        raise UserError(f"{path}: cannot be read ({err})") from None
    except (ValueError, TypeError) as err:  # not JSON, or not the settings of a table
        raise UserError(f"{path}: {' '.join(str(err).split())}; {damaged}") from None
    return config


def settings_of_runs(folder: str | os.PathLike[str]) -> TableConfig | None:
    """What ``folder/runs`` shows of a reproduction that kept no settings (one started before
    they were kept): its rows, regimes, runs and first seed from its run folders
    (``runs/ROW/REGIME/seed-K``), the other settings the defaults; None where it holds no run.
    """
    runs = Path(folder) / "runs"
    rows = tuple(r for r in ROW_IDS if (runs / r).is_dir())
    regimes = tuple(g for g in REGIMES if any((runs / r / g).is_dir() for r in rows))
    seeds = sorted(int(p.name[5:]) for r in rows for g in regimes if (runs / r / g).is_dir()
                   for p in (runs / r / g).iterdir()
                   if p.is_dir() and p.name.startswith("seed-") and p.name[5:].isdigit())
    if not seeds:
        return None
    runs_count = min(seeds[-1] - seeds[0] + 1, MAX_RUNS)
    return TableConfig(rows=rows, regimes=regimes, runs=runs_count, seed=seeds[0])


def _shown(value: Any) -> str:
    """A setting as the command line writes it (``sensor-based,no-aim-sensor``, ``3``)."""
    if isinstance(value, list):
        return ",".join(value)
    return f"{value:g}" if isinstance(value, float) else str(value)


def _check_settings(config: TableConfig, folder: Path) -> None:
    """Refuse to resume the reproduction in ``folder`` with other settings than it was started
    with (but :data:`RESUME_MAY_CHANGE`)."""
    saved_config = saved_settings(folder)
    if saved_config is None:
        return
    saved = _settings(saved_config)
    for name, value in _settings(config).items():
        if name not in RESUME_MAY_CHANGE and saved[name] != value:
            raise UserError(f"{folder}: the reproduction there was started with {name} "
                            f"{_shown(saved[name])}, not {_shown(value)}; leave --{name} out "
                            "to keep it, or reproduce into another --out")


def reproduce_table1(
    config: TableConfig,
    out: str | os.PathLike[str],
    *,
    resume: bool = False,
    log: Callable[[str], None] = print,
) -> dict[str, Any]:
    """Run every cell of Table 1 and write the table, curves and traces into ``out``.

    Args:
        config: what to run.
        out: the output folder.
        resume: reuse the runs already in ``out`` (finished ones are skipped, interrupted
            ones continue), which must hold them; without it, ``out`` must not hold runs
            yet.
        log: where progress lines go.

    Returns:
        The content of ``table1.json``.

    Raises:
        FileExistsError: ``out`` holds runs and ``resume`` is off.
        UserError: ``resume`` and ``out`` holds no runs (``out/runs`` is missing).
        UserError: a new reproduction in a folder that holds other files, or another
            process writing to ``out`` (:mod:`tournaments.folders`).
        UserError: a run in ``out`` was made with other settings (:func:`check_resumable`),
            or, with ``resume``, the reproduction was started with other settings than
            ``config`` (but :data:`RESUME_MAY_CHANGE`; kept in :data:`SETTINGS_FILE`).
    """
    folder = Path(out)
    if not resume and (folder / "runs").exists():
        raise FileExistsError(f"{folder}: already holds runs; add --resume to continue them")
    if resume and not (folder / "runs").exists():  # as evolve's and tournament's --resume
        if folder.exists() and not folder.is_dir():
            raise UserError(f"{folder}: not a folder; choose another --out")
        raise UserError(f"{folder}: no run to resume (runs missing; is the folder right?)")
    with exclusive(folder, None if resume else ("runs", "reproduction")):  # one at a time
        if resume:
            _check_settings(config, folder)
        return _reproduce(config, folder, log)


def _check_genes(config: TableConfig, specs: Sequence[RunSpec]) -> None:
    """Refuse, before any run starts, a reproduction one of whose runs would hold more genes
    a generation than :data:`tournaments.config.MAX_GENERATION_GENES`.

    Raises:
        UserError: naming the row, ``--population`` and the figure.
    """
    track = [tracks_lib.load(config.track)]
    for spec in specs:
        controller = make_controller(resolve_options(spec.config, track))
        problem = generation_genes_problem(config.population, controller.genome_size,
                                           spec.config.algorithm)
        if problem is not None:
            raise UserError(f"racearena reproduce: row {spec.row} ({controller.kind}, "
                            f"--steps {config.steps}): --population {config.population}: "
                            f"{problem}")


def _reproduce(config: TableConfig, folder: Path, log: Callable[[str], None]) -> dict[str, Any]:
    """The runs, table and pictures of :func:`reproduce_table1` into ``folder`` (locked)."""
    specs = run_specs(config, folder)
    _check_genes(config, specs)
    finished: dict[tuple[str, str, int], dict[str, Any]] = {}
    for spec in specs:  # every run's files checked before anything runs or is logged
        check_resumable(spec)
        done = _finished(spec)
        if done is not None:
            finished[(spec.row, spec.regime, spec.index)] = done
    # Kept once the runs there agree with them, and with the runs, never alone.
    (folder / "runs").mkdir(exist_ok=True)
    write_text_atomic(folder / SETTINGS_FILE, json.dumps(_settings(config), indent=2) + "\n")
    log(
        f"Table 1: {plural(len(config.rows), 'row')} x {plural(len(config.regimes), 'regime')} "
        f"x {plural(config.runs, 'run')} = {plural(len(specs), 'run')} of {config.generations} x "
        f"{config.population}, {config.jobs} at a time"
    )
    results = _execute(specs, config.jobs, log, finished)
    data = table(config, results)
    write_text_atomic(folder / TABLE_JSON, json.dumps(data, indent=2) + "\n")
    write_text_atomic(folder / TABLE_MD, markdown(data))
    for path in _pictures(config, specs, results, folder):
        log(f"wrote {path}")
    log(f"wrote {folder / TABLE_MD} and {folder / TABLE_JSON}")
    return data


__all__ = [
    "REGIMES",
    "ROWS",
    "ROW_IDS",
    "Row",
    "RunSpec",
    "TableConfig",
    "check_resumable",
    "markdown",
    "reproduce_table1",
    "row",
    "run_one",
    "run_specs",
    "saved_settings",
    "settings_of_runs",
    "table",
]
