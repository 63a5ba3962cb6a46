"""Evolution strategies over a controller's genomes: the paper's algorithm and CMA-ES.

Both strategies have the same ask/tell interface and are pure given their numpy Generator
(``evaluate`` is :func:`tournaments.evaluate.evaluate`; ``docs/evolution.md`` shows a fitness
of one's own)::

    es = TruncationES(controller, population=100, elite=2, rng=np.random.default_rng(seed))
    for _ in range(generations):
        genomes = es.ask()                    # (population, G)
        fitness = evaluate(controller, genomes, [track], rng=rng).fitness
        es.tell(fitness)                      # (population,), higher is better; any fitness

``state_dict()`` returns plain arrays, scalars and the bit generator's state;
``from_state_dict`` rebuilds the strategy so that a resumed run equals an uninterrupted one bit
for bit. :func:`save_state` / :func:`load_state` write and read such a state as one ``.npz``
file atomically, without pickle.

Fitness noise (the paper's fixed-start regime, section 2.2): with ``fitness_noise = e > 0``
every individual's fitness is raised by a uniform draw from [0, e) for ranking only, so
individuals of equal fitness are ranked at random and neutral mutations can spread. Recorded
fitness (``best_fitness``, ``history``) is always the fitness as told. The paper says "very
small" without a figure; :data:`PAPER_FITNESS_NOISE` is 1e-6, far below the 0.01 precision
fitness is reported with.
"""

from __future__ import annotations

import io
import json
import math
import os
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
from numpy.typing import NDArray
from threadpoolctl import threadpool_limits

from agents.base import Controller, FloatArray, Genomes, as_numpy
from tracks.atomic import write_atomic
from tracks.npz import read_npz

#: Magnitude of the fitness noise of the paper's fixed regime (uniform in [0, 1e-6)).
PAPER_FITNESS_NOISE = 1e-6
#: The largest CMA-ES step size (gene-scale units): ``tell`` caps the step there (on a fitness
#: that keeps rising along a line it would grow without end and overflow the genes), and a
#: checkpoint may hold no more.
MAX_SIGMA = 1e9
#: CMA-ES keeps a full covariance matrix up to this many free genes, a diagonal one beyond.
FULL_COVARIANCE_MAX_GENES = 200

State = dict[str, Any]


def rng_state(rng: np.random.Generator) -> dict[str, Any]:
    """The generator's bit generator state (a plain dict: name, integers, arrays)."""
    return dict(rng.bit_generator.state)


def rng_from_state(state: Any) -> np.random.Generator:
    """A Generator that continues exactly where the one with this state stood.

    Raises:
        ValueError: ``state`` is not the state of one of numpy's bit generators.
    """
    name = state.get("bit_generator") if isinstance(state, dict) else None
    bit_generator_cls = getattr(np.random, name, None) if isinstance(name, str) else None
    if not isinstance(bit_generator_cls, type) or not issubclass(
        bit_generator_cls, np.random.BitGenerator
    ):
        raise ValueError(f"unknown bit generator {name!r}")
    bit_generator = bit_generator_cls()
    try:
        bit_generator.state = state
    except (TypeError, ValueError, KeyError, OverflowError):
        raise ValueError(f"not the state of a {name} bit generator") from None
    return np.random.Generator(bit_generator)


_Scalar = TypeVar("_Scalar", int, float, bool, str)

#: The dtype kinds a state's scalar of each Python type may be stored as, and its name.
_SCALAR_KINDS: dict[type, tuple[str, str]] = {
    int: ("iu", "an integer"), float: ("iuf", "a real number"), bool: ("b", "true or false"),
    str: ("U", "text"),
}


def state_scalar(state: State, key: str, kind: type[_Scalar]) -> _Scalar:
    """``state[key]``, a Python scalar or a 0-d array as read back from a file, as ``kind``.

    Raises:
        KeyError: ``key`` is missing.
        ValueError: it holds something else (an array, a bool where a number goes, text),
            naming ``key``.
    """
    value = np.asarray(state[key])
    kinds, what = _SCALAR_KINDS[kind]
    if value.ndim != 0 or value.dtype.kind not in kinds:
        shown = f"an array of shape {value.shape}" if value.ndim else f"{value.item()!r}"
        raise ValueError(f"{key}: expected {what}, got {shown}")
    return kind(value.item())


