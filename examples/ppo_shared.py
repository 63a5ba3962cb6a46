"""PPO with one policy shared by every car, trained through the PettingZoo API (torch).

Every car of the env is one sample of the same policy each step (parameter sharing), so 8
cars give 8 samples a step. The observation is the ``rangefinder`` set (bias, speed, aim, 19
rays), the actions the paper's 9, the reward the progress gained each step. Cars do not
collide during training (``collisions=False``), never finish (``laps=0``) and every episode
is truncated after ``--episode-steps``; the value of the last observation is bootstrapped
there.

With ``--actor driver`` the actor is racearena's own sensor driver network over the
``paper`` observations (:class:`DriverActor`), and ``--driver OUT.json`` saves it as a driver
file that ``racearena race`` and the tournaments' ``races.drivers`` take like an evolved one.

Run ``python examples/ppo_shared.py --minutes 4`` (``docs/examples.md`` lists what it
reaches). All randomness comes from one ``torch.Generator`` and the env's seed.
"""

from __future__ import annotations

import argparse
import ast
import inspect
import itertools
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import gymnasium
import numpy as np
import torch
from torch import nn

import agents
import arena
import tracks
from arena.kernels import ACTION_THRESHOLD


@dataclass(frozen=True)
class Config:
    """Training settings."""

    track: str = "oval"
    """Track to learn on: a bundled name or a track file."""
    cars: int = 8
    """Cars in the env (samples per step); at most the track's start slots (4 on classic), so
    more are capped to them."""
    episode_steps: int = 500
    """Steps of an episode (truncation)."""
    horizon: int = 128
    """Env steps collected per update (``horizon * cars`` samples)."""
    updates: int = 10_000
    """Most updates (``minutes`` usually stops training first)."""
    minutes: float = 4.0
    """Wall-clock budget of training."""
    epochs: int = 4
    """Passes over each batch."""
    minibatches: int = 4
    """Minibatches per pass."""
    gamma: float = 0.99
    """Discount."""
    lam: float = 0.95
    """GAE lambda."""
    clip: float = 0.2
    """PPO ratio clip."""
    lr: float = 3e-4
    """Adam learning rate."""
    entropy: float = 0.01
    """Entropy bonus weight."""
    value_coef: float = 0.5
    """Value loss weight."""
    reward_scale: float = 10.0
    """Rewards (progress, about 0.05 a step) are multiplied by this."""
    hidden: int = 64
    """Hidden units of the two layers (of the critic, and of the ``mlp`` actor)."""
    actor: str = "mlp"
    """The actor: ``mlp`` (two tanh layers over the ``rangefinder`` set, 9 logits) or
    ``driver`` (racearena's sensor driver network over the ``paper`` set: a layer of
    ``driver_hidden`` tanh neurons, two tanh outputs read as drive and steer levels;
    ``--driver`` saves it as a driver file for ``racearena race``)."""
    driver_hidden: int = 8
    """Hidden neurons of the ``driver`` actor."""
    driver_sensors: int = 5
    """Wall sensors of the ``driver`` actor: spread evenly over +-60 degrees, 50 units."""
    seed: int = 0
    """Seed of the env and the torch generator."""


#: The actors :class:`Policy` can have.
ACTORS = ("mlp", "driver")


