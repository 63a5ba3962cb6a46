"""Geometry against analytic values: smoothed circles, ribbons, car footprints, grids, gates."""

from __future__ import annotations

import math

import numpy as np
import pytest

import tracks
from tracks import geometry
from tracks.schema import CAR_LENGTH, CAR_WIDTH, Centerline, Randomize, StartSlot


def circle(r: float = 100.0, n: int = 16, c: tuple[float, float] = (200.0, 200.0)):
    # Clockwise on screen (angles grow towards +y), point 0 at the bottom.
    return tuple(
        (
            c[0] + r * math.cos(math.pi / 2 + 2 * math.pi * k / n),
            c[1] + r * math.sin(math.pi / 2 + 2 * math.pi * k / n),
        )
        for k in range(n)
    )


def test_smoothed_circle_has_the_circle_length_and_radius():
    curve = geometry.sample_centerline(Centerline(circle(), 40.0))
    assert curve.length == pytest.approx(2 * math.pi * 100, rel=2e-3)
    radius = np.hypot(*(curve.points - (200, 200)).T)
    assert radius.min() > 99.0 and radius.max() < 100.5
    spacing = np.diff(curve.arc)
    assert spacing.max() <= geometry.SAMPLE_SPACING + 1e-9
    assert np.allclose(curve.points[0], (200, 300))
    assert np.allclose(curve.control_arc, np.arange(16) * curve.length / 16, atol=1.0)


def test_ribbon_of_a_circle_is_an_annulus_of_the_width():
    curve = geometry.sample_centerline(Centerline(circle(), 40.0))
    band = geometry.ribbon(curve, (400, 400))
    assert len(band.interiors) == 1
    assert band.area == pytest.approx(math.pi * (120**2 - 80**2), rel=5e-3)
    inner = np.hypot(*(np.asarray(band.interiors[0].coords) - (200, 200)).T)
    assert inner.min() > 79.0 and inner.max() < 80.6


@pytest.mark.parametrize("half_width", [95.0, 105.0, 150.0])
def test_a_circle_is_a_track_only_while_its_radius_exceeds_half_the_width(half_width):
    # Past half-width = radius the inner edge is a small circle run backwards: a simple ring
    # inside the outer one, so only the direction of the edge tells the band has folded.
    line = Centerline(circle(r=100.0, n=24, c=(300.0, 300.0)), 2 * half_width)
    if half_width < 100.0:
        curve = geometry.sample_centerline(line)
        assert geometry.ribbon(curve, (600, 600)).area == pytest.approx(
            math.pi * ((100 + half_width) ** 2 - (100 - half_width) ** 2), rel=2e-3
        )
        return
    words = rf"tighter than half the track width \({half_width:g}\), so its inner edge folds back"
    with pytest.raises(tracks.TrackError, match=r"centerline.points\[\d+\].*" + words):
        geometry.sample_centerline(line)


@pytest.mark.parametrize("half_width", [45.0, 55.0, 80.0])
def test_a_square_is_a_track_only_while_its_sides_exceed_the_width(half_width):
    # Straight sides of 100 with mitred corners: past half-width 50 the inner edge is a smaller
    # square run backwards, again a simple ring inside the outer one.
    square = ((250.0, 250.0), (150.0, 250.0), (150.0, 150.0), (250.0, 150.0))
    line = Centerline(square, 2 * half_width, smooth=False)
    if half_width < 50.0:
        band = geometry.ribbon(geometry.sample_centerline(line), (400, 400))
        assert band.area == pytest.approx((100 + 2 * half_width) ** 2 - (100 - 2 * half_width) ** 2)
        return
    with pytest.raises(tracks.TrackError, match="inner edge folds back"):
        geometry.sample_centerline(line)


def test_an_edge_that_folds_into_a_spike_is_refused():
    # A hairpin widening through its apex: the inner edge runs about 10 units backwards
    # without crossing itself, which would leave a thin spike of wall inside the corner.
    points = (
        (300.0, 250.0),
        (120.0, 250.0),
        (60.0, 190.0),
        (120.0, 130.0),
        (300.0, 130.0),
        (360.0, 190.0),
    )
    with pytest.raises(tracks.TrackError, match=r"centerline.points\[2\].*folds back"):
        geometry.sample_centerline(Centerline(points, (40.0, 40.0, 80.0, 80.0, 40.0, 40.0)))
    narrower = geometry.sample_centerline(Centerline(points, 40.0))
    assert geometry.ribbon(narrower, (400, 400)).is_valid


