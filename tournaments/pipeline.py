"""A tournament, stage by stage: generalist -> specialists -> evaluation -> races -> standings
-> report, each stage checkpointed in the tournament's folder.

Stages (``docs/tournaments.md`` has the details):

1. **Generalist**: sensor drivers, wall sensors frozen, fitness = mean laps over the training
   tracks in use (progress / checkpoints per lap, so every track weighs the same), random
   starts, ``gates`` scoring; tracks added one by one (``incremental``) or all at once.
2. **Specialists**: per training track, evolution on that track alone from the generalist with
   the sensors evolving; and from-scratch specialists with the same stage-2 budget as the
   control (the specialists also inherit the generalist's run).
   Evolutions run in lock step, one evaluation task per run and generation.
3. **Evaluation**: every driver on every track, common random starts ->
   ``evaluation.json`` (laps).
4. **Races**: per track, a solo qualifying lap sets the grid, then the heats of the schedule
   (:mod:`tournaments.schedule`) with collisions, one task per track.
5. **Standings**: ratings and points (:mod:`tournaments.ratings`) -> ``standings.json/.md``.
6. **Report**: ``report.html`` (:mod:`tournaments.report`).

The stages live in :mod:`tournaments.stages`; this module runs them in order.

Checkpoints: every evolution writes its strategy state after every generation; each driver
file, evaluation of a driver and track of races is written once done (atomically). A resumed
tournament skips what is on disk and continues the rest, and since every random draw comes
from ``seeded_rng((seed, stage tag, run, generation))`` (:mod:`tracks.seeds`) the result is the
same, bit for bit, whether it was interrupted or not and on whatever backend.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import tracks as tracks_lib
from agents.base import Driver
from agents.files import MAX_FILE_BYTES as MAX_INPUT_BYTES  # drivers: the largest inputs
from tournaments import config as config_lib
from tournaments import warmup
from tournaments.backends import Backend, ProcessBackend, SerialBackend
from tournaments.cli import package_version, stops_held
from tournaments.config import TournamentConfig
from tournaments.errors import UserError
from tournaments.evolution import state_scalar
from tournaments.folders import check_new, exclusive
from tournaments.qualifying import EntrantSpec
from tournaments.stages import STAGES
from tournaments.stages.common import (
    BASELINE,
    CHECKPOINT,
    CONFIG_FILE,
    DRIVERS_DIR,
    EVALUATION_FILE,
    GENERALIST,
    INPUTS_FILE,
    RACES_DIR,
    REPORT_FILE,
    SELECTION,
    STAGE_HISTORY_COLUMNS,
    STANDINGS_FILE,
    STANDINGS_MD,
    SUMMARY_FILE,
    Log,
    TrackSet,
    load_tracks,
    read_json,
    write_json,
)
from tournaments.stages.evaluation import claims, evaluation_stage
from tournaments.stages.evolution import (
    EvolutionSpec,
    generalist_stage,
    read_checkpoint,
    specialist_stage,
)
from tournaments.stages.races import (
    TrackRacesTask,
    check_races,
    entrant_sources,
    entrants,
    race_records,
    race_track,
    races_stage,
    saved_scoring_warning,
    standings_stage,
)
from tracks.files import UnreadableFileError, read_limited


def input_files(config: TournamentConfig) -> list[tuple[str, str]]:
    """The files a tournament reads besides its folder: ``(field, path)`` of every track given
    as a file (not a bundled name) and every saved driver of ``races.drivers``."""
    fields = [(f"tracks.training[{i}]", t) for i, t in enumerate(config.tracks.training)]
    fields += [(f"tracks.heldout[{i}]", t) for i, t in enumerate(config.tracks.heldout)]
    fields += [(f"races.tracks[{i}]", t) for i, t in enumerate(config.races.tracks)]
    fields = [(f, t) for f, t in fields if tracks_lib.names_a_file(t)]
    return fields + [(f"races.drivers[{i}]", d) for i, d in enumerate(config.races.drivers)]


def _fingerprints(config: TournamentConfig) -> dict[str, str]:
    """SHA-256 of each of :func:`input_files`, by path (a file that cannot be read: empty)."""
    out = {}
    for _, path in input_files(config):
        try:  # a file replaced by a pipe or a device is unreadable, not waited on
            out[path] = hashlib.sha256(read_limited(path, "file", MAX_INPUT_BYTES)).hexdigest()
        except UnreadableFileError:
            out[path] = ""
    return out


def config_fingerprint(config: TournamentConfig) -> str:
    """SHA-256 (hex) of the canonical text of ``config``'s ``config.json`` (its JSON with
    sorted keys and no spaces), so that a changed value changes it and a changed layout of
    the file does not."""
    text = json.dumps(config.to_json(), sort_keys=True, separators=(",", ":"),
                      ensure_ascii=False, allow_nan=False)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def _inputs_record(config: TournamentConfig, device: str) -> dict[str, Any]:
    """``inputs.json``: the SHA-256 of the input files (``sha256``, :func:`_fingerprints`)
    and of the configuration (``config_sha256``, :func:`config_fingerprint`), and where the
    evolutions' and evaluation's trials run (``device``: ``cpu`` or ``cuda``)."""
    return {"sha256": _fingerprints(config), "config_sha256": config_fingerprint(config),
            "device": device}


def _check_device(folder: Path, device: str, command_line: bool) -> None:
    """A resumed tournament's trials run where it started them (the CUDA device rounds
    otherwise than the CPU: a tournament continued on the other would be neither's); a folder
    whose ``inputs.json`` predates the record is not checked.

    Raises:
        UserError: it started on the other device.
    """
    started = read_json(folder / INPUTS_FILE, sha256=dict).get("device")
    if started is None or started == device:
        return
    if started not in ("cpu", "cuda"):
        raise UserError(f"{folder / INPUTS_FILE}: device: {started!r} is neither 'cpu' nor "
                        "'cuda'; a damaged tournament file")
    how = ("--backend cuda" if started == "cuda" else "a CPU backend (serial, process or ray)")
    if not command_line:
        how = ("a backend on the CUDA device (CudaBackend)" if started == "cuda"
               else "a CPU backend (SerialBackend, ProcessBackend or RayBackend)")
    raise UserError(f"{folder}: the tournament started on the {started.upper()} and would go "
                    f"on on the {device.upper()}, which rounds otherwise: resume it with "
                    f"{how} (the same seed gives the same tournament only on one), or start a "
                    "new tournament")


def _check_inputs(config: TournamentConfig, folder: Path) -> None:
    """A resumed tournament runs the configuration and reads the files it started with, or it
    says which changed (a folder whose ``inputs.json`` predates the configuration's SHA-256
    has its files checked only).

    Raises:
        UserError: ``config.json`` or a track or driver file differs from the one the
            tournament started with.
    """
    path = folder / INPUTS_FILE
    if not path.is_file():  # recorded anew, with a warning, by run_tournament
        return
    record = read_json(path, sha256=dict)
    recorded = record.get("config_sha256")
    if recorded is not None and not isinstance(recorded, str):
        raise UserError(f"{path}: config_sha256: {type(recorded).__name__} is not the type it "
                        "holds; a damaged tournament file")
    if recorded is not None and recorded != config_fingerprint(config):
        raise UserError(f"{folder / CONFIG_FILE}: differs from the configuration the "
                        f"tournament started with (its SHA-256 in {INPUTS_FILE}); a resumed "
                        "tournament runs the configuration it started with (restore the "
                        "file, or start a new tournament with the new configuration)")
    started = record["sha256"]
    now = _fingerprints(config)
    for field, file in input_files(config):
        if file in started and started[file] != now.get(file):
            what = "is gone or unreadable" if not now.get(file) else "has changed"
            raise UserError(f"{folder / CONFIG_FILE}: {field}: {file} {what} since the "
                            "tournament started; a resumed tournament must read the same "
                            "files (restore it, or start a new tournament)")


def prepare(config: TournamentConfig, out: str | os.PathLike[str], *, resume: bool = False,
            command_line: bool = False, device: str = "cpu") -> TournamentConfig:
    """The config to run in folder ``out``: written there for a new tournament; for a resumed
    one read from there (and ``config``, when given, must agree with it). A new tournament
    records the SHA-256 of its configuration and of the track and driver files it reads
    (``inputs.json``); a resumed one checks them. With ``command_line`` the messages speak of
    ``racearena tournament``'s options (``--resume DIR``, ``--out``), else of
    :func:`run_tournament`'s arguments.

    Raises:
        UserError: a new tournament in a folder that holds one or other files, a resumed one
            without it, a resumed one with a different configuration, or one whose
            ``config.json`` or input files changed.
    """
    folder = Path(out)
    path = folder / CONFIG_FILE
    if resume:
        if folder.exists() and not folder.is_dir():
            raise UserError(f"{folder}: not a folder, so it holds no tournament to resume")
        if not path.is_file():
            raise UserError(f"{folder}: no tournament to resume ({CONFIG_FILE} missing)")
        try:
            stored = config_lib.from_data(read_json(path), str(path))
        except ValueError as err:
            raise UserError(" ".join(str(err).splitlines())) from None
        _check_inputs(stored, folder)
        return stored
    check_new(folder, CONFIG_FILE, "tournament", python=not command_line)
    folder.mkdir(parents=True, exist_ok=True)
    # The config first: a folder stopped between the two is resumed (and its inputs recorded
    # then, by run_tournament), where inputs.json alone would make it neither new nor
    # resumable.
    write_json(path, config.to_json())
    write_json(folder / INPUTS_FILE, _inputs_record(config, device))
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
    command_line: bool = False,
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
        command_line: word the folder's messages for ``racearena tournament`` (``--resume
            DIR``, ``--out``) instead of for this call (``resume=True``, the output folder).

    Raises:
        UserError: bad configuration, tracks, driver files or folder (one line); a new
            tournament's tracks and entrants are checked before anything is written.
    """
    folder = Path(out)
    if stop_after is not None and stop_after not in STAGES:
        raise ValueError(f"stop_after must be one of {', '.join(STAGES)}")
    if resume:
        config = prepare(config, folder, resume=True)
    else:
        # before the tracks are read: at once
        check_new(folder, CONFIG_FILE, "tournament", python=not command_line)
    where = source or str(folder / CONFIG_FILE)
    ts = load_tracks(config, where)
    check_races(config, ts, where)
    for warning in ts.warnings:
        Log(progress).warning(f"racearena tournament: warning: {warning}")
    new = None if resume else (CONFIG_FILE, "tournament")
    backend = backend or SerialBackend()
    with exclusive(folder, new, python=not command_line):  # one at a time
        if not resume:
            prepare(config, folder, command_line=command_line, device=backend.device)
        elif not (folder / INPUTS_FILE).is_file():  # stopped before it was written, or lost
            Log(progress).warning(
                f"racearena tournament: warning: {folder / INPUTS_FILE}: missing, so whether "
                f"{CONFIG_FILE} and the track and driver files changed since the tournament "
                "started cannot be told; it goes on with them as they are now, recorded anew")
            write_json(folder / INPUTS_FILE, _inputs_record(config, backend.device))
        else:
            _check_device(folder, backend.device, command_line)
        return _run_stages(config, folder, ts, backend, progress, stop_after)


