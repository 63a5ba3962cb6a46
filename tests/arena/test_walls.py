"""Wall contact: no tunnelling at any speed, bounce with restitution, spin from off-centre hits.

Positions are checked with shapely against the track's drivable polygon, independently of the
arena's distance field.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from arena_support import car_polygons, kinetic_energy, state_polygons, wall_depth

import tracks
from arena import CarParams, SimParams, make_world, reset, step
from arena.walls import (
    CONTACT_SKIN,
    CONTACT_TOLERANCE,
    move,
    outline,
    push_out,
    sdf_bilinear,
    wall_corners,
)

CAR = CarParams()
#: How far a car may reach into a wall (units): nothing but rounding.
TOLERANCE = 1e-3


def test_classic_wall_corners_are_the_convex_ones(classic):
    corners = {tuple(p) for p in wall_corners(classic).round(6)}
    expected = {
        (195, 60),
        (205, 60),
        (100, 100),
        (300, 100),
        (300, 130),
        (295, 130),
        (295, 170),
        (300, 170),
        (300, 200),
        (100, 200),
    }
    assert corners == expected


def test_a_tracks_corners_and_padded_field_are_found_once_and_shared_read_only():
    """Worlds built again (one per race) share a track's corners and padded field, which
    nobody can write; a world of tracks of other sizes pads the smaller one for itself."""
    from arena.state import _pad_sdf

    oval, big = tracks.load("oval").compiled, tracks.load("grand-prix").compiled
    assert wall_corners(oval) is wall_corners(oval)
    assert not wall_corners(oval).flags.writeable
    a, b = make_world(oval, 2), make_world(oval, 2)
    np.testing.assert_array_equal(a.sdf, b.sdf)
    np.testing.assert_array_equal(a.sdf, _pad_sdf(oval, a.sdf_shape).reshape(-1))
    mixed = make_world([oval, big], track_id=np.array([0, 1]))
    fields = mixed.sdf.reshape(2, *mixed.sdf_shape)
    np.testing.assert_array_equal(fields[0], _pad_sdf(oval, mixed.sdf_shape))
    np.testing.assert_array_equal(fields[1], _pad_sdf(big, mixed.sdf_shape))


def test_distance_field_is_exact_along_straight_walls(classic):
    world = make_world(classic, n_cars=1)
    px = np.array([[2.3, 50.0, 102.0, -0.7, 150.0]])
    py = np.array([[150.0, 297.2, 150.0, 150.0, 40.0]])
    dist, gx, gy = sdf_bilinear(world, np.array([0]), px, py)
    # Left border, bottom border, inside the box's left wall, beyond the left border, and
    # between the border and the top protrusion's left face (x = 195).
    np.testing.assert_allclose(dist[0], [2.3, 2.8, -2.0, -0.7, 40.0], atol=1e-5)
    np.testing.assert_allclose(gx[0, :2], [1.0, 0.0], atol=1e-5)
    np.testing.assert_allclose(gy[0, :2], [0.0, -1.0], atol=1e-5)


def _fire(world, poses, speed, omega=0.0, steps=12, action=7):
    """Cars from poses, moving at ``speed`` along their heading; the states after each step."""
    state = reset(world, np.random.default_rng(0), poses=poses)
    h = state.heading
    state = state.replace(vx=speed * np.cos(h), vy=speed * np.sin(h), omega=np.full(len(h), omega))
    out = []
    for _ in range(steps):
        state = step(world, state, np.full(len(h), action))
        out.append(state)
    return out


@pytest.mark.parametrize(("speed", "omega"), [(7.0, 0.0), (14.0, 0.3), (40.0, 0.0)])
def test_no_tunnelling_through_the_thinnest_wall(classic, classic_drivable, speed, omega):
    # The top wall of classic's box (y 100..105) is 5 units thick. Cars above it are fired at
    # it at (and beyond) top speed over a sweep of angles from 10 to 170 degrees.
    angles = np.radians(np.arange(10, 171, 4))
    xs = np.linspace(150, 250, len(angles))
    poses = np.stack([xs, np.full(len(xs), 80.0), angles], axis=1)
    world = make_world(classic, n_cars=len(xs))
    box_inside = shapely.box(105, 105, 295, 195)
    for state in _fire(world, poses, speed, omega):
        assert wall_depth(state_polygons(state), classic_drivable).max() <= TOLERANCE
        assert not shapely.intersects_xy(box_inside, state.x, state.y).any()
    assert (state.wall_hits >= 1).mean() > 0.9  # they did reach the wall


def _bar_track(thickness: float, degrees: float) -> tracks.Track:
    """A 400 x 300 box holding one bar 200 long and ``thickness`` thick, centred at (200,
    150) and turned ``degrees`` from the x axis."""

    a = math.radians(degrees)
    u, v = np.array([math.cos(a), math.sin(a)]), np.array([-math.sin(a), math.cos(a)])
    c = np.array([200.0, 150.0])
    bar = [c - 100 * u - thickness / 2 * v, c + 100 * u - thickness / 2 * v,
           c + 100 * u + thickness / 2 * v, c - 100 * u + thickness / 2 * v]
    text = (
        "format: 1\nname: bar\nsize: [400, 300]\nwalls:\n"
        "  boundary: [[10, 10], [390, 10], [390, 290], [10, 290]]\n"
        f"  obstacles: [[{', '.join(f'[{float(x)!r}, {float(y)!r}]' for x, y in bar)}]]\n"
        "checkpoints: [[40, 150], [200, 30], [360, 150], [200, 270]]\n"
        "start: [[40, 200, -90]]\n"
    )
    return tracks.parse(text, source="bar.yaml")


@pytest.mark.parametrize("degrees", [0.0, 10.0, 22.5, 45.0, 90.0])
def test_no_tunnelling_through_a_wall_of_the_least_thickness_the_loader_takes(degrees):
    """A bar exactly MIN_WALL_THICKNESS thick, straight or slanted, keeps 2,000 cars fired at
    it from both sides out of itself: random offsets along it, headings up to 80 degrees off
    square, speeds up to twice top speed, spin and random controls. No body reaches in (a bar
    under 2.5 units lets corners reach its middle), no centre's path crosses it."""
    from tracks.geometry import MIN_WALL_THICKNESS

    track = _bar_track(MIN_WALL_THICKNESS, degrees)
    drivable = track.drivable_area()
    bar = shapely.Polygon(track.walls.obstacles[0])
    a = math.radians(degrees)
    along, normal = np.array([math.cos(a), math.sin(a)]), np.array([-math.sin(a), math.cos(a)])
    n, rng = 2000, np.random.default_rng(3)
    side = rng.choice([-1.0, 1.0], n)
    gap = rng.uniform(11.5, 16.0, n) + MIN_WALL_THICKNESS / 2  # clear of the bar at any heading
    xy = [200.0, 150.0] + rng.uniform(-60, 60, n)[:, None] * along + (side * gap)[:, None] * normal
    heading = np.arctan2(-side * normal[1], -side * normal[0]) + rng.uniform(-1.4, 1.4, n)
    world = make_world(track.compiled, n_cars=n)
    state = reset(world, rng, poses=np.stack([xy[:, 0], xy[:, 1], heading], axis=1))
    speed = rng.uniform(0.5, 2.0 * CAR.top_speed, n)
    state = state.replace(vx=speed * np.cos(heading), vy=speed * np.sin(heading),
                          omega=rng.uniform(-0.3, 0.3, n))
    for _ in range(6):
        before = state
        state = step(world, state, rng.integers(0, 9, n))
        assert wall_depth(state_polygons(state), drivable).max() <= TOLERANCE
        paths = shapely.linestrings(np.stack(
            [np.stack([before.x, state.x], 1), np.stack([before.y, state.y], 1)], axis=2))
        assert not shapely.intersects(paths, bar).any()
    assert (state.wall_hits >= 1).mean() > 0.5  # most did reach the bar