def test_left_edge_is_on_the_left_of_the_race_direction():
    # Clockwise on screen: going from the bottom towards the left, the car's left is outwards.
    curve = geometry.sample_centerline(Centerline(circle(), 40.0))
    left = np.hypot(*(curve.left - (200, 200)).T)
    assert np.all(left > 110)


def test_per_point_widths_are_interpolated_along_the_line():
    widths = tuple(40.0 if k % 2 == 0 else 60.0 for k in range(16))
    curve = geometry.sample_centerline(Centerline(circle(), widths))
    assert np.allclose(
        curve.widths[[0, *np.flatnonzero(np.isin(curve.arc, curve.control_arc))]],
        [40.0, *np.array(widths)],
    )
    mid = int(np.argmin(np.abs(curve.arc - curve.control_arc[1] / 2)))
    assert curve.widths[mid] == pytest.approx(50.0, abs=0.5)


def test_unsmoothed_square_keeps_its_corners_and_mitres_the_edges():
    square = ((100.0, 100.0), (300.0, 100.0), (300.0, 300.0), (100.0, 300.0))
    curve = geometry.sample_centerline(Centerline(square, 40.0, smooth=False))
    assert curve.length == pytest.approx(800.0)
    band = geometry.ribbon(curve, (400, 400))
    assert band.area == pytest.approx(240**2 - 160**2)


def test_car_footprint_along_its_heading():
    car = geometry.car_footprint(StartSlot(50, 150, 90))
    assert car.area == pytest.approx(CAR_LENGTH * CAR_WIDTH)
    assert car.bounds == pytest.approx((45, 140, 55, 160))
    car = geometry.car_footprint(StartSlot(50, 150, 0))
    assert car.bounds == pytest.approx((40, 145, 60, 155))


def test_grid_stands_behind_the_finish_facing_along_the_line():
    curve = geometry.sample_centerline(Centerline(circle(), 60.0))
    slots = geometry.grid_slots(curve, 4)
    # The finish is at the bottom (200, 300); the race goes clockwise on screen, so along the
    # bottom it heads towards -x and the grid stands at larger x.
    pole = slots[0]
    assert pole.x > 200
    centre_dist = [math.hypot(s.x - 200, s.y - 200) for s in slots]
    assert centre_dist[0] == pytest.approx(100 + 15, abs=0.5), "pole on the left half: outside"
    assert centre_dist[1] == pytest.approx(100 - 15, abs=0.5)
    for s in slots:
        tangent_heading = math.degrees(math.atan2(s.x - 200, -(s.y - 200))) % 360
        assert abs((s.heading - tangent_heading + 180) % 360 - 180) < 1.0
    arc = [(math.atan2(s.y - 200, s.x - 200) - math.pi / 2) * 100 for s in slots]
    assert -arc[0] == pytest.approx(geometry.GRID_POLE_BEHIND, abs=1.0)
    assert arc[0] - arc[1] == pytest.approx(geometry.GRID_STEP, abs=1.0)


def test_even_gates_span_the_track_and_end_at_the_finish():
    curve = geometry.sample_centerline(Centerline(circle(150, c=(200, 200)), 40.0))
    gates = geometry.even_gates(curve, 8, [])
    for g in gates:
        assert g.is_gate
        assert math.dist(g.point, g.end) == pytest.approx(40.0, abs=0.1)
        assert math.dist(g.center, (200, 200)) == pytest.approx(150, abs=1.0)
    assert gates[-1].center == pytest.approx((200, 350), abs=0.5)
    angles = [math.atan2(g.center[1] - 200, g.center[0] - 200) for g in gates]
    steps = np.diff(np.unwrap(angles))
    assert np.allclose(steps, 2 * math.pi / 8, atol=0.02)


