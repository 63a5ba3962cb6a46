"""The force-field controller (section 6.1): a preferred speed and heading per track cell.

The track's ``width x height`` units are tiled by square cells of ``cell`` units (the paper:
20), ``nx = ceil(width / cell)`` by ``ny = ceil(height / cell)``; a car is in the cell holding
its centre (positions outside the track are clipped to the border cells). Genome layout: cell
(ix, iy) owns genes ``2 * (iy * nx + ix)`` (preferred speed, units per step) and
``2 * (iy * nx + ix) + 1`` (preferred heading, radians in the arena's convention: 0 = +x,
pi/2 = +y, down the screen). All genes start at 0 and mutate by gaussian noise of ``sigma``
(the paper: 0.1).

Decision rule (section 6.1): forward when the car is slower than its cell's preferred speed,
backward otherwise; steer right when the car's heading is left of the preferred heading (the
wrapped difference ``preferred - heading`` is positive), left otherwise. Steering is never
centre and the motor never neutral.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from agents.base import (
    MAX_SIGMA,
    Controller,
    FloatArray,
    Genomes,
    IntArray,
    PolicyProgram,
    as_numpy,
    check_option,
    check_params,
)
from arena.programs import field_program

MAX_CELLS = 1_000_000
"""The most cells a field may have (2 genes each): 1 unit a cell over 1000 x 1000, or the
largest track (2000 x 2000) in cells of 2."""


@dataclass(frozen=True)
class ForceFieldParams:
    """Parameters of the force-field controller."""

    width: float = 400.0
    """Track width (x extent), units (``classic``: 400)."""
    height: float = 300.0
    """Track height (y extent), units (``classic``: 300)."""
    cell: float = 20.0
    """Side of a square cell, units (the paper: 20)."""
    sigma: float = 0.1
    """Standard deviation of the gaussian mutation of every gene (the paper: 0.1)."""

    def __post_init__(self) -> None:
        check_params("force-field", self)
        if not (self.width > 0.0 and self.height > 0.0 and self.cell > 0.0):
            raise ValueError("force-field: width, height and cell must be > 0")
        # The genome holds every cell a row or a column only touches (ceil): the count is
        # nx * ny, each side checked alone first (an infinite ratio, 1e308 / 1e-308, has no
        # ceiling; 1e12 x 1e-12 is 1e12 cells, not 1).
        across = (self.width / self.cell, self.height / self.cell)
        if not (all(side <= MAX_CELLS for side in across)
                and math.ceil(across[0]) * math.ceil(across[1]) <= MAX_CELLS):
            shown = " x ".join(f"{math.ceil(side):,}" if side <= MAX_CELLS else f"{side:.3g}"
                               for side in across)
            raise ValueError(f"force-field: ceil(width / cell) x ceil(height / cell) must be "
                             f"at most {MAX_CELLS:,} cells, got {shown}")
        if self.nx < 1 or self.ny < 1:  # a ratio that underflows to 0 (1e-320 / 1e10)
            raise ValueError(f"force-field: ceil(width / cell) x ceil(height / cell) must be "
                             f"at least 1 cell, got {self.nx} x {self.ny}")
        check_option("force-field", "sigma", self.sigma, 0.0, MAX_SIGMA)

    @property
    def nx(self) -> int:
        """Cells along x."""
        return math.ceil(self.width / self.cell)

    @property
    def ny(self) -> int:
        """Cells along y."""
        return math.ceil(self.height / self.cell)


class ForceFieldController(Controller):
    """A population of force fields over one track's extent."""

    kind = "force-field"

    def __init__(self, params: ForceFieldParams | None = None) -> None:
        self.params = params or ForceFieldParams()

    @property
    def genome_size(self) -> int:
        return 2 * self.params.nx * self.params.ny

    def gene_scale(self) -> FloatArray:
        return np.full(self.genome_size, self.params.sigma, dtype=np.float64)

    def mutate(self, genomes: Genomes, rng: np.random.Generator) -> FloatArray:
        g = self.genomes_array(genomes)
        return g + rng.standard_normal(g.shape) * self.params.sigma

    def cell_index(self, x: NDArray[Any], y: NDArray[Any]) -> IntArray:
        """Flat cell index ``iy * nx + ix`` (N,) of positions x, y (N,) in units."""
        p = self.params
        ix = np.clip(np.floor(np.asarray(x, dtype=np.float64) / p.cell), 0, p.nx - 1)
        iy = np.clip(np.floor(np.asarray(y, dtype=np.float64) / p.cell), 0, p.ny - 1)
        return (iy * p.nx + ix).astype(np.int64)

    def program(self, genomes: Genomes) -> PolicyProgram:
        p = self.params
        return field_program(as_numpy(genomes), p.nx, p.ny, p.cell)
