"""Smoke tests of the examples: a random agent, and a few tiny PPO updates."""

from __future__ import annotations

import copy
import dataclasses
import importlib.util
import sys
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest
import torch
from PIL import Image

import agents
from tournaments.cli import main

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


def test_the_ppo_driver_actor_becomes_a_driver_file_that_acts_as_it(tmp_path: Path) -> None:
    ppo = _load("ppo_shared")
    torch.set_num_threads(1)
    cfg = ppo.Config(actor="driver", cars=2, horizon=16, updates=2, episode_steps=20,
                     minibatches=2, epochs=1, driver_hidden=6, driver_sensors=4)
    policy, history = ppo.train(cfg, log=False)
    assert history[-1]["env_steps"] == 32
    gen = torch.Generator().manual_seed(1)
    with torch.no_grad():  # weights that use every level, not the small ones of the start
        for p in policy.actor.parameters():
            p.normal_(0.0, 1.0, generator=gen)
    path = tmp_path / "ppo.json"
    agents.save_driver(ppo.to_driver(policy, cfg, {"note": "test"}), path)
    driver = agents.load_driver(path)
    assert driver.kind == "sensor" and driver.meta["origin"] == "examples/ppo_shared.py"
    env = ppo.make_env(dataclasses.replace(cfg, episode_steps=300))  # the driver's sensors
    np.testing.assert_array_equal(driver.sensor_angles, env.sensor_angles[0])
    actor = copy.deepcopy(policy.actor).double()
    pursuit = agents.PurePursuitDriver(env.world)
    env.reset(seed=2)
    seen = set()
    for _ in range(150):  # round the track (the scripted driver's way); every car, each step
        for agent in env.agents:
            o = env.observation_for(agent)
            x = np.concatenate([[1.0, float(o["speed"])], o["wall"], [float(o["aim"])]])
            with torch.no_grad():
                greedy = int(actor(torch.from_numpy(x)[None]).argmax())
            assert driver.act(o) == greedy  # the policy's most likely action
            seen.add(greedy)
        moves = pursuit.act(env.car_state)
        env.step({a: int(moves[i]) for i, a in enumerate(env.agents)})
    # Every level of both outputs came up: drive (action // 3) and steer (action % 3).
    assert {a // 3 for a in seen} == {a % 3 for a in seen} == {0, 1, 2}
    with pytest.raises(ValueError, match="only the driver actor"):
        ppo.to_driver(ppo.train(dataclasses.replace(cfg, actor="mlp"), log=False)[0], cfg, {})
    with pytest.raises(SystemExit) as stop:  # refused before any training
        ppo.main(["--driver", str(tmp_path / "no.json"), "--updates", "1"])
    assert stop.value.code == 2 and not (tmp_path / "no.json").exists()
    assert main(["race", "--track", "oval", "--drivers", str(path), "scripted", "--laps", "1",
                 "--quiet"]) == 0


@pytest.mark.parametrize("script, argv, message", [
    ("ppo_shared", ["--minibatches", "128", "--horizon", "16"],
     "--minibatches: 128 minibatches of the 128 samples of an update leave fewer than 2"),
    ("ppo_shared", ["--updates", "0"], "--updates: at least 1, got 0"),
    ("ppo_shared", ["--lr", "-1"], "--lr: in (0, inf], got -1.0"),
    ("ppo_shared", ["--track", "nosuch"], "nosuch: no bundled track"),
    ("ppo_shared", ["--actor", "driver", "--driver", "{tmp}"], "not a file that can be written"),
    ("sb3_supersuit", ["--copies", "0"], "--copies: at least 1, got 0"),
    ("sb3_supersuit", ["--cars", "0"], "--cars: at least 1, got 0"),
    ("sb3_supersuit", ["--out", "{tmp}"], "not a file that can be written"),
    ("random_agent", ["--track", "nothere"], "nothere: no bundled track"),
    ("random_agent", ["--cars", "0"], "--cars: at least 1, got 0"),
    ("random_agent", ["--cars", "9"], "n_cars: 9 cars, but track 'classic' has only 4 start"),
    ("random_agent", ["--steps", "0"], "--steps: at least 1, got 0"),
    ("random_agent", ["--render", "{tmp}/no/x.gif"], "not a .gif file that can be written"),
    ("random_agent", ["--render", "{tmp}/x.png"], "not a .gif file that can be written"),
])
def test_the_examples_refuse_bad_settings_before_training(
        tmp_path: Path, capsys, script: str, argv: list[str], message: str) -> None:
    module = _load(script)
    with pytest.raises(SystemExit) as stop:
        module.main([a.replace("{tmp}", str(tmp_path)) for a in argv])
    err = capsys.readouterr().err
    assert stop.value.code == 2 and message in err and "Traceback" not in err
