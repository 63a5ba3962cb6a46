"""Car-to-car contact: separating axes against shapely, momentum, energy, spin, no overlap."""

from __future__ import annotations

import numpy as np
import pytest
import shapely
from arena_support import car_polygons, kinetic_energy, state_polygons, wall_depth
from shapely.geometry import box

import tracks
from agents.scripted import PurePursuitDriver
from arena import CarParams, SimParams, make_world, reset, step
from arena.contacts import box_contact, resolve

CAR = CarParams()


def _resolve(world, x, y, h, vx, vy, om):
    n = len(x)
    arrays = [np.asarray(a, dtype=float) for a in (x, y, h, vx, vy, om)]
    x, y, h, vx, vy, om = arrays
    far = (x + 1e4, y, h)  # a start pose far away: never used unless a jam is left over
    zero = np.zeros(n)
    return resolve(world, far, x, y, h, vx, vy, om, zero, zero)


def _momentum(vx, vy):
    return CAR.mass * np.array([np.sum(vx), np.sum(vy)])


def test_separating_axis_depth_is_the_minimum_translation():
    rng = np.random.default_rng(0)
    n = 400
    xa, ya, ha = np.zeros(n), np.zeros(n), rng.uniform(-np.pi, np.pi, n)
    xb, yb = rng.uniform(-22, 22, n), rng.uniform(-22, 22, n)
    hb = rng.uniform(-np.pi, np.pi, n)
    depth, nx, ny, px, py = box_contact(CAR, xa, ya, ha, xb, yb, hb)
    a = car_polygons(xa, ya, ha)
    b = car_polygons(xb, yb, hb)
    area = shapely.area(shapely.intersection(a, b))
    np.testing.assert_array_equal(area > 1e-9, depth > 0)
    hit = depth > 0
    assert hit.sum() > 100
    # Moving B by the depth along the normal separates the pair; 95% of it does not.
    apart = car_polygons(xb + nx * (depth + 1e-7), yb + ny * (depth + 1e-7), hb)
    assert shapely.area(shapely.intersection(a, apart))[hit].max() < 1e-6
    short = car_polygons(xb + nx * depth * 0.95, yb + ny * depth * 0.95, hb)
    assert shapely.area(shapely.intersection(a, short))[hit].min() > 0
    # The contact point lies in the overlap.
    overlap = shapely.intersection(a, b)[hit]
    dist = shapely.distance(overlap, shapely.points(px[hit], py[hit]))
    assert dist.max() < 1e-6


def test_race_pairs_come_from_race_ids(open_box):
    world = make_world(open_box, race_id=[0, 0, 1, 1, 1, 2], params=SimParams(collisions=True))
    assert world.pairs.tolist() == [[0, 1], [2, 3], [2, 4], [3, 4]]
    alone = make_world(open_box, race_id=[0, 0, 1], params=SimParams(collisions=False))
    assert alone.pairs.shape == (0, 2)


def _pair_world(open_box, restitution=CAR.car_restitution):
    car = CarParams(car_restitution=restitution)
    return make_world(open_box, race_id=[0, 0], params=SimParams(car=car, collisions=True))


@pytest.mark.parametrize("restitution", [0.0, 0.5, 1.0])
def test_head_on_contact(open_box, restitution):
    # Nose to nose, overlapping 0.5, closing at 10: momentum kept, the closing speed comes
    # back times the restitution, no spin (the contact is on the centre line).
    world = _pair_world(open_box, restitution)
    out = _resolve(world, [500, 519.5], [500, 500], [0, np.pi], [5, -5], [0, 0], [0, 0])
    x, _y, _h, vx, vy, om, touched, _ = out
    assert touched.all()
    np.testing.assert_allclose(_momentum(vx, vy), [0, 0], atol=1e-9)
    np.testing.assert_allclose(vx, [-5 * restitution, 5 * restitution], atol=1e-9)
    np.testing.assert_allclose(om, 0, atol=1e-12)
    assert x[1] - x[0] >= 20.0  # no overlap left


