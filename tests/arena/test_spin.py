"""Spins from hits: the tyres hold a yaw rate up to full lock's and ``spin_threshold`` more; a
hard hit spins the car past it, and then they slide and the spin dies out slowly
(``CarParams.spin_recovery``), so a bad crash can turn a car round while ordinary driving is
not touched."""

from __future__ import annotations

import numpy as np
import pytest

from arena import CarParams, SimParams, make_world, reset, step
from arena.dynamics import accelerate
from arena.state import array_fields

CAR = CarParams()
#: The yaw law without the spin rule: the tyres take out any spin at ``max_yaw_change``.
NO_SPIN_OUT = CarParams(spin_recovery=CAR.max_yaw_change)


def _yaw(omega: float, v_forward: float, steer: float, car: CarParams = CAR) -> float:
    one = np.array
    _, _, out = accelerate(car, one([v_forward]), one([0.0]), one([0.0]), one([omega]),
                           one([0.0]), one([steer]))
    return float(out[0])


def test_a_spin_past_what_the_tyres_hold_dies_out_by_spin_recovery_a_step():
    # At 2.5 units a step full lock turns 0.1 rad a step; the tyres hold up to 0.1 + 0.2.
    hold = 2.5 / CAR.turning_radius + CAR.spin_threshold
    assert _yaw(hold + 0.01, 2.5, 0.0) == pytest.approx(hold + 0.01 - CAR.spin_recovery)
    assert _yaw(0.5, 2.5, 0.0) == pytest.approx(0.5 - CAR.spin_recovery)
    assert _yaw(-0.5, 2.5, 1.0) == pytest.approx(-0.5 + CAR.spin_recovery)
    assert _yaw(0.5, -2.5, 0.0) == pytest.approx(0.5 - CAR.spin_recovery)  # either way
    assert _yaw(0.5, 0.0, 0.0) == pytest.approx(0.5 - CAR.spin_recovery)  # standing still
    # Within the hold the steering's law: at most max_yaw_change towards the target.
    assert _yaw(hold - 0.01, 2.5, 0.0) == pytest.approx(hold - 0.01 - CAR.max_yaw_change)
    assert _yaw(0.15, 2.5, 1.0) == pytest.approx(0.1)
    # Without the spin rule the same spin is taken out at max_yaw_change.
    assert _yaw(0.5, 2.5, 0.0, NO_SPIN_OUT) == pytest.approx(0.5 - CAR.max_yaw_change)


def test_a_spin_needs_a_positive_recovery_and_a_threshold_of_zero_or_more():
    with pytest.raises(ValueError, match=r"CarParams\.spin_recovery: must be positive"):
        CarParams(spin_recovery=0.0)
    with pytest.raises(ValueError, match=r"CarParams\.spin_threshold: must not be negative"):
        CarParams(spin_threshold=-0.1)


