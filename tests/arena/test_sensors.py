"""Sensors against hand-computed readings on classic (section 8.1 and 7.1)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from agents.registry import make_controller
from arena import SimParams, make_world, observe, reset
from arena.programs import drive


def _at(world, poses, **fields):
    state = reset(world, np.random.default_rng(0), poses=np.asarray(poses, dtype=float))
    return state.replace(**{k: np.asarray(v, dtype=float) for k, v in fields.items()})


def test_wall_sensors_read_one_over_the_first_point_in_a_wall(classic):
    # At the start (50, 150) facing down: the car's left is east. Reach 100 samples every
    # 9.09 units: east the box wall (x 100..105) holds point 6 (x 104.5); west point 6
    # (x -4.5) is off the grid, which counts as wall; ahead (down) the wall is 150 away.
    world = make_world(classic, n_cars=1)
    state = _at(world, [[50, 150, math.pi / 2]])
    angles = np.array([[-math.pi / 2, 0.0, math.pi / 2, -math.pi / 2, -math.pi / 2]])
    reaches = np.array([[100.0, 100.0, 100.0, 132.0, 40.0]])
    obs = observe(world, state, angles, reaches)
    # Reach 132 samples every 12 units: 98 (free), 110 (inside the box: free), ... The
    # paper's sensor looks at points, so it steps over the 5-unit wall. Reach 40: no wall.
    np.testing.assert_allclose(obs.wall[0], [1 / 6, 0.0, 1 / 6, 0.0, 0.0])


def test_shorter_reach_resolves_finer(classic):
    world = make_world(classic, n_cars=1)
    state = _at(world, [[50, 150, math.pi / 2]])
    # East wall at 50 units: reach 55 puts it at point ceil(11 * 50 / 55) = 10.
    obs = observe(world, state, np.array([[-math.pi / 2]]), np.array([[55.0]]))
    assert obs.wall[0, 0] == pytest.approx(1 / 10)


def test_aim_sensor_is_signed_negative_to_the_left(classic):
    world = make_world(classic, n_cars=3)
    state = _at(world, [[50, 150, math.pi / 2], [50, 150, math.pi / 2 + 0.3], [50, 150, 0.0]])
    obs = observe(world, state, np.zeros((3, 0)), np.zeros((3, 0)))
    # Aim point 0 is (50, 250): straight ahead; 0.3 rad to the left after turning right;
    # to the right of a car facing east.
    np.testing.assert_allclose(obs.aim, [0.0, -0.3, math.pi / 2], atol=1e-12)


def test_speed_and_newtonian_inputs_are_scaled(classic):
    world = make_world(classic, n_cars=2)
    state = _at(world, [[80, 150, 1.5 * math.pi], [300, 75, 0.25]], vx=[7.0, -14.0], vy=[0.0, 3.5])
    obs = observe(world, state, np.zeros((2, 0)), np.zeros((2, 0)))
    np.testing.assert_allclose(obs.speed, [7.0, math.hypot(14, 3.5)])
    np.testing.assert_allclose(obs.forward_speed[0], 7.0 * math.cos(1.5 * math.pi), atol=1e-12)
    np.testing.assert_allclose(obs.newtonian[0], [1, -6, 0, 10, 0, 10, -5], atol=1e-12)
    np.testing.assert_allclose(
        obs.newtonian[1], [1, 5, -5, -10, 5, 10, 0.25 * 10 / math.pi], atol=1e-12
    )
    assert np.abs(obs.newtonian).max() <= 10.0


def test_opponent_sensors_nearest_first(classic):
    world = make_world(classic, race_id=[0, 0, 0], params=SimParams(collisions=True))
    state = _at(
        world,
        [[100, 30, 0.0], [130, 30, math.pi], [100, 70, 0.0]],
        vx=[0.0, -2.0, 0.0],
        vy=[0.0, 0.0, 1.0],
    )
    obs = observe(world, state, np.zeros((3, 0)), np.zeros((3, 0)), n_opponents=3)
    # Car 0 sees car 1 ahead at 30 closing at 2, then car 2 40 to its right (down the
    # screen) opening at 1; no third opponent.
    np.testing.assert_allclose(obs.opponents[0, 0], [30.0, 0.0, 2.0], atol=1e-12)
    np.testing.assert_allclose(obs.opponents[0, 1], [40.0, math.pi / 2, -1.0], atol=1e-12)
    np.testing.assert_array_equal(obs.opponents[0, 2], 0.0)
    # Car 1 faces west: car 0 is dead ahead, closing at 2.
    np.testing.assert_allclose(obs.opponents[1, 0], [30.0, 0.0, 2.0], atol=1e-12)


def test_time_trials_have_no_opponents(classic):
    world = make_world(classic, n_cars=3)
    state = _at(world, [[100, 30, 0.0], [130, 30, math.pi], [100, 70, 0.0]])
    obs = observe(world, state, np.zeros((3, 0)), np.zeros((3, 0)), n_opponents=2)
    assert obs.opponents.shape == (3, 2, 3)
    np.testing.assert_array_equal(obs.opponents, 0.0)


def test_sensor_shapes_are_checked(classic):
    world = make_world(classic, n_cars=2)
    state = _at(world, [[50, 150, 0.0], [50, 150, 0.0]])
    with pytest.raises(ValueError, match="wall_angles"):
        observe(world, state, np.zeros((2, 3)), np.zeros((2, 2)))


@pytest.mark.parametrize("angle, reach", [
    (0.0, -1.0),  # a negative reach would look backwards
    (0.0, math.nan), (0.0, math.inf), (math.nan, 50.0),
    (math.pi / 2 + 1e-6, 50.0), (-math.pi, 50.0),  # behind the forward half-plane
])
def test_sensors_outside_the_forward_half_plane_are_refused(classic, angle, reach):
    world = make_world(classic, n_cars=2)
    state = _at(world, [[50, 150, 0.0], [50, 150, 0.0]])
    angles, reaches = np.zeros((2, 3)), np.full((2, 3), 50.0)
    angles[1, 2], reaches[1, 2] = angle, reach
    with pytest.raises(ValueError, match=r"^wall_angles, wall_reaches: car 1, sensor 2: angle "):
        observe(world, state, angles, reaches)
    # The compiled trials refuse them alike, before a step is driven.
    controller = make_controller("sensor")
    program = controller.program(np.zeros((1, controller.genome_size)))
    with pytest.raises(ValueError, match=r"^wall_angles, wall_reaches: car 1, sensor 2: "):
        drive(world, state, program, np.zeros(2, np.int64), angles, reaches, 5)


def test_a_refused_sensor_shows_its_numbers_as_python_writes_them(classic):
    """As docs/rules.md shows it: ``angle 3.14 rad, reach 50.0``, not numpy's reprs."""
    world = make_world(classic, n_cars=2)
    state = _at(world, [[50, 150, 0.0], [50, 150, 0.0]])
    angles, reaches = np.zeros((2, 3)), np.full((2, 3), 50.0)
    angles[1, 2] = 3.14
    with pytest.raises(ValueError) as info:
        observe(world, state, angles, reaches)
    assert str(info.value).startswith(
        "wall_angles, wall_reaches: car 1, sensor 2: angle 3.14 rad, reach 50.0: angles lie")


def test_the_edges_of_the_sensor_ranges_are_accepted(classic):
    world = make_world(classic, n_cars=1)
    state = _at(world, [[50, 150, math.pi / 2]])
    obs = observe(world, state, np.array([[-math.pi / 2, math.pi / 2, 0.0]]),
                  np.array([[0.0, 100.0, 1e9]]))  # reach 0 sees its own centre: free
    np.testing.assert_allclose(obs.wall[0, :2], [0.0, 1 / 6])
