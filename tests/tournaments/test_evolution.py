"""The paper's truncation ES and CMA-ES: operators, determinism, resume, progress."""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
import threadpoolctl

from agents import make_controller
from agents.base import Controller
from tournaments.evolution import (
    CMAES,
    MAX_SIGMA,
    PAPER_FITNESS_NOISE,
    TruncationES,
    load_state,
    save_state,
    strategy_from_state,
)


def _random_population(c: Controller, n: int, seed: int) -> np.ndarray:
    return c.clip(np.random.default_rng(seed).normal(size=(n, c.genome_size)))


def test_elites_untouched_and_the_rest_mutated() -> None:
    c = make_controller("newtonian")
    pop = _random_population(c, 10, 0)
    es = TruncationES(c, population=10, elite=2, rng=np.random.default_rng(1), initial=pop)
    fitness = np.array([3.0, 9.0, 1.0, 7.0, 5.0, 0.0, 8.0, 2.0, 6.0, 4.0])
    es.tell(fitness)
    nxt = es.ask()
    np.testing.assert_array_equal(nxt[0], pop[1])
    np.testing.assert_array_equal(nxt[1], pop[6])
    assert np.all(nxt[2:] != np.concatenate([pop[[3, 8, 4]], pop[[1, 6, 3, 8, 4]]]))
    assert es.best_fitness == 9.0 and es.generation == 1
    np.testing.assert_array_equal(es.best_genome, pop[1])
    np.testing.assert_allclose(es.history, [[9.0, 4.5]])


def test_truncation_replaces_the_worse_half_with_clones_of_the_better_half() -> None:
    c = make_controller("newtonian", sigma=0.0)  # mutation is the identity: see the selection
    pop = _random_population(c, 7, 2)
    es = TruncationES(c, population=7, elite=2, rng=np.random.default_rng(3), initial=pop)
    fitness = np.array([0.5, 0.1, 0.9, 0.3, 0.7, 0.2, 0.8])
    es.tell(fitness)
    ranked = [2, 6, 4, 0]  # ceil(7 / 2) = 4 survive, the best 3 are cloned
    np.testing.assert_array_equal(es.ask(), pop[ranked + ranked[:3]])


def test_mutation_of_clones_is_the_controllers_operator() -> None:
    c = make_controller("action-sequence")
    es = TruncationES(c, population=100, rng=np.random.default_rng(4))
    es.tell(np.arange(100.0))
    changed = (es.ask() != 0.0).sum(axis=1)
    assert changed[:2].tolist() == [0, 0]
    assert changed[2:].max() <= 100 and changed[2:].mean() > 25


def test_fitness_noise_breaks_ties_at_random_and_is_not_recorded() -> None:
    c = make_controller("open-loop", sigma=0.0)
    pop = _random_population(c, 10, 5)
    flat = np.ones(10)
    es = TruncationES(c, population=10, rng=np.random.default_rng(6), initial=pop)
    es.tell(flat)
    np.testing.assert_array_equal(es.ask()[:2], pop[:2])  # no noise: ties keep their order
    leaders = set()
    for seed in range(8):
        noisy = TruncationES(
            c,
            population=10,
            rng=np.random.default_rng(seed),
            initial=pop,
            fitness_noise=PAPER_FITNESS_NOISE,
        )
        noisy.tell(flat)
        leaders.add(int(np.flatnonzero((pop == noisy.ask()[0]).all(axis=1))[0]))
        assert noisy.best_fitness == 1.0
    assert len(leaders) > 3
    # Noise of 1e-6 never reorders fitness that differs by more than that.
    es = TruncationES(
        c,
        population=10,
        rng=np.random.default_rng(7),
        initial=pop,
        fitness_noise=PAPER_FITNESS_NOISE,
    )
    es.tell(np.arange(10.0) * 1e-3)
    np.testing.assert_array_equal(es.ask()[:2], pop[[9, 8]])


def _sphere(target: np.ndarray, genomes: np.ndarray) -> np.ndarray:
    return -np.sum((genomes - target) ** 2, axis=1)


def _run(es: TruncationES | CMAES, target: np.ndarray, generations: int) -> TruncationES | CMAES:
    for _ in range(generations):
        es.tell(_sphere(target, es.ask()))
    return es


