"""The batched controller interface (a population axis) and :class:`Driver`, one saved individual.

A :class:`Controller` describes one kind of driver for a whole population at once. Its genomes
are a float64 array ``(n, G)``, one row per individual (integer-valued genes, such as action
sequences, are stored as exact float64 integers). Evaluation maps every car of a batch to the
individual that drives it: ``individual (N,)`` holds a row index into the genomes for each of
the N cars, so one call drives all trials of all individuals (``N = n * trials``).

Observations follow the arena's contract (:class:`Observation`): arrays over the N cars of the
batch. Actions are ``(N,)`` int64 in 0..8, ``drive * 3 + steer`` with drive 0 backward,
1 neutral, 2 forward and steer 0 left, 1 centre, 2 right (``rules.md``).
"""

from __future__ import annotations

import dataclasses
import functools
import sys
import typing
from abc import ABC, abstractmethod
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any, ClassVar, Protocol, TypeGuard

import numpy as np
from numpy.typing import NDArray

from arena.params import whole_number
from arena.programs import BoundProgram, PolicyProgram
from tracks.schema import short_repr

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
if TYPE_CHECKING:
    import torch

    #: Genomes as a numpy array or a torch tensor, ``(n, G)``.
    Genomes = FloatArray | torch.Tensor
else:
    # torch is imported where a tensor is made (it takes seconds): nothing else needs it.
    Genomes = Any


# The bounds of a controller's options, so that a driver or tournament file from others
# cannot ask for a genome that does not fit in memory (the paper's are 5 to 7 hidden neurons,
# 3 wall sensors, 500 steps and a mutation of 0.1).
#: The most hidden neurons of a network.
MAX_HIDDEN = 1000
#: The most wall sensors of a sensor-based driver.
MAX_WALL_SENSORS = 100
#: The longest action sequence or open-loop horizon, steps.
MAX_HORIZON = 1_000_000
#: The largest mutation step, in units of a (normalised) gene.
MAX_SIGMA = 1000.0


def check_option(kind: str, name: str, value: float, low: float, high: float) -> None:
    """Refuse option ``name`` of controller ``kind`` outside ``[low, high]`` (NaN too).

    Raises:
        ValueError: ``KIND: NAME must lie in LOW..HIGH, got VALUE``.
    """
    if not low <= value <= high:
        span = "..".join(f"{b:g}" if isinstance(b, float) else str(b) for b in (low, high))
        raise ValueError(f"{kind}: {name} must lie in {span}, got {short_repr(value)}")


@functools.cache
def _field_types(params_cls: Any) -> tuple[tuple[str, Any], ...]:
    """(name, type) of each field of a parameter dataclass, resolved once per class
    (``typing.get_type_hints`` compiles every annotation, about 0.6 ms a class)."""
    hints = typing.get_type_hints(params_cls)
    return tuple((f.name, hints[f.name]) for f in dataclasses.fields(params_cls))


def plain_scalar(value: Any, expected: type) -> Any:
    """``value`` as the Python ``bool``, ``int`` or ``float`` that ``expected`` is, numpy
    scalars converted (``np.int64(6)`` -> ``6``); an int is a float too, a bool no number.

    Raises:
        TypeError: ``value`` is not such a scalar.
        OverflowError: an int beyond float64's range, for a float.
    """
    number = isinstance(value, int | np.integer) and not isinstance(value, bool | np.bool_)
    ok = {bool: isinstance(value, bool | np.bool_), int: number,
          float: number or isinstance(value, float | np.floating)}.get(expected)
    if ok is None:  # pragma: no cover - the callers' fields are bool, int or float
        raise TypeError(f"unsupported type {expected}")
    if not ok:
        raise TypeError(f"not a {expected.__name__}")
    return expected(value)


def _typed(kind: str, name: str, expected: Any, value: Any) -> Any:
    """``value`` as the field type ``expected`` (bool, int or float) wants it
    (:func:`plain_scalar`), or a one-line error naming the kind and the option."""
    try:
        return plain_scalar(value, expected)
    except TypeError:
        raise ValueError(f"{kind}: option {name} must be {expected.__name__}, got "
                         f"{short_repr(value)}") from None
    except OverflowError:
        raise ValueError(f"{kind}: option {name} is beyond float64's range") from None


def check_params(kind: str, params: Any) -> None:
    """Check every field of a frozen parameter dataclass against its type, in place: what
    its ``__post_init__`` calls first, so ``SensorDriverParams(hidden=5.5)`` is refused as
    ``make_controller("sensor", hidden=5.5)`` is, and ``hidden=np.int64(6)`` is stored as the
    Python int 6 (a driver file holds plain JSON).

    Raises:
        ValueError: ``KIND: option NAME must be int, got 5.5`` (or bool, or float).
    """
    params_cls: Any = type(params)
    for name, expected in _field_types(params_cls):
        value = getattr(params, name)
        object.__setattr__(params, name, _typed(kind, name, expected, value))


