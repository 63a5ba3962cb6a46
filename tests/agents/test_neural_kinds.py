"""Inputs and genes of the three neural kinds (sections 5.1, 7.1, 8.1)."""

from __future__ import annotations

import numpy as np
import pytest

from agents import (
    RACE_PARAMS,
    NewtonianController,
    OpenLoopController,
    SensorDriver,
    SensorDriverParams,
    make_controller,
)


def test_open_loop_inputs_are_bias_and_time(make_obs) -> None:
    c = OpenLoopController()
    assert (c.n_inputs, c.mlp.n_hidden, c.genome_size) == (2, 5, 20)
    x = c.inputs(make_obs(3, step=[0, 250, 500]))
    np.testing.assert_array_equal(x, [[1.0, 0.0], [1.0, 0.5], [1.0, 1.0]])


def test_newtonian_inputs_are_the_scaled_state(make_obs) -> None:
    c = NewtonianController()
    assert (c.n_inputs, c.mlp.n_hidden, c.genome_size) == (7, 7, 63)
    obs = make_obs(4)
    np.testing.assert_array_equal(c.inputs(obs), obs.newtonian)
    with pytest.raises(ValueError, match=r"\(N, 7\)"):
        c.inputs(make_obs(4, newtonian=np.zeros((4, 6))))


def test_sensor_inputs_in_documented_order(make_obs) -> None:
    c = SensorDriver()
    assert (c.n_inputs, c.mlp.n_hidden, c.n_wall_sensors) == (6, 5, 3)
    assert c.genome_size == 6 * 5 + 5 * 2 + 2 * 3
    obs = make_obs(2, speed=[1.5, 6.0], wall=[[0, 0.5, 1], [0.25, 0, 0]], aim=[-0.3, 0.2])
    np.testing.assert_array_equal(
        c.inputs(obs), [[1, 1.5, 0, 0.5, 1, -0.3], [1, 6.0, 0.25, 0, 0, 0.2]]
    )
    # A wider wall reading (another driver's sensors) gives its first columns, as the
    # compiled program reads it; a narrower one is refused.
    wide = make_obs(2, speed=[1.5, 6.0], wall=[[0, 0.5, 1, 0.9], [0.25, 0, 0, 0.9]],
                    aim=[-0.3, 0.2])
    np.testing.assert_array_equal(c.inputs(wide), c.inputs(obs))
    with pytest.raises(ValueError, match=r"obs.wall must be \(N, 3 or more"):
        c.inputs(make_obs(2, n_wall=2))


def test_lesions_remove_their_inputs_and_genes(make_obs) -> None:
    obs = make_obs(2, speed=[1.5, 6.0], aim=[-0.3, 0.2])
    no_wall = make_controller("sensor", wall_sensors=False)
    assert (no_wall.n_inputs, no_wall.n_wall_sensors, no_wall.genome_size) == (3, 0, 25)
    np.testing.assert_array_equal(no_wall.inputs(obs), [[1, 1.5, -0.3], [1, 6.0, 0.2]])
    angles, reaches = no_wall.sensor_spec(no_wall.initial_population(4, np.random.default_rng()))
    assert angles.shape == reaches.shape == (4, 0)
    no_aim = make_controller("sensor", aim_sensor=False)
    assert no_aim.n_inputs == 5
    np.testing.assert_array_equal(no_aim.inputs(obs)[:, 2:], obs.wall)


def test_race_variant_reads_opponents_and_pads_missing_ones(make_obs) -> None:
    c = SensorDriver(RACE_PARAMS)
    assert c.n_wall_sensors == 7
    assert c.n_inputs == 2 + 7 + 1 + 3 * 2
    obs = make_obs(3, n_wall=7, n_opp=1)
    x = c.inputs(obs)
    np.testing.assert_array_equal(x[:, 10:13], obs.opponents[:, 0, :])
    np.testing.assert_array_equal(x[:, 13:], 0.0)
    alone = make_obs(3, n_wall=7, n_opp=0)  # a car racing alone sees no opponent at all
    assert alone.opponents.shape == (3, 0, 3)
    x = c.inputs(alone)
    np.testing.assert_array_equal(x[:, :10], c.inputs(obs)[:, :10])
    np.testing.assert_array_equal(x[:, 10:], 0.0)


def test_initial_sensors_and_their_legal_ranges() -> None:
    c = SensorDriver()
    g = c.initial_population(2, np.random.default_rng(0))
    angles, reaches = c.sensor_spec(g)
    np.testing.assert_allclose(angles, [np.deg2rad([-45.0, 0.0, 45.0])] * 2, atol=1e-15)
    np.testing.assert_allclose(reaches, 50.0)
    wild = g.copy()
    wild[:, c.mlp.size :] = [[-3.0, 0.2, 5.0, -1.0, 0.3, 7.0]] * 2
    clipped = c.clip(wild)
    angles, reaches = c.sensor_spec(clipped)
    np.testing.assert_allclose(angles[0], [-np.pi / 2, 0.2 * np.pi / 2, np.pi / 2])
    np.testing.assert_allclose(reaches[0], [0.0, 30.0, 100.0])
    one = SensorDriver(SensorDriverParams(n_wall_sensors=1, max_reach=80.0))
    a1, r1 = one.sensor_spec(one.initial_population(1, np.random.default_rng(0)))
    assert a1.tolist() == [[0.0]] and r1.tolist() == [[40.0]]


def test_sensor_genes_mutate_within_range_or_stay_frozen() -> None:
    c = SensorDriver()
    rng = np.random.default_rng(1)
    g = c.initial_population(300, rng)
    for _ in range(30):
        g = c.mutate(g, rng)
    angles, reaches = c.sensor_spec(g)
    assert np.all(np.abs(angles) <= np.pi / 2) and np.all((reaches >= 0) & (reaches <= 100))
    assert np.ptp(reaches) > 50.0
    assert np.all(c.clip(g) == g)
    frozen = SensorDriver(SensorDriverParams(evolve_sensors=False))
    g0 = frozen.initial_population(50, rng)
    g1 = frozen.mutate(g0, rng)
    np.testing.assert_array_equal(g1[:, frozen.mlp.size :], g0[:, frozen.mlp.size :])
    assert np.all(g1[:, : frozen.mlp.size] != 0.0)
    assert np.all(frozen.gene_scale()[frozen.mlp.size :] == 0.0)


def test_hand_made_sensor_network_steers_towards_the_aim_point(make_obs) -> None:
    # One hidden neuron follows the aim sensor; output 1 (steer) follows that neuron and
    # output 0 (drive) the constant input: full throttle, steering to the checkpoint's side.
    c = SensorDriver()
    g = c.initial_population(1, np.random.default_rng(0))
    w1 = np.zeros((5, 6))
    w1[0, 5] = 5.0  # hidden 0 <- aim
    w1[1, 0] = 5.0  # hidden 1 <- bias
    w2 = np.zeros((2, 5))
    w2[0, 1] = 5.0  # drive <- hidden 1
    w2[1, 0] = 5.0  # steer <- hidden 0
    g[0, : c.mlp.size] = np.concatenate([w1.ravel(), w2.ravel()])
    obs = make_obs(3, aim=[-1.0, 0.0, 1.0])
    assert c.act(g, np.zeros(3, dtype=int), obs).tolist() == [6, 7, 8]
