"""The paper's multi-layer perceptron (section 3) over a population of flat genomes, in torch.

One hidden layer, tanh on every neuron, two outputs read as drive and steer: an output below
-0.3 means backward (drive) or left (steer), above 0.3 forward or right, anything in between
neutral or centre. The paper's networks have no bias terms beside the constant input of 1 that
every input vector starts with; ``biases=True`` adds them.

Flat layout of one individual's network (``MLP.size`` genes, row-major):
``[W1 (H, I), b1 (H,) if biases, W2 (O, H), b2 (O,) if biases]`` with hidden = tanh(W1 x + b1)
and outputs = tanh(W2 hidden + b2), I inputs, H hidden neurons, O = 2 outputs.
"""

from __future__ import annotations

from abc import abstractmethod
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from agents.base import (
    Controller,
    FloatArray,
    Genomes,
    IntArray,
    Observation,
    PolicyProgram,
    as_numpy,
    as_torch,
)
from arena.kernels import ACTION_THRESHOLD
from arena.programs import mlp_program

if TYPE_CHECKING:
    import torch



@dataclass(frozen=True)
class Layers:
    """A population's weights, unpacked from flat genomes."""

    w1: torch.Tensor
    """(n, H, I) input -> hidden weights."""
    b1: torch.Tensor | None
    """(n, H) hidden biases, or None without biases."""
    w2: torch.Tensor
    """(n, O, H) hidden -> output weights."""
    b2: torch.Tensor | None
    """(n, O) output biases, or None without biases."""



class MLP:
    """Shape and flat genome layout of a tanh MLP with one hidden layer.

    Args:
        n_inputs: I, including the constant input of 1.
        n_hidden: H hidden neurons.
        n_outputs: O outputs (2: drive and steer).
        biases: whether hidden and output neurons have bias genes (the paper's do not).
    """

    def __init__(self, n_inputs: int, n_hidden: int, n_outputs: int = 2, biases: bool = False):
        if n_inputs < 1 or n_hidden < 1 or n_outputs < 1:
            raise ValueError("an MLP needs at least one input, hidden and output neuron")
        self.n_inputs = n_inputs
        self.n_hidden = n_hidden
        self.n_outputs = n_outputs
        self.biases = biases

    @property
    def size(self) -> int:
        """Number of genes: ``H*I + O*H`` (+ ``H + O`` with biases)."""
        h, i, o = self.n_hidden, self.n_inputs, self.n_outputs
        return h * i + o * h + ((h + o) if self.biases else 0)

    def unpack(self, genomes: Genomes) -> Layers:
        """Layers from flat genomes ``(n, >= size)``; genes past ``size`` are ignored."""
        g = as_torch(genomes)
        n = g.shape[0]
        h, i, o = self.n_hidden, self.n_inputs, self.n_outputs
        at = 0
        w1 = g[:, at : at + h * i].reshape(n, h, i)
        at += h * i
        b1 = None
        if self.biases:
            b1 = g[:, at : at + h]
            at += h
        w2 = g[:, at : at + o * h].reshape(n, o, h)
        at += o * h
        b2 = g[:, at : at + o] if self.biases else None
        return Layers(w1=w1, b1=b1, w2=w2, b2=b2)

    @staticmethod
    def forward_layers(layers: Layers, x: torch.Tensor) -> torch.Tensor:
        """Outputs ``(n, B, O)`` of n networks for inputs ``x (n, B, I)``."""
        import torch

        hidden = torch.bmm(x, layers.w1.transpose(1, 2))
        if layers.b1 is not None:
            hidden = hidden + layers.b1[:, None, :]
        hidden = torch.tanh(hidden)
        out = torch.bmm(hidden, layers.w2.transpose(1, 2))
        if layers.b2 is not None:
            out = out + layers.b2[:, None, :]
        return torch.tanh(out)

    def forward(self, genomes: Genomes, x: torch.Tensor | NDArray[Any]) -> torch.Tensor:
        """Outputs ``(n, B, O)`` of the population's networks for inputs ``x (n, B, I)``:
        individual k sees its own batch ``x[k]``."""
        import torch

        xt = as_torch(x) if isinstance(x, np.ndarray) else x.to(torch.float64)
        return self.forward_layers(self.unpack(genomes), xt)

    def to_module(self, genome: NDArray[Any]) -> torch.nn.Module:
        """One individual's network ``(G,)`` as a plain ``nn.Sequential`` mapping ``(..., I)``
        inputs to ``(..., O)`` tanh outputs, in float64."""
        import torch

        layers = self.unpack(np.asarray(genome, dtype=np.float64).reshape(1, -1))
        first = torch.nn.Linear(self.n_inputs, self.n_hidden, bias=self.biases)
        second = torch.nn.Linear(self.n_hidden, self.n_outputs, bias=self.biases)
        module = torch.nn.Sequential(first, torch.nn.Tanh(), second, torch.nn.Tanh()).double()
        with torch.no_grad():
            first.weight.copy_(layers.w1[0])
            second.weight.copy_(layers.w2[0])
            if layers.b1 is not None and layers.b2 is not None:
                first.bias.copy_(layers.b1[0])
                second.bias.copy_(layers.b2[0])
        return module


