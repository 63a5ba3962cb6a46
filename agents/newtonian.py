"""The Newtonian neural controller (section 7.1): a network fed the car's third-person state.

Inputs: the arena's ``obs.newtonian (N, 7)`` as it comes: constant 1, x, y, vx, vy, speed and
heading, each already scaled to [-10, 10] by the sensors. 7 hidden tanh neurons, 2 outputs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from agents.base import MAX_HIDDEN, MAX_SIGMA, FloatArray, Observation, check_option, check_params
from agents.mlp import MLP, NeuralController
from arena.kernels import SOURCE_NEWTONIAN

#: Length of the Newtonian input vector (bias, x, y, vx, vy, speed, heading).
N_NEWTONIAN_INPUTS = 7


@dataclass(frozen=True)
class NewtonianParams:
    """Parameters of the Newtonian neural controller."""

    hidden: int = 7
    """Hidden neurons (the paper: 7)."""
    sigma: float = 0.1
    """Standard deviation of the gaussian mutation of every weight (the paper: 0.1)."""
    biases: bool = False
    """Bias genes on hidden and output neurons (the paper: none besides the constant input)."""

    def __post_init__(self) -> None:
        check_params("newtonian", self)
        check_option("newtonian", "hidden", self.hidden, 1, MAX_HIDDEN)
        check_option("newtonian", "sigma", self.sigma, 0.0, MAX_SIGMA)


class NewtonianController(NeuralController):
    """Tanh MLP over a population on the 7 scaled Newtonian inputs."""

    kind = "newtonian"

    def __init__(self, params: NewtonianParams | None = None) -> None:
        self.params = params or NewtonianParams()
        self.mlp = MLP(N_NEWTONIAN_INPUTS, self.params.hidden, biases=self.params.biases)
        self.sigma = self.params.sigma

    def input_sources(self) -> NDArray[np.int64]:
        return np.array([[SOURCE_NEWTONIAN, f] for f in range(N_NEWTONIAN_INPUTS)], np.int64)

    def inputs(self, obs: Observation, out: FloatArray | None = None) -> FloatArray:
        state = np.asarray(obs.newtonian)
        if state.ndim != 2 or state.shape[1] != N_NEWTONIAN_INPUTS:
            raise ValueError(f"newtonian: obs.newtonian must be (N, 7), got {state.shape}")
        x = self._input_buffer(out, state.shape[0])
        x[:] = state
        return x
