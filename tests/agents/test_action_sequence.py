"""Action sequences (section 4.1): zeros at start, 0..100 changed positions per mutation."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from agents import ActionSequenceController, ActionSequenceParams


def test_initial_population_is_zeros() -> None:
    c = ActionSequenceController()
    g = c.initial_population(10, np.random.default_rng(0))
    assert g.shape == (10, 500)
    assert np.all(g == 0.0)
    assert c.integer_genome


def test_number_of_changed_positions_is_uniform_on_0_to_100() -> None:
    c = ActionSequenceController()
    rng = np.random.default_rng(1)
    g = np.rint(rng.uniform(0, 8, size=(10_100, 500)))
    m = c.mutate(g, rng)
    changed = (m != g).sum(axis=1)
    assert changed.min() == 0 and changed.max() == 100
    counts = np.bincount(changed, minlength=101)
    assert counts.size == 101
    # Chi-square against uniform on 0..100 (100 expected per bin); seeded, so not flaky.
    assert stats.chisquare(counts).pvalue > 0.001
    assert np.all(np.isin(m, np.arange(9)))


def test_changed_positions_and_new_actions_are_uniform() -> None:
    c = ActionSequenceController(ActionSequenceParams(length=50, max_changes=50))
    rng = np.random.default_rng(2)
    g = np.full((20_000, 50), 3.0)
    m = c.mutate(g, rng)
    per_position = (m != g).sum(axis=0)
    assert stats.chisquare(per_position).pvalue > 0.001
    new = m[m != g].astype(int)
    counts = np.bincount(new, minlength=9)
    assert counts[3] == 0  # a changed position gets one of the other eight actions
    assert stats.chisquare(np.delete(counts, 3)).pvalue > 0.001


def test_mutation_does_not_modify_its_input() -> None:
    c = ActionSequenceController()
    g = np.zeros((4, 500))
    c.mutate(g, np.random.default_rng(3))
    assert np.all(g == 0.0)


def test_act_plays_the_gene_of_the_current_step_then_coasts(make_obs) -> None:
    c = ActionSequenceController(ActionSequenceParams(length=5, max_changes=2))
    g = np.array([[0, 1, 2, 3, 8], [7, 7, 7, 7, 7]], dtype=float)
    obs = make_obs(5, step=[0, 1, 4, 2, 5])
    actions = c.act(g, np.array([0, 0, 0, 1, 1]), obs)
    assert actions.tolist() == [0, 1, 8, 7, 4]


def test_wrong_genome_shape_is_a_clear_error(make_obs) -> None:
    c = ActionSequenceController()
    with pytest.raises(ValueError, match=r"shape \(n, 500\)"):
        c.act(np.zeros((2, 499)), np.zeros(1, dtype=int), make_obs(1))
    with pytest.raises(ValueError, match=r"0\.\.1"):
        c.act(np.zeros((2, 500)), np.array([2]), make_obs(1))