def state_array(state: State, key: str, ndim: int | None = None) -> FloatArray:
    """``state[key]`` as a new float64 array of real numbers (``ndim`` dimensions, if given).

    Raises:
        KeyError: ``key`` is missing.
        ValueError: it is not an array of real numbers (of ``ndim`` dimensions), naming
            ``key``.
    """
    value = np.asarray(state[key])
    if value.dtype.kind not in "iuf":
        raise ValueError(f"{key}: expected an array of real numbers, got dtype {value.dtype}")
    if ndim is not None and value.ndim != ndim:
        raise ValueError(f"{key}: expected an array of {ndim} dimensions, got shape "
                         f"{value.shape}")
    return value.astype(np.float64)


def _state_rng(state: State) -> np.random.Generator:
    """The generator of ``state["rng"]``; a :class:`ValueError` naming ``rng`` if it is none."""
    try:
        return rng_from_state(state["rng"])
    except ValueError as err:
        raise ValueError(f"rng: {err}") from None


#: The arrays of a strategy's state that hold genomes (clipped into their legal ranges).
_GENOMES = ("best_genome", "best_ever_genome", "population", "pending")


def legal_genomes(controller: Controller, genomes: NDArray[Any]) -> bool:
    """Whether every genome of ``genomes`` (``(G,)`` or ``(P, G)``) lies in ``controller``'s
    legal ranges (:meth:`Controller.clip` leaves it as it is)."""
    rows = np.asarray(genomes, dtype=np.float64).reshape(-1, controller.genome_size)
    return bool(np.array_equal(controller.clip(rows), rows))