def _run_stages(config: TournamentConfig, folder: Path, ts: TrackSet, backend: Backend,
                progress: bool, stop_after: str | None) -> dict[str, Any]:
    """The stages of :func:`run_tournament` into ``folder`` (prepared and locked)."""
    log = Log(progress)
    # Each stage's time, summed over the sessions that computed its results
    # (:func:`_stage_seconds`); summary.json is rewritten after every stage and interruption.
    before = dict(_previous_summary(folder / SUMMARY_FILE).get("stage_seconds", {}))
    complete = _complete_stages(config, ts, folder)
    session: dict[str, float] = {}  # this session's seconds of each stage it ran

    def summary() -> dict[str, Any]:
        return _summary(config, folder, ts, backend, _stage_seconds(before, session, complete))

    drivers: dict[str, Driver] = {}
    started = time.perf_counter()

    def timed(name: str, fn: Callable[[], Any]) -> Any:
        log(f"stage {STAGES.index(name) + 1}/{len(STAGES)}: {name}")
        begun = time.perf_counter()
        try:
            value = fn()
            session[name] = time.perf_counter() - begun  # one store: counted once, or not yet
            write_json(folder / SUMMARY_FILE, summary())
        except BaseException:
            # An interrupted stage keeps what it wrote, and the time it took to write it; a
            # stage stopped after it ended, before its summary was written, its whole time.
            if name not in REDONE and name not in session:
                session[name] = time.perf_counter() - begun
            if name in session:
                with stops_held(), contextlib.suppress(UserError, OSError):
                    write_json(folder / SUMMARY_FILE, summary())  # the stop is what is told
            raise
        return value

    def stop(name: str) -> bool:
        return stop_after == name

    warning = saved_scoring_warning(config)
    if warning is not None:
        log.warning(warning)
    racing = stop_after not in ("generalist", "specialists", "evaluation")
    note = warmup.first_run_note("trials_kernel", *(("step_kernel",) if racing else ()))
    if note is not None:
        log(note)
    compiling = None  # the races' kernels, compiled meanwhile in another process
    if racing and isinstance(backend, (SerialBackend, ProcessBackend)) and any(
            not (folder / RACES_DIR / f"{t}.json").is_file() for t in ts.raced):
        compiling = warmup.start(_races_warmup(config, ts))
    try:
        generalist = timed("generalist",
                           lambda: generalist_stage(config, ts, folder, backend, log))
        drivers[GENERALIST] = generalist
        result: dict[str, Any] = {}
        if not stop("generalist"):
            drivers.update(timed("specialists", lambda: specialist_stage(
                config, ts, folder, backend, log, generalist)))
        if stop_after not in ("generalist", "specialists"):
            result["evaluation"] = timed("evaluation", lambda: evaluation_stage(
                config, ts, folder, backend, log, drivers))
        field: list[EntrantSpec] = []
        if racing:
            field = entrants(config, drivers)
            sources = entrant_sources(config, drivers)

            def races() -> list[dict[str, Any]]:
                warmup.finish(compiling, log=log)  # waiting for the kernels is the races'
                return races_stage(config, ts, folder, backend, log, field, sources)

            track_results = timed("races", races)
            if not stop("races"):
                result["standings"] = timed("standings", lambda: standings_stage(
                    config, ts, folder, log, [e.name for e in field], track_results,
                    sources))
            if stop_after not in ("races", "standings"):
                from tournaments.report import write_report

                # The report shows the summary written after the standings, which then gains
                # the report's own time.
                timed("report", lambda: write_report(folder, log=log))
    finally:
        warmup.stop(compiling)
    summary_data = summary()
    write_json(folder / SUMMARY_FILE, summary_data)
    log(f"done in {time.perf_counter() - started:.0f} s; outputs in {folder}")
    return summary_data


