"""Qualifying and heats: many races of one track in one batch of the arena's core.

:func:`run_heats` runs every race of a :class:`HeatsTask` at once: one :class:`arena.World`
whose cars carry a race id per race, so cars only ever touch (and sense) the cars of their own
race. Each race ends as :class:`tournaments.race.Race` ends, when all its cars have finished or
at the step limit, and its result is taken at that moment, so a race run here gives the
result :func:`tournaments.race.run_race` gives (tested). Entrants are plain data
(:class:`EntrantSpec`), so the task can go to any backend.

:func:`qualify` is the solo lap that sets the grid: every entrant alone on the track's pole
slot (each in a race of its own, collisions off) for one lap; the order is the finishing step,
then the progress of those that did not finish, ties in entrant order.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

import tracks as tracks_lib
from agents.base import Driver
from agents.registry import controller_from_options
from agents.scripted import PurePursuitDriver
from arena import ScoringParams, SimParams, make_world, ranks, reset, step
from arena.replay import state_row
from tournaments.batch import CarPolicies
from tournaments.race import NEUTRAL, SCRIPTED, CarResult, Entrant, RaceResult
from tracks.seeds import seeded_rng

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class EntrantSpec:
    """An entrant as plain data: a name and either a saved driver's genes or the baseline."""

    name: str
    """Who it is in results and standings."""
    kind: str = SCRIPTED
    """A controller kind of :mod:`agents.registry`, or ``"scripted"`` (the baseline)."""
    options: Mapping[str, Any] = field(default_factory=dict)
    """The kind's options."""
    genome: FloatArray = field(default_factory=lambda: np.zeros(0))
    """(G,) the driver's genes (empty for the baseline)."""

    @classmethod
    def from_driver(cls, name: str, driver: Driver) -> EntrantSpec:
        """The entrant that drives as ``driver`` does."""
        return cls(name, driver.kind, driver.controller.options(), driver.genome.copy())

    def entrant(self) -> Entrant:
        """The :class:`agents.Driver` (or ``"scripted"``) this spec describes."""
        if self.kind == SCRIPTED:
            return SCRIPTED
        return Driver(controller_from_options(self.kind, dict(self.options)), self.genome)

    def to_json(self) -> dict[str, Any]:
        """Plain JSON: name, kind, options and the genes as a list."""
        return {"name": self.name, "kind": self.kind, "options": dict(self.options),
                "genome": [float(g) for g in self.genome]}


@dataclass(frozen=True, eq=False)
class HeatsTask:
    """Races of some entrants on one track, run together."""

    track: str
    """A bundled track name or a track file."""
    entrants: tuple[EntrantSpec, ...]
    """Everyone who races in any of the races."""
    grids: tuple[tuple[int, ...], ...]
    """One per race: indices into ``entrants`` in grid order, pole first."""
    laps: int
    """Laps of every race."""
    steps: int
    """Step limit of every race."""
    scoring: Literal["gates", "paper"] = "gates"
    """Progress along the track, or the paper's aim points."""
    collisions: bool = True
    """Cars are solid to each other."""
    record: int | None = None
    """Race (index into ``grids``) whose states are recorded for a replay; None: none."""
    start: Literal["fixed", "random"] = "fixed"
    """On the grid slots, or moved within the track's randomize ranges."""
    seed: tuple[int, ...] = (0,)
    """Entropy of the random starts' generator."""


@dataclass(frozen=True, eq=False)
class HeatsResult:
    """The races of a :class:`HeatsTask`, in its order."""

    track: str
    """The track's name."""
    races: tuple[RaceResult, ...]
    """One per grid, results best first (ties in grid order)."""
    replay: NDArray[np.float32] | None
    """(T + 1, K, F) the recorded race's states every step (the columns of
    :data:`arena.replay.FIELDS`), or None."""


def _check(task: HeatsTask, track: tracks_lib.Track) -> None:
    n = len(task.entrants)
    if not task.grids or any(not g for g in task.grids):
        raise ValueError("heats: every race needs at least one car")
    for g in task.grids:
        if len(g) > len(track.start):
            raise ValueError(f"heats: {len(g)} cars, but track {track.name!r} has only "
                             f"{len(track.start)} start slots")
        if len(set(g)) != len(g) or min(g) < 0 or max(g) >= n:
            raise ValueError(f"heats: a grid must name distinct entrants 0..{n - 1}, got {g}")
    if task.laps < 1 or task.steps < 0:
        raise ValueError("heats: laps must be >= 1 and steps >= 0")
    if task.record is not None and not 0 <= task.record < len(task.grids):
        raise ValueError(f"heats: record must name one of the {len(task.grids)} races")