class _Strategy:
    """What both strategies share: bookkeeping of fitness, noise and the generator."""

    algorithm = ""

    def __init__(
        self, controller: Controller, population: int, rng: np.random.Generator, noise: float
    ) -> None:
        if population < 2:
            raise ValueError("population must be at least 2")
        if not noise >= 0.0:
            raise ValueError("fitness_noise must be >= 0")
        self.controller = controller
        self.population = int(population)
        self.rng = rng
        self.fitness_noise = float(noise)
        self.generation = 0
        """Generations told so far."""
        g = controller.genome_size
        self.best_fitness = -math.inf
        """Best fitness of the last generation told (-inf before the first)."""
        self.best_genome = np.zeros(g)
        """(G,) the individual with :attr:`best_fitness`."""
        self.best_ever_fitness = -math.inf
        """Best fitness told in any generation."""
        self.best_ever_genome = np.zeros(g)
        """(G,) the individual with :attr:`best_ever_fitness`."""
        self._history = np.zeros((0, 2))  # rows [:generation] told; room to grow beyond

    @property
    def history(self) -> FloatArray:
        """(generations, 2) best and mean fitness of each generation told (read-only: a view
        of rows that are never written again, so the states of :meth:`state_dict` can share
        it)."""
        view = self._history[: self.generation]
        view.flags.writeable = False
        return view

    def _fitness(self, fitness: NDArray[Any]) -> FloatArray:
        f = np.asarray(fitness, dtype=np.float64)
        if f.shape != (self.population,):
            raise ValueError(f"fitness must have shape ({self.population},), got {f.shape}")
        if not np.all(np.isfinite(f)):
            raise ValueError("fitness must be finite")
        return f

    def _ranking(self, fitness: FloatArray) -> NDArray[np.intp]:
        """Indices from best to worst (noise added for ranking; ties keep index order)."""
        ranked = fitness
        if self.fitness_noise > 0.0:
            ranked = fitness + self.fitness_noise * self.rng.random(fitness.shape[0])
        order: NDArray[np.intp] = np.argsort(-ranked, kind="stable")
        return order

    def _record(self, genomes: FloatArray, fitness: FloatArray) -> None:
        i = int(np.argmax(fitness))
        self.best_fitness = float(fitness[i])
        self.best_genome = genomes[i].copy()
        if self.best_fitness > self.best_ever_fitness:
            self.best_ever_fitness = self.best_fitness
            self.best_ever_genome = self.best_genome.copy()
        if self.generation == self._history.shape[0]:  # room for twice as many rows
            grown = np.zeros((max(16, 2 * self.generation), 2))
            grown[: self.generation] = self._history[: self.generation]
            self._history = grown
        self._history[self.generation] = (self.best_fitness, float(fitness.mean()))
        self.generation += 1

    def _common_state(self) -> State:
        return {
            "algorithm": self.algorithm,
            "kind": self.controller.kind,
            "genome_size": self.controller.genome_size,
            "population_size": self.population,
            "fitness_noise": self.fitness_noise,
            "generation": self.generation,
            "best_fitness": self.best_fitness,
            "best_genome": self.best_genome.copy(),
            "best_ever_fitness": self.best_ever_fitness,
            "best_ever_genome": self.best_ever_genome.copy(),
            "history": self.history,  # rows that never change: no copy
            "rng": rng_state(self.rng),
        }

    def _load_common(self, state: State) -> None:
        self.generation = state_scalar(state, "generation", int)
        self.best_fitness = state_scalar(state, "best_fitness", float)
        self.best_genome = state_array(state, "best_genome", 1)
        self.best_ever_fitness = state_scalar(state, "best_ever_fitness", float)
        self.best_ever_genome = state_array(state, "best_ever_genome", 1)
        self._history = np.array(state_array(state, "history", 2), dtype=np.float64)
        self.rng = _state_rng(state)

    def _arrays(self) -> dict[str, FloatArray]:
        """The arrays of the state that must be finite, by name."""
        return {"best_genome": self.best_genome, "best_ever_genome": self.best_ever_genome}

    def _check_loaded(self) -> None:
        """Refuse a loaded state that this strategy could not have written (a damaged or
        edited checkpoint), naming the field."""
        g = self.controller.genome_size
        if self.generation < 0:
            raise ValueError(f"generation: {self.generation} is negative")
        if self._history.shape != (self.generation, 2):
            raise ValueError(f"history: shape {self._history.shape}, not the state's "
                             f"{self.generation} generations of 2 figures")
        for name in ("best_fitness", "best_ever_fitness"):
            if math.isnan(getattr(self, name)):
                raise ValueError(f"{name}: not a number")
        for name, array in self._arrays().items():
            if name.endswith("genome") and array.shape != (g,):
                raise ValueError(f"{name}: shape {array.shape}, not ({g},)")
            if not np.all(np.isfinite(array)):
                raise ValueError(f"{name}: holds a NaN or infinite value")
            if name in _GENOMES and not legal_genomes(self.controller, array):
                raise ValueError(f"{name}: a gene lies outside its legal range")

    @staticmethod
    def _check_state(controller: Controller, state: State, algorithm: str) -> None:
        if state_scalar(state, "algorithm", str) != algorithm:
            raise ValueError(f"state is of algorithm {state.get('algorithm')!r}, not {algorithm}")
        if (state_scalar(state, "kind", str), state_scalar(state, "genome_size", int)) != (
            controller.kind,
            controller.genome_size,
        ):
            raise ValueError(
                f"state is for {state['kind']} genomes of size {state['genome_size']}, not "
                f"{controller.kind} of size {controller.genome_size}"
            )


