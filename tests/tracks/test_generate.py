"""Procedural tracks: valid for many seeds, the same seed giving the same track."""

from __future__ import annotations

import sys

import numpy as np
import pytest

import tracks
from tracks import TrackError

SEEDS = range(100)


@pytest.mark.slow
def test_a_hundred_seeds_give_valid_tracks():
    lengths, widths, points = [], [], []
    for seed in SEEDS:
        t = tracks.generate(seed=seed)  # validated (and compiled) on the way out
        assert t.style == "centerline" and t.name == f"generated-{seed}"
        assert t.size == (600.0, 450.0)
        assert len(t.checkpoints) == 12 and len(t.start) == 8
        line = t.centerline
        assert line is not None and 8 <= len(line.points) <= 14
        lengths.append(t.lap_length)
        widths.extend(line.widths())
        points.append(len(line.points))
    assert min(widths) >= 40 and max(widths) <= 80
    assert np.std(lengths) > 50, "tracks vary in length"
    assert len(set(points)) >= 5, "and in their number of control points"


def test_same_seed_same_track_bit_for_bit():
    a, b = tracks.generate(seed=11), tracks.generate(seed=11)
    assert a == b
    assert a.to_yaml() == b.to_yaml()
    assert np.array_equal(a.compiled.reference_line, b.compiled.reference_line)
    assert tracks.generate(seed=12) != a


def test_generated_track_round_trips():
    t = tracks.generate(seed=3)
    again = tracks.parse(t.to_yaml())
    assert again == t
    assert "checkpoints: {count: 12}" in t.to_yaml() and "start: {slots: 8}" in t.to_yaml()
    assert "randomize:" in t.to_yaml()


def test_generated_tracks_get_the_widest_random_starts_their_grid_allows():
    from tracks import geometry
    from tracks.generate import RANDOMIZE_CHOICES

    seen = set()
    for seed in range(12):
        t = tracks.generate(seed=seed)
        assert t.randomize in RANDOMIZE_CHOICES, seed
        area = geometry.drivable_area(t)
        k = RANDOMIZE_CHOICES.index(t.randomize)
        for wider in RANDOMIZE_CHOICES[:k]:  # every wider choice puts a car into a wall
            with pytest.raises(tracks.TrackError, match="touches a wall"):
                geometry.check_random_starts(area, t.start, wider)
        seen.add(k)
    assert len(seen) >= 2, "the choice depends on the track"


def test_options_are_respected():
    t = tracks.generate(seed=5, size=(800, 600), n_points=(6, 6), width=(50, 60), name="mine")
    assert t.name == "mine" and t.size == (800.0, 600.0)
    assert t.centerline is not None and len(t.centerline.points) == 6
    assert all(50 <= w <= 60 for w in t.centerline.widths())


@pytest.mark.parametrize(("size", "n"), [((600, 450), 20), ((600, 450), 50), ((600, 450), 100),
                                       ((2000, 2000), 60), ((2000, 360), 50)])
def test_many_control_points_give_valid_tracks(size, n):
    """Loops of many control points (closer together) are smoothed more, so they fit as
    often as loops of few: valid tracks with exactly n points, for every seed tried."""
    for seed in range(3):
        t = tracks.generate(seed=seed, size=size, n_points=(n, n))  # validated on the way out
        assert t.centerline is not None
        if size == (2000, 360):  # a stadium: as many points per unit of length as a round track
            assert len(t.centerline.points) > n
        else:
            assert len(t.centerline.points) == n


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"seed": -1}, "seed"),
        ({"seed": 1.5}, "seed"),
        ({"seed": 1, "size": (100, 100)}, "size"),
        ({"seed": 1, "width": (0, 10)}, "width"),
        ({"seed": 1, "n_points": (3, 5)}, "n_points"),
        ({"seed": 1, "name": "Bad Name"}, "name"),
        # Beyond the format's 2000 per side: refused before any point is made (1e9 grew
        # memory without end, inf overflowed).
        ({"seed": 1, "size": (1e9, 600)}, "size"),
        ({"seed": 1, "size": (float("inf"), 600)}, "size"),
        ({"seed": 1, "size": (float("nan"), 600)}, "size"),
        # Shapes and bounds a Python caller can get wrong (the command line cannot).
        ({"seed": 1, "size": (600,)}, "size"),
        ({"seed": 1, "size": 600}, "size"),
        ({"seed": 1, "size": ("600", 450)}, "size"),
        ({"seed": 1, "width": (40, 50, 60)}, "width"),
        ({"seed": 1, "width": (40, float("inf"))}, "width"),
        ({"seed": 1, "n_points": (8, 14.5)}, "n_points"),
        ({"seed": 1, "n_points": (True, 14)}, "n_points"),
        ({"seed": 1, "n_points": (4, 10**7)}, "n_points"),
        ({"seed": 2**64}, "seed"),
        ({"seed": 1, "size": {600, 450}}, "size"),  # a set's order is arbitrary
    ],
)
def test_bad_options_are_track_errors(kwargs, field):
    with pytest.raises(TrackError) as info:
        tracks.generate(**kwargs)
    assert info.value.field == field
    assert info.value.file == "generate"


