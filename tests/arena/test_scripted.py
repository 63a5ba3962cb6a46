"""The reference driver: the car's calibration on classic, and every bundled track drivable."""

from __future__ import annotations

import numpy as np

import tracks
from agents.scripted import PurePursuitDriver
from arena import ScoringParams, SimParams, make_world, reset, step


def _drive(world, state, steps):
    driver = PurePursuitDriver(world)
    for _ in range(steps):
        state = step(world, state, driver.act(state))
    return state


def test_the_reference_driver_does_about_three_laps_of_classic_in_500_steps():
    # The calibration of rules.md: a good driver does about 3 laps (paper fitness 15 to 16;
    # the paper's best evolved driver scored 16.04, its best human 15.97).
    world = make_world(
        tracks.load("classic").compiled, n_cars=21, params=SimParams(scoring=ScoringParams("paper"))
    )
    rng = np.random.default_rng(0)
    fixed = reset(world, rng)
    random = reset(world, rng, start="random")
    fixed, random = _drive(world, fixed, 500), _drive(world, random, 500)
    assert 15.0 <= fixed.progress[0] <= 17.0
    assert np.all(fixed.laps == 3)
    assert 14.5 <= random.progress.mean() <= 17.0
    assert random.progress.min() >= 13.0


def test_every_bundled_track_can_be_driven_round():
    names = tracks.names()
    compiled = [tracks.load(n).compiled for n in names]
    world = make_world(compiled, track_id=np.arange(len(names)), laps=1)
    limit = np.array([c.lap_length for c in compiled]) / 3.0 + 100.0
    state = _drive(world, reset(world, np.random.default_rng(0)), int(limit.max()))
    late = [
        n
        for n, f, s, m in zip(names, state.finished, state.finish_step, limit, strict=True)
        if not f or s > m
    ]
    assert not late, f"no lap in time on {late}"


def _against_the_walls():
    # Four cars at rest on classic, each with its nose a unit from the outer wall: facing the
    # left wall (square on and at 18 degrees), the top wall and the right wall.
    world = make_world(tracks.load("classic").compiled, 4, laps=1)
    poses = np.array(
        [[11.0, 150.0, np.pi], [11.0, 150.0, 0.9 * np.pi], [150.0, 11.0, -np.pi / 2],
         [389.0, 150.0, 0.0]]
    )
    return world, reset(world, np.random.default_rng(0), poses=poses)


