"""The compiled kernels against their definitions: wrap, tanh and the output levels, ranks,
and any input layout."""

from __future__ import annotations

import math

import numpy as np

from arena import make_world, observe, ranks, reset, step, walls
from arena.kernels import (
    ACTION_THRESHOLD,
    OUTPUT_EDGE,
    level,
    output_level,
    tanh,
    wrap,
    wrap_below,
)
from arena.sensors import wrap_angle


def test_the_constant_tuple_is_the_constant_vector():
    """``unpack`` reads every constant once and nothing past the vector's end (run as Python,
    which checks the bounds that compiled code does not)."""
    from arena import CarParams
    from arena.kernels import N_CONSTANTS, car_constants, unpack

    k = car_constants(CarParams())
    assert k.shape == (N_CONSTANTS,)
    assert unpack.py_func(k) == tuple(k.tolist())


def test_compiled_wrap_is_the_formula_bit_for_bit():
    rng = np.random.default_rng(0)
    edges = [0.0, -0.0, math.pi, -math.pi, 2 * math.pi, -2 * math.pi, 3 * math.pi, 1e-300]
    angles = np.concatenate([edges, np.nextafter(edges, np.inf), np.nextafter(edges, -np.inf),
                             rng.uniform(-50.0, 50.0, 2000)])
    got = np.array([wrap(float(a)) for a in angles])
    expected = wrap_angle(angles)
    np.testing.assert_array_equal(got, expected)
    assert np.all((got > -math.pi) & (got <= math.pi))
    # pi - a is a tiny negative number: the modulo rounds up to 2 pi, which counts as 0.
    assert wrap(math.pi + 4e-16) == math.pi
    assert wrap_angle(np.array([math.pi + 4e-16]))[0] == math.pi


def test_compiled_wrap_below_is_the_formula_bit_for_bit():
    rng = np.random.default_rng(3)
    edges = [0.0, -0.0, math.pi, -math.pi, 2 * math.pi, -2 * math.pi, 3 * math.pi, 1e-300]
    angles = np.concatenate([edges, np.nextafter(edges, np.inf), np.nextafter(edges, -np.inf),
                             [-math.pi - 4e-16], rng.uniform(-50.0, 50.0, 2000)])
    got = np.array([wrap_below(float(a)) for a in angles])
    t = np.mod(angles + np.pi, 2.0 * np.pi)  # (a + pi) mod 2 pi - pi, 2 pi counting as 0
    np.testing.assert_array_equal(got, np.where(t == 2.0 * np.pi, 0.0, t) - np.pi)
    assert np.all((got >= -math.pi) & (got < math.pi))
    assert wrap_below(-math.pi - 4e-16) == -math.pi


def test_compiled_tanh_is_within_3e_16_of_the_library_one():
    rng = np.random.default_rng(1)
    xs = np.concatenate([[0.0, -0.0, 20.0, -20.0, 20.5, -25.0, 1e-12, -1e-300],
                         rng.normal(0.0, 2.0, 20_000), rng.uniform(-25.0, 25.0, 5000)])
    errors = [abs(tanh(float(x)) - math.tanh(x)) for x in xs]
    assert max(errors) <= 3e-16
    assert tanh(0.0) == 0.0 and tanh(21.0) == 1.0 and tanh(-21.0) == -1.0


def test_output_level_is_the_level_of_tanh_everywhere_also_at_the_edges():
    rng = np.random.default_rng(2)
    edge = math.atanh(ACTION_THRESHOLD)
    assert OUTPUT_EDGE == edge
    near = []
    for e in (edge, -edge):
        x = e
        for _ in range(40):  # the 40 doubles on either side of each edge
            near += [x, 2 * e - x]
            x = float(np.nextafter(x, math.inf))
        near += list(e + rng.uniform(-1e-8, 1e-8, 500))
    xs = np.concatenate([near, rng.normal(0.0, 1.0, 20_000),
                         [0.0, -0.0, math.inf, -math.inf, math.nan, 1e300, -1e300]])
    got = [output_level(float(x)) for x in xs]
    expected = [level(tanh(float(x))) for x in xs]
    assert got == expected
    assert set(got) == {0, 1, 2}


def _ahead(finished, finish_step, progress, i, j):
    """Car j is strictly ahead of car i: finishers by finish step, then by progress."""
    if finished[j] != finished[i]:
        return bool(finished[j])
    if finished[i]:
        return bool(finish_step[j] < finish_step[i])
    return bool(progress[j] > progress[i])


def test_ranks_are_one_plus_the_cars_strictly_ahead_in_the_race():
    rng = np.random.default_rng(1)
    for _ in range(50):
        n = int(rng.integers(1, 30))
        finished = rng.random(n) < 0.3
        finish_step = np.where(finished, rng.integers(10, 14, n), -1)
        progress = rng.integers(0, 5, n) * 0.5
        race = rng.integers(0, 3, n)
        cars = type("Cars", (), {"finished": finished, "finish_step": finish_step,
                                 "progress": progress})()
        expected = [
            1 + sum(_ahead(finished, finish_step, progress, i, j)
                    for j in range(n) if race[j] == race[i])
            for i in range(n)
        ]
        np.testing.assert_array_equal(ranks(cars, race), expected)


def test_strided_and_read_only_inputs_give_the_same_results(classic):
    # The stage functions hand views with strides and frozen arrays to the kernels as
    # contiguous copies: the same results as fresh arrays.
    world = make_world(classic, n_cars=4)
    state = reset(world, np.random.default_rng(2), start="random")
    state = step(world, state, np.array([7, 8, 6, 7]))
    args = [state.x, state.y, state.heading, 3.0 * np.cos(state.heading),
            3.0 * np.sin(state.heading), np.full(4, 0.1)]
    views = [np.repeat(a, 2)[::2] for a in args]
    for v in views:
        v.setflags(write=False)
    for got, expected in zip(walls.move(world, *views), walls.move(world, *args), strict=True):
        np.testing.assert_array_equal(got, expected)
    angles = np.tile(np.radians([-30.0, 0.0, 30.0]), (4, 1))
    reaches = np.full((4, 3), 80.0)
    a = observe(world, state, angles, reaches)
    b = observe(world, state, np.asfortranarray(angles), np.repeat(reaches, 2, axis=1)[:, ::2])
    for name in ("wall", "aim", "newtonian", "speed", "forward_speed"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