#: Stages computed again by every session (from the results of the others), whose time is
#: that of their last computation.
REDONE = ("standings", "report")


def _specialist_labels(config: TournamentConfig, ts: TrackSet) -> list[str]:
    """The drivers of the specialists stage: ``specialist-<track>`` (and ``scratch-<track>``)
    of every training track."""
    return [f"{kind}-{t}" for t in ts.training
            for kind in ("specialist", *(("scratch",) if config.specialists.scratch else ()))]


def _complete_stages(config: TournamentConfig, ts: TrackSet, folder: Path) -> set[str]:
    """The stages of :data:`STAGES` but :data:`REDONE` whose results are all in ``folder``:
    a session passes over them and adds nothing to their time."""
    done = set()
    labels = _specialist_labels(config, ts)
    if (folder / DRIVERS_DIR / f"{GENERALIST}.json").is_file():
        done.add("generalist")
    if all((folder / DRIVERS_DIR / f"{n}.json").is_file() for n in labels):
        done.add("specialists")
    if (folder / EVALUATION_FILE).is_file():
        done.add("evaluation")
    if all((folder / RACES_DIR / f"{t}.json").is_file() for t in ts.raced):
        done.add("races")
    return done


def _stage_seconds(before: Mapping[str, float], session: Mapping[str, float],
                   complete: set[str]) -> dict[str, float]:
    """The stages' times summed over sessions: ``before`` (the earlier sessions') with this
    session's ``session`` seconds of each stage added, nothing for a stage complete before the
    session began, in place of the earlier time for a :data:`REDONE` stage."""
    seconds = dict(before)
    for name, spent in session.items():
        if name in REDONE:
            seconds[name] = spent
        elif name not in complete:
            seconds[name] = before.get(name, 0.0) + spent
    return seconds