class Observation(Protocol):
    """What the arena's sensors return for N cars (read-only attributes, numpy arrays)."""

    @property
    def speed(self) -> NDArray[Any]:
        """(N,) speed |v|, units per step."""

    @property
    def wall(self) -> NDArray[Any]:
        """(N, S) wall sensor values, each 0 or 1/k for k = 1..11."""

    @property
    def aim(self) -> NDArray[Any]:
        """(N,) signed angle heading -> next checkpoint, radians, negative = to the left."""

    @property
    def newtonian(self) -> NDArray[Any]:
        """(N, 7) bias, x, y, vx, vy, speed, heading, each scaled to [-10, 10]."""

    @property
    def opponents(self) -> NDArray[Any]:
        """(N, M, 3) opponent sensor values (zeros in time trials)."""

    @property
    def step(self) -> NDArray[Any]:
        """(N,) integer steps since reset."""

    @property
    def x(self) -> NDArray[Any]:
        """(N,) position x, units."""

    @property
    def y(self) -> NDArray[Any]:
        """(N,) position y, units (screen convention: y grows down)."""

    @property
    def heading(self) -> NDArray[Any]:
        """(N,) heading, radians, 0 = +x, pi/2 = +y (down the screen)."""

    @property
    def vx(self) -> NDArray[Any]:
        """(N,) velocity x, units per step."""

    @property
    def vy(self) -> NDArray[Any]:
        """(N,) velocity y, units per step."""


class Policy(Protocol):
    """A population bound to the cars of one batch: call :meth:`act` once per step."""

    def act(self, obs: Observation) -> IntArray:
        """Actions ``(N,)`` int64 in 0..8 for the N cars of ``obs``.

        A driver of S wall sensors reads the first S columns of ``obs.wall`` (an observation
        of more, as a wider env gives, passes; of fewer is refused), and an opponent it
        senses that ``obs.opponents`` lacks reads as zeros (none near).
        """


def is_tensor(value: object) -> TypeGuard[torch.Tensor]:
    """Whether ``value`` is a torch tensor (without importing torch: where it is not imported
    yet, nothing can be one)."""
    torch = sys.modules.get("torch")
    return torch is not None and isinstance(value, torch.Tensor)


def as_numpy(genomes: Genomes) -> FloatArray:
    """Genomes as a float64 numpy array (a view where possible)."""
    if is_tensor(genomes):
        import torch

        return genomes.detach().cpu().to(torch.float64).numpy()
    return np.asarray(genomes, dtype=np.float64)


def as_torch(genomes: Genomes) -> torch.Tensor:
    """Genomes as a float64 torch tensor (sharing memory with a numpy input where possible)."""
    import torch

    if isinstance(genomes, torch.Tensor):
        return genomes.detach().to(torch.float64)
    array = np.ascontiguousarray(genomes, dtype=np.float64)
    if not array.flags.writeable:
        array = array.copy()  # torch cannot share read-only memory
    return torch.from_numpy(array)