def test_glancing_contact_keeps_momentum_and_loses_energy(open_box):
    world = _pair_world(open_box)
    args = ([500, 514], [500, 508], [0.2, 2.6], [4, -3], [1, 2.5], [0.05, -0.1])
    before_p = _momentum(np.array(args[3]), np.array(args[4]))
    before_e = kinetic_energy(
        np.array(args[3]), np.array(args[4]), np.array(args[5]), CAR.mass, CAR.inertia
    )
    assert (
        box_contact(
            CAR, *(np.array([a[0]]) for a in args[:3]), *(np.array([a[1]]) for a in args[:3])
        )[0][0]
        > 0
    )
    x, y, h, vx, vy, om, touched, _ = _resolve(world, *args)
    assert touched.all()
    np.testing.assert_allclose(_momentum(vx, vy), before_p, atol=1e-9)
    assert kinetic_energy(vx, vy, om, CAR.mass, CAR.inertia) <= before_e + 1e-9
    assert box_contact(CAR, x[:1], y[:1], h[:1], x[1:], y[1:], h[1:])[0][0] <= 0


def test_elastic_contact_keeps_energy(open_box):
    world = _pair_world(open_box, restitution=1.0)
    args = ([500, 512], [500, 509], [0.3, -1.2], [3, -4], [0.5, 1.0], [0.0, 0.02])
    e0 = kinetic_energy(
        np.array(args[3]), np.array(args[4]), np.array(args[5]), CAR.mass, CAR.inertia
    )
    _, _, _, vx, vy, om, touched, _ = _resolve(world, *args)
    assert touched.all()
    assert kinetic_energy(vx, vy, om, CAR.mass, CAR.inertia) == pytest.approx(e0, rel=1e-9)


def test_off_centre_contact_spins_both_cars(open_box):
    # Car B drives up (-y) into the right side of A (heading +x) near A's nose: A's nose is
    # pushed up the screen, so A turns anticlockwise (omega < 0); A is pushed, B stopped.
    world = _pair_world(open_box)
    _x, _y, _h, vx, vy, om, touched, _ = _resolve(
        world, [500, 508], [500, 514.6], [0, np.pi / 2], [0, 0], [0, -4], [0, 0]
    )
    assert touched.all()
    assert om[0] < -1e-3
    assert abs(om[1]) > 1e-3
    assert vy[0] < 0 and vy[1] > -4
    np.testing.assert_allclose(_momentum(vx, vy), [0, -40], atol=1e-9)


def test_crowded_contacts_keep_momentum_and_never_gain_energy(open_box):
    # Twelve cars dropped on top of each other, far from walls, with random velocities.
    rng = np.random.default_rng(5)
    n = 12
    world = make_world(open_box, race_id=np.zeros(n, int), params=SimParams(collisions=True))
    x, y = 500 + rng.uniform(-15, 15, n), 500 + rng.uniform(-15, 15, n)
    h, om = rng.uniform(-np.pi, np.pi, n), rng.uniform(-0.2, 0.2, n)
    vx, vy = rng.uniform(-5, 5, n), rng.uniform(-5, 5, n)
    _, _, _, vx2, vy2, om2, touched, _ = _resolve(world, x, y, h, vx, vy, om)
    assert touched.sum() >= 10
    np.testing.assert_allclose(_momentum(vx2, vy2), _momentum(vx, vy), atol=1e-9)
    e0 = kinetic_energy(vx, vy, om, CAR.mass, CAR.inertia)
    assert kinetic_energy(vx2, vy2, om2, CAR.mass, CAR.inertia) <= e0 + 1e-9


def _overlaps(state, pairs):
    polys = state_polygons(state)
    return shapely.area(shapely.intersection(polys[pairs[:, 0]], polys[pairs[:, 1]]))


