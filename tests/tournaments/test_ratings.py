"""Standings: Plackett-Luce ratings, F1 points, counts and bootstrap intervals."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from openskill.models import PlackettLuce

from tournaments.ratings import (
    Placing,
    RaceRecord,
    head_to_head,
    head_to_head_markdown,
    markdown,
    plackett_luce,
    standings,
)


def _race(order: list[str], ranks: list[int] | None = None, track: str = "oval",
          progress: float = 2.0, hits: int = 0) -> RaceRecord:
    ranks = ranks or list(range(1, len(order) + 1))
    return RaceRecord(track, tuple(
        Placing(driver=n, rank=r, progress=progress - 0.5 * (r - 1), finished=r == 1,
                wall_hits=hits, car_hits=r)
        for n, r in zip(order, ranks, strict=True)))


def test_ratings_are_openskill_plackett_luce_in_race_order():
    races = [_race(["a", "b", "c"]), _race(["b", "a", "c"]), _race(["a", "c", "b"], [1, 2, 2])]
    model = PlackettLuce()
    r = {n: model.rating(name=n) for n in "abc"}
    for race in races:
        teams = [[r[p.driver]] for p in race.placings]
        new = model.rate(teams, ranks=[p.rank for p in race.placings])
        for p, t in zip(race.placings, new, strict=True):
            r[p.driver] = t[0]
    got = plackett_luce(races, ["a", "b", "c"])
    for n in "abc":
        assert got[n] == pytest.approx((r[n].mu, r[n].sigma), rel=1e-12)
    assert got["a"][0] > got["b"][0] > got["c"][0]


def test_head_to_head_counts_who_finished_ahead_in_the_races_both_were_in():
    races = [_race(["a", "b", "c"]), _race(["b", "a"]), _race(["a", "b"], [1, 1])]
    h2h = head_to_head(races, ["a", "b", "c", "d"])
    assert h2h["a"] == {"b": {"ahead": 1, "met": 3}, "c": {"ahead": 1, "met": 1}}
    assert h2h["b"] == {"a": {"ahead": 1, "met": 3}, "c": {"ahead": 1, "met": 1}}
    assert h2h["c"] == {"a": {"ahead": 0, "met": 1}, "b": {"ahead": 0, "met": 1}}
    assert h2h["d"] == {}  # never raced: met no one
    data = standings(races, ["a", "b", "c", "d"], bootstrap=0, rng=np.random.default_rng(0))
    assert data["head_to_head"] == h2h
    order = [row["name"] for row in data["entrants"]]
    assert list(data["head_to_head"]) == order  # rows in the order of the standings
    text = head_to_head_markdown(data)
    assert text.startswith("## Head to head\n") and "| # | entrant | 1 | 2 | 3 | 4 |" in text
    start = f"| {order.index('a') + 1} | a |"
    row_a = next(line for line in text.splitlines() if line.startswith(start))
    cells = row_a.split(" | ")[2:]
    assert cells[order.index("b")] == "1/3" and cells[order.index("a")] == "-"
    assert cells[order.index("d")].strip(" |") == ""  # never met


def test_points_wins_podiums_progress_and_hits():
    races = [_race(["a", "b", "c", "d"], hits=2), _race(["b", "a", "c", "d"]),
             _race(["a", "b", "c", "d"], [1, 2, 2, 4])]
    data = standings(races, ["a", "b", "c", "d", "e"], bootstrap=0,
                     rng=np.random.default_rng(0))
    rows = {row["name"]: row for row in data["entrants"]}
    assert rows["a"]["points"] == 25 + 18 + 25
    assert rows["b"]["points"] == 18 + 25 + 18  # a tie shares the place: both score 18
    assert rows["c"]["points"] == 15 + 15 + 18
    assert rows["d"]["points"] == 12 * 3
    assert (rows["a"]["wins"], rows["a"]["podiums"], rows["d"]["podiums"]) == (2, 3, 0)
    assert rows["a"]["mean_progress"] == pytest.approx((2.0 + 1.5 + 2.0) / 3)
    assert rows["a"]["wall_hits_per_race"] == pytest.approx(2 / 3)
    assert rows["d"]["car_hits_per_race"] == pytest.approx(4.0)
    assert rows["e"]["races"] == 0 and rows["e"]["points_per_race"] is None
    assert data["entrants"][0]["name"] == "a" and data["entrants"][0]["place"] == 1
    assert rows["a"]["ci"] == {}
    assert data["races"] == 3 and data["points"][:3] == [25, 18, 15]


def test_custom_points_and_places_beyond_the_list():
    races = [_race(["a", "b", "c"])]
    rows = {r["name"]: r for r in standings(races, ["a", "b", "c"], points=(3, 1), bootstrap=0,
                                            rng=np.random.default_rng(0))["entrants"]}
    assert (rows["a"]["points"], rows["b"]["points"], rows["c"]["points"]) == (3, 1, 0)


def test_bootstrap_intervals():
    races = [_race(["a", "b", "c"]) if k % 3 else _race(["b", "c", "a"]) for k in range(12)]
    one = standings(races, ["a", "b", "c"], bootstrap=100, rng=np.random.default_rng(4))
    calls: list[tuple[int, int]] = []
    again = standings(races, ["a", "b", "c"], bootstrap=100, rng=np.random.default_rng(4),
                      on_resample=lambda done, total: calls.append((done, total)))
    assert one == again  # progress reports change nothing
    assert calls == [(k, 100) for k in range(1, 101)]
    rows = {r["name"]: r for r in one["entrants"]}
    for row in rows.values():
        for key, (lo, hi) in row["ci"].items():
            assert lo <= hi, key
        lo, hi = row["ci"]["points_per_race"]
        assert lo <= row["points_per_race"] <= hi
    # b is never worse than second: its points per race lie in [18, 25].
    lo, hi = rows["b"]["ci"]["points_per_race"]
    assert 18.0 <= lo <= hi <= 25.0
    always = standings([_race(["a", "b"])] * 5, ["a", "b"], bootstrap=50,
                       rng=np.random.default_rng(0))
    top = always["entrants"][0]
    assert top["name"] == "a" and top["ci"]["win_rate"] == [1.0, 1.0]


def test_markdown_keeps_a_name_with_a_bar_in_its_cell():
    names = ["a|b", "c\nd"]
    text = markdown(standings([_race(names)], names, bootstrap=0,
                              rng=np.random.default_rng(0)), "T")
    rows = [line for line in text.splitlines() if line.startswith("| 1 ") or
            line.startswith("| 2 ")]
    assert rows[0].startswith("| 1 | a\\|b | ") and rows[1].startswith("| 2 | c d | ")
    header = next(line for line in text.splitlines() if line.startswith("| # "))
    unescaped = [r.replace("\\|", "") for r in rows]
    assert all(r.count("|") == header.count("|") for r in unescaped)


def test_unknown_entrants_are_refused_and_markdown_lists_everyone():
    with pytest.raises(ValueError, match="unknown entrant 'x'"):
        standings([_race(["a", "x"])], ["a"], rng=np.random.default_rng(0))
    data = standings([_race(["a", "b"])], ["a", "b"], bootstrap=10,
                     rng=np.random.default_rng(0))
    text = markdown(data, "T")
    assert text.startswith("# T\n")
    assert "| 1 | a |" in text and "| 2 | b |" in text
    assert "brackets: 95% bootstrap intervals over 10 resamples of the races." in text
    bare = markdown(standings([_race(["a", "b"])], ["a", "b"], bootstrap=0,
                              rng=np.random.default_rng(0)), "T")
    assert "; no brackets: no bootstrap resamples." in bare and "[" not in bare
    none = markdown(standings([], ["a", "b"], bootstrap=10, rng=np.random.default_rng(0)), "T")
    assert "0 races;" in none and "; no brackets: no races." in none


def _cells(data: dict[str, Any], name: str) -> dict[str, str]:
    """An entrant's standings row as heading -> cell text (value without its bracket)."""
    from tournaments.ratings import STANDINGS_COLUMNS, standings_cells

    row = next(r for r in data["entrants"] if r["name"] == name)
    return {h: v for h, (v, _) in zip(STANDINGS_COLUMNS, standings_cells(row), strict=True)}


