"""A random agent through the PettingZoo API: the smallest complete use of the racing env.

Run ``python examples/random_agent.py --track classic --cars 4 --render out.gif``. Every car
picks one of the paper's 9 actions at random each step; at the end the script prints each
car's return (its progress: checkpoints passed plus the fraction to the next one) and, with
``--render``, writes the episode as a GIF.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from PIL import Image

import arena


def run(
    track: str = "classic", cars: int = 4, steps: int = 500, seed: int = 0,
    render: str | None = None,
) -> dict[str, float]:
    """One episode of random actions; returns each agent's return (= its progress)."""
    env = arena.parallel_env(
        track=track, n_cars=cars, max_steps=steps,
        render_mode="rgb_array" if render else None,
    )
    for i, agent in enumerate(env.possible_agents):
        env.action_space(agent).seed(seed + i)
    _observations, _infos = env.reset(seed=seed)
    returns = dict.fromkeys(env.possible_agents, 0.0)
    frames = [env.render()] if render else []
    while env.agents:
        actions = {agent: env.action_space(agent).sample() for agent in env.agents}
        # Finished cars leave env.agents; every car is truncated after max_steps.
        _observations, rewards, _terminations, _truncations, _infos = env.step(actions)
        for agent, reward in rewards.items():
            returns[agent] += reward
        if render and env.car_state.step % 2 == 0:
            frames.append(env.render())
    env.close()
    if render:
        images = [Image.fromarray(np.asarray(f)) for f in frames]
        images[0].save(render, save_all=True, append_images=images[1:], duration=66, loop=0)
    return returns


def main(argv: Sequence[str] | None = None) -> int:
    """Command line of the example."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--track", default="classic")
    p.add_argument("--cars", type=int, default=4)
    p.add_argument("--steps", type=int, default=500)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--render", metavar="OUT.gif", help="write the episode as a GIF")
    args = p.parse_args(argv)
    for flag, value, low in (("--cars", args.cars, 1), ("--steps", args.steps, 1),
                             ("--seed", args.seed, 0)):
        if value < low:
            p.error(f"{flag}: at least {low}, got {value}")
    if args.render is not None:
        out = Path(args.render)
        if out.suffix.lower() != ".gif" or not out.parent.is_dir() or out.is_dir():
            p.error(f"--render {args.render}: not a .gif file that can be written (is its "
                    "folder there?)")
    try:  # the track, and that it has a start slot for every car
        arena.parallel_env(track=args.track, n_cars=args.cars, max_steps=args.steps).close()
    except ValueError as err:  # tracks.TrackError is one
        p.error(str(err))
    returns = run(args.track, args.cars, args.steps, args.seed, args.render)
    for agent, value in returns.items():
        print(f"{agent}: return (progress) {value:.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