def test_even_gates_make_room_for_a_long_grid():
    curve = geometry.sample_centerline(Centerline(circle(), 40.0))
    grid = geometry.grid_slots(curve, 8)
    gates = geometry.even_gates(curve, 12, grid)
    # 12 even gates would be 52 apart; the grid reaches 124 back, so the second-to-last gate
    # stands in front of it.
    last_slot_back = geometry.GRID_POLE_BEHIND + 7 * geometry.GRID_STEP
    s = [
        (math.atan2(g.center[1] - 200, g.center[0] - 200) - math.pi / 2) % (2 * math.pi) * 100
        for g in gates
    ]
    assert s[-2] == pytest.approx(curve.length - last_slot_back - geometry.GRID_MARGIN, abs=1.0)


def test_walls_area_of_classic():
    t = tracks.load("classic")
    area = geometry.walls_area(t.walls)
    assert area.area == pytest.approx(116700)
    assert len(area.interiors) == 1, "the box is an island; the protrusion is part of the border"
    assert area.exterior.length == pytest.approx(2 * (400 + 300) + 2 * 60)


def test_swept_start_at_one_heading_is_the_car_grown_by_the_box():
    swept = geometry.swept_start(StartSlot(x=100, y=50, heading=0),
                        Randomize(x=(-4, 6), y=(-3, 1), heading=(0, 0)))
    assert len(swept) == 1
    h_lo, h_hi, polygon = swept[0]
    assert (h_lo, h_hi) == (0, 0)
    assert polygon.area == pytest.approx((CAR_LENGTH + 10) * (CAR_WIDTH + 4))
    assert polygon.bounds == pytest.approx((100 - 10 - 4, 50 - 5 - 3, 100 + 10 + 6, 50 + 5 + 1))


def test_swept_start_covers_every_car_a_random_start_can_place():
    slot = StartSlot(x=60, y=80, heading=35)
    r = Randomize(x=(-10, 10), y=(-30, 30), heading=(-30, 30))
    swept = geometry.swept_start(slot, r)
    assert len(swept) == 30  # 2-degree steps
    rng = np.random.default_rng(1)
    for dx, dy, dh in rng.uniform([-10, -30, -30], [10, 30, 30], (300, 3)):
        moved = StartSlot(x=slot.x + dx, y=slot.y + dy, heading=slot.heading + dh)
        car = geometry.car_footprint(moved)
        polygon = next(p for lo, hi, p in swept if lo <= dh <= hi)
        assert polygon.contains(car)


def test_first_crossing_finds_a_crossing_exactly_when_a_ring_is_not_simple():
    """The validity-based test agrees with shapely's is_simple: random rings (most of them
    crossing themselves), a ring touching itself at a point, one folding back along itself."""
    import numpy as np
    from shapely.geometry import LinearRing, Point

    rng = np.random.default_rng(0)
    rings = [LinearRing(rng.uniform(0, 100, size=(int(rng.integers(4, 12)), 2)))
             for _ in range(300)]
    rings += [
        LinearRing([(0, 0), (10, 0), (10, 10), (5, 0), (0, 10)]),  # touches itself at (5, 0)
        LinearRing([(0, 0), (10, 0), (20, 0), (10, 0), (10, 10)]),  # back along itself
        LinearRing([(0, 0), (10, 0), (10, 10), (0, 10)]),  # simple
    ]
    simple = 0
    for ring in rings:
        where = geometry.first_crossing(ring)
        assert (where is None) == ring.is_simple
        if where is None:
            simple += 1
        else:
            assert ring.distance(Point(where)) < 1e-6  # the point lies on the ring
    assert 20 < simple < len(rings) - 20  # both kinds were tried


def test_longer_sides_of_pieces_with_and_without_area():
    """The measure thin walls are judged by: a rectangle's longer side, a segment's length."""
    import shapely

    from tracks.geometry import _longer_sides

    with_area = np.array([shapely.box(0, 0, 4, 1), shapely.box(0, 0, 2, 7)])
    np.testing.assert_allclose(_longer_sides(with_area), [4.0, 7.0])
    mixed = np.array([shapely.box(0, 0, 4, 1), shapely.LineString([(0, 0), (3, 4)])])
    np.testing.assert_allclose(_longer_sides(mixed), [4.0, 5.0])
    assert _longer_sides(np.array([], dtype=object)).shape == (0,)