@pytest.mark.parametrize("size", [(2000, 360), (360, 2000), (900, 360)])
def test_elongated_areas_give_valid_tracks_that_fill_them(size):
    """An ellipse as long as these areas would have ends too tight to drive round; the
    generator lays such loops round a stadium, valid for every seed tried."""
    long_axis = int(np.argmax(size))
    for seed in range(3):
        t = tracks.generate(seed=seed, size=size)  # validated on the way out
        assert t.size == (float(size[0]), float(size[1]))
        assert t.centerline is not None
        along = np.array(t.centerline.points)[:, long_axis]
        assert np.ptp(along) > 0.75 * max(size)


def test_a_candidate_that_no_random_start_ranges_fit_is_replaced(monkeypatch):
    from tracks import geometry
    from tracks.generate import RANDOMIZE_CHOICES

    first = tracks.generate(seed=3)
    checks = []
    real = geometry.check_random_starts

    def refuse_the_first_candidate(area, slots, ranges):
        if ranges in RANDOMIZE_CHOICES:  # the generator's tries (loading checks the others)
            checks.append(ranges)
            if len(checks) <= len(RANDOMIZE_CHOICES):
                raise tracks.TrackError("", "randomize", "touches a wall")
        return real(area, slots, ranges)

    monkeypatch.setattr(geometry, "check_random_starts", refuse_the_first_candidate)
    replaced = tracks.generate(seed=3)
    assert checks[: len(RANDOMIZE_CHOICES)] == list(RANDOMIZE_CHOICES)  # every one was tried
    assert replaced.randomize in RANDOMIZE_CHOICES
    assert replaced.centerline != first.centerline  # another candidate of the same seed


def test_widths_no_grid_fits_are_refused_before_any_attempt(monkeypatch):
    # Under twice a car's width, the grid's cars (a quarter of the width off the line, half a
    # car wide) reach past the wall: refused at once, with no candidate drawn.
    gen = sys.modules["tracks.generate"]

    def drawn(*args, **kwargs):
        raise AssertionError("a candidate was drawn")

    monkeypatch.setattr(gen, "_candidate", drawn)
    with pytest.raises(TrackError, match=r"^generate: width: 12 to 19.9: the two-wide start "
                                         r"grid puts each car a quarter of the width off the "
                                         r"centre line, so a car 10 wide needs widths of at "
                                         r"least 20 \(more with random starts; the default "
                                         r"is 40 to 80\)$"):
        tracks.generate(seed=0, width=(12, 19.9))
    # a low end under the least width of a track: refused at once too (not by narrowing the
    # candidates drawn to those that happen to stay above it)
    with pytest.raises(TrackError, match=r"^generate: width: 5 to 60: a track is at least 11 "
                                         r"wide \(a car is 10 wide and keeps off the walls\)$"):
        tracks.generate(seed=0, width=(5, 60))


@pytest.mark.parametrize(("width", "shown"), [((20, 24), "20 to 24"), ((32, 32), "32 to 32")])
def test_widths_too_narrow_for_the_start_grid_say_so(width, shown):
    # Two cars side by side a quarter of the width from the line, moved by random starts:
    # 20 to 24 units leave no room, and the message says what to change. At 32 four
    # candidates in five fail for want of width and seed 0's 200th on a corner: the message
    # gives a width failure and asks for wider tracks all the same.
    with pytest.raises(TrackError, match=r"^generate: no valid track in 200 attempts for seed "
                                         r"0 \(generated: (start|randomize).*\); the two-wide "
                                         r"start grid with random starts needs wider tracks "
                                         f"than {shown} \\(the default is 40 to 80\\)$"):
        tracks.generate(seed=0, width=width)