def test_no_overlap_after_any_step_of_a_crowded_random_race(classic, classic_drivable):
    # Two races of twelve cars packed into the same corridor, driven at random (mostly flat
    # out, so they pile into the corner): cars of a race never overlap after a step, nor reach
    # into a wall. Cars of the two races drive through each other.
    g = 12
    world = make_world(classic, race_id=np.repeat([0, 1], g), params=SimParams(collisions=True))
    cols, rows = np.arange(g) % 6, np.arange(g) // 6
    grid = np.stack([60 + 25.0 * cols, 235 + 30.0 * rows, np.zeros(g)], axis=1)
    rng = np.random.default_rng(11)
    state = reset(world, rng, poses=np.vstack([grid, grid]))
    other = np.array([[i, j] for i in range(g) for j in range(g, 2 * g)])
    crossed = False
    for _ in range(150):
        actions = np.where(rng.random(2 * g) < 0.7, 7, rng.integers(0, 9, 2 * g))
        state = step(world, state, actions)
        assert _overlaps(state, world.pairs).max() < 1e-9
        assert wall_depth(state_polygons(state), classic_drivable).max() <= 1e-3
        crossed |= bool(_overlaps(state, other).max() > 1.0)
    assert state.car_hits.sum() > 20
    assert crossed


@pytest.mark.parametrize("offset", [0.0, 3.0, 5.0, 8.0])
@pytest.mark.parametrize("head_on", [False, True])
def test_a_fast_hit_stops_the_cars_along_their_way(open_box, offset, head_on):
    """A rear-end or head-on hit at top speed, with the cars' centre lines ``offset`` apart:
    they close by more than their sideways overlap in the step, and are stopped along their
    way (momentum passed along it), never shifted sideways past each other."""
    world = _pair_world(open_box)
    poses = np.array([[400.0, 500.0, 0.0], [422.0, 500.0 + offset, np.pi if head_on else 0.0]])
    state = reset(world, None, poses=poses)
    state = state.replace(vx=np.array([7.0, -7.0 if head_on else 0.0]), vy=np.zeros(2))
    actions = np.array([7, 7 if head_on else 4])  # full throttle; a coasting car ahead
    p0 = _momentum(state.vx, state.vy)
    state = step(world, state, actions)
    assert state.car_hits.tolist() == [1, 1]
    np.testing.assert_allclose(state.vy, 0.0, atol=1e-9)  # the impulse is along the way
    if head_on:  # both thrown back (a corner hit turns some of it into spin)
        assert state.vx[0] < 0.0 < state.vx[1]
    else:  # the car ahead is pushed on, faster than the one behind: momentum passed over
        assert state.vx[1] > max(state.vx[0], 2.0)
        np.testing.assert_allclose(_momentum(state.vx, state.vy), p0, atol=1e-9)
    for _ in range(6):
        assert state.x[1] - state.x[0] > 10.0  # never alongside, never past
        state = step(world, state, actions)


@pytest.mark.parametrize(("gap", "turn"), [(0.0, 0.0), (0.1, 0.1), (0.5, -0.1), (0.1, -0.1)])
def test_a_turning_or_flush_car_is_stopped_by_the_car_ahead(open_box, gap, turn):
    """A car at top speed that steers as it runs into the car ahead (its yaw changes the
    rectangles' extents by more than the gap) or that starts flush behind it (gap 0) is
    stopped along its way too: the car ahead is pushed on, and stays ahead."""
    world = _pair_world(open_box)
    state = reset(world, None, poses=np.array([[400.0, 500.0, 0.0], [420.0 + gap, 504.0, 0.0]]))
    state = state.replace(vx=np.array([7.0, 0.0]), omega=np.array([turn, 0.0]))
    action = 8 if turn > 0 else 6 if turn < 0 else 7
    for _ in range(3):
        state = step(world, state, np.array([action, 4]))
        c, s = np.cos(state.heading[0]), np.sin(state.heading[0])
        dx, dy = state.x[1] - state.x[0], state.y[1] - state.y[0]
        assert dx * c + dy * s > 15.0  # B stays ahead of A, in A's own frame
    assert state.vx[1] > 3.0 and state.vx[0] < 3.5  # momentum passed on, A slowed


