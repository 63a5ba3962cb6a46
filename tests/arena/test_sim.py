"""The batch against itself: N cars in one batch are N batches of one, bit for bit; seeds."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from arena import CarState, ScoringParams, SimParams, make_world, reset, step
from arena.sensors import Observation, observe
from arena.state import array_fields, state_of

# (track, race) of each car: a race of three and one of two on classic (colliding), a time
# trial on classic and one on the open box, in an order that interleaves races and tracks.
TRACK = np.array([0, 1, 0, 0, 0, 0, 0])
RACE = np.array([0, 1, 2, 0, 3, 2, 0])


def _poses(classic, open_box, rng):
    down, up = np.pi / 2, -np.pi / 2
    base = np.array(
        [
            [50, 150, down],
            [*open_box.start_poses[0]],
            [30, 110, down],
            [55, 190, up],
            [70, 130, down],
            [33, 140, up],
            [45, 240, up],
        ]
    )
    base[:, :2] += rng.uniform(-3, 3, (len(TRACK), 2))  # head-on meetings in both races
    return base


def _actions(rng, steps, n):
    forward = rng.random((steps, n)) < 0.75
    return np.where(forward, 7, rng.integers(0, 9, (steps, n)))


def _run(world, poses, actions):
    state = reset(world, np.random.default_rng(0), poses=poses)
    trail = [state]
    for a in actions:
        state = step(world, state, a)
        trail.append(state)
    return trail


@pytest.mark.parametrize("mode", ["gates", "paper"])
def test_a_batch_of_n_equals_n_batches_of_one(classic, open_box, mode):
    rng = np.random.default_rng(1)
    poses = _poses(classic, open_box, rng)
    actions = _actions(rng, 250, len(TRACK))
    params = SimParams(scoring=ScoringParams(mode), collisions=True)
    big = make_world([classic, open_box], track_id=TRACK, race_id=RACE, laps=2, params=params)
    together = _run(big, poses, actions)
    assert together[-1].car_hits[RACE == 0].sum() > 0  # the races did collide
    assert together[-1].car_hits[RACE == 2].sum() > 0
    assert together[-1].wall_hits.sum() > 0
    for race in np.unique(RACE):
        cars = np.flatnonzero(RACE == race)
        track = [classic, open_box][TRACK[cars[0]]]
        alone = make_world(track, race_id=np.zeros(len(cars), int), laps=2, params=params)
        single = _run(alone, poses[cars], actions[:, cars])
        for t, (s_big, s_one) in enumerate(zip(together, single, strict=True)):
            for name in array_fields():
                a, b = getattr(s_big, name)[cars], getattr(s_one, name)
                assert np.array_equal(a, b), f"race {race}, step {t}, field {name}"


def test_cars_in_other_races_drive_through_each_other(classic):
    # Two cars on the same spot in different races move exactly as each alone.
    params = SimParams(collisions=True)
    both = make_world(classic, race_id=[0, 1], params=params)
    one = make_world(classic, race_id=[0], params=params)
    poses = np.array([[50.0, 150.0, np.pi / 2], [50.0, 150.0, np.pi / 2]])
    actions = np.tile([[7, 8]], (60, 1))
    a = _run(both, poses, actions)[-1]
    b = _run(one, poses[1:], actions[:, 1:])[-1]
    assert a.x[1] == b.x[0] and a.y[1] == b.y[0] and a.car_hits.sum() == 0


def _seeded_run(classic, seed, steps=1000):
    rng = np.random.default_rng(seed)
    params = SimParams(collisions=True)
    world = make_world(classic, race_id=[0, 0, 0, 0, 1, 2], params=params, laps=3)
    state = reset(world, rng, start="random", slots=np.array([0, 1, 2, 3, 0, 0]))
    for _ in range(steps):
        state = step(world, state, rng.integers(0, 9, world.n_cars))
    return state


def test_determinism_over_a_thousand_steps(classic):
    a = _seeded_run(classic, 123)
    b = _seeded_run(classic, 123)
    c = _seeded_run(classic, 124, steps=50)
    for name in array_fields():
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert a.step == b.step == 1000
    assert not np.array_equal(a.x[:3], c.x[:3])


def test_step_is_pure(classic):
    world = make_world(classic, n_cars=3)
    state = reset(world, np.random.default_rng(0))
    copies = {name: getattr(state, name).copy() for name in array_fields()}
    new = step(world, state, np.array([7, 8, 6]))
    for name, value in copies.items():
        assert np.array_equal(getattr(state, name), value), name
    assert new.step == 1 and state.step == 0
    assert isinstance(new, CarState)


def test_states_and_observations_are_built_as_their_dataclasses_build_them(classic):
    """A step's state and its observation, made without the dataclasses' ``__init__``, are
    what the constructors make: every field set, still frozen, and nothing skipped but the
    state's check of its fields' shapes (its ``__post_init__`` changes nothing)."""
    world = make_world(classic, n_cars=3)
    new = step(world, reset(world, np.random.default_rng(0)), np.array([7, 8, 6]))
    seen = observe(world, new, np.zeros((3, 2)), np.full((3, 2), 50.0), 2)
    for made, cls in ((new, CarState), (seen, Observation)):
        assert not hasattr(cls, "__slots__")
        values = {f.name: getattr(made, f.name) for f in dataclasses.fields(cls)}
        assert vars(made) == vars(cls(**values))  # the same fields, the same objects
        with pytest.raises(dataclasses.FrozenInstanceError):
            made.x = made.y  # type: ignore[misc]
    assert new.step == 1 and new.replace(step=5).step == 5
    assert np.array_equal(seen.step, [1, 1, 1])
    assert np.array_equal(seen.x, new.x) and not np.shares_memory(seen.x, new.x)  # its own
    assert state_of([getattr(new, name) for name in array_fields()], 7).step == 7


def test_continuous_actions_match_the_discrete_ones(classic):
    world = make_world(classic, n_cars=9)
    state = reset(world, np.random.default_rng(0))
    discrete = np.arange(9)
    continuous = np.stack([discrete // 3 - 1, discrete % 3 - 1], axis=1).astype(float)
    a, b = state, state
    for _ in range(30):
        a, b = step(world, a, discrete), step(world, b, continuous)
    for name in array_fields():
        assert np.array_equal(getattr(a, name), getattr(b, name)), name


def test_bad_inputs_are_clear_errors(classic):
    world = make_world(classic, n_cars=2)
    state = reset(world, np.random.default_rng(0))
    with pytest.raises(ValueError, match="actions"):
        step(world, state, np.array([7]))
    with pytest.raises(ValueError, match=r"^actions\[1\]: discrete actions must be in 0\.\.8, "
                       r"got 9$"):
        step(world, state, np.array([7, 9]))
    with pytest.raises(ValueError, match="slots"):
        reset(world, np.random.default_rng(0), slots=np.array([0, 9]))
    with pytest.raises(ValueError, match=r"^poses: car 0 at \(200, 102\) has its centre in a "
                       r"wall or within a cell of one \(the track's progress grid has 2-unit "
                       r"cells\)$"):
        reset(world, np.random.default_rng(0), poses=np.array([[200.0, 102.0, 0.0]] * 2))
    # Just off the box's left wall (x 100 to 105): the progress grid reads that cell as wall.
    with pytest.raises(ValueError, match=r"car 1 at \(105\.2, 175\) has its centre in a wall"):
        reset(world, np.random.default_rng(0), poses=np.array([[50, 150, 0], [105.2, 175, 0]]))
    assert reset(world, np.random.default_rng(0),
                 poses=np.array([[50, 150, 0], [107.5, 175, 0]])).x[1] == 107.5
    with pytest.raises(ValueError, match=r"poses: car 1 has a pose that is not finite"):
        reset(world, np.random.default_rng(0), poses=np.array([[50, 150, 0], [50, 150, np.inf]]))
    with pytest.raises(ValueError, match=r"poses: car 0 at \(401, 150\) is off track 'classic'"):
        reset(world, np.random.default_rng(0), poses=np.array([[401, 150, 0], [50, 150, 0]]))
    # The core places cars against walls and on each other (the contact tests start so).
    on_each_other = np.array([[50.0, 6.0, 0.0]] * 2)
    assert reset(world, np.random.default_rng(0), poses=on_each_other).y.tolist() == [6.0, 6.0]
    with pytest.raises(ValueError, match="track_id"):
        make_world(classic, track_id=[0, 1])
    for laps in (-1, 1001, 2**63, 2**64, 2.0, True, [1, 2.5]):  # never truncated or wrapped
        with pytest.raises(ValueError, match=r"^laps: must be whole numbers in 0\.\.1000, got "):
            make_world(classic, n_cars=2, laps=laps)
    assert make_world(classic, n_cars=2, laps=np.array([0, 1000], np.uint16)).laps.tolist() \
        == [0, 1000]


def test_random_starts_never_put_two_cars_of_a_race_on_each_other():
    """Offsets drawn for every car alone would often overlap neighbours on the grid (half the
    resets of 8 cars on `oval`); a car moved onto another draws again."""
    import tracks
    from arena.contacts import box_depth

    track = tracks.load("oval").compiled
    world = make_world(track, race_id=np.zeros(8, np.int64), params=SimParams(collisions=True))
    a, b = np.triu_indices(8, 1)
    car = world.params.car
    slots = world.start_poses[0, :8]
    for seed in range(30):
        s = reset(world, np.random.default_rng(seed), start="random", slots=np.arange(8))
        depth = box_depth(car, s.x[a], s.y[a], s.heading[a], s.x[b], s.y[b], s.heading[b])
        assert (depth <= 0.0).all(), seed
        assert (s.x != slots[:, 0]).all()  # every car still moved off its slot
        again = reset(world, np.random.default_rng(seed), start="random", slots=np.arange(8))
        assert np.array_equal(s.x, again.x) and np.array_equal(s.heading, again.heading)


def test_random_starts_of_cars_sharing_a_slot_end():
    """Cars on one slot overlap however they are moved; after the redraws they stand on the
    slot, as fixed starts would (the core allows such starts; the env refuses them)."""
    import tracks

    world = make_world(tracks.load("classic").compiled, race_id=np.zeros(8, np.int64),
                       params=SimParams(collisions=True))
    s = reset(world, np.random.default_rng(0), start="random", slots=np.zeros(8, np.int64))
    fixed = reset(world, np.random.default_rng(0), start="fixed", slots=np.zeros(8, np.int64))
    assert np.array_equal(s.x, fixed.x) and np.array_equal(s.heading, fixed.heading)


def test_random_starts_of_time_trials_draw_one_offset_per_car():
    """Cars that cannot touch keep their first offsets: the draws of a time trial are one
    (N, 3) call, as evaluations (and their seeds) rely on."""
    import tracks

    track = tracks.load("oval").compiled
    world = make_world(track, n_cars=8)
    s = reset(world, np.random.default_rng(3), start="random")
    lo, hi = world.randomize[0, :, 0], world.randomize[0, :, 1]
    offsets = lo + np.random.default_rng(3).random((8, 3)) * (hi - lo)
    expected = world.start_poses[0, 0] + offsets  # the order of the sums, bit for bit
    assert np.array_equal(np.stack([s.x, s.y, s.heading], 1), expected)
