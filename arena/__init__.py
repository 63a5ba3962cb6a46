"""The arena: one batched simulation of many cars, in many races, on many tracks.

The core is pure functions over struct-of-arrays state (``docs/rules.md`` has the rules)::

    import numpy as np
    import tracks
    from arena import SimParams, make_world, observe, reset, step

    world = make_world(tracks.load("classic").compiled, n_cars=100)
    state = reset(world, np.random.default_rng(0))
    state = step(world, state, np.full(100, 7))  # everyone forward, straight
"""

from arena.params import CarParams, ScoringMode, ScoringParams, SimParams
from arena.scoring import ranks
from arena.sensors import WALL_SAMPLES, Observation, observe
from arena.sim import reset, step
from arena.state import CarState, World, make_world

__all__ = [
    "WALL_SAMPLES",
    "CarParams",
    "CarState",
    "Observation",
    "ScoringMode",
    "ScoringParams",
    "SimParams",
    "World",
    "make_world",
    "observe",
    "ranks",
    "reset",
    "step",
]

# --- PettingZoo environment (arena/env.py) and many races of it at once (arena/vector_env.py),
# imported last: they build on the core above ---
from arena.env import RacingEnv, env, parallel_env
from arena.vector_env import VectorRacingEnv, vector_env

__all__ += ["RacingEnv", "VectorRacingEnv", "env", "parallel_env", "vector_env"]
