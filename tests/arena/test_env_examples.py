"""Smoke tests of the examples: a random agent, and a few tiny PPO updates."""

from __future__ import annotations

import dataclasses
import importlib.util
import sys
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest
import torch
from PIL import Image

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def _load(name: str) -> ModuleType:
    spec = importlib.util.spec_from_file_location(f"examples_{name}", EXAMPLES / f"{name}.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def test_random_agent(tmp_path: Path, capsys) -> None:
    random_agent = _load("random_agent")
    returns = random_agent.run("classic", cars=2, steps=30, seed=1)
    assert set(returns) == {"car_0", "car_1"}
    assert returns == random_agent.run("classic", cars=2, steps=30, seed=1)
    gif = tmp_path / "episode.gif"
    assert random_agent.main(["--cars", "1", "--steps", "6", "--render", str(gif)]) == 0
    assert "car_0: return (progress)" in capsys.readouterr().out
    with Image.open(gif) as img:
        assert img.n_frames == 4  # the start and every second step


def test_a_few_tiny_ppo_updates() -> None:
    ppo = _load("ppo_shared")
    torch.set_num_threads(1)
    cfg = ppo.Config(cars=2, horizon=16, updates=3, episode_steps=20, minibatches=2, epochs=2)
    policy, history = ppo.train(cfg, log=False)
    assert [row["update"] for row in history] == [1.0, 2.0, 3.0]
    assert history[-1]["env_steps"] == 48
    assert np.isfinite(history[-1]["episode_progress"])  # two 20-step episodes ended
    again, _ = ppo.train(cfg, log=False)  # one seed, one result
    for a, b in zip(policy.parameters(), again.parameters(), strict=True):
        assert torch.equal(a, b)
    assert np.isfinite(ppo.evaluate(policy, cfg))


def test_ppo_caps_its_cars_at_the_start_slots(capsys) -> None:
    ppo = _load("ppo_shared")
    torch.set_num_threads(1)
    cfg = ppo.Config(track="classic", horizon=8, updates=1, episode_steps=10, minibatches=2,
                     epochs=1)
    assert cfg.cars == 8 and ppo.make_env(cfg).n_cars == 4  # classic has 4 start slots
    _, history = ppo.train(cfg, log=False)
    assert history[-1]["env_steps"] == 8
    assert ppo.main(["--track", "classic", "--updates", "1", "--horizon", "8",
                     "--episode-steps", "10", "--minibatches", "2", "--epochs", "1"]) == 0
    out = capsys.readouterr().out
    assert "classic has 4 start slots: training with 4 cars, not 8" in out
    assert "(32 car steps)" in out


def test_ppo_help_gives_each_config_field_its_docstring(capsys) -> None:
    ppo = _load("ppo_shared")
    with pytest.raises(SystemExit):
        ppo.main(["--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "--lr LR Adam learning rate. (default: 0.0003)" in text
    assert "--horizon HORIZON Env steps collected per update (horizon * cars samples)" in text
    assert len(ppo.field_docs()) == len(dataclasses.fields(ppo.Config))


def test_sb3_ppo_through_supersuit(tmp_path: Path, capsys) -> None:
    sb3 = _load("sb3_supersuit")
    torch.set_num_threads(1)
    cfg = sb3.Config(cars=2, copies=2, episode_steps=20, timesteps=128)
    vec = sb3.vector_env(cfg)
    assert vec.num_envs == 4  # every car of every copy is one sub-env
    assert vec.observation_space.shape == sb3.make_env(cfg).observation_space("car_0").shape
    ppo = {"n_steps": 32, "batch_size": 32, "n_epochs": 2}
    model = sb3.train(cfg, log=False, **ppo)
    again = sb3.train(cfg, log=False, **ppo)  # one seed, one result
    for a, b in zip(model.policy.parameters(), again.policy.parameters(), strict=True):
        assert torch.equal(a, b)
    other = sb3.train(dataclasses.replace(cfg, seed=1), log=False, **ppo)
    assert not all(torch.equal(a, b) for a, b in
                   zip(model.policy.parameters(), other.policy.parameters(), strict=True))
    assert np.isfinite(sb3.evaluate(model, cfg))
    out = tmp_path / "policy.zip"
    assert sb3.main(["--cars", "2", "--copies", "1", "--episode-steps", "10", "--timesteps",
                     "64", "--out", str(out)]) == 0
    assert "greedy episode: mean progress" in capsys.readouterr().out
    assert out.is_file()