class TruncationES(_Strategy):
    """The paper's algorithm (section 2.3): truncation selection with elitism.

    Each generation the population is sorted by fitness; the worse half is replaced by clones of
    the better half (the i-th best individual is cloned into place ``keep + i``, where
    ``keep = ceil(population / 2)``), and every individual except the ``elite`` best is then
    mutated by the controller's operator. The elites stay in places 0..elite-1, unchanged.

    Args:
        controller: the kind, whose ``initial_population`` and ``mutate`` are used.
        population: individuals per generation (the paper: 100).
        elite: best individuals kept unmutated (the paper: 2).
        rng: the only source of randomness (mutation and fitness noise).
        fitness_noise: ranking noise magnitude (see the module docstring); 0 turns it off.
        initial: optional starting population ``(population, G)`` (default: the controller's).
    """

    algorithm = "truncation"

    def __init__(
        self,
        controller: Controller,
        *,
        population: int = 100,
        elite: int = 2,
        rng: np.random.Generator,
        fitness_noise: float = 0.0,
        initial: Genomes | None = None,
    ) -> None:
        super().__init__(controller, population, rng, fitness_noise)
        if not 0 <= elite <= (population + 1) // 2:
            raise ValueError("elite must lie in 0..ceil(population / 2)")
        self.elite = int(elite)
        if initial is None:
            pop = controller.initial_population(population, rng)
        else:
            pop = as_numpy(initial).copy()
            if pop.shape != (population, controller.genome_size):
                raise ValueError(
                    f"initial population must be ({population}, {controller.genome_size})"
                )
        self._population = pop

    def ask(self) -> FloatArray:
        """The current population ``(population, G)`` to evaluate (a copy)."""
        return self._population.copy()

    def tell(self, fitness: NDArray[Any]) -> None:
        """Fitness ``(population,)`` of the population :meth:`ask` returned; breeds the next."""
        f = self._fitness(fitness)
        self._record(self._population, f)
        ranked = self._population[self._ranking(f)]
        keep = (self.population + 1) // 2
        nxt = np.concatenate([ranked[:keep], ranked[: self.population - keep]])
        nxt[self.elite :] = self.controller.mutate(nxt[self.elite :], self.rng)
        self._population = nxt

    def state_dict(self) -> State:
        """Everything needed to continue: plain arrays, scalars and the generator state."""
        state = self._common_state()
        state.update(elite=self.elite, population=self._population.copy())
        return state

    @classmethod
    def from_state_dict(cls, controller: Controller, state: State) -> TruncationES:
        """The strategy as :meth:`state_dict` left it (``controller`` must be the same kind)."""
        cls._check_state(controller, state, cls.algorithm)
        es = cls(
            controller,
            population=state_scalar(state, "population_size", int),
            elite=state_scalar(state, "elite", int),
            rng=_state_rng(state),
            fitness_noise=state_scalar(state, "fitness_noise", float),
            initial=state_array(state, "population", 2),
        )
        es._load_common(state)
        es._check_loaded()
        return es

    def _arrays(self) -> dict[str, FloatArray]:
        return {**super()._arrays(), "population": self._population}


def _flat(fitness: FloatArray) -> bool:
    """Whether the best of ``fitness`` and its ``ceil(0.1 + lambda / 4)``-th best are equal (a
    plateau: the ranking that steers the search is noise)."""
    k = min(fitness.shape[0], math.ceil(0.1 + fitness.shape[0] / 4.0))
    return bool(np.partition(fitness, -k)[-k] == fitness.max())


