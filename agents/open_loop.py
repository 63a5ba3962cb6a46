"""The open-loop neural controller (section 5.1): a network fed only the time.

Inputs ``[1, step / horizon]``: the constant 1 and the step number divided by the trial length
(0 at the first step, 499/500 at the last of the paper's 500, which the paper rounds to "1 in
the last"), 5 hidden tanh neurons, 2 outputs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from agents.base import (
    MAX_HIDDEN,
    MAX_HORIZON,
    MAX_SIGMA,
    FloatArray,
    Observation,
    check_option,
    check_params,
)
from agents.mlp import MLP, NeuralController
from arena.kernels import SOURCE_ONE, SOURCE_STEP


@dataclass(frozen=True)
class OpenLoopParams:
    """Parameters of the open-loop neural controller."""

    hidden: int = 5
    """Hidden neurons (the paper: 5)."""
    horizon: int = 500
    """Steps of a trial; the time input is step / horizon (the paper: 500)."""
    sigma: float = 0.1
    """Standard deviation of the gaussian mutation of every weight (the paper: 0.1)."""
    biases: bool = False
    """Bias genes on hidden and output neurons (the paper: none besides the constant input)."""

    def __post_init__(self) -> None:
        check_params("open-loop", self)
        check_option("open-loop", "hidden", self.hidden, 1, MAX_HIDDEN)
        check_option("open-loop", "horizon", self.horizon, 1, MAX_HORIZON)
        check_option("open-loop", "sigma", self.sigma, 0.0, MAX_SIGMA)


class OpenLoopController(NeuralController):
    """Open-loop tanh MLP over a population; inputs bias and step / horizon."""

    kind = "open-loop"

    def __init__(self, params: OpenLoopParams | None = None) -> None:
        self.params = params or OpenLoopParams()
        self.mlp = MLP(2, self.params.hidden, biases=self.params.biases)
        self.sigma = self.params.sigma

    @property
    def step_scale(self) -> float:
        return float(self.params.horizon)

    def input_sources(self) -> NDArray[np.int64]:
        return np.array([[SOURCE_ONE, 0], [SOURCE_STEP, 0]], np.int64)

    def inputs(self, obs: Observation, out: FloatArray | None = None) -> FloatArray:
        step = np.asarray(obs.step)
        x = self._input_buffer(out, step.shape[0])
        np.divide(step, self.params.horizon, out=x[:, 1])
        return x