def test_a_pocket_one_car_long_keeps_cars_out_of_its_walls():
    """A wall ending 20 units (the car's length) short of the border leaves a pocket that a
    car driven in end first cannot fit: pushed from wall to wall, it ended steps a corner up
    to 0.43 into one here (81 car-steps). A car that its settling leaves inside a wall, as
    the distance field reads it, now stays where it started the step; what is left is the
    field's own error near a wall's corner, under a quarter of a cell (0.17 in 36 car-steps
    here). A car is stuck for good only wedged across the pocket's mouth."""
    text = ("format: 1\nname: pocket\nsize: [320, 200]\nwalls:\n"
            "  boundary: [[0, 0], [320, 0], [320, 200], [0, 200]]\n"
            "  obstacles: [[[100, 20], [103, 20], [103, 180], [100, 180]]]\n"
            "checkpoints: [[50, 100], [160, 190], [300, 100], [160, 10]]\n"
            "checkpoint_radius: 20\nstart: [[30, 30, 0]]\n")
    track = tracks.parse(text, source="pocket.yaml")
    drivable = track.drivable_area()
    rng = np.random.default_rng(3)
    angle = rng.uniform(0.0, 2.0 * np.pi, 3000)  # about the wall's two ends, towards them
    end = np.where(rng.random(3000) < 0.5, 180.0, 20.0)
    distance = rng.uniform(14.0, 40.0, 3000)
    x, y = 101.5 + distance * np.cos(angle), end + distance * np.sin(angle)
    heading = angle + np.pi + rng.uniform(-0.4, 0.4, 3000)
    bodies = shapely.buffer(car_polygons(x, y, heading), CONTACT_SKIN)
    clear = shapely.covered_by(bodies, drivable)
    x, y, heading = x[clear], y[clear], heading[clear]
    n = x.size
    world = make_world(track.compiled, n_cars=n)
    obstacle, border = shapely.box(100, 20, 103, 180), shapely.box(0, 0, 320, 200).exterior
    worst, stuck = 0.0, 0
    for speed in (5.0, 7.0, 40.0):
        state = reset(world, rng, poses=np.stack([x, y, heading], axis=1))
        state = state.replace(vx=speed * np.cos(heading), vy=speed * np.sin(heading))
        for _ in range(25):
            state = step(world, state, np.full(n, 7))
            worst = max(worst, float(wall_depth(state_polygons(state), drivable).max()))
        wedged, moved = state, np.zeros(n)
        for action in range(9):  # some action held for 30 steps frees a car...
            state = wedged
            for _ in range(30):
                state = step(world, state, np.full(n, action))
            moved = np.maximum(moved, np.hypot(state.x - wedged.x, state.y - wedged.y))
        held = state_polygons(wedged)[moved <= 5.0]
        # ... but one wedged across a pocket's mouth, between the wall's end and the border
        # (driven in aslant, or turned there by a crash): the pocket is shorter
        # than the car's diagonal, and no control moves it sideways.
        assert (shapely.distance(held, obstacle) < 2.0).all()
        assert (shapely.distance(held, border) < 2.0).all()
        stuck += len(held)
    assert worst < 0.25
    assert stuck < 0.01 * n


