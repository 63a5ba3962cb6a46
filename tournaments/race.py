"""Races of drivers against each other on the arena's batched core, with collisions.

A race puts one car per entrant on a track's start grid in the given order (the first entrant
on pole), runs every car in one :class:`arena.World` (one race, collisions on by default) and
stops when every car has completed the laps or the step limit is reached. A car that has
finished coasts (neutral drive, centre steering) and stays on the track.

Entrants are saved drivers (:class:`agents.Driver`), the built-in scripted baseline (the name
``"scripted"``: :class:`agents.scripted.PurePursuitDriver`), or :data:`EXTERNAL` for a car whose
actions the caller supplies each step (a person at the keyboard). Drivers may carry different
wall sensors: the cars are sensed once per step with the widest sensor table (padded with
zero-reach sensors) and each driver reads its own columns.

Results rank cars as :func:`arena.ranks` does: finished cars by finish step, then the others by
progress; equal values tie.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

import tracks as tracks_lib
from agents.base import Driver
from agents.files import load_driver
from agents.scripted import PurePursuitDriver
from arena import CarState, ScoringParams, SimParams, make_world, ranks, reset, step
from arena.params import whole_number
from arena.state import World
from tournaments.batch import NEUTRAL, CarPolicies
from tournaments.errors import UserError
from tracks.io import MAX_LAPS
from tracks.schema import printable

SCRIPTED = "scripted"
"""Entrant name of the built-in scripted baseline."""
EXTERNAL = "external"
"""Entrant whose actions the caller passes to :meth:`Race.step` (e.g. a person)."""
DEFAULT_STEPS_PER_LAP = 600
"""Default step limit per lap of a race (a good driver needs about 170 on ``classic``)."""

Entrant = Driver | str
"""A saved driver, :data:`SCRIPTED` or :data:`EXTERNAL`."""


def load_entrant(spec: str | Path) -> Entrant:
    """An entrant from the command line: ``"scripted"`` or the path of a driver file.

    Raises:
        UserError: the file is missing or not a valid driver file (one line, naming it).
    """
    if str(spec) == SCRIPTED:
        return SCRIPTED
    if not str(spec):
        raise UserError('"": the driver name is empty; give a driver file or \'scripted\'')
    try:
        return load_driver(spec)
    except ValueError as err:
        raise UserError(" ".join(str(err).splitlines())) from None


def entrant_name(spec: str | Path) -> str:
    """The name a result shows for an entrant given as ``spec``: the file's stem, or the name."""
    text = str(spec)
    return text if text in (SCRIPTED, EXTERNAL) else Path(text).stem


def scoring_warning(command: str, entrants: list[Any], names: list[str], scoring: str,
                    match: str | None, where: str = "race") -> str | None:
    """The warning that drivers were evolved under another scoring than the race's (or the
    run's), whose aim sensor then points elsewhere (their ``meta`` ``scoring``), or None.

    Args:
        command: the command, for the message.
        entrants: the race's entrants (drivers, or names of built-in ones).
        names: their names, as the results show them.
        scoring: the race's scoring.
        match: how to race with the drivers' scoring (``--scoring paper``), if there is a way.
        where: what scores (``race``, or ``run`` for an evolution that starts from them).
    """
    # Only a driver whose aim sensor is on senses where the scoring's aim points are.
    other = [(name, e.meta["scoring"]) for name, e in zip(names, entrants, strict=True)
             if isinstance(e, Driver) and e.meta.get("scoring") in ("paper", "gates")
             and e.meta["scoring"] != scoring
             and getattr(e.controller.params, "aim_sensor", False) is True]
    if not other:
        return None
    name, evolved = other[0]
    more, was, sensor = ((f" (and {len(other) - 1} more)", "were", "their aim sensors point")
                         if len(other) > 1 else ("", "was", "its aim sensor points"))
    how = f"; add {match} to {command} as evolved" if match else ""
    return printable(f"racearena {command}: warning: {name}{more} {was} evolved with {evolved} "
                     f"scoring and this {where} scores with {scoring}, so {sensor} at other "
                     f"aim points{how}")


