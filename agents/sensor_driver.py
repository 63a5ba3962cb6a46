"""The sensor-based neural controller (section 8.1) and its lesioned and wider variants.

Input vector, in this order (I entries):
``[1, speed, wall_0 .. wall_{S-1}, aim, opponent_0 .. opponent_{M-1}]``, where

* speed is |v| in units per step, unscaled (top speed about 7);
* wall_j is the value of wall sensor j (0 or 1/k, k = 1..11), absent when ``wall_sensors`` is
  off (the paper's "no wall sensors" lesion; then S = 0 and the genome has no sensor genes);
* aim is the signed angle heading -> next checkpoint in radians, absent when ``aim_sensor`` is
  off (the "no aim point sensor" lesion);
* opponent_m is the three values ``obs.opponents[:, m, :]`` of the m-th nearest opponent
  (M = ``n_opponents``, 0 in the paper); missing opponent columns read as 0.

The paper's controller: 3 wall sensors and aim (I = 6), with 5 hidden neurons (the paper gives
no hidden size for this network; 5 is this project's choice, the size the paper gives its
open-loop network).

Genome layout: ``[MLP weights (see agents.mlp), angle genes (S,), reach genes (S,)]``. Sensor
genes are normalised so that one gaussian step size fits all genes: angle = a * pi/2 with
a in [-1, 1] (the forward half-plane, negative = left) and reach = r * max_reach with r in
[0, 1]. Mutation adds gaussian noise of ``sigma`` to every gene (0.1: 9 degrees and 10 units on
``classic``) and clips the sensor genes into range; ``evolve_sensors=False`` freezes them.

Initial sensors (the paper does not say): angles evenly spaced over
[-initial_half_angle, +initial_half_angle] (a single sensor points straight ahead) and reaches
``initial_reach_fraction * max_reach``; with the defaults, 3 sensors at -45, 0 and 45 degrees
reaching 50 units. Initial weights are 0, as in section 3.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from agents.base import (
    MAX_HIDDEN,
    MAX_SIGMA,
    MAX_WALL_SENSORS,
    FloatArray,
    Genomes,
    Observation,
    as_numpy,
    check_option,
    check_params,
)
from agents.mlp import MLP, NeuralController
from arena.kernels import (
    SOURCE_AIM,
    SOURCE_ONE,
    SOURCE_OPPONENT,
    SOURCE_SPEED,
    SOURCE_WALL,
)
from arena.sensors import MAX_OPPONENTS


@dataclass(frozen=True)
class SensorDriverParams:
    """Parameters of the sensor-based neural controller."""

    hidden: int = 5
    """Hidden neurons (5: the paper gives no size for this network; this project's choice)."""
    n_wall_sensors: int = 3
    """Wall sensors when ``wall_sensors`` is on (the paper: 3)."""
    wall_sensors: bool = True
    """Feed the wall sensors (False: the paper's "no wall sensors" lesion)."""
    aim_sensor: bool = True
    """Feed the aim sensor (False: the paper's "no aim point sensor" lesion)."""
    n_opponents: int = 0
    """Opponents whose 3 sensor values are fed (0 in time trials and in the paper)."""
    max_reach: float = 100.0
    """Longest legal wall sensor reach, units (the paper: 100 on ``classic``)."""
    sigma: float = 0.1
    """Standard deviation of the gaussian mutation of every (normalised) gene."""
    evolve_sensors: bool = True
    """Mutate the sensor genes with the weights (False: evolve the weights only)."""
    initial_half_angle_deg: float = 45.0
    """Initial sensors are spread evenly over +-this angle from straight ahead, degrees."""
    initial_reach_fraction: float = 0.5
    """Initial reach of every sensor as a fraction of ``max_reach``."""
    biases: bool = False
    """Bias genes on hidden and output neurons (the paper: none besides the constant input)."""

    def __post_init__(self) -> None:
        check_params("sensor", self)
        for name, low, high in (("hidden", 1, MAX_HIDDEN), ("n_wall_sensors", 0, MAX_WALL_SENSORS),
                                ("n_opponents", 0, MAX_OPPONENTS), ("sigma", 0.0, MAX_SIGMA)):
            check_option("sensor", name, getattr(self, name), low, high)
        if not 0.0 < self.max_reach < math.inf:
            raise ValueError(f"sensor: max_reach must be a finite number > 0, got "
                             f"{self.max_reach}")
        if not 0.0 <= self.initial_half_angle_deg <= 90.0:
            raise ValueError("sensor: initial_half_angle_deg must lie in [0, 90]")
        if not 0.0 <= self.initial_reach_fraction <= 1.0:
            raise ValueError("sensor: initial_reach_fraction must lie in [0, 1]")

    @property
    def active_wall_sensors(self) -> int:
        """S, the wall sensors actually carried (0 under the wall-sensor lesion)."""
        return self.n_wall_sensors if self.wall_sensors else 0


#: The wider variant for races: 7 wall sensors, the 2 nearest opponents, 8 hidden neurons.
RACE_PARAMS = SensorDriverParams(hidden=8, n_wall_sensors=7, n_opponents=2)


class SensorDriver(NeuralController):
    """Sensor-based tanh MLP over a population, with co-evolved wall sensor genes."""

    kind = "sensor"

    def __init__(self, params: SensorDriverParams | None = None) -> None:
        self.params = p = params or SensorDriverParams()
        self._s = p.active_wall_sensors
        n_inputs = 2 + self._s + (1 if p.aim_sensor else 0) + 3 * p.n_opponents
        self.mlp = MLP(n_inputs, p.hidden, biases=p.biases)
        self.sigma = p.sigma

    @property
    def genome_size(self) -> int:
        return self.mlp.size + 2 * self._s

    @property
    def n_wall_sensors(self) -> int:
        return self._s

    def initial_population(self, n: int, rng: np.random.Generator) -> FloatArray:
        g = super().initial_population(n, rng)
        if self._s:
            half = self.params.initial_half_angle_deg / 90.0
            angles = np.linspace(-half, half, self._s) if self._s > 1 else np.zeros(1)
            g[:, self.mlp.size : self.mlp.size + self._s] = angles
            g[:, self.mlp.size + self._s :] = self.params.initial_reach_fraction
        return g

    def gene_scale(self) -> FloatArray:
        scale = np.full(self.genome_size, self.sigma, dtype=np.float64)
        if not self.params.evolve_sensors:
            scale[self.mlp.size :] = 0.0
        return scale

    def clip(self, genomes: Genomes) -> FloatArray:
        g = as_numpy(genomes).copy()
        w, s = self.mlp.size, self._s
        g[:, w : w + s] = np.clip(g[:, w : w + s], -1.0, 1.0)
        g[:, w + s :] = np.clip(g[:, w + s :], 0.0, 1.0)
        return g

    def sensor_spec(self, genomes: Genomes) -> tuple[FloatArray, FloatArray]:
        g = as_numpy(genomes)
        w, s = self.mlp.size, self._s
        angles = np.clip(g[:, w : w + s], -1.0, 1.0) * (np.pi / 2.0)
        reaches = np.clip(g[:, w + s :], 0.0, 1.0) * self.params.max_reach
        return angles, reaches

    def input_sources(self) -> NDArray[np.int64]:
        sources = [(SOURCE_ONE, 0), (SOURCE_SPEED, 0)]
        sources += [(SOURCE_WALL, j) for j in range(self._s)]
        if self.params.aim_sensor:
            sources.append((SOURCE_AIM, 0))
        sources += [(SOURCE_OPPONENT, v) for v in range(3 * self.params.n_opponents)]
        return np.array(sources, np.int64).reshape(-1, 2)

    def inputs(self, obs: Observation, out: FloatArray | None = None) -> FloatArray:
        speed = np.asarray(obs.speed)
        x = self._input_buffer(out, speed.shape[0])
        x[:, 1] = speed
        at = 2
        if self._s:
            wall = np.asarray(obs.wall)
            if wall.ndim != 2 or wall.shape[1] < self._s:
                # as the compiled programs read it (arena.programs.program_actions)
                raise ValueError(f"sensor: obs.wall must be (N, {self._s} or more: the first "
                                 f"are the driver's), got {wall.shape}")
            x[:, at : at + self._s] = wall[:, : self._s]
            at += self._s
        if self.params.aim_sensor:
            x[:, at] = obs.aim
            at += 1
        m = self.params.n_opponents
        if m:
            opp = np.asarray(obs.opponents)
            k = min(m, opp.shape[1])
            x[:, at : at + 3 * k] = opp[:, :k].reshape(opp.shape[0], 3 * k)
            x[:, at + 3 * k :] = 0.0
        return x
