"""Standings of a tournament's races: ratings, points, wins, podiums, progress, hits, with
bootstrap confidence intervals.

* Rating: openskill's Plackett-Luce model of multi-car finishing orders (ties allowed),
  updated race by race in schedule order from mu 25, sigma 25/3; ``ordinal`` is the
  conservative mu - 3 sigma that orders the standings.
* Points: ``points[rank - 1]`` per race (F1's 25-18-15-12-10-8-6-4-2-1 by default); cars that
  tie share the place and each scores its points.
* Wins (rank 1), podiums (rank <= 3), mean progress in laps (progress, checkpoints passed plus
  the fraction of the way to the next, divided by the track's checkpoints per lap, so tracks
  weigh the same; a finisher's is its progress at the step it finished, a little past the
  finish line), finishes, wall and car hits per race.
* Confidence intervals: percentile intervals of a bootstrap over races: the schedule's races
  are resampled with replacement (kept in schedule order) and every figure recomputed,
  the rating included; an entrant absent from a resample does not count for it.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from tournaments.config import F1_POINTS
from tournaments.wording import fixed, plural

#: Initial rating of every entrant, mu and sigma (openskill's defaults).
MU0 = 25.0
SIGMA0 = 25.0 / 3.0


@dataclass(frozen=True)
class Placing:
    """One car's result in a race."""

    driver: str
    """Who drove it."""
    rank: int
    """1 = winner; ties share a rank."""
    progress: float
    """Progress at the end, laps (checkpoints passed / checkpoints per lap)."""
    finished: bool
    """Completed the race's laps."""
    wall_hits: int
    """Wall contacts begun."""
    car_hits: int
    """Car-to-car contacts begun."""


@dataclass(frozen=True)
class RaceRecord:
    """A race: its track and every car's placing."""

    track: str
    """Where it was raced."""
    placings: tuple[Placing, ...]
    """One per car."""

    def __post_init__(self) -> None:
        """Refuse ranks that no race gives: each car's rank is 1 + the cars placed ahead of it
        (ties share a rank: 1, 1, 3), and one driver races once.

        Raises:
            ValueError: ``ranks [0, 1]: not the competition ranks of a race`` and the like.
        """
        ranks = [p.rank for p in self.placings]
        if any(r != 1 + sum(o < r for o in ranks) for r in ranks):
            raise ValueError(f"ranks {ranks}: not the competition ranks of a race (1 + the "
                             "cars ahead; ties share a rank)")
        drivers = [p.driver for p in self.placings]
        if len(set(drivers)) != len(drivers):
            raise ValueError(f"drivers {drivers}: a driver in the race twice")


def plackett_luce(races: Sequence[RaceRecord], names: Sequence[str]) -> dict[str, tuple[float,
                                                                                       float]]:
    """Openskill Plackett-Luce ratings after the races in order: name -> (mu, sigma)."""
    from openskill.models import PlackettLuce

    model = PlackettLuce(mu=MU0, sigma=SIGMA0)
    ratings = {n: model.rating(name=n) for n in names}
    for race in races:
        if len(race.placings) < 2:
            continue
        teams = [[ratings[p.driver]] for p in race.placings]
        updated = model.rate(teams, ranks=[float(p.rank) for p in race.placings])
        for p, team in zip(race.placings, updated, strict=True):
            ratings[p.driver] = team[0]
    return {n: (float(r.mu), float(r.sigma)) for n, r in ratings.items()}