@pytest.mark.parametrize(("seed", "n"), [(56, 14), (272, 14), (303, 4)])
def test_fixed_counts_that_rarely_fit_still_give_a_track(seed, n, monkeypatch):
    """These seeds' first 200 candidates all fold back on themselves (12 to 14 points, or 4,
    fit least often); a seed tries up to MAX_ATTEMPTS while its failures are of shape."""
    from tracks.generate import NARROW_ATTEMPTS

    t = tracks.generate(seed=seed, n_points=(n, n))
    assert t.centerline is not None and len(t.centerline.points) == n
    monkeypatch.setattr(sys.modules["tracks.generate"], "MAX_ATTEMPTS", NARROW_ATTEMPTS)
    with pytest.raises(TrackError, match=f"no valid track in {NARROW_ATTEMPTS} attempts for "
                                         f"seed {seed} .*; another seed, or other points or "
                                         "widths, may give one$"):
        tracks.generate(seed=seed, n_points=(n, n))


@pytest.mark.parametrize(("width", "shown"), [((600, 600), "600 to 600"),
                                               ((1e308, 1e308), "1e+308 to 1e+308"),
                                               ((40, 490.0001), "40 to 490.0001")])
def test_widths_no_area_holds_are_refused_naming_the_width(width, shown, monkeypatch):
    """Widths over 490 need a side over 2000: the message blamed the size (``each side at
    least 2440``, ``at least inf``), which no size could satisfy."""
    monkeypatch.setattr(sys.modules["tracks.generate"], "_candidate", None)  # none is drawn
    for size in ((600, 450), (2000, 2000)):
        with pytest.raises(TrackError) as info:
            tracks.generate(seed=1, width=width, size=size)
        assert str(info.value) == (
            f"generate: width: {shown}: each side of the area must be at least 4 times the "
            "widest width plus 40, and a side is at most 2000, so the widest width is at most "
            "490")


def test_the_widest_width_an_area_holds_is_left_to_the_size():
    with pytest.raises(TrackError) as info:
        tracks.generate(seed=1, width=(40, 490))
    assert str(info.value) == ("generate: size: 600 x 450 is too small for widths up to 490 "
                               "(each side at least 2000)")


def test_sizes_and_widths_beyond_their_limits_are_shown_in_full():
    with pytest.raises(TrackError) as info:
        tracks.generate(seed=1, size=(2000.0001, 600))
    assert str(info.value) == "generate: size: each side must be in (0, 2000], got 2000.0001 x 600"
    with pytest.raises(TrackError) as info:
        tracks.generate(seed=1, width=(10.9999999, 60))
    assert str(info.value) == ("generate: width: 10.9999999 to 60: a track is at least 11 wide "
                               "(a car is 10 wide and keeps off the walls)")


@pytest.mark.parametrize(("size", "width"), [((360, 360), (80, 80)), ((450, 450), (102.5, 102.5)),
                                             ((1000, 1000), (240, 240))])
def test_tracks_wide_for_their_area_are_generated(size, width):
    """At the narrowest area their widths allow, wide tracks draw their points nearer the
    ellipse (a point far in makes a corner tighter than half the width): every seed tried
    gives a valid track."""
    for seed in range(8):
        t = tracks.generate(seed=seed, size=size, width=width)  # validated on the way out
        assert t.centerline is not None
        assert all(w == width[0] for w in t.centerline.widths())


@pytest.mark.parametrize(("size", "width", "crowded"), [((600, 450), (40, 80), False),
                                                        ((360, 360), (40, 80), False),
                                                        ((360, 360), (80, 80), True),
                                                        ((1000, 1000), (240, 240), True)])
def test_control_points_keep_off_the_middle_as_the_track_widens(size, width, crowded):
    """Each point of an ellipse loop is the drawn fraction of the ellipse (rounded to 0.1
    unit): drawn from 0.3 up for the default widths and any area they fit, from at least
    min(0.9, 0.3 + 3 (crowding - 0.45)) when the mean width is over 0.45 of the shorter
    half-axis (the crowding)."""
    from tracks.generate import _candidate

    w, h = size
    semi = (np.array([w, h]) / 2 - (width[1] / 2 + 8)) * 1.08
    crowding = np.mean(width) / semi.min()
    assert (crowding > 0.45) == crowded
    least = min(0.9, 0.3 + 3 * (crowding - 0.45)) if crowded else 0.3
    fractions = []
    for seed in range(40):
        doc = _candidate(np.random.default_rng([seed, 0]), (w, h), (8, 14), width)
        xy = np.array(doc["points"]) - np.array([w / 2, h / 2])
        fractions.extend(np.hypot(*(xy / semi).T))
    low = min(fractions)
    assert max(fractions) <= 1.0 + 1e-3
    assert least - 1e-3 <= low < least + 0.1, "as far in as the least fraction, and no further"