class CMAES(_Strategy):
    """(mu/mu_w, lambda) CMA-ES (Hansen's tutorial, 2016) for real-valued genomes, maximising.

    The search runs in gene units of the controller's :meth:`~Controller.gene_scale` (genes of
    scale 0 are frozen at the initial mean), with cumulative step-size adaptation. Up to
    :data:`FULL_COVARIANCE_MAX_GENES` free genes it adapts a full covariance matrix; beyond, the
    separable (diagonal) variant of Ros & Hansen (2008) with its faster learning rates.
    Sampled genomes are clipped into the controller's legal ranges and the update uses the
    clipped points.

    Args:
        controller: a kind with real-valued genes (not action sequences).
        population: lambda, samples per generation; mu = population // 2 parents.
        rng: the only source of randomness.
        sigma0: initial step size in gene-scale units (1: about one paper mutation), at most
            :data:`MAX_SIGMA`, where :meth:`tell` caps the step.
        mean: initial mean genome ``(G,)`` (default: the controller's initial individual).
        diagonal: force the separable variant (True) or the full one (False); None chooses by
            the number of free genes.
        fitness_noise: ranking noise magnitude, as for :class:`TruncationES`.
    """

    algorithm = "cma-es"

    def __init__(
        self,
        controller: Controller,
        *,
        population: int = 100,
        rng: np.random.Generator,
        sigma0: float = 1.0,
        mean: NDArray[Any] | None = None,
        diagonal: bool | None = None,
        fitness_noise: float = 0.0,
    ) -> None:
        super().__init__(controller, population, rng, fitness_noise)
        if controller.integer_genome:
            raise ValueError(f"CMA-ES needs real genes; {controller.kind} genes are integers")
        if not 0.0 < sigma0 <= MAX_SIGMA:
            raise ValueError(f"sigma0 must be > 0 and at most {MAX_SIGMA:g}")
        scale = np.asarray(controller.gene_scale(), dtype=np.float64)
        self._free = scale > 0.0
        n = int(self._free.sum())
        if n == 0:
            raise ValueError(f"{controller.kind}: every gene is frozen; nothing to optimise")
        self._scale = scale[self._free]
        if mean is None:
            template = controller.initial_population(1, rng)[0]
        else:
            template = np.array(mean, dtype=np.float64).reshape(-1)
        self._template = controller.clip(template[None])[0]
        self.diagonal = bool(n > FULL_COVARIANCE_MAX_GENES if diagonal is None else diagonal)
        self.sigma0 = float(sigma0)
        self._set_constants(n)
        self.mean = self._template[self._free] / self._scale
        self.sigma = float(sigma0)
        self.cov = np.ones(n) if self.diagonal else np.eye(n)
        # The eigenvectors (n, n) of a full covariance; the separable variant's are the axes,
        # kept as an empty (0, 0) array (n x n of them would only take memory).
        self.eig_vectors = np.zeros((0, 0)) if self.diagonal else np.eye(n)
        self.eig_values = np.ones(n)
        """Square roots of the covariance's eigenvalues (the axis lengths D)."""
        self.path_sigma = np.zeros(n)
        self.path_cov = np.zeros(n)
        self._pending = np.zeros((0, controller.genome_size))

    def _set_constants(self, n: int) -> None:
        lam = self.population
        mu = lam // 2
        w = np.log((lam + 1) / 2) - np.log(np.arange(1, mu + 1))  # Hansen's, odd lam too
        self.weights = w / w.sum()
        mueff = 1.0 / float(np.sum(self.weights**2))
        self.mu, self.n, self.mueff = mu, n, mueff
        self.cc = (4.0 + mueff / n) / (n + 4.0 + 2.0 * mueff / n)
        self.cs = (mueff + 2.0) / (n + mueff + 5.0)
        c1 = 2.0 / ((n + 1.3) ** 2 + mueff)
        cmu = min(1.0 - c1, 2.0 * (mueff - 2.0 + 1.0 / mueff) / ((n + 2.0) ** 2 + mueff))
        if self.diagonal:
            c1 = min(1.0, c1 * (n + 2.0) / 3.0)
            cmu = min(1.0 - c1, cmu * (n + 2.0) / 3.0)
        self.c1, self.cmu = c1, cmu
        self.damps = 1.0 + 2.0 * max(0.0, math.sqrt((mueff - 1.0) / (n + 1.0)) - 1.0) + self.cs
        self.chi_n = math.sqrt(n) * (1.0 - 1.0 / (4.0 * n) + 1.0 / (21.0 * n * n))

    @threadpool_limits.wrap(limits=1, user_api="blas")
    def ask(self) -> FloatArray:
        """Sample (once per generation) and return the genomes ``(population, G)`` to evaluate.

        The linear algebra here and in :meth:`tell` runs on one BLAS thread: OpenBLAS splits a
        product of about 100 genes or more over its threads in a way that changes the last bits, so
        a seed's run would otherwise depend on the machine's core count and BLAS settings.
        """
        if self._pending.shape[0] == 0:
            z = self.rng.standard_normal((self.population, self.n))
            if self.diagonal:
                y = z * self.eig_values
            else:
                y = z @ (self.eig_vectors * self.eig_values).T
            x = self.mean + self.sigma * y
            genomes = np.tile(self._template, (self.population, 1))
            genomes[:, self._free] = x * self._scale
            self._pending = self.controller.clip(genomes)
        return self._pending.copy()

    @threadpool_limits.wrap(limits=1, user_api="blas")
    def tell(self, fitness: NDArray[Any]) -> None:
        """Fitness ``(population,)`` of the genomes :meth:`ask` returned; updates the search."""
        if self._pending.shape[0] == 0:
            raise ValueError("tell() without a pending ask()")
        f = self._fitness(fitness)
        genomes = self._pending
        self._record(genomes, f)
        order = self._ranking(f)[: self.mu]
        x = genomes[order][:, self._free] / self._scale
        y = (x - self.mean) / self.sigma
        y_w = self.weights @ y
        self.mean = self.mean + self.sigma * y_w
        cs, cc, c1, cmu = self.cs, self.cc, self.c1, self.cmu
        if self.diagonal:
            inv_sqrt_y = y_w / self.eig_values
        else:
            inv_sqrt_y = self.eig_vectors @ ((self.eig_vectors.T @ y_w) / self.eig_values)
        self.path_sigma = (1.0 - cs) * self.path_sigma + math.sqrt(
            cs * (2.0 - cs) * self.mueff
        ) * inv_sqrt_y
        norm_ps = float(np.linalg.norm(self.path_sigma))
        g = self.generation
        threshold = (1.4 + 2.0 / (self.n + 1.0)) * self.chi_n
        hsig = float(norm_ps / math.sqrt(1.0 - (1.0 - cs) ** (2 * g)) < threshold)
        self.path_cov = (1.0 - cc) * self.path_cov + hsig * math.sqrt(
            cc * (2.0 - cc) * self.mueff
        ) * y_w
        keep = 1.0 - c1 - cmu + c1 * (1.0 - hsig) * cc * (2.0 - cc)
        if self.diagonal:
            rank_mu = self.weights @ (y * y)
            self.cov = keep * self.cov + c1 * self.path_cov**2 + cmu * rank_mu
            self.eig_values = np.sqrt(np.maximum(self.cov, 1e-300))
        else:
            rank_mu = (y * self.weights[:, None]).T @ y
            cov = keep * self.cov + c1 * np.outer(self.path_cov, self.path_cov) + cmu * rank_mu
            self.cov = (cov + cov.T) / 2.0
            values, vectors = np.linalg.eigh(self.cov)
            self.eig_values = np.sqrt(np.maximum(values, 1e-300))
            self.eig_vectors = vectors
        step = math.exp(min(1.0, (cs / self.damps) * (norm_ps / self.chi_n - 1.0)))
        if _flat(f):  # Hansen's rule: a plateau as wide as the best quarter, step out of it
            step *= math.exp(0.2 + cs / self.damps)
        self.sigma = min(self.sigma * step, MAX_SIGMA)
        self._pending = np.zeros((0, self.controller.genome_size))

    @property
    def mean_genome(self) -> FloatArray:
        """(G,) the distribution's mean as a genome (clipped into legal ranges)."""
        genome = self._template.copy()
        genome[self._free] = self.mean * self._scale
        return self.controller.clip(genome[None])[0]

    def state_dict(self) -> State:
        """Everything needed to continue: plain arrays, scalars and the generator state."""
        state = self._common_state()
        state.update(
            sigma0=self.sigma0,
            diagonal=self.diagonal,
            template=self._template.copy(),
            mean=self.mean.copy(),
            sigma=self.sigma,
            cov=self.cov.copy(),
            eig_vectors=self.eig_vectors.copy(),
            eig_values=self.eig_values.copy(),
            path_sigma=self.path_sigma.copy(),
            path_cov=self.path_cov.copy(),
            pending=self._pending.copy(),
        )
        return state

    @classmethod
    def from_state_dict(cls, controller: Controller, state: State) -> CMAES:
        """The strategy as :meth:`state_dict` left it (``controller`` must be the same kind)."""
        cls._check_state(controller, state, cls.algorithm)
        es = cls(
            controller,
            population=state_scalar(state, "population_size", int),
            rng=_state_rng(state),
            sigma0=state_scalar(state, "sigma0", float),
            mean=state_array(state, "template", 1),
            diagonal=state_scalar(state, "diagonal", bool),
            fitness_noise=state_scalar(state, "fitness_noise", float),
        )
        es._load_common(state)
        es.sigma = state_scalar(state, "sigma", float)
        for name in ("mean", "cov", "eig_vectors", "eig_values", "path_sigma", "path_cov"):
            setattr(es, name, state_array(state, name))
        if es.diagonal and es.eig_vectors.shape == (es.mean.size, es.mean.size):
            es.eig_vectors = np.zeros((0, 0))  # the identity that earlier versions kept
        es._pending = state_array(state, "pending", 2)
        if es._pending.shape[1:] != (controller.genome_size,):
            raise ValueError(f"pending: shape {es._pending.shape}, not (k, "
                             f"{controller.genome_size})")
        es._check_loaded()
        return es

    def _check_loaded(self) -> None:
        n = int(self._free.sum())
        shapes = {"mean": (n,), "cov": (n,) if self.diagonal else (n, n),
                  "eig_vectors": (0, 0) if self.diagonal else (n, n), "eig_values": (n,),
                  "path_sigma": (n,),
                  "path_cov": (n,)}
        for name, shape in shapes.items():
            if getattr(self, name).shape != shape:
                raise ValueError(f"{name}: shape {getattr(self, name).shape}, not {shape}")
        if not (math.isfinite(self.sigma) and 0 < self.sigma <= MAX_SIGMA):
            raise ValueError(f"sigma: {self.sigma:g} is not a step size (a number in (0, "
                             f"{MAX_SIGMA:g}])")
        for name in shapes:
            if not np.isfinite(getattr(self, name)).all():
                raise ValueError(f"{name}: holds a NaN or infinite value")
        variances = self.cov if self.diagonal else np.diag(self.cov)
        if not ((self.eig_values > 0).all() and (variances > 0).all()
                and (self.diagonal or np.allclose(self.cov, self.cov.T))):
            raise ValueError("cov: not a covariance (its variances must be positive, its "
                             "matrix symmetric)")
        super()._check_loaded()

    def _arrays(self) -> dict[str, FloatArray]:
        return {**super()._arrays(), "mean": self.mean, "cov": self.cov,
                "eig_vectors": self.eig_vectors, "eig_values": self.eig_values,
                "path_sigma": self.path_sigma, "path_cov": self.path_cov,
                "pending": self._pending}


