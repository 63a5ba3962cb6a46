"""Stages 4 and 5: per track a solo qualifying lap sets the grid, then the heats of the
schedule with collisions (one task per track, a replay of the first heat); the standings of
all races."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

import tracks as tracks_lib
from agents.base import Driver
from agents.files import DriverFileError, load_driver
from tournaments.backends import Backend
from tournaments.config import ConfigError, TournamentConfig
from tournaments.errors import UserError
from tournaments.progress import LateProgress
from tournaments.qualifying import (
    EntrantSpec,
    HeatsTask,
    QualifyingTask,
    qualify,
    run_heats,
)
from tournaments.race import scoring_warning
from tournaments.ratings import (
    Placing,
    RaceRecord,
    head_to_head_markdown,
    markdown,
    same_drivers_note,
    standings,
)
from tournaments.schedule import summary, track_schedule
from tournaments.stages.common import (
    BASELINE,
    BUILT_IN,
    CONFIG_FILE,
    DRIVERS_DIR,
    EVALUATION_FILE,
    RACES_DIR,
    REPLAYS_DIR,
    STANDINGS_FILE,
    STANDINGS_MD,
    TAG_BOOTSTRAP,
    TAG_SCHEDULE,
    Log,
    TrackSet,
    drivers_alike,
    read_json,
    saved_drivers_note,
    scoring_mode,
    write_json,
)
from tournaments.wording import plural
from tracks.atomic import write_text_atomic
from tracks.seeds import seeded_rng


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
                               scoring=scoring_mode(task.scoring)))
    names = [e.name for e in task.entrants]
    schedule = track_schedule(q.track, q.order, task.heat_size, task.grids, seeded_rng(task.seed))
    record = next((k for k, r in enumerate(schedule) if 0 in r.grid), 0) if task.record else None
    heats = run_heats(HeatsTask(
        track=task.track, entrants=task.entrants, grids=tuple(r.grid for r in schedule),
        laps=task.laps, steps=task.steps, scoring=scoring_mode(task.scoring),
        collisions=task.collisions, record=record,
    ))
    races = [
        {**sr.to_json(names), **res.to_json(),
         "results": [{**c.to_json(), "grid": c.grid} for c in res.results]}
        for sr, res in zip(schedule, heats.races, strict=True)
    ]
    car_steps = sum(lap.steps for lap in q.laps) + sum(  # a lap is a race of one car
        len(sr.grid) * res.steps for sr, res in zip(schedule, heats.races, strict=True))
    return {
        "track": q.track,
        "qualifying": q.to_json(),
        "schedule": dict(summary(schedule, names)),
        "races": races,
        "recorded": record,
        "replay": heats.replay,
        "car_steps": car_steps,
    }


def _saved_names(config: TournamentConfig, taken: set[str]) -> list[tuple[str, str]]:
    """``(name, path)`` of every saved driver of ``races.drivers``: its file's stem, with
    ``#2``, ``#3``, ... added while the name is in ``taken`` (the names before it)."""
    out = []
    taken = set(taken)
    for path in config.races.drivers:
        base = Path(path).stem
        name, k = base, 2
        while name in taken:
            name, k = f"{base}#{k}", k + 1
        taken.add(name)
        out.append((name, path))
    return out


def _own_names(config: TournamentConfig, drivers: Mapping[str, Driver]) -> list[str]:
    """The tournament's own drivers that race: the generalist, the specialists (and the
    from-scratch ones with ``races.scratch``)."""
    return [n for n in drivers if not n.startswith("scratch-") or config.races.scratch]


def entrants(config: TournamentConfig, drivers: Mapping[str, Driver]) -> list[EntrantSpec]:
    """Everyone racing: the generalist, the specialists, (the controls,) saved drivers, the
    baseline.

    Raises:
        UserError: a saved driver file cannot be read (one line naming the file).
    """
    out = [EntrantSpec.from_driver(n, drivers[n]) for n in _own_names(config, drivers)]
    for name, path in _saved_names(config, {e.name for e in out} | {BASELINE}):
        try:
            d = load_driver(path)
        except DriverFileError as err:
            raise UserError(" ".join(str(err).splitlines())) from None
        out.append(EntrantSpec.from_driver(name, d))
    if config.races.baseline:
        out.append(EntrantSpec(BASELINE))
    return out