def test_the_table_gives_sigma_and_the_finish_rate_and_says_what_orders_it():
    races = [_race(["a", "b", "c"]), _race(["b", "a", "c"]), _race(["a", "c", "b"])]
    data = standings(races, ["a", "b", "c"], bootstrap=0, rng=np.random.default_rng(0))
    rows = {r["name"]: r for r in data["entrants"]}
    a, b = _cells(data, "a"), _cells(data, "b")
    assert a["sigma"] == f"{rows['a']['sigma']:.2f}"
    assert a["finish rate (%)"] == "67" and b["finish rate (%)"] == "33"  # won 2 of 3, 1 of 3
    text = markdown(data, "T")
    header = next(line for line in text.splitlines() if line.startswith("| # "))
    assert "| rating mu | sigma | ordinal |" in header and "| finish rate (%) |" in header
    assert "3 races; rating: openskill PlackettLuce (mu, and sigma its uncertainty), ordered " \
           "by the ordinal, mu - 3 sigma, a conservative rating;" in text
    assert _cells(standings([], ["a", "b"], bootstrap=0, rng=np.random.default_rng(0)),
                  "a")["finish rate (%)"] == "-"  # no races: no rate
    from tournaments.ratings import _percent

    counts = ((6, 48), (1, 200), (0, 3), (3, 3), (23, 40), (57, 200), (1, 3), (2, 3))
    assert [_percent(*c) for c in counts] == ["13", "1", "0", "100", "58", "29", "33", "67"]


def test_counts_are_singular_for_one_and_negative_zero_prints_as_zero():
    from tournaments.ratings import races_count
    from tournaments.wording import fixed, plural

    assert races_count({"races": 2, "tracks": ["oval"]}) == "2 races on 1 track"
    assert races_count({"races": 1, "tracks": ["oval", "slalom"]}) == "1 race on 2 tracks"
    assert races_count({"races": 0}) == "0 races" and plural(1, "start slot") == "1 start slot"
    assert fixed(-0.0, 2) == "0.00" and fixed(-0.004, 2) == "0.00" and fixed(-0.006, 2) == "-0.01"
    signed = [fixed(v, 2, sign=True) for v in (0.0, -0.004, 0.004, 0.006, -0.006, 1.5)]
    assert signed == ["0.00", "0.00", "0.00", "+0.01", "-0.01", "+1.50"]  # a difference
    backwards = _race(["a", "b"], progress=-0.001)  # the winner ends a hair behind the line
    data = standings([backwards], ["a", "b"], bootstrap=0, rng=np.random.default_rng(0))
    assert _cells(data, "a")["mean progress (laps)"] == "0.00"
    assert "1 race;" in markdown(data, "T")