@pytest.mark.parametrize("algorithm", ["truncation", "cma-es", "cma-es-pending"])
def test_resume_equals_an_uninterrupted_run_bit_for_bit(tmp_path: Path, algorithm: str) -> None:
    c = make_controller("sensor")
    target = np.random.default_rng(8).uniform(-0.5, 0.5, c.genome_size)

    def fresh() -> TruncationES | CMAES:
        rng = np.random.default_rng(9)
        if algorithm == "truncation":
            return TruncationES(c, population=12, rng=rng, fitness_noise=PAPER_FITNESS_NOISE)
        return CMAES(c, population=12, rng=rng, fitness_noise=PAPER_FITNESS_NOISE)

    whole = _run(fresh(), target, 9)
    first = _run(fresh(), target, 4)
    if algorithm == "cma-es-pending":
        first.ask()  # interrupted between ask and tell
    save_state(first.state_dict(), tmp_path / "checkpoint.npz")
    state = load_state(tmp_path / "checkpoint.npz")
    resumed = _run(strategy_from_state(c, state), target, 5)
    np.testing.assert_array_equal(resumed.ask(), whole.ask())
    np.testing.assert_array_equal(resumed.history, whole.history)
    np.testing.assert_array_equal(resumed.best_ever_genome, whole.best_ever_genome)
    assert resumed.rng.bit_generator.state == whole.rng.bit_generator.state
    assert resumed.generation == 9


def test_saved_state_keeps_any_bit_generator(tmp_path: Path) -> None:
    c = make_controller("open-loop")
    rng = np.random.Generator(np.random.MT19937(5))  # its state holds an array
    es = TruncationES(c, population=4, rng=rng)
    es.tell(np.arange(4.0))
    save_state(es.state_dict(), tmp_path / "s.npz")
    resumed = TruncationES.from_state_dict(c, load_state(tmp_path / "s.npz"))
    assert resumed.rng.random() == es.rng.random()
    assert resumed.rng.bit_generator.__class__ is np.random.MT19937


def test_same_seed_same_run_other_seed_other_run() -> None:
    c = make_controller("newtonian")
    target = np.full(c.genome_size, 0.3)
    runs = [
        _run(TruncationES(c, population=10, rng=np.random.default_rng(s)), target, 5).ask()
        for s in (1, 1, 2)
    ]
    np.testing.assert_array_equal(runs[0], runs[1])
    assert not np.array_equal(runs[0], runs[2])


@pytest.mark.parametrize("diagonal", [False, True])
def test_cma_es_solves_a_sphere(diagonal: bool) -> None:
    c = make_controller("open-loop")  # 20 real genes
    target = np.random.default_rng(10).uniform(-1.0, 1.0, c.genome_size)
    es = CMAES(c, population=12, rng=np.random.default_rng(11), sigma0=3.0, diagonal=diagonal)
    _run(es, target, 250)
    assert es.best_ever_fitness > -1e-8
    np.testing.assert_allclose(es.mean_genome, target, atol=1e-4)
    assert es.diagonal == diagonal


def test_cma_es_keeps_frozen_genes_and_legal_ranges() -> None:
    c = make_controller("sensor", evolve_sensors=False)
    es = CMAES(c, population=10, rng=np.random.default_rng(12), sigma0=5.0)
    start = c.initial_population(1, np.random.default_rng(0))[0]
    g = es.ask()
    np.testing.assert_array_equal(g[:, c.mlp.size :], np.tile(start[c.mlp.size :], (10, 1)))
    free = make_controller("sensor")
    es = CMAES(free, population=10, rng=np.random.default_rng(13), sigma0=30.0)
    g = es.ask()
    assert np.array_equal(free.clip(g), g) and not np.array_equal(g[:, -6:], g[:1, -6:])


def test_cma_es_refuses_integer_genomes_and_a_wrong_state() -> None:
    with pytest.raises(ValueError, match="integers"):
        CMAES(make_controller("action-sequence"), rng=np.random.default_rng(0))
    state = TruncationES(make_controller("newtonian"), rng=np.random.default_rng(0)).state_dict()
    with pytest.raises(ValueError, match="not open-loop"):
        strategy_from_state(make_controller("open-loop"), state)
    with pytest.raises(ValueError, match="shape"):
        TruncationES(make_controller("newtonian"), rng=np.random.default_rng(0)).tell(np.ones(3))