def _figures(
    races: Sequence[RaceRecord], names: Sequence[str], points: Sequence[int]
) -> dict[str, NDArray[np.float64]]:
    """Per-entrant figures (arrays over ``names``) of a list of races."""
    index = {n: i for i, n in enumerate(names)}
    n = len(names)
    acc = {k: np.zeros(n) for k in ("races", "wins", "podiums", "points", "progress",
                                     "finishes", "wall_hits", "car_hits", "rank")}
    for race in races:
        for p in race.placings:
            i = index[p.driver]
            acc["races"][i] += 1
            acc["wins"][i] += p.rank == 1
            acc["podiums"][i] += p.rank <= 3
            acc["points"][i] += points[p.rank - 1] if p.rank <= len(points) else 0
            acc["progress"][i] += p.progress
            acc["finishes"][i] += p.finished
            acc["wall_hits"][i] += p.wall_hits
            acc["car_hits"][i] += p.car_hits
            acc["rank"][i] += p.rank
    count = acc["races"]
    with np.errstate(invalid="ignore", divide="ignore"):
        per = {k: np.where(count > 0, acc[k] / count, np.nan)
               for k in ("points", "progress", "wall_hits", "car_hits", "rank", "wins",
                         "podiums", "finishes")}
    rating = plackett_luce(races, names)
    mu = np.array([rating[nm][0] for nm in names])
    sigma = np.array([rating[nm][1] for nm in names])
    return {
        **{k: acc[k] for k in ("races", "wins", "podiums", "points", "finishes")},
        "points_per_race": per["points"],
        "win_rate": per["wins"],
        "podium_rate": per["podiums"],
        "finish_rate": per["finishes"],
        "mean_progress": per["progress"],
        "mean_rank": per["rank"],
        "wall_hits_per_race": per["wall_hits"],
        "car_hits_per_race": per["car_hits"],
        "mu": mu,
        "sigma": sigma,
        "ordinal": mu - 3.0 * sigma,
    }


#: Figures that get a bootstrap confidence interval.
CI_FIGURES = ("mu", "ordinal", "points_per_race", "win_rate", "podium_rate", "mean_progress",
              "mean_rank", "wall_hits_per_race", "car_hits_per_race")


def standings(
    races: Sequence[RaceRecord],
    names: Sequence[str],
    *,
    points: Sequence[int] = F1_POINTS,
    bootstrap: int = 200,
    confidence: float = 0.95,
    rng: np.random.Generator,
    on_resample: Callable[[int, int], None] | None = None,
) -> dict[str, Any]:
    """The standings as JSON-ready data, best first by rating ordinal.

    Args:
        races: the races in schedule order.
        names: every entrant (also those who never raced).
        points: points for places 1, 2, ...
        bootstrap: resamples of the races for the intervals (0: no intervals).
        confidence: coverage of the intervals.
        rng: the resampling's source.
        on_resample: called with (resamples done, bootstrap) after each resample (each
            rates every race again).

    Returns:
        ``{"model", "races", "bootstrap", "confidence", "points", "entrants": [...]}``; each
        entrant has its figures and ``ci`` (figure -> [low, high]) for :data:`CI_FIGURES`.
    """
    for race in races:
        for p in race.placings:
            if p.driver not in names:
                raise ValueError(f"race on {race.track}: unknown entrant {p.driver!r}")
    figures = _figures(races, names, points)
    low_q, high_q = (1.0 - confidence) / 2.0, 1.0 - (1.0 - confidence) / 2.0
    ci: dict[str, NDArray[np.float64]] = {}
    if bootstrap > 0 and races:
        draws = {k: np.empty((bootstrap, len(names))) for k in CI_FIGURES}
        for b in range(bootstrap):
            pick = np.sort(rng.integers(0, len(races), len(races)))
            sample = [races[i] for i in pick.tolist()]
            f = _figures(sample, names, points)
            absent = f["races"] == 0
            for k in CI_FIGURES:
                draws[k][b] = np.where(absent, np.nan, f[k])
            if on_resample is not None:
                on_resample(b + 1, bootstrap)
        for k in CI_FIGURES:
            col = draws[k]
            ok = ~np.all(np.isnan(col), axis=0)
            band = np.full((2, len(names)), np.nan)
            if ok.any():
                band[:, ok] = np.nanquantile(col[:, ok], [low_q, high_q], axis=0)
            ci[k] = band
    order = sorted(range(len(names)),
                   key=lambda i: (-figures["ordinal"][i], -figures["points"][i], names[i]))
    entrants = []
    for place, i in enumerate(order, start=1):
        row: dict[str, Any] = {"place": place, "name": names[i]}
        for k, v in figures.items():
            value = float(v[i])
            row[k] = None if np.isnan(value) else (int(value) if k in
                                                   ("races", "wins", "podiums", "finishes")
                                                   else value)
        row["points"] = int(figures["points"][i])
        row["ci"] = {k: [_num(ci[k][0, i]), _num(ci[k][1, i])] for k in ci}
        entrants.append(row)
    return {
        "model": "openskill PlackettLuce",
        "races": len(races),
        "bootstrap": bootstrap,
        "confidence": confidence,
        "points": list(points),
        "entrants": entrants,
        "head_to_head": head_to_head(races, [names[i] for i in order]),
    }


