"""The observation vector of the environments: which sensor goes in which column, its space, and
one float32 array of every car's vectors filled from an :class:`arena.Observation`.

:class:`arena.env.RacingEnv` (a dict entry per agent) and :class:`arena.vector_env.VectorRacingEnv`
(one array of every race) share it, so both give the same vector for the same car.
"""

from __future__ import annotations

import math
from typing import Literal

import gymnasium
import numpy as np
from numpy.typing import NDArray

from arena.sensors import WALL_SAMPLES, Observation

ObservationSet = Literal["paper", "newtonian", "rangefinder"]
"""Which sensors make the observation vector (``docs/env.md``)."""
OBSERVATION_SETS = ("paper", "newtonian", "rangefinder")
"""The observation sets, as the envs' ``observations`` argument takes them."""


class ObservationLayout:
    """Columns of the observation vector of one observation set.

    * ``"paper"``: ``[1, speed, wall_0 .. wall_{S-1}, aim, opponents]``;
    * ``"newtonian"``: the 7 Newtonian inputs, then the opponents;
    * ``"rangefinder"``: ``[1, speed, aim, ray_0 .. ray_{S-1}, opponents]``, each ray the free
      fraction of its reach;

    ``M`` opponents of 3 values each (distance units, bearing rad, closing speed units a step)
    end every set.

    Args:
        observations: the set.
        n_wall_sensors: S (0 for ``newtonian``).
        n_opponents: M.
        n_cars: N, the rows of :meth:`fill`'s array.
    """

    def __init__(self, observations: ObservationSet, n_wall_sensors: int, n_opponents: int,
                 n_cars: int) -> None:
        s, m = n_wall_sensors, n_opponents
        self.observations: ObservationSet = observations
        self.n_wall_sensors, self.n_opponents, self.n_cars = s, m, n_cars
        # Index tuples of the (N, D) array, ``(slice(None), column)``, made once so that a step
        # fills its array without building them.
        every = slice(None)
        if observations == "newtonian":
            self.dim = 7 + 3 * m
            self._at_newtonian = (every, slice(0, 7))
        else:
            self.dim = 3 + s + 3 * m
            self._at_speed = (every, 1)
            if observations == "paper":
                self._at_wall, self._at_aim = (every, slice(2, 2 + s)), (every, 2 + s)
            else:
                self._at_aim, self._at_wall = (every, 2), (every, slice(3, 3 + s))
        self._at_opponents = (every, slice(self.dim - 3 * m, self.dim))
        # (N, D) float32: the bias column of 1 (the newtonian inputs bring their own), zeros
        # where the sensors go.
        self._template = np.zeros((n_cars, self.dim), dtype=np.float32)
        if observations != "newtonian":
            self._template[:, 0] = 1.0

    def space(self) -> gymnasium.spaces.Box:
        """The ``Box`` of one car's vector, ``(D,)`` float32."""
        s, m, inf, pi = self.n_wall_sensors, self.n_opponents, np.inf, math.pi
        # The bias column is always 1; its bounds admit 0 too, so that the all-zero vectors
        # of padding wrappers (SuperSuit's black_death, frame_stack) lie in the space.
        if self.observations == "paper":
            low = [0.0, 0.0] + [0.0] * s + [-pi]
            high = [1.0, inf] + [1.0] * s + [pi]
        elif self.observations == "newtonian":
            low, high = [0.0] + [-10.0] * 6, [1.0] + [10.0] * 6
        else:
            low = [0.0, 0.0, -pi] + [0.0] * s
            high = [1.0, inf, pi] + [1.0] * s
        low += [0.0, -pi, -inf] * m
        high += [inf, pi, inf] * m
        return gymnasium.spaces.Box(
            np.array(low, np.float32), np.array(high, np.float32), dtype=np.float32
        )

    def fill(self, o: Observation) -> NDArray[np.float32]:
        """Every car's vector: a new ``(N, D)`` float32 array (a copy of the template, then one
        assignment per sensor, each cast from float64 once)."""
        buf = self._template.copy()
        if self.observations == "newtonian":
            buf[self._at_newtonian] = o.newtonian
        else:
            buf[self._at_speed] = o.speed
            buf[self._at_aim] = o.aim
            if self.observations == "paper":
                buf[self._at_wall] = o.wall
            else:
                free = np.where(o.wall > 0, (1.0 / np.maximum(o.wall, 1e-12) - 1.0), 11.0)
                buf[self._at_wall] = free * (1.0 / WALL_SAMPLES)
        if self.n_opponents:
            buf[self._at_opponents] = o.opponents.reshape(self.n_cars, -1)
        return buf