def test_the_loader_refuses_a_wall_cars_would_pass():
    """Half the least thickness is refused, naming the obstacle: on the grid it would hold no
    cell centre at all."""
    from tracks.geometry import MIN_WALL_THICKNESS

    with pytest.raises(tracks.TrackError, match=r"^bar\.yaml: walls\.obstacles\[0\]: near "
                       r"\(200, 150\): the wall is under 3 units thick for about 200 units"):
        _bar_track(MIN_WALL_THICKNESS / 2, 0.0)


def _post_track(width: float, length: float | None = None,
                centre: tuple[float, float] = (200.0, 150.0)) -> tracks.Track:
    """A 400 x 300 box holding one post at ``centre``: a rectangle ``length`` along x and
    ``width`` along y, or without ``length`` a 64-gon ``width`` across (round: no corners)."""
    if length is None:
        post = np.asarray(shapely.Point(centre).buffer(width / 2, quad_segs=16).exterior.coords)
        points = [(float(x), float(y)) for x, y in post[:-1]]
    else:
        (cx, cy), w, h = centre, length / 2, width / 2
        points = [(cx - w, cy - h), (cx + w, cy - h), (cx + w, cy + h), (cx - w, cy + h)]
    text = (
        "format: 1\nname: post\nsize: [400, 300]\nwalls:\n"
        "  boundary: [[10, 10], [390, 10], [390, 290], [10, 290]]\n"
        f"  obstacles: [[{', '.join(f'[{x!r}, {y!r}]' for x, y in points)}]]\n"
        "checkpoints: [[40, 150], [200, 30], [360, 150], [200, 270]]\n"
        "start: [[40, 200, -90]]\n"
    )
    return tracks.parse(text, source="post.yaml")