class Controller(ABC):
    """One kind of controller over a population of flat float64 genomes ``(n, G)``.

    Subclasses set :attr:`kind` (the registry name) and keep their frozen parameter dataclass in
    :attr:`params`; ``type(c)(c.params)`` rebuilds an equal controller.
    """

    kind: ClassVar[str]
    """Registry and command-line name of the kind."""
    integer_genome: ClassVar[bool] = False
    """True when the genes are integers (real-valued optimisers such as CMA-ES do not apply)."""
    params: Any
    """The kind's frozen parameter dataclass."""

    @property
    @abstractmethod
    def genome_size(self) -> int:
        """G, the number of genes of one individual."""

    @property
    def n_wall_sensors(self) -> int:
        """S, the number of wall sensors each individual carries (0 for kinds without)."""
        return 0

    def options(self) -> dict[str, Any]:
        """The parameters as a JSON-ready dict (field name -> value)."""
        return dataclasses.asdict(self.params)

    def initial_population(self, n: int, rng: np.random.Generator) -> FloatArray:
        """The generation-0 population ``(n, G)``; the paper's kinds start from zeros.

        Args:
            n: number of individuals, a whole number >= 0 (else a ValueError).
            rng: unused by the paper's kinds (all individuals start equal); kept for kinds
                with random initialisation.
        """
        del rng
        n = whole_number(n, "n")  # 2.5 or -1 would reach numpy as a TypeError
        return np.zeros((n, self.genome_size), dtype=np.float64)

    @abstractmethod
    def mutate(self, genomes: Genomes, rng: np.random.Generator) -> FloatArray:
        """The kind's mutation operator applied to every row; returns new genomes ``(n, G)``."""

    @abstractmethod
    def gene_scale(self) -> FloatArray:
        """(G,) typical step of each gene: the gaussian mutation's standard deviation, 0 for a
        frozen gene. Real-valued optimisers search in these units."""

    def clip(self, genomes: Genomes) -> FloatArray:
        """Genomes ``(n, G)`` moved into their legal ranges (a copy)."""
        return as_numpy(genomes).copy()

    def sensor_spec(self, genomes: Genomes) -> tuple[FloatArray, FloatArray]:
        """Wall sensors of each individual, for the simulation to compute ``obs.wall``.

        Returns:
            angles ``(n, S)`` radians from the heading in [-pi/2, pi/2], negative = left, and
            reaches ``(n, S)`` in units; S = 0 for kinds without wall sensors.
        """
        n = as_numpy(genomes).shape[0]
        empty = np.zeros((n, 0), dtype=np.float64)
        return empty, empty.copy()

    @abstractmethod
    def program(self, genomes: Genomes) -> PolicyProgram:
        """The population ``(n, G)`` as a driver program that the compiled core runs itself
        (:mod:`arena.programs`): row k of its tables is individual k."""

    def bind(self, genomes: Genomes, individual: NDArray[Any]) -> Policy:
        """Bind genomes ``(n, G)`` to cars: car i is driven by row ``individual[i]``.

        Work that does not change from step to step (the program's tables) is done here once;
        the returned policy's ``act`` then runs once per step.
        """
        _, ind = self._check(genomes, individual)
        return BoundProgram(self.program(genomes), ind)

    def act(self, genomes: Genomes, individual: NDArray[Any], obs: Observation) -> IntArray:
        """Actions ``(N,)`` int64 for N cars; car i is driven by genome row ``individual[i]``."""
        return self.bind(genomes, individual).act(obs)

    def genomes_array(self, genomes: Genomes) -> FloatArray:
        """``genomes`` (a numpy array, a tensor or nested lists) as a float64 array ``(n, G)``
        (a view where possible, :func:`as_numpy`).

        Raises:
            ValueError: another shape: ``KIND: genomes must have shape (n, G), got SHAPE``.
        """
        array = as_numpy(genomes)
        if array.ndim != 2 or array.shape[1] != self.genome_size:
            raise ValueError(f"{self.kind}: genomes must have shape (n, {self.genome_size}), "
                             f"got {array.shape}")
        return array

    def _check(self, genomes: Genomes, individual: NDArray[Any]) -> tuple[int, IntArray]:
        """Validate shapes; returns (n, individual as int64)."""
        shape = self.genomes_array(genomes).shape
        ind = np.asarray(individual, dtype=np.int64).reshape(-1)
        if ind.size and (ind.min() < 0 or ind.max() >= shape[0]):
            raise ValueError(f"{self.kind}: individual indices must lie in 0..{shape[0] - 1}")
        return shape[0], ind


#: Expected number of dimensions of each observation field for a batch of cars.
_FIELD_NDIM = {
    "speed": 1,
    "wall": 2,
    "aim": 1,
    "newtonian": 2,
    "opponents": 3,
    "step": 1,
    "x": 1,
    "y": 1,
    "heading": 1,
    "vx": 1,
    "vy": 1,
}


class _CheckedFields:
    """An observation (attributes or a mapping) whose fields are checked as a driver reads
    them: numbers and, for ``one_car``, one car with or without the car axis (seen as a batch
    of one). The program checks a batch's shapes, and that every value is finite, itself."""

    def __init__(self, source: Any, one_car: bool) -> None:
        self._source = source
        self._one_car = one_car

    def __getattr__(self, name: str) -> NDArray[Any]:
        if name not in _FIELD_NDIM:
            raise AttributeError(name)
        src = self._source
        try:
            value = src[name] if isinstance(src, Mapping) else getattr(src, name)
        except (KeyError, AttributeError):
            raise ValueError(f"observation: the field {name!r} is missing (an observation has "
                             f"{', '.join(_FIELD_NDIM)}; a driver reads speed, which counts the "
                             "cars, and those of the others it needs)"
                             ) from None
        arr = np.asarray(value)
        if self._one_car:
            if arr.ndim == _FIELD_NDIM[name] - 1:
                arr = arr[None]
            if arr.ndim != _FIELD_NDIM[name] or arr.shape[0] != 1:
                raise ValueError(f"observation field {name!r} has shape {arr.shape}: not one car")
        if arr.dtype.kind not in "iuf":
            raise ValueError(f"observation field {name!r} holds {arr.dtype} values, not numbers")
        if name == "step" and not (np.all(arr >= 0) and np.all(arr == np.floor(arr))):
            raise ValueError(f"observation field 'step' holds {arr.reshape(-1).tolist()[:4]}: "
                             "steps are whole numbers from 0")
        return arr


