"""scripts/cmaes_bounds.py: pycma's linear-quadratic bound map, and both variants' runs."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

SCRIPT = Path(__file__).resolve().parents[2] / "scripts" / "cmaes_bounds.py"


@pytest.fixture(scope="module")
def bounds_script():
    spec = importlib.util.spec_from_file_location("cmaes_bounds", SCRIPT)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules["cmaes_bounds"] = module
    spec.loader.exec_module(module)
    return module


def test_the_map_is_the_identity_inside_and_quadratic_at_the_bounds(bounds_script) -> None:
    lower, upper = np.array([0.0, -1.0, -np.inf]), np.array([1.0, 1.0, np.inf])
    x = np.array([[0.5, 0.0, 7.0], [0.06, -0.89, -1e9]])
    assert np.array_equal(bounds_script.lin_quad(x, lower, upper), x)  # a = 0.05 at 0, else 0.1
    # Within a = 0.05 of the bound 0: 0 + (x + 0.05)^2 / (4 a); x = -0.05 maps onto the bound.
    y = bounds_script.lin_quad(np.array([[0.0, 0.0, 0.0], [-0.05, 0.0, 0.0]]), lower, upper)
    assert y[0, 0] == pytest.approx(0.0125) and y[1, 0] == pytest.approx(0.0)
    # Mirrored beyond, periodic far out: every value lands in the bounds.
    wild = np.random.default_rng(0).normal(scale=50.0, size=(1000, 3))
    mapped = bounds_script.lin_quad(wild, lower, upper)
    assert np.all((mapped[:, :2] >= lower[:2]) & (mapped[:, :2] <= upper[:2]))
    assert np.array_equal(mapped[:, 2], wild[:, 2])
    # Continuous: a fine walk across both bounds moves the image by at most the step.
    walk = np.linspace(-1.5, 2.5, 40001)
    image = bounds_script.lin_quad(walk[:, None], lower[:1], upper[:1])[:, 0]
    assert np.max(np.abs(np.diff(image))) <= np.diff(walk)[0] * (1 + 1e-9)


def test_both_variants_repeat_and_the_transform_evaluates_legal_genomes(bounds_script) -> None:
    for bounds in ("clip", "transform"):  # each a whole evolve run, the same for its seed
        runs = [bounds_script.one_run(bounds, 0, "fixed", 3.0, generations=2, population=6)
                for _ in range(2)]
        assert runs[0] == runs[1] and runs[0]["bounds"] == bounds
    from agents import make_controller

    c = make_controller("sensor")
    es = bounds_script.TransformedCMAES(c, population=6, rng=np.random.default_rng(0),
                                        sigma0=50.0)  # samples far beyond the bounds
    genomes = es.ask()
    assert np.array_equal(c.clip(genomes), genomes)  # legal as evaluated
    es.tell(np.arange(6.0))
    assert np.array_equal(es.best_genome, genomes[5])