def entrant_sources(config: TournamentConfig, drivers: Mapping[str, Driver]) -> dict[str, str]:
    """Where each entrant of :func:`entrants` comes from, by name: the tournament's own driver
    file (``drivers/<name>.json``, in its folder), a saved driver's file as ``races.drivers``
    gives it, or :data:`BUILT_IN` for the scripted baseline."""
    own = _own_names(config, drivers)
    out = {n: f"{DRIVERS_DIR}/{n}.json" for n in own}
    out.update(_saved_names(config, set(own) | {BASELINE}))
    if config.races.baseline:
        out[BASELINE] = BUILT_IN
    return out


def check_races(config: TournamentConfig, ts: TrackSet, source: str = CONFIG_FILE) -> int:
    """Check before any work that the races can be run; returns the number of entrants.

    Raises:
        ConfigError: a saved driver file cannot be read (naming it and the field), fewer
            than 2 entrants, or heats larger than a raced track's grid.
    """
    for i, path in enumerate(config.races.drivers):
        try:
            load_driver(path)
        except DriverFileError as err:
            raise ConfigError(source, f"races.drivers[{i}]", str(err)) from None
    r = config.races
    n = (1 + len(ts.training) * (2 if r.scratch and config.specialists.scratch else 1)
         + len(r.drivers) + int(r.baseline))
    if n < 2:
        raise ConfigError(source, "races", f"{plural(n, 'entrant')}; races need at least 2")
    size = min(r.heat_size, n)
    for t in ts.raced:
        if size > ts.start_slots[t]:
            heats = (f"{size} cars" if size == r.heat_size
                     else f"{r.heat_size}: heats of all {size} entrants")
            raise ConfigError(source, "races.heat_size",
                              f"{heats}, but track {t!r} has only "
                              f"{plural(ts.start_slots[t], 'start slot')}")
    return n


def saved_scoring_warning(config: TournamentConfig) -> str | None:
    """The warning that saved drivers of ``races.drivers`` were evolved with the other scoring
    than the tournament's (:func:`tournaments.race.scoring_warning`), or None."""
    paths = list(config.races.drivers)
    drivers = [load_driver(path) for path in paths]  # read before (check_races)
    return scoring_warning("tournament", drivers, paths, scoring_mode(config.scoring), None,
                           where="tournament")


def races_stage(config: TournamentConfig, ts: TrackSet, out: Path, backend: Backend, log: Log,
                field: Sequence[EntrantSpec], sources: Mapping[str, str] | None = None
                ) -> list[dict[str, Any]]:
    """Stage 4: qualifying and races per track -> ``races/<track>.json`` (with ``sources``,
    :func:`entrant_sources`, as its ``drivers``), replays."""
    r = config.races
    if len(field) != check_races(config, ts):  # pragma: no cover - the two counts agree
        raise ValueError("the entrants differ from the configuration's")
    folder = out / RACES_DIR
    # A track is raced again when its results are missing, or its replay where replays are
    # wanted (a lost file: the replay is written first): the same seed races it the same way.
    todo = [t for t in ts.raced if not (folder / f"{t}.json").is_file()
            or (config.report.replays and not (out / REPLAYS_DIR / f"{t}.npz").is_file())]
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
            if sources is not None:
                result["drivers"] = dict(sources)
            write_json(folder / f"{t}.json", result)
            done += 1
            if bar is not None:
                bar.update(done)
    finally:
        if bar is not None:
            bar.close()
    names = {e.name for e in field}
    return [_read_races(folder / f"{t}.json", ts, names) for t in ts.raced]