#: Strategies by the name in their state's ``algorithm``.
STRATEGIES: dict[str, type[TruncationES] | type[CMAES]] = {
    TruncationES.algorithm: TruncationES,
    CMAES.algorithm: CMAES,
}


def new_strategy(
    controller: Controller,
    algorithm: str,
    *,
    population: int,
    rng: np.random.Generator,
    start: NDArray[Any] | None = None,
    elite: int = 2,
    sigma0: float = 1.0,
    fitness_noise: float = 0.0,
) -> TruncationES | CMAES:
    """A fresh strategy: ``"cmaes"``'s :class:`CMAES` (its first mean ``start``), else the
    paper's :class:`TruncationES` (its whole first generation ``start``, tiled; ``elite``
    kept as they are each generation).

    Args:
        controller: the kind of the genomes.
        algorithm: ``"paper"`` or ``"cmaes"``.
        population: individuals a generation.
        rng: the strategy's only source of randomness.
        start: (G,) a genome to start from, or None for the kind's initial population.
        elite: truncation only: the best kept unchanged.
        sigma0: CMA-ES only: the first step size, in units of a gene's range.
        fitness_noise: the ranking noise's magnitude (``TruncationES``'s, ``CMAES``'s).
    """
    if algorithm == "cmaes":
        return CMAES(controller, population=population, rng=rng, sigma0=sigma0,
                     fitness_noise=fitness_noise, mean=start)
    return TruncationES(controller, population=population, elite=elite, rng=rng,
                        fitness_noise=fitness_noise,
                        initial=None if start is None else np.tile(start, (population, 1)))