@dataclass(frozen=True)
class _Obs:
    speed: np.ndarray
    wall: np.ndarray
    aim: np.ndarray


def _steering_fitness(c: Controller, genomes: np.ndarray, obs: _Obs) -> np.ndarray:
    """Share of synthetic situations in which the network drives forward towards the aim
    point (action 6 when it is left, 8 when right, 7 when nearly straight ahead)."""
    n, cases = genomes.shape[0], obs.aim.shape[0] // genomes.shape[0]
    wanted = np.where(obs.aim < -0.2, 6, np.where(obs.aim > 0.2, 8, 7))
    actions = c.act(genomes, np.repeat(np.arange(n), cases), obs)
    return (actions == wanted).reshape(n, cases).mean(axis=1)


def test_evolution_improves_a_sensor_driver_on_a_toy_task() -> None:
    c = make_controller("sensor")
    population, cases = 20, 60
    rng = np.random.default_rng(14)
    base = _Obs(
        speed=rng.uniform(0, 7, cases),
        wall=rng.choice([0.0, 0.5, 0.2, 1.0], size=(cases, 3)),
        aim=rng.uniform(-1.5, 1.5, cases),
    )
    obs = _Obs(
        *(
            np.tile(a, (population,) + (1,) * (a.ndim - 1))
            for a in (base.speed, base.wall, base.aim)
        )
    )
    es = TruncationES(c, population=population, rng=np.random.default_rng(15))
    for _ in range(40):
        es.tell(_steering_fitness(c, es.ask(), obs))
    assert es.history[0, 0] == 0.0  # zero weights coast: never the wanted action
    assert es.best_ever_fitness > 0.8
    assert np.all(np.diff(es.history[:, 0]) >= 0.0)  # elitism on a noise-free fitness


def test_a_loaded_state_with_illegal_genes_or_bad_json_is_refused(tmp_path: Path) -> None:
    c = make_controller("sensor")  # sensor angles and reaches have legal ranges
    es = TruncationES(c, population=4, rng=np.random.default_rng(0))
    es.tell(np.arange(4.0))
    state = es.state_dict()
    state["population"] = state["population"].copy()
    state["population"][1, -1] = 1e6  # a reach far past the largest
    save_state(state, tmp_path / "s.npz")
    with pytest.raises(ValueError, match="population: a gene lies outside its legal range"):
        TruncationES.from_state_dict(c, load_state(tmp_path / "s.npz"))
    arrays = dict(np.load(tmp_path / "s.npz"))
    arrays["__json__"] = np.asarray("[" * 100_000 + "]" * 100_000)
    np.savez(tmp_path / "deep.npz", **arrays)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="__json__: not readable JSON"):
        load_state(tmp_path / "deep.npz")


@pytest.mark.parametrize("algorithm", ["truncation", "cmaes"])
def test_a_state_field_of_the_wrong_type_is_refused_naming_it(algorithm: str) -> None:
    """An edited or damaged state (a float count, text for numbers, a flat history, no
    generator) is a ValueError naming the field, never Python's own TypeError."""
    controller = make_controller("newtonian")
    rng = np.random.default_rng(0)
    es = (TruncationES(controller, population=6, rng=rng) if algorithm == "truncation"
          else CMAES(controller, population=6, rng=rng))
    es.ask()
    es.tell(np.arange(6.0))
    good = es.state_dict()
    edits: list[tuple[str, object, str]] = [
        ("generation", 1.5, "generation: expected an integer, got 1.5"),
        ("generation", np.asarray(True), "generation: expected an integer, got True"),
        ("best_fitness", "fast", "best_fitness: expected a real number, got 'fast'"),
        ("best_fitness", np.zeros(2), "best_fitness: expected a real number, got an array "
                                      "of shape (2,)"),
        ("best_genome", np.asarray(["x"] * 7), "best_genome: expected an array of real "
                                               "numbers, got dtype <U1"),
        ("history", np.zeros(2), "history: expected an array of 2 dimensions, got shape (2,)"),
        ("history", np.zeros((1, 3)), "history: shape (1, 3), not the state's 1 generations"),
        ("kind", 7, "kind: expected text, got 7"),
        ("rng", None, "rng: unknown bit generator None"),
        ("rng", {"bit_generator": "PCG64", "state": None},
         "rng: not the state of a PCG64 bit generator"),
        ("population_size", 2**70, "population_size: expected an integer, got"),
    ]
    if algorithm == "truncation":
        edits += [("elite", True, "elite: expected an integer, got True"),
                  ("population", np.zeros(6),
                   "population: expected an array of 2 dimensions")]
    else:
        edits += [("diagonal", 1, "diagonal: expected true or false, got 1"),
                  ("sigma", 1j, "sigma: expected a real number, got 1j"),
                  ("pending", np.zeros((1, 3)),
                   f"pending: shape (1, 3), not (k, {controller.genome_size})")]
    for name, value, message in edits:
        with pytest.raises(ValueError, match=f"^{re.escape(message)}"):
            strategy_from_state(controller, {**good, name: value})
    assert strategy_from_state(controller, good, population=6).generation == 1