def test_pushes_that_add_up_never_take_a_car_through_a_thin_wall(classic, classic_drivable):
    """Three cars driving into one car under classic's 5-unit wall: each push of the pass is
    a sub-step long, but together they carry the car 3.7 units towards the wall, past its
    middle. It must stay on its own side."""
    n = 4
    world = make_world(classic, race_id=np.zeros(n, int), params=SimParams(collisions=True))
    x0 = np.array([200.0, 189.9, 200.0, 210.1])
    y0 = np.array([94.65, 79.35, 79.35, 79.35])
    h0 = np.array([0.0, np.pi / 2, np.pi / 2, np.pi / 2])
    vy = np.array([0.0, 2.65, 3.85, 5.05])  # the three overlap it by 2.35, 3.55, 4.75
    zero = np.zeros(n)
    out = resolve(world, (x0, y0, h0), x0, y0 + vy, h0, zero, vy, zero, zero, zero)
    assert out.touched.all() and out.walled[0]
    walls = box(0, 0, 400, 300).difference(classic_drivable)
    before = reset(world, None, poses=np.stack([x0, y0, h0], 1))
    after = before.replace(x=out.x, y=out.y)
    assert not _crossed(walls, before, after).any()
    assert out.y[0] < 95.0
    assert wall_depth(car_polygons(out.x, out.y, out.heading), classic_drivable).max() <= 1e-3


def _crossed(walls, before, after):
    """(N,) whether each car's centre went through a wall between two states."""
    paths = shapely.linestrings(np.stack([np.stack([before.x, before.y], -1),
                                          np.stack([after.x, after.y], -1)], 1))
    return shapely.intersects(paths, walls)


def test_a_push_never_takes_a_car_through_a_thin_wall(classic, classic_drivable):
    """Cars pushed by other cars against the 5-unit top wall of classic's box (y 100 to 105):
    a push may be deeper than half the wall, and must still leave the car on its own side,
    out of the wall. 300 pairs at once, each its own race: overlapping at the start by up to
    9.9 units across, or driving into each other at up to 7 units a step."""
    n = 300
    rng = np.random.default_rng(3)
    world = make_world(classic, race_id=np.repeat(np.arange(n), 2),
                       params=SimParams(collisions=True))
    x = rng.uniform(130, 270, n)
    ya = rng.uniform(88.0, 94.6, n)  # car A next to the wall, under its lower face
    spawned = rng.random(n) < 0.5
    yb = np.where(spawned, ya - rng.uniform(0.1, 9.9, n), ya - rng.uniform(10.5, 13.0, n))
    poses = np.zeros((2 * n, 3))
    poses[0::2] = np.stack([x, ya, rng.uniform(-0.05, 0.05, n)], -1)
    poses[1::2] = np.stack([x + rng.uniform(-6, 6, n), yb, rng.uniform(-0.05, 0.05, n)], -1)
    state = reset(world, None, poses=poses)
    vy = np.zeros(2 * n)
    vy[1::2] = rng.uniform(0.0, 7.0, n)  # B drives at A, towards the wall
    before = state.replace(vy=vy)
    after = step(world, before, np.full(2 * n, 4))
    walls = box(0, 0, 400, 300).difference(classic_drivable)
    assert after.car_hits.sum() > n
    assert not _crossed(walls, before, after).any()
    assert wall_depth(state_polygons(after), classic_drivable).max() <= 1e-3


def test_cars_of_other_races_never_interact(open_box):
    # The same two overlapping cars: in one race they push apart, in two races they do not.
    together = _pair_world(open_box)
    apart = make_world(open_box, race_id=[0, 1], params=SimParams(collisions=True))
    args = ([500, 515], [500, 500], [0, 0], [2, 0], [0, 0], [0, 0])
    moved = _resolve(together, *args)
    still = _resolve(apart, *args)
    assert moved[6].all() and not still[6].any()
    np.testing.assert_array_equal(still[0], args[0])
    np.testing.assert_array_equal(still[3], args[3])


