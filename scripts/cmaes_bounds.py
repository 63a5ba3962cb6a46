"""CMA-ES on bounded genes: clipping (tournaments.evolution.CMAES) against pycma's transform.

``CMAES`` clips each sample into the controller's legal ranges and updates its distribution
from the clipped points. pycma's default instead searches an unbounded space that a smooth
piecewise linear-quadratic map (``BoundTransform``, Hansen's ``BoxConstraintsLinQuad``) lays
onto the bounds, so no sample is moved. This script runs both on the sensor-based row of
docs/reproduction.md (``classic``, 100 x 100, CMA-ES from the all-zero genome) and prints each
run's best fitness (and its 100 fresh starts under ``--regime random``), then a JSON line per
run; docs/evolution.md records its figures. About 3 s a run on an idle 2-core machine.

    .venv/bin/python scripts/cmaes_bounds.py --seeds 10 --regime fixed  # and --regime random
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import numpy as np

import tournaments.run as run_module
from agents.base import Controller
from tournaments.evolution import CMAES, TruncationES


def lin_quad(x: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """pycma's ``BoxConstraintsLinQuadTransformation`` of ``x`` (..., G) onto [lower, upper]
    (G,): the identity well inside, quadratic within ``a = min((upper - lower) / 2,
    (1 + |bound|) / 20)`` of a bound (so the map's slope is continuous), and mirrored
    periodically beyond. Genes with infinite bounds pass through unchanged."""
    lb, ub = np.broadcast_to(lower, x.shape), np.broadcast_to(upper, x.shape)
    bounded = np.isfinite(lb) & np.isfinite(ub)
    out = np.array(x, dtype=np.float64)
    v, lb, ub = out[bounded], lb[bounded], ub[bounded]
    al = np.minimum((ub - lb) / 2.0, (1.0 + np.abs(lb)) / 20.0)
    au = np.minimum((ub - lb) / 2.0, (1.0 + np.abs(ub)) / 20.0)
    start = lb - 2.0 * al - (ub - lb) / 2.0
    period = 2.0 * (ub - lb + al + au)
    far = (v < start) | (v > ub + 2.0 * au + (ub - lb) / 2.0)
    v = np.where(far, v - period * np.floor((v - start) / period), v)
    v = np.where(v > ub + au, v - 2.0 * (v - ub - au), v)
    v = np.where(v < lb - al, v + 2.0 * (lb - al - v), v)
    low = lb + (v - (lb - al)) ** 2 / (4.0 * al)
    high = ub - (v - (ub + au)) ** 2 / (4.0 * au)
    out[bounded] = np.where(v < lb + al, low, np.where(v < ub - au, v, high))
    return out


def sensor_bounds(controller: Controller) -> tuple[np.ndarray, np.ndarray]:
    """(G,) lower and upper bounds of a sensor driver's genes (weights unbounded)."""
    g = controller.genome_size
    lower, upper = np.full(g, -np.inf), np.full(g, np.inf)
    w = controller.mlp.size  # type: ignore[attr-defined]
    s = (g - w) // 2
    lower[w : w + s], upper[w : w + s] = -1.0, 1.0  # angles, in right angles from the heading
    lower[w + s :], upper[w + s :] = 0.0, 1.0  # reaches, in the longest reach
    return lower, upper


class _Unclipped:
    """A controller whose ``clip`` moves nothing (everything else is the wrapped one's)."""

    def __init__(self, controller: Controller) -> None:
        self._controller = controller

    def clip(self, genomes: Any) -> np.ndarray:
        return np.array(genomes, dtype=np.float64)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._controller, name)


class TransformedCMAES(CMAES):
    """:class:`CMAES` searching unbounded genes, evaluated through :func:`lin_quad`."""

    def __init__(self, controller: Controller, **kwargs: Any) -> None:
        super().__init__(_Unclipped(controller), **kwargs)  # type: ignore[arg-type]
        self._lower, self._upper = sensor_bounds(controller)

    def _phenotype(self, genomes: np.ndarray) -> np.ndarray:
        return lin_quad(genomes, self._lower, self._upper)

    def ask(self) -> np.ndarray:
        return self._phenotype(super().ask())  # the update reads the unbounded samples

    def _record(self, genomes: np.ndarray, fitness: np.ndarray) -> None:
        super()._record(self._phenotype(genomes), fitness)  # the best as it was evaluated

    @property
    def mean_genome(self) -> np.ndarray:
        return self._phenotype(super().mean_genome)


@contextmanager
def transformed_strategy() -> Iterator[None]:
    """``tournaments.run.evolve`` builds :class:`TransformedCMAES` instead of CMA-ES."""
    original = run_module.make_strategy

    def make(config: run_module.RunConfig, controller: Controller) -> TruncationES | CMAES:
        es = original(config, controller)
        if not isinstance(es, CMAES):
            return es
        return TransformedCMAES(controller, population=es.population, rng=es.rng,
                                sigma0=es.sigma0, fitness_noise=es.fitness_noise)

    run_module.make_strategy = make
    try:
        yield
    finally:
        run_module.make_strategy = original


def one_run(bounds: str, seed: int, regime: str, sigma0: float, generations: int,
            population: int) -> dict[str, Any]:
    """One sensor-based CMA-ES run on ``classic``; its summary's figures."""
    config = run_module.RunConfig(kind="sensor", tracks=("classic",), regime=regime,  # type: ignore[arg-type]
                                  seed=seed, algorithm="cmaes", sigma0=sigma0,
                                  generations=generations, population=population)
    with tempfile.TemporaryDirectory() as out:
        if bounds == "transform":
            with transformed_strategy():
                summary = run_module.evolve(config, out, progress=False)
        else:
            summary = run_module.evolve(config, out, progress=False)
    return {"bounds": bounds, "seed": seed, "regime": regime, "sigma0": sigma0,
            "best_fitness": summary["best_fitness"], "test_fitness": summary.get("test_fitness")}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=10, help="seeds 0 .. N-1 (default 10)")
    parser.add_argument("--regime", choices=("fixed", "random"), default="fixed")
    parser.add_argument("--sigma0", type=float, default=3.0)
    parser.add_argument("--generations", type=int, default=100)
    parser.add_argument("--population", type=int, default=100)
    args = parser.parse_args(argv)
    rows: dict[str, list[dict[str, Any]]] = {"clip": [], "transform": []}
    for seed in range(args.seeds):
        for bounds, kept in rows.items():
            row = one_run(bounds, seed, args.regime, args.sigma0, args.generations,
                          args.population)
            kept.append(row)
            print(json.dumps(row), flush=True)
    for bounds, kept in rows.items():
        best = [r["best_fitness"] for r in kept]
        spread = f" ± {statistics.stdev(best):.2f}" if len(best) > 1 else ""
        line = f"{bounds:>9}: best {statistics.mean(best):.2f}{spread}"
        if args.regime == "random":
            line += f", 100 fresh starts {statistics.mean(r['test_fitness'] for r in kept):.2f}"
        print(line, file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
