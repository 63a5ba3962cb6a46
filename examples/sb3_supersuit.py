"""Stable-Baselines3's PPO on the racing env through SuperSuit's vector wrappers.

SuperSuit turns the PettingZoo env into a vector env whose every car is one sub-env
(``pettingzoo_env_to_vec_env_v1``), and stacks copies of it (``concat_vec_envs_v1``): one
policy drives every car (parameter sharing), so 8 cars in 2 copies give 16 samples a step.
The env is the one ``ppo_shared.py`` trains on: the ``rangefinder`` observations, the paper's
9 actions, rewards the progress gained each step, no collisions, no finish (``laps=0``) and
every car present every step (``keep_finished_agents=True``), episodes truncated after
``--episode-steps``.

Run ``python examples/sb3_supersuit.py --timesteps 200000 --out policy.zip`` with the ``rl``
extra installed (``pip install -e '.[rl]'``: supersuit, stable-baselines3); ``docs/examples.md``
lists what it reaches.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import supersuit as ss
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.logger import Logger
from stable_baselines3.common.utils import set_random_seed

import arena
import tracks


@dataclass(frozen=True)
class Config:
    """Training settings."""

    track: str = "oval"
    cars: int = 8
    copies: int = 2
    episode_steps: int = 500
    timesteps: int = 200_000
    seed: int = 0


def make_env(cfg: Config) -> arena.RacingEnv:
    """One PettingZoo env: ``cfg.cars`` cars (or the track's start slots, if fewer), every car
    present every step, no collisions, no finish."""
    track = tracks.load(cfg.track)
    return arena.parallel_env(
        track=track, n_cars=min(cfg.cars, len(track.start)), max_steps=cfg.episode_steps,
        observations="rangefinder", collisions=False, laps=0, n_opponents=0,
        keep_finished_agents=True,
    )


def vector_env(cfg: Config) -> Any:
    """The env as SB3 takes it: ``copies`` copies of the env, each car one sub-env, seeded.

    SuperSuit's stack of copies has no ``seed`` method, which SB3 calls when given a seed
    (``PPO(seed=...)``), so the copies are seeded here by a reset with a seed (copy k gets
    ``seed + k``) and SB3 is not given one; :func:`train` seeds torch and numpy itself.
    """
    vec = ss.pettingzoo_env_to_vec_env_v1(make_env(cfg))
    vec = ss.concat_vec_envs_v1(vec, cfg.copies, num_cpus=0, base_class="stable_baselines3")
    vec.venv.reset(seed=cfg.seed)
    return vec


def check(cfg: Config) -> None:
    """Refuse settings that cannot train (one line naming the option).

    Raises:
        ValueError: a count below its least value, or a bad track.
    """
    for name, low in (("cars", 1), ("copies", 1), ("episode_steps", 1), ("timesteps", 1),
                      ("seed", 0)):
        if getattr(cfg, name) < low:
            raise ValueError(f"--{name.replace('_', '-')}: at least {low}, got "
                             f"{getattr(cfg, name)}")
    make_env(cfg)


def train(cfg: Config, log: bool = True, **ppo: Any) -> PPO:
    """PPO (SB3's defaults but for ``ppo``) for at least ``cfg.timesteps`` samples (SB3 trains
    whole rollouts: ``model.num_timesteps`` says how many).

    Raises:
        ValueError: settings :func:`check` refuses.
    """
    check(cfg)
    set_random_seed(cfg.seed)
    model = PPO("MlpPolicy", vector_env(cfg), verbose=0, **ppo)
    # A logger that writes nothing: SB3's own, at verbose=0, makes an empty folder in the
    # temporary directory at every learn().
    model.set_logger(Logger(folder=None, output_formats=[]))
    started = time.perf_counter()
    model.learn(total_timesteps=cfg.timesteps)
    if log:
        print(f"trained {model.num_timesteps:,} samples (whole rollouts of every car; "
              f"--timesteps {cfg.timesteps:,}) in {time.perf_counter() - started:.1f} s")
    return model


def evaluate(model: PPO, cfg: Config, seed: int = 1000) -> float:
    """Mean progress of the cars over one greedy episode (the most likely action), on the
    PettingZoo env itself."""
    env = make_env(cfg)
    obs, _ = env.reset(seed=seed)
    agents = env.possible_agents
    total = np.zeros(len(agents))
    while env.agents:
        actions, _ = model.predict(np.stack([obs[a] for a in agents]), deterministic=True)
        obs, rewards, *_ = env.step(dict(zip(agents, actions.tolist(), strict=True)))
        total += [rewards[a] for a in agents]
    return float(total.mean())


def main(argv: Sequence[str] | None = None) -> int:
    """Command line of the example."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    defaults = Config()
    p.add_argument("--track", default=defaults.track)
    p.add_argument("--cars", type=int, default=defaults.cars)
    p.add_argument("--copies", type=int, default=defaults.copies, help="copies of the env")
    p.add_argument("--episode-steps", type=int, default=defaults.episode_steps)
    p.add_argument("--timesteps", type=int, default=defaults.timesteps,
                   help="samples to train on (env steps x cars x copies)")
    p.add_argument("--seed", type=int, default=defaults.seed)
    p.add_argument("--out", metavar="POLICY.zip", help="save the trained model (SB3's format)")
    args = p.parse_args(argv)
    cfg = Config(track=args.track, cars=args.cars, copies=args.copies,
                 episode_steps=args.episode_steps, timesteps=args.timesteps, seed=args.seed)
    out = None if args.out is None else Path(args.out).with_suffix(".zip")  # as SB3 saves it
    if out is not None and (not out.parent.is_dir() or out.is_dir() or Path(args.out).is_dir()):
        p.error(f"--out {args.out}: not a file that can be written (is its folder there?)")
    try:
        check(cfg)
    except (ValueError, tracks.TrackError) as err:
        p.error(str(err))
    cars = make_env(cfg).n_cars
    if cars < cfg.cars:
        print(f"{cfg.track} has {cars} start slots: training with {cars} cars, not "
              f"{cfg.cars}", flush=True)
    torch.set_num_threads(1)
    model = train(cfg)
    print(f"greedy episode: mean progress {evaluate(model, cfg):.2f} "
          f"({cfg.episode_steps} steps, {cfg.track})")
    if out is not None:
        model.save(out)
        print(f"saved {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