def strategy_from_state(
    controller: Controller, state: State, population: int | None = None
) -> TruncationES | CMAES:
    """Rebuild whichever strategy wrote ``state``.

    Args:
        controller: the kind of the genomes (as when the state was written).
        state: a :meth:`~TruncationES.state_dict` (of either strategy), perhaps read back.
        population: the individuals a generation the state must hold, checked before
            anything is allocated; None takes the state's.

    Raises:
        KeyError: a field is missing.
        ValueError: the state is not one the strategy could have written (naming the field).
    """
    algorithm = state_scalar(state, "algorithm", str) if "algorithm" in state else None
    if algorithm not in STRATEGIES:
        raise ValueError(f"unknown algorithm {algorithm!r} in state")
    held = state_scalar(state, "population_size", int)
    if population is not None and held != population:
        raise ValueError(f"population_size: the state holds {held} individuals, the run "
                         f"{population}")
    return STRATEGIES[algorithm].from_state_dict(controller, state)


def _to_json(value: Any) -> Any:
    """Generator states hold ints, strings and small arrays; arrays become tagged lists."""
    if isinstance(value, dict):
        return {k: _to_json(v) for k, v in value.items()}
    if isinstance(value, np.ndarray):
        return {"__array__": value.tolist(), "dtype": value.dtype.str}
    if isinstance(value, np.integer):
        return int(value)
    return value