class DriverActor(nn.Module):
    """racearena's sensor driver network as a policy over the 9 actions.

    ``u = tanh(W2 tanh(W1 x + b1) + b2)``, two outputs: drive and steer. Each gives its 3
    levels the logits ``beta * (-(u + 0.3), 0, u - 0.3)`` and an action's logit is the sum
    of its drive's and its steer's (action = 3 drive + steer), so the most likely action is
    the driver's own reading of ``u``: below -0.3 backward (left), above 0.3 forward (right),
    else neutral (centre). ``beta`` (learnt, > 0) sets how sure the policy is; the driver
    file keeps only the network.
    """

    def __init__(self, n_obs: int, hidden: int, gen: torch.Generator) -> None:
        super().__init__()
        self.first = nn.Linear(n_obs, hidden)
        self.second = nn.Linear(hidden, 2)
        nn.init.orthogonal_(self.first.weight, gain=1.0, generator=gen)
        nn.init.orthogonal_(self.second.weight, gain=0.1, generator=gen)
        nn.init.zeros_(self.first.bias)
        nn.init.zeros_(self.second.bias)
        self.log_beta = nn.Parameter(torch.tensor(math.log(5.0)))

    def outputs(self, obs: torch.Tensor) -> torch.Tensor:
        """The network's two tanh outputs ``(B, 2)``: drive, steer."""
        return torch.tanh(self.second(torch.tanh(self.first(obs))))

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """Action logits ``(B, 9)``."""
        u = self.outputs(obs)
        zero = torch.zeros_like(u)
        t = ACTION_THRESHOLD  # the driver file's 0.3
        levels = torch.stack([-(u + t), zero, u - t], -1) * self.log_beta.exp()
        return (levels[:, 0, :, None] + levels[:, 1, None, :]).reshape(-1, 9)