def test_a_car_with_its_nose_against_a_wall_backs_away_and_drives_on():
    world, state = _against_the_walls()
    driver = PurePursuitDriver(world)
    p = driver.params
    drives = []
    for _ in range(400):
        act = driver.act(state)
        drives.append(act // 3)
        state = step(world, state, act)
    drives = np.array(drives)
    # Pushing into the wall it stays below stuck_speed, so it backs away after stuck_steps
    # steps, for reverse_steps steps, then drives forward again.
    assert np.all(drives[: p.stuck_steps - 1] == 2)
    assert np.all(drives[p.stuck_steps - 1 : p.stuck_steps - 1 + p.reverse_steps] == 0)
    assert np.all(drives[p.stuck_steps - 1 + p.reverse_steps] == 2)
    assert state.finished.all()  # without backing away none of them ever left its wall


def test_the_stuck_counts_start_afresh_on_a_reset():
    world, state = _against_the_walls()
    driver = PurePursuitDriver(world)
    for _ in range(driver.params.stuck_steps - 2):  # one step short of backing away
        state = step(world, state, driver.act(state))
    _, state = _against_the_walls()
    drives = []
    for _ in range(driver.params.stuck_steps - 1):
        drives.append(driver.act(state) // 3)
        drives.append(driver.act(state) // 3)  # asking twice in a step counts once
        state = step(world, state, drives[-1] * 3 + 1)
    assert np.all(np.array(drives) == 2)
    assert np.all(driver.act(state) // 3 == 0)


def test_full_grids_race_every_bundled_track_to_the_finish():
    # Every track's own race: a full grid of scripted cars, collisions on, the track's laps.
    # Knocked into walls and into each other, every car still finishes within the solo
    # bound of every bundled track per lap (a driver that never backed away left one car
    # of esses going round in circles against a wall).
    names = tracks.names()
    loaded = [tracks.load(n) for n in names]
    grid = [len(t.start) for t in loaded]
    track_id = np.repeat(np.arange(len(names)), grid)
    laps = np.repeat([t.laps for t in loaded], grid)
    world = make_world([t.compiled for t in loaded], track_id=track_id, race_id=track_id,
                       laps=laps, params=SimParams(collisions=True))
    slots = np.concatenate([np.arange(k) for k in grid])
    state = reset(world, np.random.default_rng(0), slots=slots)
    bound = laps * (np.repeat([t.lap_length for t in loaded], grid) / 3.0 + 100.0)
    driver = PurePursuitDriver(world)
    for _ in range(int(bound.max())):
        state = step(world, state, driver.act(state))
    assert state.car_hits.sum() > 1000  # they did race each other
    late = {names[t] for t, done, s, b in zip(track_id, state.finished, state.finish_step, bound,
                                              strict=True) if not done or s > b}
    assert not late, f"cars late on {sorted(late)}"


def _reference_actions(driver: PurePursuitDriver, state, slow, backing):
    """The pure pursuit rules of the module's docstring written out with numpy, a whole batch
    an operation (the driver's actions before its kernel); advances ``slow`` and ``backing``
    one step in place, as the driver does once a step."""
    from arena.scoring import track_position
    from arena.sensors import wrap_angle

    p, world = driver.params, driver.world
    tid = world.track_id

    def sample(s):
        return tid * driver._width + np.floor(s / p.sample_spacing).astype(np.int64) % \
            driver._n[tid]

    s = track_position(world, state.x, state.y)
    s = np.where(np.isnan(s), np.mod(state.arc, world.car_lap_length), s)
    speed = np.hypot(state.vx, state.vy)
    was_backing = backing > 0
    backing[was_backing] -= 1
    slow[:] = np.where(~was_backing & (speed < p.stuck_speed) & ~state.finished, slow + 1, 0)
    stuck = slow >= p.stuck_steps
    backing[stuck], slow[stuck] = p.reverse_steps, 0
    target = driver._xy.reshape(-1, 2)[sample(s + (p.lookahead + p.lookahead_per_speed * speed))]
    angle = wrap_angle(np.arctan2(target[:, 1] - state.y, target[:, 0] - state.x)
                       - state.heading)
    steer = np.where(angle < -p.deadband, 0, np.where(angle > p.deadband, 2, 1))
    dirs = driver._dir.reshape(-1)
    here, horizon = dirs[sample(s)], p.brake_horizon * np.maximum(speed, 1.0)
    turn = np.zeros_like(s)
    for frac in (0.25, 0.5, 0.75, 1.0):
        turn = np.maximum(turn, np.abs(wrap_angle(dirs[sample(s + frac * horizon)] - here)))
    limit = p.straight_speed + (p.corner_speed - p.straight_speed) * np.clip(
        turn / (0.5 * np.pi), 0.0, 1.0)
    drive = np.where(speed > limit + 0.5, 0, np.where(speed > limit, 1, 2))
    drive = np.where(np.abs(angle) > 0.5 * np.pi, 2, drive)
    drive, steer = np.where(backing > 0, 0, drive), np.where(backing > 0, 2 - steer, steer)
    return drive * 3 + steer


def test_the_compiled_driver_acts_as_its_rules_written_with_numpy():
    """Bit for bit the same actions, racing with collisions on every bundled track from
    random starts, and pushed against the walls (where it backs away)."""
    names = tracks.names()
    track_id = np.repeat(np.arange(len(names)), 4)
    world = make_world([tracks.load(n).compiled for n in names], track_id=track_id,
                       race_id=track_id, laps=1, params=SimParams(collisions=True))
    state = reset(world, np.random.default_rng(0), slots=np.tile(np.arange(4), len(names)),
                  start="random")
    cases = [(world, state, 600), (*_against_the_walls(), 120)]
    ended = []
    for world, state, steps in cases:
        driver = PurePursuitDriver(world)
        slow, backing = np.zeros(world.n_cars, np.int64), np.zeros(world.n_cars, np.int64)
        backed = 0
        for _ in range(steps):
            act = driver.act(state)
            np.testing.assert_array_equal(act, _reference_actions(driver, state, slow, backing))
            backed += int((backing > 0).sum())
            state = step(world, state, act)
        ended.append(int(state.finished.sum()))
    assert ended[0] == len(names) * 4  # every race car finished its lap
    assert backed > 0  # the walls' case did back away
