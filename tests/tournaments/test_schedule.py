"""The race schedule (heats covering every pair, grid orders) and running it (qualifying, heats
in one batch equal to races run one by one)."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

import tracks
from agents.base import Driver
from agents.registry import make_controller
from tournaments.qualifying import (
    EntrantSpec,
    HeatsTask,
    QualifyingTask,
    grid_orders,
    qualify,
    run_heats,
)
from tournaments.race import Race, run_race
from tournaments.schedule import grid_positions, heats, meetings, summary, track_schedule


@pytest.mark.parametrize(("n", "size"), [(2, 4), (4, 4), (5, 4), (8, 4), (9, 4), (7, 3),
                                         (12, 5), (6, 2)])
def test_heats_cover_every_pair(n: int, size: int):
    hs = heats(n, size, np.random.default_rng(0))
    assert all(len(h) == min(size, n) and len(set(h)) == len(h) for h in hs)
    met = {frozenset(p) for h in hs for p in itertools.combinations(h, 2)}
    assert met == {frozenset(p) for p in itertools.combinations(range(n), 2)}
    lower = math.ceil(math.comb(n, 2) / math.comb(min(size, n), 2))
    assert lower <= len(hs) <= 2 * lower


def test_eight_in_fours_is_the_optimal_covering():
    assert len(heats(8, 4, np.random.default_rng(0))) == 6  # C(8, 4, 2) = 6


def test_heats_are_seeded():
    a = heats(9, 4, np.random.default_rng(1))
    assert a == heats(9, 4, np.random.default_rng(1))
    assert any(heats(9, 4, np.random.default_rng(s)) != a for s in range(2, 6))


def test_bad_schedules_are_refused():
    with pytest.raises(ValueError, match="at least 2 entrants"):
        heats(1, 4, np.random.default_rng(0))
    with pytest.raises(ValueError, match="heat_size"):
        heats(5, 1, np.random.default_rng(0))


def test_grid_orders():
    order = [3, 0, 2, 1]  # qualifying: 3 fastest
    assert grid_orders(order, (0, 1, 3), "qualifying") == [(3, 0, 1)]
    assert grid_orders(order, (0, 1, 3), "reversed") == [(1, 0, 3)]
    rotated = grid_orders(order, (0, 1, 3), "rotate")
    assert rotated == [(3, 0, 1), (0, 1, 3), (1, 3, 0)]
    with pytest.raises(ValueError, match="unknown mode"):
        grid_orders(order, (0, 1), "random")


def test_a_track_schedule_meets_everyone_and_balances_the_grid():
    names = [f"e{i}" for i in range(6)]
    races = track_schedule("oval", list(range(6)), 3, ("rotate",), np.random.default_rng(0))
    met = meetings(races, 6)
    assert met[~np.eye(6, dtype=bool)].min() >= 3  # every heat is raced from 3 grids
    pos = grid_positions(races, 6)
    np.testing.assert_array_equal(pos, np.repeat(met.diagonal()[:, None] // 3, 3, axis=1))
    info = summary(races, names)
    assert info["races"] == len(races) and info["fewest_meetings"] >= 3


def _entrants() -> tuple[EntrantSpec, ...]:
    c = make_controller("sensor")
    rng = np.random.default_rng(3)
    drivers = [Driver(c, rng.normal(0.0, 0.6, c.genome_size)) for _ in range(2)]
    return (EntrantSpec("scripted"), EntrantSpec.from_driver("a", drivers[0]),
            EntrantSpec.from_driver("b", drivers[1]), EntrantSpec("scripted"))


def test_heats_in_one_batch_equal_races_one_by_one():
    specs = _entrants()
    grids = ((0, 1, 2, 3), (2, 0), (3, 1, 0))
    names = [e.name for e in specs]
    batch = run_heats(HeatsTask("classic", specs, grids, laps=1, steps=150, record=1))
    track = tracks.load("classic")
    for k, grid in enumerate(grids):
        race = Race(track, [specs[i].entrant() for i in grid], [names[i] for i in grid],
                    laps=1, steps=150, rng=np.random.default_rng(0))
        assert run_race(race) == batch.races[k]
    assert batch.replay is not None and batch.replay.shape[1:] == (2, 12)
    assert batch.replay.shape[0] == batch.races[1].steps + 1


def test_heats_refuse_overfull_grids():
    specs = _entrants()
    with pytest.raises(ValueError, match="start slots"):
        run_heats(HeatsTask("classic", specs * 2, (tuple(range(8)),), laps=1, steps=5))
    with pytest.raises(ValueError, match="distinct entrants"):
        run_heats(HeatsTask("classic", specs, ((0, 0),), laps=1, steps=5))


def test_qualifying_orders_by_lap_time_then_progress():
    specs = _entrants()
    q = qualify(QualifyingTask("classic", specs, steps=200))
    rows = [lap.results[0] for lap in q.laps]
    # The two baselines drive identically: both finish, in entrant order, ahead of the rest.
    assert rows[0].finish_step is not None and rows[0].finish_step == rows[3].finish_step
    assert q.order[:2] == (0, 3)
    rest = [rows[i] for i in q.order[2:]]
    assert all(r.finish_step is None for r in rest)
    assert rest[0].progress >= rest[1].progress
    data = q.to_json()
    assert data["order"][0] == "scripted" and {row["position"] for row in data["laps"]} == {
        1, 2, 3, 4}