def fit_problem(driver: Driver, steps: int, runs: str, track: tracks_lib.Track) -> str | None:
    """What a driver's file fixes that does not fit a run of ``steps`` steps on ``track``, or
    None: an action sequence's length or an open-loop network's time horizon against the
    steps, a force field's extent against the track's.

    Args:
        runs: how the run's steps are said (``"the trials run 500 (--steps)"``).
    """
    options = driver.controller.options()
    if driver.kind == "action-sequence" and options["length"] != steps:
        return (f"is an action sequence of {options['length']} steps and {runs}"
                + (", the rest neutral" if options["length"] < steps else ""))
    if driver.kind == "open-loop" and options["horizon"] != steps:
        return f"reads the time over a horizon of {options['horizon']} steps and {runs}"
    if driver.kind == "force-field":
        width, height = (float(v) for v in track.size)
        if (options["width"], options["height"]) != (width, height):
            return (f"covers {options['width']:g} x {options['height']:g} units and "
                    f"{printable(track.name)} is {width:g} x {height:g}")
    return None


def fit_warnings(command: str, entrants: Sequence[Any], names: Sequence[str], steps: int,
                 track: tracks_lib.Track) -> list[str]:
    """One warning line for each driver of a race that its file does not fit
    (:func:`fit_problem`), as ``racearena <command>`` says it."""
    lines = []
    for entrant, name in zip(entrants, names, strict=True):
        if isinstance(entrant, Driver):
            problem = fit_problem(entrant, steps, f"the race runs up to {steps}", track)
            if problem is not None:
                lines.append(f"racearena {command}: warning: {printable(name)} {problem}")
    return lines


@dataclass(frozen=True)
class CarResult:
    """One car's result."""

    driver: str
    """Who drove it."""
    grid: int
    """Start position, 0 = pole (the entrant's position in the list)."""
    rank: int
    """1 = winner; equal results share a rank."""
    laps: int
    """Completed laps."""
    progress: float
    """Checkpoints passed plus the fraction of the way to the next one."""
    finish_step: int | None
    """Step on which the car completed the laps; None when it did not."""
    wall_hits: int
    """Wall contacts begun."""
    car_hits: int
    """Car-to-car contacts begun."""

    def to_json(self) -> dict[str, Any]:
        """The fields of ``racearena race --json`` (``driver``, ``rank``, ``laps``, ...)."""
        return {
            "driver": self.driver,
            "rank": self.rank,
            "laps": self.laps,
            "progress": self.progress,
            "finish_step": self.finish_step,
            "wall_hits": self.wall_hits,
            "car_hits": self.car_hits,
        }


@dataclass(frozen=True)
class RaceResult:
    """A race's outcome: results best first (ties in grid order)."""

    track: str
    """The track's name."""
    steps: int
    """Steps run."""
    results: tuple[CarResult, ...]
    """One per car, by rank."""

    def to_json(self) -> dict[str, Any]:
        """``{"track", "steps", "results": [...]}`` as ``racearena race --json`` prints."""
        return {
            "track": self.track,
            "steps": self.steps,
            "results": [r.to_json() for r in self.results],
        }