def decode_outputs(outputs: torch.Tensor) -> torch.Tensor:
    """Actions (int64, shape ``(...)``) from network outputs ``(..., 2)``: output 0 is drive
    and output 1 steer, each > 0.3 -> 2, >= -0.3 -> 1, else 0 (a NaN too, as the compiled
    core decodes it); action = drive * 3 + steer."""
    level = (outputs > ACTION_THRESHOLD).long() + (outputs >= -ACTION_THRESHOLD).long()
    return level[..., 0] * 3 + level[..., 1]


class NeuralController(Controller):
    """A controller whose genome starts with the flat weights of one :class:`MLP`.

    Subclasses build :attr:`mlp` and define :meth:`inputs`; genes past ``mlp.size`` (such as
    sensor genes) belong to the subclass.
    """

    mlp: MLP
    sigma: float

    @property
    def genome_size(self) -> int:
        return self.mlp.size

    @property
    def n_inputs(self) -> int:
        """I, the length of the network's input vector."""
        return self.mlp.n_inputs

    @abstractmethod
    def inputs(self, obs: Observation, out: FloatArray | None = None) -> FloatArray:
        """The network's input vectors ``(N, I)`` for the N cars of ``obs``, written into
        ``out (N, I)`` when given (the policies reuse one buffer)."""

    def _input_buffer(self, out: FloatArray | None, n_cars: int) -> FloatArray:
        """``out`` checked to be ``(n_cars, I)``, or a new one; its column 0 set to 1."""
        if out is None:
            out = np.empty((n_cars, self.n_inputs), dtype=np.float64)
        elif out.shape != (n_cars, self.n_inputs):
            raise ValueError(
                f"{self.kind}: observation of {n_cars} cars for a policy bound to {out.shape[0]}"
            )
        out[:, 0] = 1.0
        return out

    def gene_scale(self) -> FloatArray:
        return np.full(self.genome_size, self.sigma, dtype=np.float64)

    def mutate(self, genomes: Genomes, rng: np.random.Generator) -> FloatArray:
        """Add gaussian noise (standard deviation :meth:`gene_scale`) to every gene, then clip."""
        g = self.genomes_array(genomes)
        noise = rng.standard_normal(g.shape) * self.gene_scale()
        return self.clip(g + noise)

    @abstractmethod
    def input_sources(self) -> NDArray[np.int64]:
        """(I, 2) what each network input is, as :func:`arena.programs.mlp_program` reads it
        (``arena.kernels.SOURCE_*`` and argument), in the order of :meth:`inputs`."""

    def program(self, genomes: Genomes) -> PolicyProgram:
        m = self.mlp
        return mlp_program(
            as_numpy(genomes)[:, : m.size],
            m.n_inputs,
            m.n_hidden,
            self.input_sources(),
            biases=m.biases,
            step_scale=self.step_scale,
        )

    @property
    def step_scale(self) -> float:
        """The divisor of a step input, steps (only the open-loop kind reads the step)."""
        return 1.0

    def to_module(self, genome: NDArray[Any]) -> torch.nn.Module:
        """One individual's network as a plain ``torch.nn.Module`` (see :meth:`MLP.to_module`)."""
        return self.mlp.to_module(np.asarray(genome, dtype=np.float64)[: self.mlp.size])


def decode_outputs_numpy(outputs: FloatArray) -> IntArray:
    """:func:`decode_outputs` for a numpy array ``(N, 2)``: actions ``(N,)`` int64."""
    level = (outputs > ACTION_THRESHOLD).astype(np.int64)
    level += outputs >= -ACTION_THRESHOLD
    actions: IntArray = level[:, 0] * 3 + level[:, 1]
    return actions