def test_a_jam_left_after_the_passes_moves_on_as_one_body(open_box):
    # A chain of three cars, each faster than the one ahead, closes by a unit a gap: one pass
    # cannot part it. The two cars still overlapping share their momentum and move on from
    # their start poses by their mean displacement, as far as the front car lets them; before,
    # they stayed where they started, so a chain pushed the same way every step never moved.
    car = CarParams(car_contact_iterations=1)
    world = make_world(open_box, race_id=np.zeros(3, int),
                       params=SimParams(car=car, collisions=True))
    x0, y0, h0 = np.array([500.0, 521.0, 542.0]), np.full(3, 500.0), np.zeros(3)
    vx, zero = np.array([6.0, 4.0, 2.0]), np.zeros(3)
    out = resolve(world, (x0, y0, h0), x0 + vx, y0, h0, vx, zero, zero, zero, zero)
    polygons = car_polygons(out.x, out.y, out.heading)
    assert shapely.area(shapely.intersection(polygons[[0, 0, 1]], polygons[[1, 2, 2]])).max() \
        < 1e-9
    assert out.touched.all()
    assert out.x[1] - out.x[0] == pytest.approx(21.0, abs=1e-9)  # moved as one body
    assert out.x[0] - x0[0] > 3.0  # and moved on (by 3.83 here)
    assert out.x[2] - out.x[1] < 20.01  # up to the front car
    assert out.vx[0] == out.vx[1]
    np.testing.assert_allclose(_momentum(out.vx, out.vy), _momentum(vx, zero), atol=1e-9)
    e0 = kinetic_energy(vx, zero, zero, CAR.mass, CAR.inertia)
    assert kinetic_energy(out.vx, out.vy, out.omega, CAR.mass, CAR.inertia) <= e0 + 1e-9


def test_a_jam_in_one_race_leaves_the_jams_of_the_other_races_of_the_batch_alone(open_box):
    # Race 0 is the chain above, whose jam moves only as far as its front car lets it; race
    # 1 jams all three of its cars, free to move on by their mean displacement (4.33). Once
    # one shared search halved both moves, and race 1's cars moved 3.61 in the batch.
    car = CarParams(car_contact_iterations=1)

    def resolved(race_id, x0, y0, vx):
        world = make_world(open_box, race_id=race_id, params=SimParams(car=car, collisions=True))
        h0, zero = np.zeros(len(x0)), np.zeros(len(x0))
        return resolve(world, (x0, y0, h0), x0 + vx, y0, h0, vx, zero, zero, zero, zero)

    chain = np.array([500.0, 521.0, 542.0])
    blocked, free = np.array([6.0, 4.0, 2.0]), np.array([6.0, 4.0, 3.0])
    batch = resolved(np.repeat([0, 1], 3), np.r_[chain, chain], np.repeat([500.0, 700.0], 3),
                     np.r_[blocked, free])
    alone = [resolved(np.zeros(3, int), chain, np.full(3, y), v)
             for y, v in ((500.0, blocked), (700.0, free))]
    np.testing.assert_allclose(alone[1].x - chain, 13 / 3, rtol=1e-12)  # moved on in full
    assert alone[0].x[0] - chain[0] < 13 / 3  # cut short
    for field in ("x", "y", "heading", "vx", "vy", "omega"):
        got = getattr(batch, field)
        np.testing.assert_array_equal(got[:3], getattr(alone[0], field))
        np.testing.assert_array_equal(got[3:], getattr(alone[1], field))


def test_crowded_races_come_out_the_same_in_a_batch_as_alone():
    """Races jam (one pass a step leaves many), and each race of a batch moves on as it
    would alone, bit for bit: races never touch one another."""
    track = tracks.load("esses").compiled
    params = SimParams(car=CarParams(car_contact_iterations=1), collisions=True)
    n, races, steps = 8, 3, 150

    def run(race_id: np.ndarray, seeds: list[int]) -> np.ndarray:
        world = make_world(track, race_id=race_id, laps=1, params=params)
        slots = np.concatenate([np.arange(n)] * len(seeds))
        state = reset(world, np.random.default_rng(0), slots=slots)
        driver = PurePursuitDriver(world)
        rngs = [np.random.default_rng(s) for s in seeds]
        poses = []
        for _ in range(steps):
            actions = np.asarray(driver.act(state)).copy()
            for k, rng in enumerate(rngs):  # each race's own noise: the same alone
                noisy = rng.random(n) < 0.3
                actions[k * n:(k + 1) * n] = np.where(noisy, rng.integers(0, 9, n),
                                                      actions[k * n:(k + 1) * n])
            state = step(world, state, actions.astype(np.int64))
            poses.append(np.stack([state.x, state.y, state.heading, state.vx, state.vy]))
        return np.array(poses)

    seeds = [10, 11, 12]
    batch = run(np.repeat(np.arange(races), n), seeds)
    for k, seed in enumerate(seeds):
        np.testing.assert_array_equal(batch[:, :, k * n:(k + 1) * n],
                                      run(np.zeros(n, int), [seed]))