def test_ordinary_driving_is_the_same_with_or_without_the_spin_rule(open_box):
    """Cars far from any wall, at random controls (held 1 to 6 steps: full lock both ways,
    reversing, braking from top speed): the tyres always hold, so every state is the same,
    bit for bit, as with the spin rule switched off."""
    n, steps = 600, 70
    rng = np.random.default_rng(3)
    poses = np.column_stack([np.full(n, 500.0), np.full(n, 500.0), rng.uniform(-3.2, 3.2, n)])
    speed = rng.uniform(0.0, CAR.top_speed, n)
    plan = rng.integers(0, 9, (steps, n))
    hold = rng.integers(1, 7, n)
    plan = plan[(np.arange(steps)[:, None] // hold) * hold, np.arange(n)]
    states, fastest = [], 0.0
    for car in (CAR, NO_SPIN_OUT):
        world = make_world(open_box, n_cars=n, params=SimParams(car=car))
        state = reset(world, None, poses=poses)
        state = state.replace(vx=speed * np.cos(poses[:, 2]), vy=speed * np.sin(poses[:, 2]))
        for actions in plan:
            state = step(world, state, actions)
            fastest = max(fastest, float(np.abs(state.omega).max()))
        states.append(state)
    with_rule, without = states
    assert not with_rule.wall_hits.any()
    assert fastest > 0.25  # full lock near top speed was driven
    for name in array_fields():
        np.testing.assert_array_equal(getattr(with_rule, name), getattr(without, name),
                                      err_msg=name)


def _t_bone(open_box, car: CarParams, speed: float, struck_speed: float) -> float:
    """The struck car's largest heading change (degrees) in the 60 steps after a car at
    ``speed``, one unit from it, drives up into the middle of its side; it drives on, straight,
    at ``struck_speed`` (0: it stands, in neutral)."""
    world = make_world(open_box, race_id=[0, 0], params=SimParams(car=car, collisions=True))
    gap = CAR.width / 2 + CAR.length / 2 + 1.0
    poses = np.array([[500.0, 500.0, 0.0], [500.0, 500.0 + gap, -np.pi / 2]])
    state = reset(world, None, poses=poses)
    state = state.replace(vx=np.array([struck_speed, 0.0]), vy=np.array([0.0, -speed]))
    actions = np.array([7 if struck_speed else 4, 4])
    turned = 0.0
    for _ in range(60):
        state = step(world, state, actions)
        turned = max(turned, abs(float(state.heading[0])))
    assert state.car_hits[0] >= 1
    return float(np.degrees(turned))


def test_a_t_bone_at_top_speed_spins_the_struck_car_round(open_box):
    assert _t_bone(open_box, CAR, CAR.top_speed, 6.0) > 180.0
    # The tyres' yaw law alone takes that spin out within a few steps.
    assert _t_bone(open_box, NO_SPIN_OUT, CAR.top_speed, 6.0) < 60.0


def test_a_gentle_knock_does_not_spin_a_car_out(open_box):
    assert _t_bone(open_box, CAR, 3.0, 3.0) < 20.0


def test_the_naive_baseline_spins_as_the_core_does(open_box):
    """A car spun by hand past what its tyres hold, stepped by the core and by the
    one-car-at-a-time baseline (tournaments.naive): the same yaw rate and heading."""
    from tournaments.naive import Car, NaiveSim, NaiveTrack

    world = make_world(open_box, n_cars=1)
    state = reset(world, None, poses=np.array([[500.0, 500.0, 0.3]]))
    state = state.replace(vx=np.array([2.0]), vy=np.array([1.0]), omega=np.array([0.45]))
    naive_track = NaiveTrack(open_box)
    sim = NaiveSim(naive_track)
    car = Car(naive_track, 500.0, 500.0, 0.3)
    car.vx, car.vy, car.omega = 2.0, 1.0, 0.45
    for action in [7, 7, 8, 4, 6, 1, 7, 7, 7, 7]:
        state = step(world, state, np.array([action]))
        sim.step(car, action)
        assert car.omega == pytest.approx(float(state.omega[0]), abs=1e-12)
        assert car.heading == pytest.approx(float(state.heading[0]), abs=1e-12)
    # Spinning past what the tyres hold all along: spin_recovery a step came off.
    assert car.omega == pytest.approx(0.45 - 10 * CAR.spin_recovery)


def test_a_car_that_slid_into_a_wall_leaves_it_spinning_past_what_its_tyres_hold(open_box):
    """At top speed, 35 degrees into the bottom wall, sliding 30 degrees off its heading and
    turning at full lock: the hit sends it off spinning past the hold, and off the wall the
    spin comes out at spin_recovery a step (the car coasts, steering straight)."""
    world = make_world(open_box, n_cars=1)
    way, slip = np.radians(35.0), np.radians(30.0)
    state = reset(world, None, poses=np.array([[500.0, 975.0, way + slip]]))
    state = state.replace(vx=CAR.top_speed * np.cos([way]), vy=CAR.top_speed * np.sin([way]),
                          omega=np.array([CAR.top_speed / CAR.turning_radius]))
    spinning = 0
    for _ in range(40):
        before = state
        state = step(world, state, np.array([4]))
        c, s = np.cos(before.heading[0]), np.sin(before.heading[0])
        v_forward = before.vx[0] * c + before.vy[0] * s
        past = abs(before.omega[0]) > abs(v_forward) / CAR.turning_radius + CAR.spin_threshold
        if past and before.wall_hits[0] and not (before.wall_contact[0] or state.wall_contact[0]):
            change = abs(before.omega[0]) - abs(state.omega[0])
            assert change == pytest.approx(CAR.spin_recovery, abs=1e-12)
            spinning += 1
    assert spinning >= 2