def head_to_head(races: Sequence[RaceRecord], names: Sequence[str]
                 ) -> dict[str, dict[str, dict[str, int]]]:
    """How each pair of entrants fared in the races both were in: ``{a: {b: {"ahead": n,
    "met": m}}}``, ``a`` placed ahead of ``b`` (a lower rank; a tie counts for neither) in
    ``n`` of the ``m`` races they met in; pairs that never met are left out, and the rows
    and columns keep the order of ``names``."""
    ahead = {a: dict.fromkeys(names, 0) for a in names}
    met = {a: dict.fromkeys(names, 0) for a in names}
    for race in races:
        for p in race.placings:
            for q in race.placings:
                if p.driver != q.driver:
                    met[p.driver][q.driver] += 1
                    ahead[p.driver][q.driver] += int(p.rank < q.rank)
    return {a: {b: {"ahead": ahead[a][b], "met": met[a][b]} for b in names if met[a][b]}
            for a in names}


def _num(x: float) -> float | None:
    return None if np.isnan(x) else float(x)


#: The standings table's column headings (``standings.md`` and the report).
STANDINGS_COLUMNS = ("#", "entrant", "rating mu", "sigma", "ordinal", "points", "points/race",
                     "wins", "podiums", "races", "finish rate (%)", "mean progress (laps)",
                     "wall hits/race", "car hits/race")


def _band(row: Mapping[str, Any], key: str, digits: int) -> str:
    band = row.get("ci", {}).get(key)
    if not band or band[0] is None:
        return ""
    return f"[{fixed(band[0], digits)}, {fixed(band[1], digits)}]"


def _fmt(value: Any, digits: int) -> str:
    return "-" if value is None else fixed(value, digits)


def _percent(part: float, whole: float) -> str:
    """``part`` of ``whole`` as a whole percentage rounded half up (1 of 8, 12.5 %, reads 13;
    23 of 40 reads 58, which ``100 * 0.575`` in floats would not), ``-`` for a whole of 0."""
    part, whole = int(part), int(whole)  # counts
    return "-" if whole == 0 else f"{(200 * part + whole) // (2 * whole)}"


def standings_cells(row: Mapping[str, Any]) -> list[tuple[str, str]]:
    """An entrant's row of the standings (of :func:`standings`) as ``(value, bracket)`` texts,
    one per :data:`STANDINGS_COLUMNS` (``bracket``: ``[low, high]``, or empty)."""
    return [
        (str(row["place"]), ""), (str(row["name"]), ""),
        (fixed(row["mu"], 2), _band(row, "mu", 1)), (fixed(row["sigma"], 2), ""),
        (fixed(row["ordinal"], 2), ""),
        (str(row["points"]), ""),
        (_fmt(row["points_per_race"], 2), _band(row, "points_per_race", 1)),
        (str(row["wins"]), ""), (str(row["podiums"]), ""), (str(row["races"]), ""),
        (_percent(row["finishes"], row["races"]), ""),
        (_fmt(row["mean_progress"], 2), _band(row, "mean_progress", 2)),
        (_fmt(row["wall_hits_per_race"], 1), ""), (_fmt(row["car_hits_per_race"], 1), ""),
    ]


def rating_note(data: Mapping[str, Any]) -> str:
    """What the rating columns of the standings' tables are and how the tables are ordered:
    ``rating: openskill PlackettLuce (mu, and sigma its uncertainty), ordered by the ordinal,
    mu - 3 sigma, a conservative rating``."""
    return (f"rating: {data['model']} (mu, and sigma its uncertainty), ordered by the ordinal, "
            "mu - 3 sigma, a conservative rating")


def races_count(data: Mapping[str, Any]) -> str:
    """How many races the standings rate, and on how many tracks where they say (``12 races
    on 3 tracks``)."""
    tracks = data.get("tracks")
    where = "" if tracks is None else f" on {plural(len(tracks), 'track')}"
    return plural(int(data["races"]), "race") + where


def standings_note(data: Mapping[str, Any]) -> str:
    """The sentence under a standings table (``standings.md`` and the report): the races, the
    rating and its order, the points and the brackets."""
    return (f"{races_count(data)}; {rating_note(data)}; points "
            f"{'-'.join(str(p) for p in data['points'])}; {brackets_note(data)}.")