class Policy(nn.Module):
    """Actor and critic over the observation vector (the actor an MLP or a
    :class:`DriverActor`)."""

    def __init__(self, n_obs: int, n_actions: int, hidden: int, gen: torch.Generator,
                 actor: str = "mlp", driver_hidden: int = 8) -> None:
        super().__init__()

        def mlp(out: int, gain: float) -> nn.Sequential:
            net = nn.Sequential(nn.Linear(n_obs, hidden), nn.Tanh(),
                                nn.Linear(hidden, hidden), nn.Tanh(), nn.Linear(hidden, out))
            for layer in net:
                if isinstance(layer, nn.Linear):
                    nn.init.orthogonal_(layer.weight, gain=2**0.5, generator=gen)
                    nn.init.zeros_(layer.bias)
            last = net[-1]
            assert isinstance(last, nn.Linear)
            nn.init.orthogonal_(last.weight, gain=gain, generator=gen)
            return net

        self.actor: nn.Module = (mlp(n_actions, 0.01) if actor == "mlp"
                                 else DriverActor(n_obs, driver_hidden, gen))
        self.critic = mlp(1, 1.0)

    def forward(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Action logits (B, A) and values (B,)."""
        return self.actor(obs), self.critic(obs).squeeze(-1)


def _stack(obs: dict[str, np.ndarray], agents: Sequence[str]) -> torch.Tensor:
    return torch.from_numpy(np.stack([obs[a] for a in agents]))


def field_docs() -> dict[str, str]:
    """The docstring under each :class:`Config` field, on one line (for ``--help``)."""
    (cls,) = ast.parse(inspect.getsource(Config)).body
    assert isinstance(cls, ast.ClassDef)
    body = cls.body
    docs = {}
    for field, doc in itertools.pairwise(body):
        if (isinstance(field, ast.AnnAssign) and isinstance(field.target, ast.Name)
                and isinstance(doc, ast.Expr) and isinstance(doc.value, ast.Constant)):
            docs[field.target.id] = " ".join(str(doc.value.value).replace("``", "").split())
    return docs


def driver_controller(cfg: Config) -> agents.SensorDriver:
    """The sensor driver the ``driver`` actor is: its hidden neurons, wall sensors (spread over
    +-60 degrees, reaching 50 units) and biases."""
    controller = agents.make_controller(
        "sensor", hidden=cfg.driver_hidden, n_wall_sensors=cfg.driver_sensors, biases=True,
        initial_half_angle_deg=60.0)
    assert isinstance(controller, agents.SensorDriver)
    return controller


def _driver_sensors(controller: agents.SensorDriver) -> tuple[np.ndarray, np.ndarray]:
    """The sensor genes of the driver's initial genome, and its (S,) angles and reaches."""
    genome = controller.initial_population(1, np.random.default_rng(0))
    angles, reaches = controller.sensor_spec(genome)
    return genome[0, controller.mlp.size:], np.stack([angles[0], reaches[0]])


def make_env(cfg: Config) -> arena.RacingEnv:
    """The training env: every car present every step, no collisions, no finish; ``cfg.cars``
    cars, or the track's start slots where it has fewer. The ``mlp`` actor sees the
    ``rangefinder`` set, the ``driver`` actor the ``paper`` set of its own wall sensors (the
    sensor driver's input vector)."""
    track = tracks.load(cfg.track)
    sensing: dict[str, Any] = {"observations": "rangefinder"}
    if cfg.actor == "driver":
        _, (angles, reaches) = _driver_sensors(driver_controller(cfg))
        sensing = {"observations": "paper",
                   "sensors": {"angles": angles.tolist(), "reaches": reaches.tolist()}}
    elif cfg.actor not in ACTORS:
        raise ValueError(f"actor: 'mlp' or 'driver', not {cfg.actor!r}")
    return arena.parallel_env(
        track=track, n_cars=min(cfg.cars, len(track.start)), max_steps=cfg.episode_steps,
        collisions=False, laps=0, n_opponents=0, keep_finished_agents=True, **sensing,
    )


def to_driver(policy: Policy, cfg: Config, meta: dict[str, Any]) -> agents.Driver:
    """The ``driver`` actor as a racearena driver: its weights and the env's wall sensors in
    the sensor driver's genome (``docs/driver-format.md``). Its action is the actor's most
    likely one."""
    actor = policy.actor
    if not isinstance(actor, DriverActor):
        raise ValueError("only the driver actor (--actor driver) makes a driver file")
    controller = driver_controller(cfg)
    sensor_genes, _ = _driver_sensors(controller)
    weights = [actor.first.weight, actor.first.bias, actor.second.weight, actor.second.bias]
    genome = np.concatenate([w.detach().double().reshape(-1).numpy() for w in weights]
                            + [sensor_genes])
    scoring = make_env(cfg).world.params.scoring.mode
    return agents.Driver(controller, genome, {"origin": "examples/ppo_shared.py",
                                              "scoring": scoring, **meta})


def evaluate(policy: Policy, cfg: Config, seed: int = 1000) -> float:
    """Mean progress of the cars over one greedy episode (argmax actions)."""
    env = make_env(cfg)
    obs, _ = env.reset(seed=seed)
    agents = env.possible_agents
    total = np.zeros(len(agents))
    while env.agents:
        with torch.no_grad():
            logits, _ = policy(_stack(obs, agents))
        actions = logits.argmax(-1).tolist()
        obs, rewards, *_ = env.step(dict(zip(agents, actions, strict=True)))
        total += [rewards[a] for a in agents]
    return float(total.mean())


def check(cfg: Config) -> None:
    """Refuse settings that cannot train (one line naming the option).

    Raises:
        ValueError: a count below its least value, a rate out of its range, a minibatch of
            fewer than 2 samples (whose advantages cannot be normalised), or a bad track.
    """
    for name, low in (("cars", 1), ("episode_steps", 1), ("horizon", 1), ("updates", 1),
                      ("epochs", 1), ("minibatches", 1), ("hidden", 1), ("driver_hidden", 1),
                      ("driver_sensors", 0), ("seed", 0)):
        if getattr(cfg, name) < low:
            raise ValueError(f"--{name.replace('_', '-')}: at least {low}, got "
                             f"{getattr(cfg, name)}")
    for name, low, high in (("minutes", 0.0, math.inf), ("lr", 0.0, math.inf),
                            ("clip", 0.0, math.inf), ("gamma", 0.0, 1.0), ("lam", 0.0, 1.0)):
        if not low < getattr(cfg, name) <= high:
            raise ValueError(f"--{name}: in ({low:g}, {high:g}], got {getattr(cfg, name)}")
    for name in ("entropy", "value_coef", "reward_scale"):
        if not 0.0 <= getattr(cfg, name) < math.inf:
            raise ValueError(f"--{name.replace('_', '-')}: a number >= 0, got "
                             f"{getattr(cfg, name)}")
    samples = cfg.horizon * make_env(cfg).n_cars  # the track's start slots may cap the cars
    if samples // cfg.minibatches < 2:
        raise ValueError(f"--minibatches: {cfg.minibatches} minibatches of the {samples} "
                         "samples of an update leave fewer than 2 in one")


def train(cfg: Config, log: bool = True) -> tuple[Policy, list[dict[str, float]]]:
    """Train a shared policy; returns it and one log row per update.

    Raises:
        ValueError: settings :func:`check` refuses.
    """
    check(cfg)
    gen = torch.Generator().manual_seed(cfg.seed)
    env = make_env(cfg)
    agents = env.possible_agents
    n_obs = env.observation_space(agents[0]).shape[0]
    space = env.action_space(agents[0])
    assert isinstance(space, gymnasium.spaces.Discrete)
    n_act = int(space.n)
    policy = Policy(n_obs, n_act, cfg.hidden, gen, cfg.actor, cfg.driver_hidden)
    optim = torch.optim.Adam(policy.parameters(), lr=cfg.lr, eps=1e-5)
    n, horizon = len(agents), cfg.horizon
    buf_obs = torch.zeros(horizon, n, n_obs)
    buf_act = torch.zeros(horizon, n, dtype=torch.long)
    buf_logp = torch.zeros(horizon, n)
    buf_val = torch.zeros(horizon, n)
    buf_rew = torch.zeros(horizon, n)
    buf_done = torch.zeros(horizon, n)
    obs_dict, _ = env.reset(seed=cfg.seed)
    obs = _stack(obs_dict, agents)
    episode_return = np.zeros(n)
    finished_returns: list[float] = []
    history: list[dict[str, float]] = []
    start = time.perf_counter()
    env_steps = 0
    for update in range(cfg.updates):
        for t in range(horizon):
            with torch.no_grad():
                logits, value = policy(obs)
                probs = torch.softmax(logits, -1)
                action = torch.multinomial(probs, 1, generator=gen).squeeze(-1)
                logp = torch.log(probs.gather(1, action[:, None]).squeeze(1))
            obs_dict, rewards, _, truncs, _ = env.step(
                dict(zip(agents, action.tolist(), strict=True)))
            env_steps += 1
            reward = np.array([rewards[a] for a in agents])
            episode_return += reward
            next_obs = _stack(obs_dict, agents)
            scaled = torch.as_tensor(reward * cfg.reward_scale, dtype=torch.float32)
            done = bool(truncs[agents[0]])
            if done:  # truncation, not failure: bootstrap the value of the last state
                with torch.no_grad():
                    scaled += cfg.gamma * policy(next_obs)[1]
                finished_returns.extend(episode_return.tolist())
                episode_return[:] = 0.0
                obs_dict, _ = env.reset()
                next_obs = _stack(obs_dict, agents)
            buf_obs[t], buf_act[t], buf_logp[t], buf_val[t] = obs, action, logp, value
            buf_rew[t], buf_done[t] = scaled, float(done)
            obs = next_obs

        with torch.no_grad():
            next_value = policy(obs)[1]
        adv = torch.zeros(horizon, n)
        gae = torch.zeros(n)
        for t in reversed(range(horizon)):
            nv = next_value if t == horizon - 1 else buf_val[t + 1]
            live = 1.0 - buf_done[t]
            delta = buf_rew[t] + cfg.gamma * nv * live - buf_val[t]
            gae = delta + cfg.gamma * cfg.lam * live * gae
            adv[t] = gae
        ret = adv + buf_val

        b_obs, b_act = buf_obs.reshape(-1, n_obs), buf_act.reshape(-1)
        b_logp, b_adv, b_ret = buf_logp.reshape(-1), adv.reshape(-1), ret.reshape(-1)
        size = b_obs.shape[0]
        mb = size // cfg.minibatches
        for _ in range(cfg.epochs):
            perm = torch.randperm(size, generator=gen)
            for k in range(cfg.minibatches):
                idx = perm[k * mb : (k + 1) * mb]
                logits, value = policy(b_obs[idx])
                logp_all = torch.log_softmax(logits, -1)
                new_logp = logp_all.gather(1, b_act[idx][:, None]).squeeze(1)
                entropy = -(logp_all.exp() * logp_all).sum(-1).mean()
                a = b_adv[idx]
                a = (a - a.mean()) / (a.std() + 1e-8)
                ratio = (new_logp - b_logp[idx]).exp()
                pg = -torch.min(ratio * a, ratio.clamp(1 - cfg.clip, 1 + cfg.clip) * a).mean()
                v_loss = 0.5 * (value - b_ret[idx]).pow(2).mean()
                loss = pg + cfg.value_coef * v_loss - cfg.entropy * entropy
                optim.zero_grad()
                loss.backward()
                nn.utils.clip_grad_norm_(policy.parameters(), 0.5)
                optim.step()

        elapsed = time.perf_counter() - start
        recent = finished_returns[-4 * n :]
        row = {
            "update": float(update + 1),
            "env_steps": float(env_steps),
            "seconds": elapsed,
            "episode_progress": float(np.mean(recent)) if recent else float("nan"),
        }
        history.append(row)
        if log and (update + 1) % 10 == 0:
            print(f"update {update + 1:4d}  env steps {env_steps:7d}  {elapsed:6.0f} s  "
                  f"mean episode progress {row['episode_progress']:.2f}", flush=True)
        if elapsed > cfg.minutes * 60:
            break
    return policy, history


def writable(path: str) -> bool:
    """Whether ``path`` names a file that can be written: its folder exists and it is not a
    folder itself (checked before training, so a run is not lost at the end)."""
    target = Path(path)
    return target.parent.is_dir() and not target.is_dir()


def main(argv: Sequence[str] | None = None) -> int:
    """Command line: every :class:`Config` field is an option (``--episode-steps`` ...)."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    docs = field_docs()
    for f in fields(Config):
        choices = ACTORS if f.name == "actor" else None
        p.add_argument(f"--{f.name.replace('_', '-')}", type=type(f.default), default=f.default,
                       choices=choices,
                       help=docs[f.name].replace("%", "%%") + " (default: %(default)s)")
    p.add_argument("--out", help="save the trained policy's state_dict here (torch.save)")
    p.add_argument("--driver", metavar="DRIVER.json",
                   help="with --actor driver: save the actor as a racearena driver file")
    args = p.parse_args(argv)
    cfg = Config(**{f.name: getattr(args, f.name) for f in fields(Config)})
    if args.driver and cfg.actor != "driver":
        p.error("--driver saves the driver actor: give --actor driver")
    for flag, path in (("--out", args.out), ("--driver", args.driver)):
        if path is not None and not writable(path):
            p.error(f"{flag} {path}: not a file that can be written (is its folder there?)")
    try:
        check(cfg)
    except (ValueError, tracks.TrackError) as err:
        p.error(str(err))
    env = make_env(cfg)
    checkpoints, cars = len(env.track.checkpoints), env.n_cars
    if cars < cfg.cars:
        print(f"{cfg.track} has {cars} start slots: training with {cars} cars, not "
              f"{cfg.cars}", flush=True)
    torch.set_num_threads(1)
    policy, history = train(cfg)
    greedy = evaluate(policy, cfg)
    print(f"trained {len(history)} updates, {int(history[-1]['env_steps'])} env steps "
          f"({int(history[-1]['env_steps']) * cars} car steps) in "
          f"{history[-1]['seconds']:.0f} s")
    print(f"greedy episode: mean progress {greedy:.2f} = {greedy / checkpoints:.2f} laps "
          f"in {cfg.episode_steps} steps on {cfg.track}")
    if args.out:
        torch.save(policy.state_dict(), args.out)
    if args.driver:
        driver = to_driver(policy, cfg, {"track": env.track.name,
                                         "env_steps": int(history[-1]["env_steps"]),
                                         "greedy_progress": greedy, "seed": cfg.seed})
        agents.save_driver(driver, args.driver)
        print(f"saved {args.driver}: race it with racearena race --track {cfg.track} "
              f"--drivers {args.driver} scripted")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