class Driver:
    """One saved individual driving one car (or every car of a batch) on its own.

    Args:
        controller: the kind and its parameters.
        genome: ``(G,)`` the individual's genes.
        meta: where and how it was trained (for example track, regime, fitness, seed).

    Raises:
        ValueError: the genome has the wrong number of genes, or a NaN or infinite one.
    """

    def __init__(
        self,
        controller: Controller,
        genome: NDArray[Any],
        meta: Mapping[str, Any] | None = None,
    ) -> None:
        flat = np.array(genome, dtype=np.float64).reshape(-1)
        if flat.size != controller.genome_size:
            raise ValueError(
                f"{controller.kind}: genome has {flat.size} genes, expected "
                f"{controller.genome_size}"
            )
        bad = np.flatnonzero(~np.isfinite(flat))
        if bad.size:
            raise ValueError(f"{controller.kind}: genome: gene {int(bad[0])} is NaN or infinite")
        flat.setflags(write=False)
        self.controller = controller
        self.genome = flat
        self.meta: dict[str, Any] = dict(meta or {})
        angles, reaches = controller.sensor_spec(flat[None])
        self._angles = angles[0]
        self._reaches = reaches[0]

    def __repr__(self) -> str:
        """``Driver(sensor, 46 genes, 3 wall sensors, meta: track, fitness)``."""
        parts = [self.kind, f"{self.genome.size} genes"]
        if self._angles.size:
            parts.append(f"{self._angles.size} wall sensors")
        if self.meta:
            parts.append("meta: " + ", ".join(map(str, list(self.meta)[:6]))
                         + (", ..." if len(self.meta) > 6 else ""))
        return f"Driver({', '.join(parts)})"

    @property
    def kind(self) -> str:
        """The controller kind's registry name."""
        return self.controller.kind

    @property
    def sensor_angles(self) -> FloatArray:
        """(S,) wall sensor angles, radians from the heading, negative = left."""
        return self._angles.copy()

    @property
    def sensor_reaches(self) -> FloatArray:
        """(S,) wall sensor reaches, units."""
        return self._reaches.copy()

    def act_batch(self, obs: Observation) -> IntArray:
        """Actions ``(N,)`` int64 for N cars all driven by this driver.

        Args:
            obs: the N cars' observation (an :class:`Observation`, or any object or mapping
                with its fields, each with the leading car axis).

        Raises:
            ValueError: a field the driver reads is missing, of the wrong shape, not numbers,
                or holds a NaN or infinite value.
        """
        return self._act_checked(_CheckedFields(obs, one_car=False))

    def _act_checked(self, obs: _CheckedFields) -> IntArray:
        n_cars = obs.speed.shape[0]
        individual = np.zeros(n_cars, dtype=np.int64)
        return self.controller.act(self.genome[None], individual, obs)

    def act(self, obs: Any) -> int:
        """The action (0..8) for one car.

        Args:
            obs: one car's observation: an object with the :class:`Observation` attributes or a
                mapping with those keys, each with or without the leading car axis of length 1
                (its wall sensors read as :meth:`Policy.act` reads them: the first S).
        """
        if isinstance(obs, np.ndarray) or is_tensor(obs):
            raise TypeError(
                "Driver.act takes an observation with named fields (an object or a mapping), "
                "not a flat vector: in arena.parallel_env, give it env.observation_for(agent)"
            )
        return int(self._act_checked(_CheckedFields(obs, one_car=True))[0])

    def to_torch(self) -> torch.nn.Module:
        """The network as a plain ``torch.nn.Module`` from the input vector ``(..., I)`` to the
        two tanh outputs ``(..., 2)`` (drive, steer), for neural kinds, in float64 as the core
        computes it: the env's float32 observation goes in as
        ``torch.from_numpy(obs).double()``.

        Raises:
            TypeError: the kind is not a neural network.
        """
        to_module = getattr(self.controller, "to_module", None)
        if to_module is None:
            raise TypeError(f"{self.kind} drivers are not neural networks")
        module: torch.nn.Module = to_module(self.genome)
        return module