@pytest.mark.parametrize("round_post", [True, False])
def test_a_post_of_the_least_width_the_loader_takes_stops_cars(round_post):
    """A post MIN_POST_WIDTH across, round (no corners for the cars' outlines to meet) or
    square, off the grid's cell centres: 2,000 cars fired at it from every side at up to twice
    top speed never reach into it. (A round post 3 across let 39 in, one 4 across 0.13 deep.)"""
    from tracks.geometry import MIN_POST_WIDTH

    centre = (200.3, 150.2)
    track = _post_track(MIN_POST_WIDTH, None if round_post else MIN_POST_WIDTH, centre)
    drivable = track.drivable_area()
    n, rng = 2000, np.random.default_rng(1)
    towards = rng.uniform(0, 2 * math.pi, n)  # from the post out to where the car starts
    gap = rng.uniform(13.0, 18.0, n) + MIN_POST_WIDTH / 2
    x, y = centre[0] + gap * np.cos(towards), centre[1] + gap * np.sin(towards)
    heading = towards + math.pi + rng.uniform(-0.5, 0.5, n)
    world = make_world(track.compiled, n_cars=n)
    state = reset(world, rng, poses=np.stack([x, y, heading], axis=1))
    speed = rng.uniform(0.5, 2.0 * CAR.top_speed, n)
    state = state.replace(vx=speed * np.cos(heading), vy=speed * np.sin(heading))
    post = shapely.Polygon(track.walls.obstacles[0])
    for _ in range(6):
        state = step(world, state, rng.integers(0, 9, n))
        assert wall_depth(state_polygons(state), drivable).max() <= TOLERANCE
        assert not shapely.intersects(state_polygons(state), post).any()
    assert (state.wall_hits >= 1).mean() > 0.2  # a good part of them did hit it


@pytest.mark.parametrize(("width", "length", "reason"), [
    (0.08, 200.0, "the wall is under 3 units thick for about 200 units"),  # no cell holds it
    (1.0, 4.0, r"the post \(a wall on its own, under 10 long\) is nowhere 6 units across"),
    (0.5, 0.5, r"the post \(a wall on its own, under 10 long\) is nowhere 6 units across"),
    (4.0, None, r"the post \(a wall on its own, under 10 long\) is nowhere 6 units across"),
])
def test_the_loader_refuses_slivers_and_posts_cars_would_pass(width, length, reason):
    with pytest.raises(tracks.TrackError, match=rf"^post\.yaml: walls\.obstacles\[0\]: near "
                       rf"\(\d+(\.\d+)?, \d+(\.\d+)?\): {reason}"):
        _post_track(width, length)


@pytest.mark.parametrize("name", tracks.names())
def test_no_tunnelling_on_any_bundled_track(name):
    # From every start slot, cars fired at twice top speed in 16 directions, spinning, with
    # random controls: no car ever reaches into a wall, and no centre crosses one.
    track = tracks.load(name)
    drivable = track.drivable_area()
    walls = shapely.box(-50, -50, track.size[0] + 50, track.size[1] + 50).difference(drivable)
    solid = walls.buffer(-1.0)
    compiled = track.compiled
    k = len(compiled.start_poses)
    directions = np.radians(np.arange(0, 360, 22.5))
    poses = np.repeat(compiled.start_poses, len(directions), axis=0)
    poses[:, 2] = np.tile(directions, k)
    n = len(poses)
    world = make_world(compiled, n_cars=n)
    rng = np.random.default_rng(7)
    state = reset(world, rng, poses=poses)
    speed = 2.0 * CAR.top_speed
    state = state.replace(
        vx=speed * np.cos(state.heading),
        vy=speed * np.sin(state.heading),
        omega=rng.uniform(-0.4, 0.4, n),
    )
    for _ in range(40):
        before = state
        state = step(world, state, np.where(rng.random(n) < 0.7, 7, rng.integers(0, 9, n)))
        assert wall_depth(state_polygons(state), drivable).max() <= TOLERANCE
        paths = shapely.linestrings(
            np.stack([np.stack([before.x, state.x], 1), np.stack([before.y, state.y], 1)], axis=2)
        )
        assert not shapely.intersects(paths, solid).any()


def _square_hit(world, x0, heading, speed):
    n = len(x0)
    x, y = np.asarray(x0, float), np.full(n, 500.0)
    h = np.asarray(heading, float)
    vx, vy = speed * np.cos(h), speed * np.sin(h)
    return move(world, x, y, h, vx, vy, np.zeros(n))


