"""The car's dynamics against closed forms: friction, top speed, steering, tyres, controls."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from arena import make_world, reset, step
from arena.dynamics import accelerate, controls
from arena.params import CarParams

CAR = CarParams()
DECAY = 1.0 - CAR.drag / CAR.mass


def _one(v: float) -> np.ndarray:
    return np.array([float(v)])


def test_actions_map_to_drive_and_steer():
    drive, steer = controls(np.arange(9))
    np.testing.assert_array_equal(drive, [-1, -1, -1, 0, 0, 0, 1, 1, 1])
    np.testing.assert_array_equal(steer, [-1, 0, 1, -1, 0, 1, -1, 0, 1])
    drive, steer = controls(np.array([[2.0, -0.5], [-3.0, 0.25]]))
    np.testing.assert_array_equal(drive, [1.0, -1.0])
    np.testing.assert_array_equal(steer, [-0.5, 0.25])


@pytest.mark.parametrize(("bad", "message"), [
    (np.array([9]), "in 0..8"), (np.array([-1]), "in 0..8"), (np.array([1.5]), "whole"),
    (np.zeros((2, 3)), "shape"), (np.array([True, False]), "integers 0..8, got dtype bool"),
    (np.array([[np.nan, 0.0], [1.0, 0.0]]), "a continuous action is NaN"),
    (np.array([[0.0, np.nan]]), "a continuous action is NaN"),
    (np.array([[1j, 0.0]]), "expected numbers (drive, steer), got dtype complex128"),
])
def test_bad_actions_are_refused(bad, message):
    """Also a NaN command, which would make the car's pose NaN (it passes np.clip)."""
    with pytest.raises(ValueError, match=re.escape(message)):
        controls(bad)


def test_coasting_decays_as_the_friction_law_says():
    # Force -drag * v with v += F / m: v_n = v_0 (1 - drag / m)^n, along any heading.
    heading = np.array([0.0, 0.7, -2.0, math.pi])
    v0 = np.array([7.0, 3.0, 5.5, 1.0])
    vx, vy = v0 * np.cos(heading), v0 * np.sin(heading)
    omega = np.zeros(4)
    zeros = np.zeros(4)
    for n in range(1, 41):
        vx, vy, omega = accelerate(CAR, vx, vy, heading, omega, zeros, zeros)
        np.testing.assert_allclose(np.hypot(vx, vy), v0 * DECAY**n, rtol=1e-12)
    np.testing.assert_allclose(np.arctan2(vy, vx), heading, atol=1e-12)
    assert np.all(omega == 0.0)


def test_top_speed_is_motor_force_over_drag():
    # From rest at full throttle: v_n = (F / drag) (1 - (1 - drag / m)^n) -> F / drag.
    vx, vy, omega = _one(0), _one(0), _one(0)
    heading = _one(0.3)
    for n in range(1, 301):
        vx, vy, omega = accelerate(CAR, vx, vy, heading, omega, _one(1), _one(0))
        expected = CAR.top_speed * (1.0 - DECAY**n)
        assert math.hypot(vx[0], vy[0]) == pytest.approx(expected, rel=1e-12)
    assert CAR.top_speed == pytest.approx(7.0)
    assert math.hypot(vx[0], vy[0]) == pytest.approx(7.0, rel=1e-9)


def test_reverse_top_speed():
    vx, vy, omega = _one(0), _one(0), _one(0)
    for _ in range(300):
        vx, vy, omega = accelerate(CAR, vx, vy, _one(0), omega, _one(-1), _one(0))
    assert vx[0] == pytest.approx(-CAR.reverse_top_speed, rel=1e-9)
    assert CAR.reverse_top_speed == pytest.approx(3.5)  # half the top speed (rules.md)
    assert vy[0] == 0.0