def test_separable_cma_es_keeps_no_square_matrix_and_reads_older_states() -> None:
    """Beyond 200 genes (a force field's 600) CMA-ES is separable: it keeps no n x n
    eigenvectors (an empty array), and a state of an earlier version with their identity
    reads back to the same search, bit for bit."""
    controller = make_controller("force-field")
    es = CMAES(controller, population=8, rng=np.random.default_rng(1))
    assert es.diagonal and es.eig_vectors.shape == (0, 0)
    for _ in range(2):
        es.ask()
        es.tell(np.random.default_rng(2).normal(size=8))
    n = es.mean.size
    older = {**es.state_dict(), "eig_vectors": np.eye(n)}
    for state in (es.state_dict(), older):
        again = strategy_from_state(controller, state)
        assert again.eig_vectors.shape == (0, 0)
        np.testing.assert_array_equal(again.ask(), es.ask())


def test_a_state_of_another_population_is_refused_before_it_is_built() -> None:
    """The population a run expects is checked first: a state claiming 10**15 individuals is
    one line, not an allocation of petabytes."""
    controller = make_controller("newtonian")
    es = CMAES(controller, population=6, rng=np.random.default_rng(0))
    state = {**es.state_dict(), "population_size": 10**15}
    with pytest.raises(ValueError, match=r"^population_size: the state holds "
                                         r"1000000000000000 individuals, the run 6$"):
        strategy_from_state(controller, state, population=6)


@pytest.mark.parametrize("diagonal", [False, True])
def test_a_loaded_cma_es_state_must_hold_a_step_size_and_a_covariance(diagonal: bool) -> None:
    """An edited checkpoint whose step size would overflow the genes, or whose covariance is
    not one, is refused naming the field (it would fill the run with NaN genes)."""
    controller = make_controller("newtonian")
    es = CMAES(controller, population=6, rng=np.random.default_rng(0), diagonal=diagonal)
    es.ask()
    es.tell(np.arange(6.0))
    good = es.state_dict()
    assert strategy_from_state(controller, good).sigma == es.sigma
    n = es.mean.size
    asymmetric = np.eye(n)
    asymmetric[0, 1] = 0.5
    edits = {
        "sigma": [(1e308, "sigma: 1e+308 is not a step size"), (0.0, "sigma: 0 is not"),
                  (float("nan"), "sigma: nan is not")],
        "mean": [(np.full(n, np.inf), "mean: holds a NaN or infinite value")],
        "eig_values": [(-np.ones(n), "cov: not a covariance")],
        "cov": [(-np.ones(n) if diagonal else -np.eye(n), "cov: not a covariance")],
    }
    if not diagonal:
        edits["cov"].append((asymmetric, "cov: not a covariance"))
    for name, cases in edits.items():
        for value, message in cases:
            state = {**good, name: value}
            with pytest.raises(ValueError, match=f"^{re.escape(message)}"):
                strategy_from_state(controller, state)