def _from_json(value: Any) -> Any:
    if isinstance(value, dict):
        if set(value) == {"__array__", "dtype"}:
            return np.asarray(value["__array__"], dtype=np.dtype(value["dtype"]))
        return {k: _from_json(v) for k, v in value.items()}
    return value


def save_state(state: State, path: str | os.PathLike[str]) -> Path:
    """Write a strategy state to ``path`` (an ``.npz`` file) atomically.

    Arrays and scalars become npz entries; nested dicts (the generator state) are stored as
    one JSON string. Nothing needs pickle to be read back.
    """
    target = Path(path)
    arrays: dict[str, NDArray[Any]] = {}
    nested: dict[str, Any] = {}
    for key, value in state.items():
        if isinstance(value, dict):
            nested[key] = _to_json(value)
        else:
            arrays[key] = np.asarray(value)
    arrays["__json__"] = np.asarray(json.dumps(nested))
    # The archive is built in memory, then written: interrupted (Ctrl-C) while building it,
    # numpy's half-made zip file is never left open on a closed file.
    buf = io.BytesIO()
    np.savez(buf, **arrays)  # type: ignore[arg-type]
    return write_atomic(target, lambda f: f.write(buf.getvalue()), binary=True)


def load_state(path: str | os.PathLike[str]) -> State:
    """Read a state written by :func:`save_state` (no pickle).

    Raises:
        OSError: the file cannot be read.
        ValueError: it is not such a state (damaged, or another kind of file).
        KeyError: a field is missing.
    """
    state: State = dict(read_npz(path))
    try:
        nested = json.loads(str(state.pop("__json__")))
    except (ValueError, RecursionError):
        raise ValueError("__json__: not readable JSON") from None
    if not isinstance(nested, dict):
        raise ValueError("__json__: not a JSON object")
    for key in ("algorithm", "kind"):
        state[key] = str(state[key])
    state.update({k: _from_json(v) for k, v in nested.items()})
    return state