def test_scripted_cars_in_a_crowded_race_all_finish():
    # Eight pure-pursuit cars on one line of `esses` push into each other all race long;
    # every one finishes its lap (under the old last resort, five froze in a jam for good).
    n = 8
    world = make_world(tracks.load("esses").compiled, race_id=np.zeros(n, int), laps=1,
                       params=SimParams(collisions=True))
    state = reset(world, np.random.default_rng(0), slots=np.arange(n))
    driver = PurePursuitDriver(world)
    for _ in range(600):
        state = step(world, state, driver.act(state))
    assert state.car_hits.sum() > 50
    assert state.finished.all()


def test_two_cars_come_out_the_same_whichever_index_each_has(open_box):
    """The sequential solver's order shows only with three or more cars in contact
    (docs/rules.md, "Crowds"): also when the two cars' headings are equal, opposite or at a
    right angle, so that an axis of one is an axis of the other (cars on a grid, or that
    drove straight)."""
    rng = np.random.default_rng(5)
    world = _pair_world(open_box)
    checked = 0
    for case in range(120):
        a = np.array([500.0, 500.0, rng.uniform(-np.pi, np.pi)])
        angle, gap = rng.uniform(-np.pi, np.pi), rng.uniform(12.0, 22.0)
        turn = (None, 0.0, np.pi, np.pi / 2)[case % 4]
        heading_b = rng.uniform(-np.pi, np.pi) if turn is None else a[2] + turn
        b = np.array([500 + gap * np.cos(angle), 500 + gap * np.sin(angle), heading_b])
        speed = rng.uniform(2.0, 7.0, 2)
        poses = np.stack([a, b])
        vel = np.stack([speed * np.cos(poses[:, 2]), speed * np.sin(poses[:, 2])], axis=1)
        runs = []
        for order in ([0, 1], [1, 0]):
            start = reset(world, np.random.default_rng(0), poses=poses[order])
            start = start.replace(vx=vel[order, 0].copy(), vy=vel[order, 1].copy())
            after = step(world, start, np.full(2, 7))
            back = np.argsort(order)
            runs.append((np.stack([after.x, after.y, after.heading, after.vx, after.vy,
                                   after.omega])[:, back], after.car_hits[back]))
        np.testing.assert_array_equal(runs[0][0], runs[1][0])
        checked += int(runs[0][1].sum() > 0)
    assert checked >= 40  # enough of them touched


def test_three_cars_in_one_contact_depend_on_their_order(open_box):
    """A car at rest struck from both sides at once: the pair resolved first bounces
    harder, so the middle car is pushed away from the lower-indexed striker."""
    world = make_world(open_box, race_id=[0, 0, 0], params=SimParams(collisions=True))
    poses = np.array([[478.0, 500.0, 0.0], [500.0, 500.0, 0.0], [522.0, 500.0, np.pi]])
    vx = np.array([7.0, 0.0, -7.0])
    middle = {}
    for order in ([0, 1, 2], [2, 1, 0]):
        start = reset(world, np.random.default_rng(0), poses=poses[order])
        after = step(world, start.replace(vx=vx[order].copy()), np.full(3, 4))
        middle[order[0]] = after.vx[1]
        np.testing.assert_allclose(after.vx.sum(), 0.0, atol=1e-12)  # momentum kept
    assert middle[0] > 0.1 and middle[2] < -0.1  # away from car 0, then from car 2
    assert middle[0] == pytest.approx(-middle[2], rel=1e-9)  # the same hit, mirrored