def test_a_car_at_rest_does_not_turn_whatever_it_steers(open_box):
    # Neutral drive with every steering command, from rest, through the full step.
    world = make_world(open_box, n_cars=3)
    state = reset(world, np.random.default_rng(0), poses=np.array([[500, 500, 0.4]] * 3))
    for _ in range(50):
        state = step(world, state, np.array([3, 4, 5]))
    np.testing.assert_array_equal(state.heading, 0.4)
    np.testing.assert_array_equal(state.omega, 0.0)
    np.testing.assert_array_equal(state.x, 500.0)
    np.testing.assert_array_equal(state.y, 500.0)


def test_yaw_rate_follows_speed_over_turning_radius():
    # Right (steer +1) turns clockwise on screen: the heading grows. The yaw rate moves towards
    # v / R by at most max_yaw_change a step.
    v = 5.0  # target 0.2 rad a step, more than one step's change
    _, _, omega = accelerate(CAR, _one(v), _one(0), _one(0), _one(0), _one(0), _one(1))
    assert omega[0] == pytest.approx(CAR.max_yaw_change)
    _, _, omega = accelerate(CAR, _one(v), _one(0), _one(0), omega, _one(0), _one(1))
    assert omega[0] == pytest.approx(v / CAR.turning_radius)
    slow = 1.0  # target 0.04 rad a step, reached at once; left turns the heading down
    _, _, omega = accelerate(CAR, _one(slow), _one(0), _one(0), _one(0), _one(0), _one(-1))
    assert omega[0] == pytest.approx(-slow / CAR.turning_radius)


def test_reversing_turns_the_other_way():
    _, _, fwd = accelerate(CAR, _one(2), _one(0), _one(0), _one(0), _one(0), _one(1))
    _, _, back = accelerate(CAR, _one(-2), _one(0), _one(0), _one(0), _one(0), _one(1))
    assert fwd[0] > 0 > back[0]
    assert fwd[0] == pytest.approx(-back[0])


def test_rolling_tyres_remove_small_sideways_slip():
    # Slip angle below the threshold: all sideways velocity goes.
    v_lat = 0.5 * math.tan(CAR.slip_threshold) * 5.0
    vx, vy, _ = accelerate(CAR, _one(5), _one(v_lat), _one(0), _one(0), _one(0), _one(0))
    assert vy[0] == 0.0
    assert vx[0] == pytest.approx(5.0 * DECAY)


def test_sliding_tyres_remove_at_most_grip_over_mass():
    # A car sliding sideways (heading +x, moving +y at 4): drag, then grip / mass, a step.
    vy = 4.0
    vx_, vy_ = _one(0), _one(vy)
    for _ in range(5):
        vx_, vy_, _ = accelerate(CAR, vx_, vy_, _one(0), _one(0), _one(0), _one(0))
        vy = max(vy * DECAY - CAR.grip / CAR.mass, 0.0)
        assert vy_[0] == pytest.approx(vy, rel=1e-12)
        assert vx_[0] == 0.0


def test_a_fast_car_slides_out_of_a_corner():
    # Full lock at top speed makes the car slide (under-steer); at low speed it does not.
    def slip_after(speed: float) -> float:
        vx, vy, omega, heading = _one(speed), _one(0), _one(0), _one(0)
        worst = 0.0
        for _ in range(8):
            vx, vy, omega = accelerate(CAR, vx, vy, heading, omega, _one(0), _one(1))
            v_lat = vy * np.cos(heading) - vx * np.sin(heading)  # left after the tyres
            worst = max(worst, float(abs(v_lat[0])))
            heading = heading + omega
        return worst

    assert slip_after(7.0) > 0.5
    assert slip_after(2.0) < 1e-12


def test_params_are_validated():
    with pytest.raises(ValueError, match=r"CarParams\.mass"):
        CarParams(mass=0)
    with pytest.raises(ValueError, match=r"CarParams\.wall_restitution"):
        CarParams(wall_restitution=1.5)
    with pytest.raises(ValueError, match=r"CarParams\.motor_forward: must be positive \(it sets "
                       r"the top speed"):
        CarParams(motor_forward=0.0)
    assert CarParams().inertia == pytest.approx(10 * (400 + 100) / 12)