class Race:
    """A race in progress; :meth:`step` advances it, :meth:`result` reads the standings.

    Args:
        track: the track, or a bundled track's name or a track file's path.
        entrants: one per car, in grid order.
        names: who drives each car (results and pictures); default ``car_0`` ...
        laps: race length; default the track's laps.
        steps: step limit; default :data:`DEFAULT_STEPS_PER_LAP` per lap.
        rng: source of random starts.
        start: ``"fixed"`` (on the grid slots) or ``"random"`` (moved within the track's
            randomize ranges).
        scoring: ``"gates"`` or ``"paper"``.
        collisions: cars are solid to each other.

    Raises:
        UserError: more entrants than the track has start slots, or none; laps or steps that
            are not whole numbers >= 0.
        TrackError: a track name or file that does not load.
    """

    def __init__(
        self,
        track: tracks_lib.Track | str | Path,
        entrants: Sequence[Entrant],
        names: Sequence[str] | None = None,
        *,
        laps: int | None = None,
        steps: int | None = None,
        rng: np.random.Generator,
        start: Literal["fixed", "random"] = "fixed",
        scoring: Literal["paper", "gates"] = "gates",
        collisions: bool = True,
    ) -> None:
        if not isinstance(track, tracks_lib.Track):
            track = tracks_lib.load(track)
        n = len(entrants)
        if n == 0:
            raise UserError("race: at least one driver is needed")
        if n > len(track.start):
            raise UserError(f"race: {n} drivers, but track {track.name!r} has only "
                            f"{len(track.start)} start slots")
        for e in entrants:
            if isinstance(e, str) and e not in (SCRIPTED, EXTERNAL):
                raise UserError(f"race: unknown entrant {e!r} (a driver, {SCRIPTED!r} or "
                                f"{EXTERNAL!r})")
        self.track = track
        self.entrants = list(entrants)
        self.names = list(names) if names is not None else [f"car_{i}" for i in range(n)]
        if len(self.names) != n:
            raise UserError(f"race: {len(self.names)} names for {n} drivers")
        try:  # a fraction is refused, not truncated
            self.laps = track.laps if laps is None else whole_number(laps, "laps", 0, MAX_LAPS)
            self.max_steps = (DEFAULT_STEPS_PER_LAP * max(self.laps, 1) if steps is None
                              else whole_number(steps, "steps"))
        except ValueError as err:
            raise UserError(f"race: {err}") from None
        params = SimParams(scoring=ScoringParams(mode=scoring), collisions=collisions)
        self.world: World = make_world(
            track.compiled, n, race_id=np.zeros(n, np.int64), laps=self.laps, params=params
        )
        self._bind()
        self.state: CarState = reset(self.world, rng, start=start, slots=np.arange(n))

    def _bind(self) -> None:
        """Sensor tables and per-driver car groups, built once."""
        n = len(self.entrants)
        drivers = [(i, e) for i, e in enumerate(self.entrants) if isinstance(e, Driver)]
        car_driver = np.full(n, -1, dtype=np.int64)
        for k, (i, _) in enumerate(drivers):
            car_driver[i] = k
        self._policies = CarPolicies([d.controller for _, d in drivers],
                                     [d.genome for _, d in drivers], car_driver)
        scripted = [i for i, e in enumerate(self.entrants) if e == SCRIPTED]
        self._scripted = np.array(scripted, dtype=np.intp)
        self._pursuit = PurePursuitDriver(self.world) if scripted else None
        self._external = np.array(
            [i for i, e in enumerate(self.entrants) if e == EXTERNAL], dtype=np.intp
        )

    @property
    def done(self) -> bool:
        """Every car has finished, or the step limit is reached."""
        st = self.state
        return st.step >= self.max_steps or (self.laps > 0 and bool(st.finished.all()))

    def actions(self, external: NDArray[np.integer] | Sequence[int] | None = None) -> NDArray[
        np.int64
    ]:
        """(N,) the actions every car takes now.

        Args:
            external: actions of the :data:`EXTERNAL` cars, in car order; default neutral.
        """
        st = self.state
        act = self._policies.act(self.world, st)  # NEUTRAL for cars no driver file drives
        if self._pursuit is not None:
            act[self._scripted] = self._pursuit.act(st)[self._scripted]
        if external is not None and self._external.size:
            act[self._external] = np.asarray(external, dtype=np.int64)
        act[st.finished] = NEUTRAL
        return act

    def step(self, external: NDArray[np.integer] | Sequence[int] | None = None) -> CarState:
        """Advance the race one step (see :meth:`actions`); returns the new state."""
        self.state = step(self.world, self.state, self.actions(external))
        return self.state

    def ranks(self) -> NDArray[np.int64]:
        """(N,) current rank of every car."""
        return ranks(self.state)

    def result(self) -> RaceResult:
        """The standings now, best first (ties in grid order)."""
        st = self.state
        r = self.ranks()
        order = np.lexsort((np.arange(st.n_cars), r))
        results = tuple(
            CarResult(
                driver=self.names[i],
                grid=int(i),
                rank=int(r[i]),
                laps=int(st.laps[i]),
                progress=float(st.progress[i]),
                finish_step=int(st.finish_step[i]) if st.finished[i] else None,
                wall_hits=int(st.wall_hits[i]),
                car_hits=int(st.car_hits[i]),
            )
            for i in order.tolist()
        )
        return RaceResult(track=self.track.name, steps=int(st.step), results=results)


def run_race(race: Race, on_step: Any = None) -> RaceResult:
    """Run ``race`` to its end; ``on_step(race)`` is called after the reset and every step."""
    if on_step is not None:
        on_step(race)
    while not race.done:
        race.step()
        if on_step is not None:
            on_step(race)
    return race.result()


__all__ = [
    "EXTERNAL",
    "SCRIPTED",
    "CarResult",
    "Entrant",
    "Race",
    "RaceResult",
    "entrant_name",
    "load_entrant",
    "run_race",
]
