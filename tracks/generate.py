"""Procedural tracks: closed centre lines around a centre, valid by construction.

Control points are placed by angle around the middle of the area (so the loop never crosses
itself) at random distances, with random widths; the smooth curve through them gives corners of
varied radius. A candidate that fails validation (a corner too tight for its width, a track
too close to itself) or whose grid fits none of the random-start ranges is replaced by the
next candidate from a generator derived from the same seed, so the same seed always gives the
same track.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from tracks import geometry, io
from tracks.geometry import exact_number as _exact
from tracks.schema import (
    CAR_WIDTH,
    DEFAULT_CHECKPOINT_COUNT,
    DEFAULT_START_SLOTS,
    Randomize,
    Track,
    TrackError,
)
from tracks.seeds import seeded_rng

MAX_ATTEMPTS = 1000
"""Candidates tried before giving up (with the defaults, seeds 0 to 999 need 5.6 on average,
at most 40; a fixed count of 12 to 14 points, or of 4, 17 to 52 on average and 200 or more
for about 2 seeds in 100)."""
NARROW_ATTEMPTS = 200
"""Candidates after which a seed gives up when most of them failed for want of width (their
start grid or random starts did not fit: about 4 in 5 at a constant width of 32 or 33, 1 in
200 with the defaults): wider tracks are needed, not more draws."""
MAX_CONTROL_POINTS = 100
"""Most control points asked for (``n_points``; more only crowd the largest area). A stadium
gets as many per unit of length as a round track of its breadth, so more in all."""
SMOOTH_POINTS = 14
"""Loops of more control points than this are smoothed more (:func:`_candidate`)."""
MAX_SEED = 2**64 - 1
"""Largest seed (the generated name and description hold it)."""
RANDOMIZE_CHOICES = (
    Randomize(x=(-10.0, 10.0), y=(-10.0, 10.0), heading=(-30.0, 30.0)),
    Randomize(x=(-5.0, 5.0), y=(-5.0, 5.0), heading=(-15.0, 15.0)),
    Randomize(x=(-5.0, 5.0), y=(-5.0, 5.0), heading=(-5.0, 5.0)),
    Randomize(x=(-3.0, 3.0), y=(-3.0, 3.0), heading=(-10.0, 10.0)),
    Randomize(x=(-2.0, 2.0), y=(-2.0, 2.0), heading=(-5.0, 5.0)),
)
"""Randomised-start ranges a generated track gets: the widest that keeps every car a random
start can place clear of the walls (a candidate that not even the last fits is replaced)."""


AREA_MARGIN = 40.0
"""Units each side of the area holds beyond four times the widest width (:func:`generate`)."""
ELONGATED = 2.0
"""Areas whose loop would be longer than this many times its breadth get a stadium (two
straights and two round ends) instead of an ellipse, whose ends would be too tight to drive."""

CROWDED = 0.45
"""Mean track width over the ellipse's shorter half-axis past which control points are drawn
nearer the ellipse. At most 0.45 every draw is as it always was: the default widths give
0.31 in the default area and 0.42 in the smallest area they fit."""


def _stadium_points(
    rng: np.random.Generator, n: int, semi: np.ndarray, jitter: float = 0.3, extra: int = 0
) -> np.ndarray:
    """Control points round a stadium of half-sizes ``semi``, relative to its middle.

    The stadium's ends are half circles as wide as the area is broad. A round track of that
    breadth would get ``n`` points; the stadium gets as many per unit of length, evenly spread
    with ``jitter`` (a fraction of their spacing), each moved in towards the middle of its
    straight or end by up to 0.3 of the end's radius (neighbours' depths averaged, 2 +
    ``extra`` times, so the loop stays smooth).
    """
    long_axis = int(np.argmax(semi))
    r = float(min(semi))
    half = float(max(semi)) - r  # half the length of a straight
    cap = math.pi * r
    perimeter = 4 * half + 2 * cap
    count = max(n, round(n * perimeter / (2 * cap)))
    s = ((np.arange(count) + rng.uniform(-jitter, jitter, count)) / count % 1.0) * perimeter
    depth = rng.uniform(0.0, 0.3 * r, count)
    for _ in range(2 + extra):
        depth = 0.5 * depth + 0.25 * (np.roll(depth, 1) + np.roll(depth, -1))
    out = np.empty((count, 2))
    for k, (arc, d) in enumerate(zip(s, depth, strict=True)):
        # From the middle of the first end, anticlockwise: end, top straight, end, bottom.
        if arc < cap / 2 or arc >= perimeter - cap / 2:
            a = (arc if arc < cap / 2 else arc - perimeter) / r
            u, v = half + (r - d) * math.cos(a), (r - d) * math.sin(a)
        elif arc < cap / 2 + 2 * half:
            u, v = half - (arc - cap / 2), r - d
        elif arc < 1.5 * cap + 2 * half:
            a = math.pi / 2 + (arc - cap / 2 - 2 * half) / r
            u, v = -half + (r - d) * math.cos(a), (r - d) * math.sin(a)
        else:
            u, v = -half + (arc - 1.5 * cap - 2 * half), -(r - d)
        out[k] = (u, v) if long_axis == 0 else (v, u)
    return out


def _smoothed(values: NDArray[np.float64]) -> NDArray[np.float64]:
    """(n,) values around a loop, each averaged with its neighbours (weights 0.2, 0.6, 0.2)."""
    return 0.6 * values + 0.2 * (np.roll(values, 1) + np.roll(values, -1))


def _candidate(
    rng: np.random.Generator,
    size: tuple[float, float],
    n_points: tuple[int, int],
    width: tuple[float, float],
) -> dict[str, Any]:
    """One candidate centre line (points rounded to 0.1 unit, widths to 0.5)."""
    n = int(rng.integers(n_points[0], n_points[1] + 1))
    w, h = size
    margin = width[1] / 2 + 8.0
    semi = np.array([w / 2 - margin, h / 2 - margin]) * 1.08
    # Past SMOOTH_POINTS control points, closer together, the jitter shrinks and the distances
    # and widths are smoothed more, so that a loop of many points is no more crooked than one
    # of few (at most SMOOTH_POINTS, the draws are as they always were).
    extra = math.ceil((n / SMOOTH_POINTS) ** 2) - 1 if n > SMOOTH_POINTS else 0
    jitter = 0.3 * min(1.0, SMOOTH_POINTS / n)
    # Angles evenly spread with jitter; distances as a fraction of the ellipse that fits.
    angles = (np.arange(n) + rng.uniform(-jitter, jitter, n)) * 2 * math.pi / n
    fraction = rng.uniform(0.3, 1.0, n)
    # A track wide for its area gets its points nearer the ellipse (the same draws, rescaled),
    # since a point drawn far in makes a corner tighter than half its width.
    crowding = float(np.mean(width)) / float(min(semi))
    if crowding > CROWDED:
        least = min(0.9, 0.3 + (crowding - CROWDED) * 3)
        fraction = least + (fraction - 0.3) * (1.0 - least) / 0.7
    # Neighbours not too different: a smoother loop has fewer impossible corners.
    for _ in range(1 + extra):
        fraction = _smoothed(fraction)
    if max(semi) > ELONGATED * min(semi):
        xy = _stadium_points(rng, n, semi / 1.08, jitter, extra)
    else:
        xy = np.stack([np.cos(angles), np.sin(angles)], 1) * semi * fraction[:, None]
    xy = np.round(xy + np.array([w / 2, h / 2]), 1)
    widths = rng.uniform(width[0], width[1], len(xy))
    for _ in range(extra):
        widths = _smoothed(widths)
    widths = np.round(widths * 2) / 2
    if rng.random() < 0.5:  # half the tracks run the other way round
        xy, widths = xy[::-1], widths[::-1]
    shift = int(rng.integers(n))  # the finish line at a random control point
    xy, widths = np.roll(xy, shift, axis=0), np.roll(widths, shift)
    return {
        "points": [[float(x), float(y)] for x, y in xy],
        "width": [float(v) for v in widths],
    }


def generate(
    seed: int,
    *,
    size: tuple[float, float] = (600.0, 450.0),
    n_points: tuple[int, int] = (8, 14),
    width: tuple[float, float] = (40.0, 80.0),
    name: str | None = None,
) -> Track:
    """A procedural closed centre-line track; the same arguments always give the same track.

    Args:
        seed: non-negative integer seed.
        size: (width, height) of the area, units.
        n_points: inclusive range of the number of control points. Each candidate draws it
            evenly, but candidates with more points are replaced more often, so tracks lean
            to the low end of the range (``docs/track-format.md``); ``(n, n)`` fixes it.
        width: range of the track width at each control point, units.
        name: the track's name; default ``generated-{seed}``.

    Raises:
        TrackError: the arguments cannot give a track (e.g. an area too small for the widths).
    """
    if (isinstance(seed, bool) or not isinstance(seed, int | np.integer)
            or not 0 <= seed <= MAX_SEED):
        raise TrackError("generate", "seed", f"expected a whole number in 0..2**64-1, got "
                                             f"{seed!r}")
    size = _pair(size, "size", whole=False)
    n_points = _pair(n_points, "n_points", whole=True)
    width = _pair(width, "width", whole=False)
    if not (4 <= n_points[0] <= n_points[1] <= MAX_CONTROL_POINTS):
        raise TrackError("generate", "n_points",
                         f"expected 4 <= low <= high <= {MAX_CONTROL_POINTS}, got {n_points}")
    if not (0 < width[0] <= width[1] < math.inf):
        raise TrackError("generate", "width", f"expected finite 0 < low <= high, got {width}")
    widths = f"{_exact(width[0])} to {_exact(width[1])}"
    if width[0] < io.MIN_WIDTH:
        raise TrackError("generate", "width", f"{widths}: a track is at least {io.MIN_WIDTH:g} "
                         f"wide (a car is {CAR_WIDTH:g} wide and keeps off the walls)")
    if width[1] < 2 * CAR_WIDTH:
        # A grid slot stands a quarter of the local width off the centre line
        # (geometry.grid_slots), so its car's side reaches width / 4 + CAR_WIDTH / 2 from the
        # line: past the wall at width / 2 wherever the width is under 2 CAR_WIDTH.
        raise TrackError(
            "generate", "width",
            f"{widths}: the two-wide start grid puts each car a quarter of the width off the "
            f"centre line, so a car {CAR_WIDTH:g} wide needs widths of at least "
            f"{2 * CAR_WIDTH:g} (more with random starts; the default is 40 to 80)",
        )
    if _least_side(width[1]) > io.MAX_SIDE:  # no size holds them (inf for the widest floats)
        raise TrackError(
            "generate", "width",
            f"{widths}: each side of the area must be at least 4 times the widest width plus "
            f"{AREA_MARGIN:g}, and a side is at most {io.MAX_SIDE:g}, so the widest width is "
            f"at most {_exact((io.MAX_SIDE - AREA_MARGIN) / 4)}",
        )
    if not all(0 < side <= io.MAX_SIDE for side in size):  # nan and inf too, before any loop
        raise TrackError("generate", "size", f"each side must be in (0, {io.MAX_SIDE:g}], got "
                                             f"{_exact(size[0])} x {_exact(size[1])}")
    if min(size) < _least_side(width[1]):
        raise TrackError(
            "generate",
            "size",
            f"{_exact(size[0])} x {_exact(size[1])} is too small for widths up to "
            f"{_exact(width[1])} (each side at least {_exact(_least_side(width[1]))})",
        )
    track_name = f"generated-{seed}" if name is None else name
    last: TrackError | None = None
    narrow = 0  # candidates whose start grid or random starts did not fit
    last_narrow: TrackError | None = None
    attempts = 0
    for attempt in range(MAX_ATTEMPTS):
        if attempt >= NARROW_ATTEMPTS and 2 * narrow > attempt:
            break
        attempts = attempt + 1
        rng = seeded_rng((seed, attempt))
        doc = {
            "format": 1,
            "name": track_name,
            "description": f"procedural track, seed {seed}",
            "size": [float(size[0]), float(size[1])],
            "centerline": _candidate(rng, (float(size[0]), float(size[1])), n_points, width),
            "checkpoints": {"count": DEFAULT_CHECKPOINT_COUNT},
            "start": {"slots": DEFAULT_START_SLOTS},
        }
        try:
            # Compiled once, with its random-start ranges: the distance grids cost the most.
            ranges = _random_starts(io.from_data(doc, source="generated", compile=False))
            if ranges is not None:
                return io.from_data({**doc, "randomize": ranges}, source="generated")
            failed = TrackError("generated", "randomize", "no random-start ranges fit the grid")
        except TrackError as e:
            if e.field in ("name", "size", "size[0]", "size[1]"):
                raise e.in_file("generate") from None
            failed = e
        last = failed
        if failed.field == "randomize" or failed.field.startswith("start"):
            narrow, last_narrow = narrow + 1, failed
    if 2 * narrow > attempts:
        last = last_narrow
        hint = (f"; the two-wide start grid with random starts needs wider tracks than "
                f"{widths} (the default is 40 to 80)")
    else:
        hint = "; another seed, or other points or widths, may give one"
    raise TrackError(
        "generate", "",
        f"no valid track in {attempts} attempts for seed {seed} ({last}){hint}",
    )


def _least_side(widest: float) -> float:
    """The shortest side of an area that holds a generated loop of widths up to ``widest``."""
    return 4 * widest + AREA_MARGIN


def _pair(value: Any, field: str, *, whole: bool) -> tuple[Any, Any]:
    """``value`` as a (low, high) pair of numbers (whole numbers if ``whole``), or a
    :class:`TrackError` naming ``field``."""
    kinds = (int, np.integer) if whole else (int, float, np.integer, np.floating)
    # An ordered pair only: a set's order is arbitrary (it would swap width and height).
    items = tuple(value) if isinstance(value, list | tuple | np.ndarray) else ()
    if len(items) != 2 or any(isinstance(v, bool) or not isinstance(v, kinds) for v in items):
        what = "whole numbers" if whole else "numbers"
        raise TrackError("generate", field, f"expected a pair of {what}, got {value!r}")
    if whole:
        return int(items[0]), int(items[1])
    return float(items[0]), float(items[1])


def _random_starts(track: Track) -> dict[str, list[float]] | None:
    """The ``randomize`` document of the first of :data:`RANDOMIZE_CHOICES` the track's slots
    allow (None if none does: the candidate is then replaced, so every generated track has
    random starts)."""
    area = track.drivable_area()
    for choice in RANDOMIZE_CHOICES:
        try:
            geometry.check_random_starts(area, track.start, choice)
        except TrackError:
            continue
        return {"x": list(choice.x), "y": list(choice.y), "heading": list(choice.heading)}
    return None
