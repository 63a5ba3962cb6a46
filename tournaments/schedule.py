"""The race schedule: heats over tracks and grid positions so every entrant meets every other.

With more entrants than a race holds, each track gets a set of *heats* (groups of at most
``heat_size`` entrants) that together cover every pair of entrants at least once: a greedy
covering design, built heat by heat from the entrant with most opponents still unmet, adding
whoever meets most unmet opponents, ties broken by fewest races so far and then by a seeded
shuffle, and filled up to ``heat_size`` with the entrants who have raced least. Each track
draws its own shuffle, so the groupings vary from track to track.

Every heat is then raced once per grid order (:func:`tournaments.qualifying.grid_orders`):
``qualifying`` puts the fastest qualifier on pole, ``reversed`` the slowest, ``rotate`` starts
every car once from every position, so grid advantage evens out across the schedule.
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from tournaments.qualifying import grid_orders


def heats(n_entrants: int, heat_size: int, rng: np.random.Generator) -> list[tuple[int, ...]]:
    """Groups of entrants covering every pair at least once.

    Args:
        n_entrants: entrants 0..n-1 (at least 2).
        heat_size: most entrants per heat (at least 2).
        rng: the tie-break shuffle (one permutation is drawn).

    Returns:
        Heats of ``min(heat_size, n_entrants)`` distinct entrants each, in increasing index
        order within a heat; every pair of entrants shares at least one heat.

    Raises:
        ValueError: fewer than 2 entrants or a heat size below 2.
    """
    if n_entrants < 2:
        raise ValueError(f"a schedule needs at least 2 entrants, got {n_entrants}")
    if heat_size < 2:
        raise ValueError(f"heat_size must be >= 2, got {heat_size}")
    size = min(heat_size, n_entrants)
    if size == n_entrants:
        return [tuple(range(n_entrants))]
    tie = rng.permutation(n_entrants)  # tie[i]: entrant i's place among equals
    unmet = np.ones((n_entrants, n_entrants), dtype=bool)
    np.fill_diagonal(unmet, False)
    races = np.zeros(n_entrants, dtype=np.int64)
    out: list[tuple[int, ...]] = []
    while unmet.any():
        start = min(range(n_entrants),
                    key=lambda i: (-int(unmet[i].sum()), int(races[i]), int(tie[i])))
        heat = [start]
        while len(heat) < size:
            rest = [i for i in range(n_entrants) if i not in heat]
            heat.append(min(rest, key=lambda i: (-int(unmet[i, heat].sum()), int(races[i]),
                                                 int(tie[i]))))
        for a, b in itertools.combinations(heat, 2):
            unmet[a, b] = unmet[b, a] = False
        races[heat] += 1
        out.append(tuple(sorted(heat)))
    return out


@dataclass(frozen=True)
class ScheduledRace:
    """One race of the schedule."""

    track: str
    """Where it is raced."""
    heat: int
    """Which heat of that track (index into the track's heats)."""
    grid_mode: str
    """The grid order it is raced with."""
    grid: tuple[int, ...]
    """Entrant indices in grid order, pole first."""

    def to_json(self, names: Sequence[str] | None = None) -> dict[str, Any]:
        """The race as JSON (entrant names where given)."""
        grid: list[Any] = list(self.grid) if names is None else [names[i] for i in self.grid]
        return {"track": self.track, "heat": self.heat, "grid_mode": self.grid_mode,
                "grid": grid}


def track_schedule(
    track: str,
    qualifying_order: Sequence[int],
    heat_size: int,
    grids: Sequence[str],
    rng: np.random.Generator,
) -> list[ScheduledRace]:
    """The races of one track: its heats, each raced once per grid order.

    Args:
        track: the track's name.
        qualifying_order: every entrant's index, fastest qualifier first.
        heat_size: most cars per race.
        grids: grid orders (``qualifying``, ``reversed``, ``rotate``).
        rng: the track's tie-break shuffle.
    """
    n = len(qualifying_order)
    races: list[ScheduledRace] = []
    for h, heat in enumerate(heats(n, heat_size, rng)):
        for mode in grids:
            for grid in grid_orders(qualifying_order, heat, mode):
                races.append(ScheduledRace(track, h, mode, grid))
    return races


def meetings(races: Sequence[ScheduledRace], n_entrants: int) -> np.ndarray:
    """(n, n) how many races each pair of entrants shares (diagonal: races entered)."""
    count = np.zeros((n_entrants, n_entrants), dtype=np.int64)
    for race in races:
        idx = np.asarray(race.grid, dtype=np.intp)
        count[np.ix_(idx, idx)] += 1
    return count


def grid_positions(races: Sequence[ScheduledRace], n_entrants: int) -> np.ndarray:
    """(n, P) how often each entrant starts from grid position p (0 = pole)."""
    width = max((len(r.grid) for r in races), default=0)
    count = np.zeros((n_entrants, width), dtype=np.int64)
    for race in races:
        for p, i in enumerate(race.grid):
            count[i, p] += 1
    return count


def summary(races: Sequence[ScheduledRace], names: Sequence[str]) -> Mapping[str, Any]:
    """Counts for people: races per entrant, the fewest meetings of any pair, grid spread."""
    n = len(names)
    met = meetings(races, n)
    off = met[~np.eye(n, dtype=bool)]
    pos = grid_positions(races, n)
    return {
        "races": len(races),
        "tracks": sorted({r.track for r in races}),
        "races_per_entrant": {names[i]: int(met[i, i]) for i in range(n)},
        "fewest_meetings": int(off.min()) if off.size else 0,
        "poles": {names[i]: int(pos[i, 0]) for i in range(n)} if pos.size else {},
    }


__all__ = ["ScheduledRace", "grid_positions", "heats", "meetings", "summary", "track_schedule"]
