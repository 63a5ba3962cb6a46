"""Synthetic observations following the arena's observation contract."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import pytest


@dataclass(frozen=True)
class Obs:
    """A batch of N cars' observations, with the fields of agents.base.Observation."""

    speed: np.ndarray
    wall: np.ndarray
    aim: np.ndarray
    newtonian: np.ndarray
    opponents: np.ndarray
    step: np.ndarray
    x: np.ndarray
    y: np.ndarray
    heading: np.ndarray
    vx: np.ndarray
    vy: np.ndarray


def random_obs(n: int, rng: np.random.Generator, n_wall: int = 3, n_opp: int = 0) -> Obs:
    """N cars in random but plausible states on a 400 x 300 track."""
    heading = rng.uniform(-np.pi, np.pi, n)
    speed = rng.uniform(0.0, 7.0, n)
    x, y = rng.uniform(0, 400, n), rng.uniform(0, 300, n)
    vx, vy = speed * np.cos(heading), speed * np.sin(heading)
    k = rng.integers(0, 12, (n, n_wall))
    wall = np.where(k == 0, 0.0, 1.0 / np.maximum(k, 1))
    newtonian = np.stack(
        [
            np.ones(n),
            x / 20 - 10,
            y / 15 - 10,
            vx * 10 / 7,
            vy * 10 / 7,
            speed * 10 / 7,
            heading * 10 / np.pi,
        ],
        axis=1,
    )
    return Obs(
        speed=speed,
        wall=wall,
        aim=rng.uniform(-np.pi, np.pi, n),
        newtonian=newtonian,
        opponents=rng.normal(size=(n, n_opp, 3)),
        step=rng.integers(0, 600, n),
        x=x,
        y=y,
        heading=heading,
        vx=vx,
        vy=vy,
    )


@pytest.fixture
def make_obs() -> Callable[..., Obs]:
    """``make_obs(n, seed=0, n_wall=3, n_opp=0, **fields)``: random observations, with the
    given fields replaced."""

    def make(n: int, seed: int = 0, n_wall: int = 3, n_opp: int = 0, **fields: Any) -> Obs:
        obs = random_obs(n, np.random.default_rng(seed), n_wall, n_opp)
        fields = {k: np.asarray(v) for k, v in fields.items()}
        return replace(obs, **fields)

    return make
