"""Force fields (section 6.1): cells over the track, the paper's decision rule."""

from __future__ import annotations

import re

import numpy as np
import pytest

from agents import ForceFieldController, ForceFieldParams

# Actions are drive * 3 + steer: 0 back-left, 2 back-right, 6 forward-left, 8 forward-right.


def test_cells_tile_the_track() -> None:
    c = ForceFieldController()
    assert (c.params.nx, c.params.ny) == (20, 15)
    assert c.genome_size == 600
    odd = ForceFieldController(ForceFieldParams(width=410.0, height=300.0))
    assert odd.params.nx == 21
    idx = c.cell_index(
        np.array([0.0, 19.9, 20.0, 399.0, 450.0, -5.0]), np.array([0.0, 0, 0, 0, 310.0, 25.0])
    )
    assert idx.tolist() == [0, 0, 1, 19, 14 * 20 + 19, 20]


def _field(c: ForceFieldController, cell: int, speed: float, heading: float) -> np.ndarray:
    g = np.zeros((1, c.genome_size))
    g[0, 2 * cell] = speed
    g[0, 2 * cell + 1] = heading
    return g


@pytest.mark.parametrize(
    ("speed", "heading", "expected"),
    [
        (1.0, np.pi / 2 - 0.2, 8),  # slower than preferred, heading left of preferred
        (5.0, np.pi / 2 - 0.2, 2),  # faster: backward; still steer right
        (1.0, np.pi / 2 + 0.2, 6),  # heading right of preferred: steer left
        (3.0, np.pi / 2 + 0.2, 0),  # equal speed is not "less": backward
        (1.0, np.pi / 2 - 0.2 + 2 * np.pi, 8),  # headings wrap
    ],
)
def test_decision_rule(make_obs, speed: float, heading: float, expected: int) -> None:
    c = ForceFieldController()
    cell = 7 * 20 + 2  # x 40..60, y 140..160: the paper's start
    g = _field(c, cell, speed=3.0, heading=np.pi / 2)
    obs = make_obs(1, x=[50.0], y=[150.0], speed=[speed], heading=[heading])
    assert c.act(g, np.zeros(1, dtype=int), obs).tolist() == [expected]


def test_each_car_reads_its_own_cell_and_individual(make_obs) -> None:
    c = ForceFieldController()
    g = np.zeros((2, c.genome_size))
    g[0, 0] = 9.0  # individual 0, cell 0: fast
    g[1, 2 * 21] = 9.0  # individual 1, cell (1, 1): fast
    obs = make_obs(3, x=[5.0, 25.0, 25.0], y=[5.0, 25.0, 25.0], speed=[1.0] * 3, heading=[0.0] * 3)
    actions = c.act(g, np.array([0, 1, 0]), obs)
    assert (actions // 3).tolist() == [2, 2, 0]


def test_gaussian_mutation_sigma() -> None:
    c = ForceFieldController()
    g = np.zeros((200, c.genome_size))
    delta = c.mutate(g, np.random.default_rng(0)) - g
    assert delta.std() == pytest.approx(0.1, rel=0.02)


@pytest.mark.parametrize(
    ("width", "height", "cell", "shown"),
    [
        (1e12, 1e-12, 1.0, "1e+12 x 1"),  # 1 cell by the ratios' product, 1e12 in the genome
        (1000.5, 999.5, 1.0, "1,001 x 1,000"),  # rounded up: 1,001,000 cells
        (1e308, 1e308, 1e-308, "inf x inf"),
    ],
)
def test_the_cell_limit_counts_the_cells_of_the_genome(
    width: float, height: float, cell: float, shown: str
) -> None:
    with pytest.raises(ValueError, match=re.escape(f"at most 1,000,000 cells, got {shown}")):
        ForceFieldParams(width=width, height=height, cell=cell)
    largest = ForceFieldController(ForceFieldParams(width=1000.0, height=999.5, cell=1.0))
    assert largest.genome_size == 2 * 1_000_000