def _read_races(path: Path, ts: TrackSet, names: set[str]) -> dict[str, Any]:
    """A raced track's file, checked as the standings and the report read it (``names``: the
    entrants).

    Raises:
        UserError: a damaged file, naming it and the field.
    """
    damaged = "a damaged tournament file"
    doc: dict[str, Any] = read_json(path, track=str, races=list, car_steps=int,
                                    qualifying=dict, schedule=dict)
    try:
        records = race_records([doc], ts)
    except (KeyError, TypeError, ValueError, IndexError, AttributeError) as err:
        raise UserError(f"{path}: races: {type(err).__name__} {err}; {damaged}") from None
    strangers = sorted({p.driver for r in records for p in r.placings} - names)
    if strangers:
        raise UserError(f"{path}: races: {strangers[0]!r} is not an entrant; {damaged}")
    problem = _report_parts_problem(doc["qualifying"], doc["schedule"], names)
    if problem is not None:
        raise UserError(f"{path}: {problem}; {damaged}")
    return doc


def _count(value: Any) -> bool:
    """Whether ``value`` is a JSON whole number (not a bool)."""
    return isinstance(value, int) and not isinstance(value, bool)


def _report_parts_problem(qualifying: Mapping[str, Any], schedule: Mapping[str, Any],
                          names: set[str]) -> str | None:
    """What is wrong with a raced track's ``qualifying`` and ``schedule``, as the report
    shows them (the grid order, each entrant's lap, the counts), or None."""
    order, laps = qualifying.get("order"), qualifying.get("laps")
    if not (isinstance(order, list) and isinstance(laps, list)
            and all(isinstance(row, dict) for row in laps)):
        return "qualifying: not its order and laps"
    lap_of = {row.get("driver"): row.get("finish_step") for row in laps}
    if not (set(order) <= names and set(order) <= set(lap_of)):
        return "qualifying: an entrant in its order without a lap, or not an entrant"
    if not all(step is None or _count(step) for step in lap_of.values()):
        return "qualifying: laps: a finish_step that is not a step"
    if not (_count(schedule.get("races")) and _count(schedule.get("fewest_meetings"))):
        return "schedule: races or fewest_meetings not a count"
    return None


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
    Replay(header, np.asarray(states, dtype=np.float32), track).save(path)  # atomically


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


def standings_stage(config: TournamentConfig, ts: TrackSet, out: Path, log: Log,
                    names: Sequence[str], track_results: Sequence[Mapping[str, Any]],
                    sources: Mapping[str, str] | None = None) -> dict[str, Any]:
    """Stage 5: ``standings.json`` (with ``sources``, :func:`entrant_sources`, as its
    ``drivers``) and ``standings.md``."""
    s = config.standings
    log(f"standings of {plural(sum(len(t['races']) for t in track_results), 'race')} "
        f"({plural(s.bootstrap, 'bootstrap resample')})")
    progress = LateProgress(s.bootstrap, label="bootstrap") if log.enabled else None
    try:
        data = standings(race_records(track_results, ts), names, points=s.points,
                         bootstrap=s.bootstrap, confidence=s.confidence,
                         rng=seeded_rng((config.seed, TAG_BOOTSTRAP)),
                         on_resample=None if progress is None else progress.update)
    finally:
        if progress is not None:
            progress.close()
    data["tracks"] = list(ts.raced)
    text = markdown(data, f"Standings: {config.name}")
    evaluation = out / EVALUATION_FILE
    alike = same_drivers_note(data, drivers_alike(
        read_json(evaluation) if evaluation.is_file() else None))
    if alike is not None:
        text += f"\n{alike}.\n"
    if sources is not None:
        data["drivers"] = dict(sources)
        saved = saved_drivers_note(sources)
        if saved is not None:
            text += f"\n{saved}\n"
    versus = head_to_head_markdown(data)
    if versus:
        text += f"\n{versus}"
    write_json(out / STANDINGS_FILE, data)
    write_text_atomic(out / STANDINGS_MD, text)
    return data