def test_a_hand_set_speed_or_spin_beyond_any_car_still_ends_its_step(open_box):
    """A state set by hand may hold any speed or spin: the move ends after ``MAX_SUBSTEPS``
    sub-steps, the last taking what is left of the step (a speed whose square overflows, a
    spin whose sub-step is below the rounding of the step's remainder, and a speed that
    bounces from wall to wall without end once sub-stepped, all once never returned)."""
    world = make_world(open_box, n_cars=4)
    x0 = np.full(4, 500.0)
    vx = np.array([1e155, 1e150, 0.0, 0.0])
    omega = np.array([0.0, 0.0, 1e17, math.inf])
    x, _y, h, *_ = move(world, x0, x0.copy(), np.zeros(4), vx, np.zeros(4), omega)
    assert x[0] == pytest.approx(1e155, rel=1e-9)  # the last sub-step went the whole way
    # x[1]: bounced between the walls, then wherever its last sub-step left it.
    assert x[2] == x[3] == 500.0  # spinning on the spot, far from any wall
    assert h[2] == pytest.approx(1e17, rel=1e-9)


def test_square_hit_reverses_normal_velocity_with_restitution_and_no_spin(open_box):
    world = make_world(open_box, n_cars=1)
    # Heading +x, 3 units short of touching the wall at x = 1000, at 6 units a step.
    x0 = 1000.0 - CAR.length / 2 - CONTACT_SKIN - 3.0
    x, _y, _h, vx, vy, om, touched, nx, ny = _square_hit(world, [x0], [0.0], 6.0)
    assert touched[0]
    assert vx[0] == pytest.approx(-CAR.wall_restitution * 6.0, rel=1e-9)
    assert abs(vy[0]) < 1e-12
    assert abs(om[0]) < 1e-12
    assert (nx[0], ny[0]) == pytest.approx((-1.0, 0.0), abs=1e-9)
    assert x[0] + CAR.length / 2 <= 1000.0


def test_off_centre_hit_spins_by_the_impulse_law(open_box):
    # Without friction the impulse is J = -(1 + e) v_n / (1/m + (r x n)^2 / I) along the
    # normal n, applied at the corner that hits first (r from the centre).
    car = CarParams(wall_friction=0.0)
    world = make_world(open_box, n_cars=1, params=SimParams(car=car))
    heading, speed = math.radians(40.0), 5.0
    c, s = math.cos(heading), math.sin(heading)
    r = np.array([10 * c + 5 * s, 10 * s - 5 * c])  # the front corner on the car's left
    x0 = 1000.0 - r[0] - CONTACT_SKIN - 2.0
    _, _, _, vx, vy, om, touched, _, _ = _square_hit(world, [x0], [heading], speed)
    assert touched[0]
    v = speed * np.array([c, s])
    n = np.array([-1.0, 0.0])
    rn = r[0] * n[1] - r[1] * n[0]
    j = -(1 + car.wall_restitution) * (v @ n) / (1 / car.mass + rn**2 / car.inertia)
    assert vx[0] == pytest.approx(v[0] + j * n[0] / car.mass, rel=1e-9)
    assert vy[0] == pytest.approx(v[1] + j * n[1] / car.mass, rel=1e-9)
    assert om[0] == pytest.approx(rn * j / car.inertia, rel=1e-9)
    # Hit on the left front corner, the nose is pushed back: the car turns right (clockwise).
    assert om[0] > 0.01


def test_wall_contacts_cost_speed(open_box):
    # Hits at 15 (glancing), 30 and 60 degrees to the wall at top speed: restitution and
    # wall friction take speed and energy (a car must not slide along walls for free).
    world = make_world(open_box, n_cars=3)
    heading = np.radians(90.0 - np.array([15.0, 30.0, 60.0]))
    reach = 10 * np.cos(heading) + 5 * np.sin(heading)  # the body's extent along +x
    x0 = 1000.0 - reach - CONTACT_SKIN - 0.5 * CAR.top_speed * np.cos(heading)
    _, _, _, vx, vy, om, touched, _, _ = _square_hit(world, x0, heading, CAR.top_speed)
    assert touched.all()
    energy_before = kinetic_energy(CAR.top_speed, 0.0, 0.0, CAR.mass, CAR.inertia)
    for i, loss in enumerate([0.08, 0.25, 0.4]):
        assert np.hypot(vx[i], vy[i]) < (1.0 - loss) * CAR.top_speed
        energy = kinetic_energy(vx[i], vy[i], om[i], CAR.mass, CAR.inertia)
        assert energy < (1.0 - loss) * energy_before