@pytest.mark.parametrize("algorithm", ["paper", "cmaes"])
def test_a_state_keeps_its_history_while_the_strategy_goes_on(algorithm: str) -> None:
    c = make_controller("newtonian")
    es: TruncationES | CMAES = (
        TruncationES(c, population=6, rng=np.random.default_rng(0)) if algorithm == "paper"
        else CMAES(c, population=6, rng=np.random.default_rng(0)))
    fitness = np.random.default_rng(1).random((60, 6))
    for f in fitness[:20]:
        es.ask()
        es.tell(f)
    state = es.state_dict()
    told = np.stack([[f.max(), f.mean()] for f in fitness])
    for f in fitness[20:50]:  # the history's rows move to larger arrays twice meanwhile
        es.ask()
        es.tell(f)
    np.testing.assert_array_equal(state["history"], told[:20])
    np.testing.assert_array_equal(es.history, told[:50])
    assert not es.history.flags.writeable  # the rows a state shares are never written
    again = strategy_from_state(c, state, 6)
    for f in fitness[20:]:
        again.ask()
        again.tell(f)
    np.testing.assert_array_equal(again.history, told)
    np.testing.assert_array_equal(state["history"], told[:20])


def test_cma_es_is_the_same_run_on_any_number_of_blas_threads() -> None:
    """OpenBLAS splits products of 100 or more genes over its threads in a way that changes
    the last bits; the strategy's linear algebra runs on one thread whatever the caller set."""
    controller = make_controller("sensor", hidden=16)  # 134 free genes, a full covariance
    target = np.random.default_rng(3).uniform(-0.5, 0.5, controller.genome_size)
    runs = []
    for threads in (1, 2):
        with threadpoolctl.threadpool_limits(limits=threads, user_api="blas"):
            es = CMAES(controller, population=40, rng=np.random.default_rng(4))
            _run(es, target, 8)
        assert not es.diagonal
        runs.append((es.ask(), es.cov))
    np.testing.assert_array_equal(runs[0][0], runs[1][0])
    np.testing.assert_array_equal(runs[0][1], runs[1][1])


def test_cma_es_steps_out_of_a_plateau() -> None:
    """Where the best and the ceil(0.1 + lambda / 4)-th best fitness are equal, the step
    grows by exp(0.2 + cs / damps) on top of its path-length rule (Hansen's flat-fitness
    rule): a run of all-zero networks, which score 0 until an output passes +-0.3, leaves the
    plateau instead of wandering on it."""
    controller = make_controller("sensor")
    for fitness, flat in ((lambda g: np.zeros(len(g)), True),  # every individual scores 0
                          (lambda g: np.r_[1.0, np.zeros(len(g) - 1)], False),  # one stands out
                          (lambda g: -np.abs(g).sum(axis=1), False)):
        es = CMAES(controller, population=20, rng=np.random.default_rng(1), sigma0=1.0)
        for _ in range(5):
            before = es.sigma
            es.tell(fitness(es.ask()))
            path = float(np.linalg.norm(es.path_sigma))
            expected = math.exp(min(1.0, es.cs / es.damps * (path / es.chi_n - 1.0)))
            if flat:
                expected *= math.exp(0.2 + es.cs / es.damps)
            assert es.sigma == pytest.approx(before * expected, rel=1e-12)


def test_cma_es_caps_its_step_and_reloads_its_own_state() -> None:
    """On a fitness rising without end along one gene the step grows to MAX_SIGMA and stays
    there; the state saved then loads again (a checkpoint it wrote is never refused)."""
    controller = make_controller("newtonian", hidden=1)
    es = CMAES(controller, population=20, rng=np.random.default_rng(0))
    for _ in range(100):
        genomes = es.ask()
        es.tell(genomes[:, 0])
    assert es.sigma == MAX_SIGMA
    assert strategy_from_state(controller, es.state_dict()).sigma == MAX_SIGMA
    with pytest.raises(ValueError, match=r"^sigma0 must be > 0 and at most 1e\+09$"):
        CMAES(controller, rng=np.random.default_rng(0), sigma0=2 * MAX_SIGMA)


@pytest.mark.parametrize("population", [12, 25])
def test_cmaes_recombination_weights_are_hansens(population: int) -> None:
    """w_i proportional to ln((lambda + 1) / 2) - ln i over the mu = lambda // 2 best, summing
    to 1: for an odd lambda too (ln(mu + 1/2) differs there)."""
    es = CMAES(make_controller("open-loop"), population=population,
               rng=np.random.default_rng(0))
    mu = population // 2
    raw = np.log((population + 1) / 2) - np.log(np.arange(1, mu + 1))
    np.testing.assert_allclose(es.weights, raw / raw.sum(), rtol=1e-15)
    assert es.weights[-1] > 0 and es.weights.sum() == pytest.approx(1.0, abs=1e-15)