def brackets_note(data: Mapping[str, Any]) -> str:
    """What the brackets of the standings' tables are (``brackets: 95% bootstrap intervals
    over 200 resamples of the races``), or that there are none."""
    if not data["races"]:
        return "no brackets: no races"
    if not data["bootstrap"]:
        return "no brackets: no bootstrap resamples"
    pct = round(100 * float(data["confidence"]))
    return (f"brackets: {pct}% bootstrap intervals over {data['bootstrap']} resamples of the "
            "races")


def _md_cell(text: object) -> str:
    """``text`` as one Markdown table cell: a ``|`` (which would end the cell) is escaped and a
    line break is a space; the rest is left as written, for the file is read as text too."""
    return " ".join(str(text).replace("|", "\\|").splitlines())


def same_drivers_note(data: Mapping[str, Any], same: Sequence[str]) -> str | None:
    """What the ratings of entrants that drive alike (``same``: the generalist and the
    specialists that kept it) say of the races' noise, or None for fewer than two of them
    among the entrants: ``"Drivers alike: specialist-chicane and specialist-twisty drive as the
    generalist ...: their ratings, mu 20.30 to 29.00, ..."`` (a sentence that keeps the
    names' spelling)."""
    rows = [r for r in data["entrants"] if r["name"] in same]
    if len(rows) < 2:
        return None
    copies = [r["name"] for r in rows if r["name"] != same[0]]
    mus = [r["mu"] for r in rows]
    return (f"Drivers alike: {' and '.join(copies)} {'drives' if len(copies) == 1 else 'drive'}"
            f" as the {same[0]} (the final selection kept it): their ratings, mu "
            f"{fixed(min(mus), 2)} to {fixed(max(mus), 2)}, differ by the races' chance alone "
            "(grid slots, whom they meet), a measure of how far apart two ratings must be to "
            "tell drivers apart")


def markdown(data: Mapping[str, Any], title: str = "Standings") -> str:
    """``standings.md``: the standings of :func:`standings` as a Markdown table."""
    lines = [
        f"# {title}",
        "",
        standings_note(data),
        "",
        "| " + " | ".join(STANDINGS_COLUMNS) + " |",
        "|" + "---|" * len(STANDINGS_COLUMNS),
    ]
    for row in data["entrants"]:
        cells = [_md_cell(f"{value} {band}" if band else value)
                 for value, band in standings_cells(row)]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def head_to_head_markdown(data: Mapping[str, Any]) -> str:
    """``standings.md``'s section ``## Head to head`` (:func:`head_to_head_cells`), or ``""``
    for standings without it."""
    table = head_to_head_cells(data)
    if not table:
        return ""
    lines = ["## Head to head", "", f"{HEAD_TO_HEAD_NOTE}.", "",
             "| " + " | ".join(table[0]) + " |", "|" + "---|" * len(table[0])]
    lines += ["| " + " | ".join(_md_cell(c) for c in row) + " |" for row in table[1:]]
    return "\n".join(lines) + "\n"


#: What a cell of the head-to-head table is.
HEAD_TO_HEAD_NOTE = ("Each cell: the races the row's entrant finished ahead of the column's, "
                     "of the races both were in (a tie counts for neither); columns by place "
                     "in the standings")


def head_to_head_cells(data: Mapping[str, Any]) -> list[list[str]]:
    """The head-to-head table of :func:`standings`' data, heading first (``#``, ``entrant``,
    then one column per place), ``ahead/met`` in each cell, ``-`` on the diagonal and empty
    for a pair that never met; no rows where the data has no ``head_to_head``."""
    h2h = data.get("head_to_head")
    if not h2h:
        return []
    names = [row["name"] for row in data["entrants"]]
    rows = [["#", "entrant", *(str(k) for k in range(1, len(names) + 1))]]
    for k, a in enumerate(names, start=1):
        cells = []
        for b in names:
            pair = h2h.get(a, {}).get(b)
            cells.append("-" if a == b else "" if pair is None
                         else f"{pair['ahead']}/{pair['met']}")
        rows.append([str(k), a, *cells])
    return rows


__all__ = [
    "CI_FIGURES",
    "HEAD_TO_HEAD_NOTE",
    "MU0",
    "SIGMA0",
    "STANDINGS_COLUMNS",
    "Placing",
    "RaceRecord",
    "brackets_note",
    "head_to_head",
    "head_to_head_cells",
    "head_to_head_markdown",
    "markdown",
    "plackett_luce",
    "races_count",
    "rating_note",
    "same_drivers_note",
    "standings",
    "standings_cells",
    "standings_note",
]
