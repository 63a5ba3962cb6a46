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