def test_a_bounce_counts_as_one_wall_hit(open_box):
    world = make_world(open_box, n_cars=1)
    state = reset(world, np.random.default_rng(0), poses=np.array([[970.0, 500.0, 0.0]]))
    state = state.replace(vx=np.array([5.0]))
    hits = []
    for _ in range(30):
        state = step(world, state, np.array([4]))  # coast
        hits.append(int(state.wall_hits[0]))
    assert hits[-1] == 1
    assert not state.wall_contact[0]
    assert state.vx[0] < 0


def test_cars_that_start_apart_from_walls_stay_apart(classic, classic_drivable):
    # Random drivers from random starts on classic for 200 steps never reach into a wall.
    world = make_world(classic, n_cars=64)
    rng = np.random.default_rng(3)
    state = reset(world, rng, start="random", slots=rng.integers(0, 4, 64))
    for _ in range(200):
        state = step(world, state, rng.integers(0, 9, 64))
    polygons = car_polygons(state.x, state.y, state.heading)
    assert wall_depth(polygons, classic_drivable).max() <= TOLERANCE


def test_push_out_finds_the_contact_of_every_outline_point_read(classic):
    # The compiled push-out skips outline points it can bound above the skin. Against reading
    # every point (and every wall corner) in numpy, over cars anywhere on and around the grid,
    # it finds the same contacts, the same depths and normals.
    n = 6000
    rng = np.random.default_rng(11)
    x = rng.uniform(-25.0, classic.width + 25.0, n)
    y = rng.uniform(-25.0, classic.height + 25.0, n)
    heading = rng.uniform(-math.pi, math.pi, n)
    zeros = np.zeros(n)
    world = make_world(classic, n_cars=n)
    cars = np.arange(n)
    new_x, new_y, _, _, _, hit, nx, ny = push_out(
        world, cars, x, y, heading, zeros, zeros, zeros, impulse=False
    )

    pts = outline(CAR)
    c, s = np.cos(heading)[:, None], np.sin(heading)[:, None]
    rx = c * pts[:, 0] - s * pts[:, 1]
    ry = s * pts[:, 0] + c * pts[:, 1]
    dist, gx, gy = sdf_bilinear(world, cars, x[:, None] + rx, y[:, None] + ry)
    deepest = np.argmin(dist, axis=1)
    depth_points = CONTACT_SKIN - dist[cars, deepest]
    corners = wall_corners(classic)
    dx = corners[None, :, 0] - x[:, None]
    dy = corners[None, :, 1] - y[:, None]
    pen_f = 0.5 * CAR.length + CONTACT_SKIN - np.abs(dx * c + dy * s)
    pen_r = 0.5 * CAR.width + CONTACT_SKIN - np.abs(dy * c - dx * s)
    depth_corners = np.where((pen_f > 0) & (pen_r > 0), np.minimum(pen_f, pen_r), -np.inf).max(1)
    depth = np.maximum(depth_points, depth_corners)
    expected_hit = depth > CONTACT_TOLERANCE
    np.testing.assert_array_equal(hit, expected_hit)

    by_points = expected_hit & (depth_points >= depth_corners)
    normal = np.stack([gx[cars, deepest], gy[cars, deepest]])
    flat = np.hypot(*normal) < 1e-9  # deep in a wall: towards the centre
    normal[:, flat] = -np.stack([rx[cars, deepest], ry[cars, deepest]])[:, flat]
    normal /= np.hypot(*normal)
    np.testing.assert_allclose(np.stack([nx, ny])[:, by_points], normal[:, by_points], atol=1e-12)
    np.testing.assert_allclose(new_x[by_points], (x + normal[0] * depth)[by_points], atol=1e-9)
    np.testing.assert_allclose(new_y[by_points], (y + normal[1] * depth)[by_points], atol=1e-9)
    unmoved = ~hit
    assert np.array_equal(new_x[unmoved], x[unmoved]) and np.array_equal(new_y[unmoved], y[unmoved])
    # The draw covers contacts by points and by corners, cars clear of every wall, and cars
    # whose outline reaches off the grid.
    assert by_points.sum() > 500 and (expected_hit & ~by_points).sum() > 5
    assert (~hit).sum() > 500
    assert ((x < CAR.length) | (x > classic.width - CAR.length)).sum() > 300