def _races_warmup(config: TournamentConfig, ts: TrackSet) -> dict[str, Any]:
    """The races of :func:`tournaments.warmup.start`: the first raced track, the tournament's
    controller options and race settings."""
    r = config.races
    return {"track": ts.entry(ts.raced[0]), "options": dict(config.driver),
            "baseline": r.baseline, "grids": list(r.grids), "collisions": r.collisions,
            "scoring": config.scoring, "record": config.report.replays}


def _previous_summary(path: Path) -> dict[str, Any]:
    """The timings of the sessions before this one (``{}`` for a new tournament).

    Raises:
        UserError: a damaged ``summary.json``, naming it.
    """
    if not path.is_file():
        return {}
    doc: dict[str, Any] = read_json(path, wall_seconds=(int, float), stage_seconds=dict)
    times = [doc["wall_seconds"], *doc["stage_seconds"].values()]
    if not all(isinstance(v, int | float) and not isinstance(v, bool) and 0 <= v < 1e12
               for v in times):
        raise UserError(f"{path}: stage_seconds: not times in seconds; a damaged tournament file")
    return doc


def _summary(config: TournamentConfig, folder: Path, ts: TrackSet, backend: Backend,
             seconds: Mapping[str, float]) -> dict[str, Any]:
    """``summary.json``: time per stage (summed over sessions, :func:`_stage_seconds`) and in all,
    car-steps, claims, the main result files in the folder and whether they are all there
    (``complete``: false after ``--stop-after`` or an interruption), all read from the folder
    (a session that stops early leaves the summary of a later stage as it was)."""
    drivers = [n for n in (GENERALIST, *_specialist_labels(config, ts))
               if (folder / DRIVERS_DIR / f"{n}.json").is_file()]
    car_steps = {"evolution": 0, "evaluation": 0, "races": 0}
    for label in drivers:
        sub = GENERALIST if label == GENERALIST else f"specialists/{label}"
        path, selection = folder / sub / CHECKPOINT, folder / sub / SELECTION
        for needed in (path, selection):  # the run's car-steps are counted from them
            if not needed.is_file():
                raise UserError(f"{needed}: missing, though {DRIVERS_DIR}/{label}.json is "
                                "there; a damaged tournament file")
        state = read_checkpoint(path)
        try:
            car_steps["evolution"] += state_scalar(state, "job_car_steps", int)
        except KeyError:
            raise UserError(f"{path}: not a readable checkpoint (the field "
                            "'job_car_steps' is missing)") from None
        except ValueError as err:
            raise UserError(f"{path}: not a readable checkpoint ({err})") from None
        car_steps["evolution"] += read_json(selection, car_steps=int)["car_steps"]
    if (folder / EVALUATION_FILE).is_file():
        evaluation = read_json(folder / EVALUATION_FILE, car_steps=int, claims=dict)
        car_steps["evaluation"] = evaluation["car_steps"]
        claims_data = evaluation["claims"]
    else:
        claims_data = None
    for t in ts.raced:
        path = folder / RACES_DIR / f"{t}.json"
        if path.is_file():
            car_steps["races"] += read_json(path, car_steps=int)["car_steps"]
    total = float(sum(seconds.values()))
    files = {"evaluation": EVALUATION_FILE, "standings": STANDINGS_FILE,
             "standings_md": STANDINGS_MD, "report": REPORT_FILE}
    written = {key: name for key, name in files.items() if (folder / name).is_file()}
    return {
        "name": config.name,
        "complete": written == files,
        "seed": config.seed,
        "backend": backend.name,
        "workers": backend.workers,
        "racearena": package_version(),
        "wall_seconds": total,
        "stage_seconds": dict(seconds),
        "car_steps": car_steps,
        "car_steps_per_second": (sum(car_steps.values()) / total) if total > 0 else None,
        "drivers": sorted(drivers),
        "claims": claims_data,
        "outputs": {  # the main result files written so far
            **written, "drivers": sorted(f"{DRIVERS_DIR}/{n}.json" for n in drivers),
        },
    }


__all__ = [
    "BASELINE",
    "GENERALIST",
    "STAGES",
    "STAGE_HISTORY_COLUMNS",
    "EvolutionSpec",
    "TrackRacesTask",
    "TrackSet",
    "check_races",
    "claims",
    "entrant_sources",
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
