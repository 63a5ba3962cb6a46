"""The paper's MLP: layout, batched forward, output decoding, mutation."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import torch

from agents import make_controller
from agents.base import Driver
from agents.mlp import MLP, decode_outputs, decode_outputs_numpy
from arena import kernels


def test_size_and_layout_match_the_documented_order() -> None:
    mlp = MLP(n_inputs=3, n_hidden=2, biases=True)
    assert mlp.size == 2 * 3 + 2 + 2 * 2 + 2
    genome = np.arange(mlp.size, dtype=float)[None]
    layers = mlp.unpack(genome)
    assert torch.equal(layers.w1[0], torch.tensor([[0.0, 1, 2], [3, 4, 5]], dtype=torch.float64))
    assert layers.b1 is not None and layers.b2 is not None
    assert layers.b1[0].tolist() == [6.0, 7.0]
    assert layers.w2[0].tolist() == [[8.0, 9.0], [10.0, 11.0]]
    assert layers.b2[0].tolist() == [12.0, 13.0]
    assert MLP(6, 5).size == 6 * 5 + 5 * 2


def test_forward_is_tanh_of_tanh() -> None:
    rng = np.random.default_rng(1)
    mlp = MLP(4, 3, biases=True)
    g = rng.normal(size=(1, mlp.size))
    x = rng.normal(size=(1, 6, 4))
    w1 = g[0, :12].reshape(3, 4)
    b1 = g[0, 12:15]
    w2 = g[0, 15:21].reshape(2, 3)
    b2 = g[0, 21:23]
    expected = np.tanh(np.tanh(x[0] @ w1.T + b1) @ w2.T + b2)
    np.testing.assert_allclose(mlp.forward(g, x)[0].numpy(), expected, rtol=0, atol=1e-14)


def test_population_forward_equals_a_loop_of_single_forwards() -> None:
    rng = np.random.default_rng(2)
    mlp = MLP(6, 5)
    g = rng.normal(size=(7, mlp.size))
    x = torch.from_numpy(rng.normal(size=(7, 11, 6)))
    batched = mlp.forward(g, x)
    for k in range(7):
        single = mlp.forward(g[k : k + 1], x[k : k + 1])
        assert torch.allclose(batched[k], single[0], rtol=0, atol=1e-15)


def test_decoding_follows_the_paper_thresholds() -> None:
    out = torch.tensor(
        [[0.31, 0.31], [-0.31, -0.31], [0.3, -0.3], [0.0, 0.5], [0.9, 0.0], [-0.5, 0.29]],
        dtype=torch.float64,
    )
    # drive: > 0.3 forward (2), < -0.3 back (0), else neutral (1); steer likewise right/left.
    assert decode_outputs(out).tolist() == [8, 0, 4, 5, 7, 1]


def test_numpy_torch_and_kernel_decoding_agree_at_and_around_the_thresholds() -> None:
    edges = np.array([-1.0, -0.3000001, -0.3, -0.2999999, 0.0, 0.2999999, 0.3, 0.3000001, 1.0,
                      np.nan])
    out = np.stack(np.meshgrid(edges, edges), axis=-1).reshape(-1, 2)
    actions = decode_outputs_numpy(out)
    np.testing.assert_array_equal(actions, decode_outputs(torch.from_numpy(out)))
    compiled = [kernels.level(drive) * 3 + kernels.level(steer) for drive, steer in out]
    np.testing.assert_array_equal(actions, compiled)
    assert sorted(set(actions.tolist())) == list(range(9))
    assert decode_outputs_numpy(np.array([[np.nan, np.nan]])).tolist() == [0]  # level 0 each


@pytest.mark.parametrize("kind", ["sensor", "newtonian", "open-loop"])
def test_zero_weights_coast_straight(kind: str, make_obs) -> None:
    c = make_controller(kind)
    g = c.initial_population(3, np.random.default_rng(0))
    assert np.all(g[:, : c.mlp.size] == 0.0)
    actions = c.act(g, np.array([0, 1, 2, 0]), make_obs(4))
    assert actions.dtype == np.int64
    assert actions.tolist() == [4, 4, 4, 4]


@pytest.mark.parametrize("kind", ["sensor", "newtonian", "open-loop"])
def test_per_car_actions_equal_one_individual_at_a_time(kind: str, make_obs) -> None:
    c = make_controller(kind)
    rng = np.random.default_rng(3)
    g = c.clip(rng.normal(scale=2.0, size=(5, c.genome_size)))
    individual = rng.integers(0, 5, 40)
    obs = make_obs(40, seed=4)
    batched = c.act(torch.from_numpy(g), individual, obs)
    for i in range(40):
        one = replace(obs, **{f: getattr(obs, f)[i : i + 1] for f in obs.__dataclass_fields__})
        assert c.act(g[individual[i]][None], np.zeros(1, dtype=np.int64), one)[0] == batched[i]
    assert len(set(batched.tolist())) > 1


def test_gaussian_mutation_has_sigma_point_one() -> None:
    c = make_controller("newtonian")
    g = np.zeros((400, c.genome_size))
    delta = c.mutate(g, np.random.default_rng(5)) - g
    assert delta.std() == pytest.approx(0.1, rel=0.02)
    assert abs(delta.mean()) < 0.002
    assert np.all(delta != 0.0)


def test_to_torch_module_computes_the_same_outputs(make_obs) -> None:
    c = make_controller("sensor", biases=True)
    rng = np.random.default_rng(6)
    genome = c.clip(rng.normal(size=(1, c.genome_size)))[0]
    driver = Driver(c, genome)
    module = driver.to_torch()
    assert isinstance(module, torch.nn.Module)
    obs = make_obs(9, seed=7)
    x = torch.from_numpy(c.inputs(obs))
    expected = c.mlp.forward(genome[None], x[None])[0]
    with torch.no_grad():
        assert torch.allclose(module(x), expected, rtol=0, atol=1e-14)
    assert decode_outputs(module(x)).tolist() == driver.act_batch(obs).tolist()
