"""The action-sequence controller (section 4.1): one action per time step, no inputs.

A genome is ``length`` (the paper: 500) actions in 0..8, stored as exact float64 integers;
gene t is the action of step t. Past the end of the sequence the car coasts (action 4, neutral
and centre). The population starts as sequences of zeros (backward and left).

Mutation (section 4.1): each individual draws a number k uniformly from 0..max_changes (the
paper: 100), picks k distinct positions uniformly and gives each a new action, uniformly one of
the eight actions other than the one it held, so exactly k positions change.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from agents.base import (
    MAX_HORIZON,
    Controller,
    FloatArray,
    Genomes,
    PolicyProgram,
    as_numpy,
    check_option,
    check_params,
)
from arena.dynamics import N_ACTIONS
from arena.programs import sequence_program


@dataclass(frozen=True)
class ActionSequenceParams:
    """Parameters of the action-sequence controller."""

    length: int = 500
    """Actions in a sequence, one per step (the paper: 500)."""
    max_changes: int = 100
    """Mutation changes a uniform number 0..max_changes of positions (the paper: 100)."""

    def __post_init__(self) -> None:
        check_params("action-sequence", self)
        check_option("action-sequence", "length", self.length, 1, MAX_HORIZON)
        if not 0 <= self.max_changes <= self.length:
            raise ValueError(f"action-sequence: max_changes must be 0 .. length ({self.length}), "
                             f"got {self.max_changes} (its default is 100, the paper's: give "
                             "it with a length under 100)")


class ActionSequenceController(Controller):
    """A population of fixed action sequences."""

    kind = "action-sequence"
    integer_genome = True

    def __init__(self, params: ActionSequenceParams | None = None) -> None:
        self.params = params or ActionSequenceParams()

    @property
    def genome_size(self) -> int:
        return self.params.length

    def gene_scale(self) -> FloatArray:
        # No gaussian step applies to integer genes; 1 action is the natural unit.
        return np.ones(self.genome_size, dtype=np.float64)

    def clip(self, genomes: Genomes) -> FloatArray:
        return np.clip(np.rint(as_numpy(genomes)), 0.0, N_ACTIONS - 1.0)

    def mutate(self, genomes: Genomes, rng: np.random.Generator) -> FloatArray:
        g = self.clip(self.genomes_array(genomes))
        n, length = g.shape
        changes = rng.integers(0, self.params.max_changes + 1, size=n)
        order = np.argsort(rng.random((n, length)), axis=1)
        chosen = np.zeros((n, length), dtype=bool)
        np.put_along_axis(chosen, order, np.arange(length)[None, :] < changes[:, None], axis=1)
        shift = rng.integers(1, N_ACTIONS, size=(n, length))
        changed = (g + shift) % N_ACTIONS
        return np.where(chosen, changed, g)

    def program(self, genomes: Genomes) -> PolicyProgram:
        return sequence_program(self.clip(genomes).astype(np.int64))