#: A hexagon of straights 40 wide with a sharp corner (63 degrees) at (300, 250); point 0,
#: the finish, stands on the bottom straight.
SHARP = [(200.0, 250.0), (300.0, 250.0), (350.0, 150.0), (300.0, 50.0), (100.0, 50.0),
         (50.0, 150.0), (100.0, 250.0)]


def _sharp(points) -> tracks.Track:
    return tracks.parse("name: sharp\nsize: [400, 300]\ncenterline:\n  points: "
                        f"{[list(p) for p in points]}\n  width: 40\n  smooth: false\n"
                        "start: {slots: 4}\n")


@pytest.mark.parametrize("extra", [
    [(295.0, 250.0)],  # 5 units before the corner, inside its inner inset (12.4)
    [(285.0, 250.0)],  # 15 before: outside it
    [(290.0, 250.0), (295.0, 250.0), (299.0, 250.0)],
    [(300.0 + 5 / math.sqrt(5), 250.0 - 10 / math.sqrt(5))],  # 5 after the corner
    [(302.0, 246.0)],  # 4.5 after it, written in whole numbers
])
def test_a_point_on_a_straight_next_to_a_sharp_corner_leaves_the_band_as_it_is(extra):
    """With ``smooth: false`` a point on a straight within the inset of a corner next to it
    offset its edge vertex past the corner's, so the edge ran backwards: the band, the same
    as without the point, was refused as overlapping itself."""
    base = _sharp(SHARP)
    before = [p for p in extra if p[0] <= 300]
    points = [SHARP[0], *before, SHARP[1], *[p for p in extra if p[0] > 300], *SHARP[2:]]
    t = _sharp(points)
    assert t.lap_length == pytest.approx(base.lap_length, rel=1e-12)
    assert t.drivable_area().area == pytest.approx(base.drivable_area().area, rel=1e-12)
    curve = geometry.sample_centerline(t.centerline)
    again = geometry.sample_centerline(base.centerline)
    assert np.allclose(curve.left, again.left, atol=1e-9)
    assert np.allclose(curve.right, again.right, atol=1e-9)
    assert np.allclose([c.center for c in t.checkpoints], [c.center for c in base.checkpoints],
                       rtol=0, atol=1e-9)


def test_a_point_on_a_straight_whose_width_keeps_the_edges_straight_is_no_corner():
    points = [SHARP[0], (295.0, 250.0), *SHARP[1:]]
    even = geometry.sample_centerline(Centerline(tuple(points), (40.0,) * 8, smooth=False))
    assert len(even.left) == 6  # the corners only: points 0 and 1 stand on the straight
    with pytest.raises(tracks.TrackError) as info:  # a width of its own there is a corner
        geometry.sample_centerline(Centerline(tuple(points), (40.0, 44.0, *(40.0,) * 6),
                                              smooth=False))
    assert str(info.value) == (
        "centerline.points[1]: near (295, 228): the track overlaps itself here: a corner tighter "
        "than half the track width (22), so its inner edge folds back")


@pytest.mark.parametrize(("points", "message"), [
    # two corners of 45 degrees 10 apart, their insets 8.3 each: too tight for 40
    ([(100.0, 250.0), (300.0, 250.0), (310.0, 240.0), (310.0, 50.0), (100.0, 50.0)],
     "centerline.points[1]: near (291.7, 230): the track overlaps itself here: a corner "
     "tighter than half the track width (20), so its inner edge folds back"),
    # a bend of 1 degree 5 units before the sharp corner: a corner (its inset, 0.17, and the
    # sharp corner's, 12.4, overlap), not a point on the straight
    ([SHARP[0], (300.0 - 5 * math.cos(math.radians(1)), 250.0 - 5 * math.sin(math.radians(1))),
      *SHARP[1:]],
     "centerline.points[1]: near (295.2, 229.9): the track overlaps itself here: a corner "
     "tighter than half the track width (20), so its inner edge folds back"),
])
def test_corners_closer_than_their_insets_still_fold_the_edge(points, message):
    with pytest.raises(tracks.TrackError) as info:
        geometry.sample_centerline(Centerline(tuple(points), 40.0, smooth=False))
    assert str(info.value) == message