def run_heats(task: HeatsTask) -> HeatsResult:
    """Run every race of ``task`` in one batch; results in the task's order."""
    track = tracks_lib.load(task.track)
    _check(task, track)
    entrant_of_car = np.concatenate([np.asarray(g, np.int64) for g in task.grids])
    race_of_car = np.concatenate(
        [np.full(len(g), k, np.int64) for k, g in enumerate(task.grids)]
    )
    slot = np.concatenate([np.arange(len(g), dtype=np.int64) for g in task.grids])
    n = entrant_of_car.shape[0]
    params = SimParams(scoring=ScoringParams(mode=task.scoring), collisions=task.collisions)
    world = make_world(track.compiled, n, race_id=race_of_car, laps=task.laps, params=params)
    rng = seeded_rng(task.seed)
    state = reset(world, rng, start=task.start, slots=slot)

    built = [e.entrant() for e in task.entrants]
    drivers = {i: e for i, e in enumerate(built) if isinstance(e, Driver)}
    order = sorted(drivers)
    index = np.full(len(built), -1, dtype=np.int64)
    index[order] = np.arange(len(order))
    policies = CarPolicies([drivers[i].controller for i in order],
                           [drivers[i].genome for i in order], index[entrant_of_car])
    scripted = np.flatnonzero(np.isin(entrant_of_car, [i for i, e in enumerate(built)
                                                       if e == SCRIPTED]))
    pursuit = PurePursuitDriver(world) if scripted.size else None

    n_races = len(task.grids)
    first = np.array([0, *np.cumsum([len(g) for g in task.grids])[:-1]], dtype=np.intp)
    results: list[RaceResult | None] = [None] * n_races
    recorded = None if task.record is None else np.flatnonzero(race_of_car == task.record)
    frames: list[NDArray[np.float32]] = []

    def record_frame() -> None:
        if recorded is not None and results[task.record or 0] is None:
            frames.append(state_row(state.select(recorded),
                                    ranks(state, race_of_car)[recorded]))

    def settle() -> None:
        done = state.step >= task.steps
        all_finished = np.minimum.reduceat(state.finished.astype(np.int64), first) > 0
        for k in np.flatnonzero(all_finished | done).tolist():
            if results[k] is None:
                results[k] = _result(track.name, task, k, state, race_of_car, first[k])

    record_frame()
    settle()
    while any(r is None for r in results):
        act = policies.act(world, state)
        if pursuit is not None:
            act[scripted] = pursuit.act(state)[scripted]
        act[state.finished] = NEUTRAL
        state = step(world, state, act)
        record_frame()
        settle()
    replay = np.stack(frames) if frames else None
    return HeatsResult(track=track.name, races=tuple(r for r in results if r is not None),
                       replay=replay)


def _result(
    track: str, task: HeatsTask, k: int, state: Any, race_of_car: NDArray[np.int64], start: int
) -> RaceResult:
    """Race ``k``'s result now, as :meth:`tournaments.race.Race.result` gives it."""
    grid = task.grids[k]
    cars = start + np.arange(len(grid))
    r = ranks(state, race_of_car)[cars]
    order = np.lexsort((np.arange(len(grid)), r))
    results = tuple(
        CarResult(
            driver=task.entrants[grid[i]].name,
            grid=int(i),
            rank=int(r[i]),
            laps=int(state.laps[cars[i]]),
            progress=float(state.progress[cars[i]]),
            finish_step=int(state.finish_step[cars[i]]) if state.finished[cars[i]] else None,
            wall_hits=int(state.wall_hits[cars[i]]),
            car_hits=int(state.car_hits[cars[i]]),
        )
        for i in order.tolist()
    )
    return RaceResult(track=track, steps=int(state.step), results=results)


@dataclass(frozen=True, eq=False)
class QualifyingTask:
    """A solo qualifying lap of every entrant on one track."""

    track: str
    """A bundled track name or a track file."""
    entrants: tuple[EntrantSpec, ...]
    """Everyone who qualifies."""
    steps: int = 600
    """Step limit of the lap."""
    scoring: Literal["gates", "paper"] = "gates"
    """Progress along the track, or the paper's aim points."""


@dataclass(frozen=True)
class QualifyingResult:
    """The qualifying of one track."""

    track: str
    """The track's name."""
    order: tuple[int, ...]
    """Entrant indices, fastest first: the grid order."""
    laps: tuple[RaceResult, ...]
    """Each entrant's solo lap, in entrant order."""

    def to_json(self) -> dict[str, Any]:
        """``{"track", "order": [names], "laps": [{driver, finish_step, progress, ...}]}``."""
        rows = [lap.results[0] for lap in self.laps]
        return {
            "track": self.track,
            "order": [rows[i].driver for i in self.order],
            "laps": [
                {**{k: v for k, v in row.to_json().items() if k != "rank"},
                 "position": self.order.index(i) + 1}
                for i, row in enumerate(rows)
            ],
        }


def qualify(task: QualifyingTask) -> QualifyingResult:
    """Every entrant's solo lap from the pole slot (all at once, none touching); the order."""
    heats = run_heats(HeatsTask(
        track=task.track,
        entrants=task.entrants,
        grids=tuple((i,) for i in range(len(task.entrants))),
        laps=1,
        steps=task.steps,
        scoring=task.scoring,
        collisions=False,
    ))
    rows = [race.results[0] for race in heats.races]

    def key(i: int) -> tuple[int, float, int]:
        row = rows[i]
        if row.finish_step is not None:
            return (0, float(row.finish_step), i)
        return (1, -row.progress, i)

    order = tuple(sorted(range(len(rows)), key=key))
    return QualifyingResult(track=heats.track, order=order, laps=heats.races)


def grid_orders(qualifying_order: Sequence[int], heat: Sequence[int], mode: str
                ) -> list[tuple[int, ...]]:
    """The grids one heat is raced with under a grid ``mode``.

    Args:
        qualifying_order: entrant indices, fastest qualifier first (all entrants).
        heat: the entrants of the heat.
        mode: ``qualifying`` (fastest on pole), ``reversed`` (slowest on pole) or ``rotate``
            (one grid per car: the qualifying grid rotated so each car starts once from each
            position).
    """
    members = set(heat)
    ordered = tuple(i for i in qualifying_order if i in members)
    if len(ordered) != len(members):
        raise ValueError("grid: every entrant of the heat must have qualified")
    if mode == "qualifying":
        return [ordered]
    if mode == "reversed":
        return [ordered[::-1]]
    if mode == "rotate":
        return [ordered[k:] + ordered[:k] for k in range(len(ordered))]
    raise ValueError(f"grid: unknown mode {mode!r}")


__all__ = [
    "EntrantSpec",
    "HeatsResult",
    "HeatsTask",
    "QualifyingResult",
    "QualifyingTask",
    "grid_orders",
    "qualify",
    "run_heats",
]
