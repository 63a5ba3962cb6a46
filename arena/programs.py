"""Driver programs: controllers as plain data that the compiled core runs itself.

A :class:`PolicyProgram` describes how n individuals choose their actions (a tanh network over
named sensor inputs, an action sequence, or a force field; see "driver programs" in
:mod:`arena.kernels`) with nothing but arrays, so the core runs it without calling back into
Python:

* :func:`program_actions` gives the actions of N cars from an observation, one step at a time
  (the policies of :mod:`agents` use it);
* :func:`drive` drives every car for many steps in one compiled call, the cars of a time
  trial, or the races, spread over numba's threads. It gives, bit for bit, the state that a
  loop of :func:`arena.observe`, :func:`program_actions` and :func:`arena.step` gives.

Car ``i`` of a batch is driven by row ``individual[i]`` of the program's tables.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from typing import Any

import numba
import numpy as np
from numpy.typing import NDArray

from arena import kernels
from arena.kernels import (
    KIND_FIELD,
    KIND_MLP,
    KIND_SEQUENCE,
    SOURCE_NEWTONIAN,
    SOURCE_OPPONENT,
    SOURCE_STEP,
    SOURCE_WALL,
)
from arena.params import whole_number
from arena.sensors import check_sensors, sensor_args
from arena.sim import state_from_rows, step_args
from arena.state import CarState, World, check_state

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: Fewest cars (time trials) or races a thread of :func:`drive` is given.
MIN_TASKS_PER_THREAD = 8

_EMPTY_F = np.zeros(0)
_EMPTY_F2 = np.zeros((0, 0))
_EMPTY_F3 = np.zeros((0, 0, 3))
_EMPTY_I = np.zeros(0, np.int64)


def _unused(shape: tuple[int, ...], dtype: Any) -> NDArray[Any]:
    """A read-only array of zeros for a field that a program kind does not use: read-only
    like the fields it does use, so that every kind hands the kernels the same array types
    and a second kind compiles nothing more (a minute a kernel on first use)."""
    return kernels.frozen(np.zeros(shape, dtype), dtype)


@dataclass(frozen=True, eq=False)
class PolicyProgram:
    """How n individuals drive, as arrays (each kind: "driver programs" in :mod:`arena.kernels`).

    Build one with :func:`mlp_program`, :func:`sequence_program` or :func:`field_program`.
    """

    kind: int
    """``KIND_MLP``, ``KIND_SEQUENCE`` or ``KIND_FIELD``."""
    header: IntArray
    """The kind's integers: ``[I, H, O, biases]``, ``[L]`` or ``[nx, ny]``."""
    sources: IntArray
    """(I, 2) the source (``SOURCE_*``) and argument of each network input; (0, 2) else."""
    scale: float
    """Steps per unit of the step input (networks), or the cell side in units (fields)."""
    weights: FloatArray
    """(n, G) float genes of each individual (network weights, field cells)."""
    table: IntArray
    """(n, L) actions of each individual (sequences); (n, 0) else."""
    reads: frozenset[str] = field(init=False, repr=False)
    """The observation fields :func:`program_actions` reads besides ``speed``."""

    def __post_init__(self) -> None:
        src = set(self.sources[:, 0].tolist())
        names = {SOURCE_WALL: "wall", kernels.SOURCE_AIM: "aim", SOURCE_NEWTONIAN: "newtonian",
                 SOURCE_OPPONENT: "opponents"}
        reads = {names[k] for k in src if k in names} if self.kind == KIND_MLP else set()
        if self.kind == KIND_SEQUENCE or SOURCE_STEP in src:
            reads.add("step")
        if self.kind == KIND_FIELD:
            reads.update(("x", "y", "heading"))
        object.__setattr__(self, "reads", frozenset(reads))

    @property
    def n_individuals(self) -> int:
        """n, the rows of the tables."""
        return int(self.weights.shape[0])

    @property
    def fields(self) -> tuple[Any, ...]:
        """``(kind, header, sources, scale, weights, table)``, as the kernels take them."""
        return (self.kind, self.header, self.sources, self.scale, self.weights, self.table)

    @functools.cached_property
    def n_wall_sensors(self) -> int:
        """Wall sensors the program reads (one more than the highest wall argument; computed
        once: every action of a step asks)."""
        walls = self.sources[self.sources[:, 0] == SOURCE_WALL, 1]
        return int(walls.max()) + 1 if walls.size else 0


def _frozen(a: NDArray[Any], dtype: Any, ndim: int, what: str) -> NDArray[Any]:
    """``a`` as a read-only C-contiguous array of the program's own (a copy: a caller editing
    its population in place afterwards leaves the program as it was; whether the caller's
    array is writable must not compile the kernels once more, :func:`arena.kernels.frozen`)."""
    array = kernels.frozen(np.array(a, dtype=dtype), dtype)
    if array.ndim != ndim:
        raise ValueError(f"program: {what} must have {ndim} dimensions, got {array.shape}")
    return array


def mlp_program(
    weights: NDArray[Any],
    n_inputs: int,
    n_hidden: int,
    sources: NDArray[Any],
    *,
    biases: bool = False,
    step_scale: float = 1.0,
) -> PolicyProgram:
    """A tanh MLP (one hidden layer, 2 outputs) over the inputs ``sources (I, 2)``.

    Args:
        weights: (n, >= size) flat weights in :mod:`agents.mlp`'s layout (extra genes
            ignored).
        n_inputs: I.
        n_hidden: H.
        sources: (I, 2) ``(SOURCE_*, argument)`` of each input.
        biases: whether the layout has bias genes.
        step_scale: the divisor of a ``SOURCE_STEP`` input (steps).
    """
    w = _frozen(weights, np.float64, 2, "weights")
    src = _frozen(sources, np.int64, 2, "sources")
    size = n_hidden * n_inputs + 2 * n_hidden + ((n_hidden + 2) if biases else 0)
    if src.shape != (n_inputs, 2) or w.shape[1] < size:
        raise ValueError(
            f"program: an MLP of {n_inputs} inputs and {n_hidden} hidden needs sources "
            f"({n_inputs}, 2) and >= {size} weights, got {src.shape} and {w.shape[1]}"
        )
    if np.any((src[:, 0] < 0) | (src[:, 0] > SOURCE_OPPONENT)) or np.any(src[:, 1] < 0):
        raise ValueError("program: unknown input source")
    newt = src[src[:, 0] == SOURCE_NEWTONIAN, 1]
    if newt.size and newt.max() > 6:
        raise ValueError("program: newtonian inputs are numbered 0..6")
    if np.any(src[:, 0] == SOURCE_STEP) and not step_scale > 0.0:
        raise ValueError("program: step_scale must be > 0")
    header = kernels.frozen(np.array([n_inputs, n_hidden, 2, int(biases)]), np.int64)
    return PolicyProgram(
        KIND_MLP, header, src, float(step_scale), w, _unused((w.shape[0], 0), np.int64)
    )


def sequence_program(actions: NDArray[Any]) -> PolicyProgram:
    """Action sequences ``actions (n, L)`` (ints 0..8): action ``actions[row, step]`` at each
    step, neutral after the last."""
    table = _frozen(actions, np.int64, 2, "actions")
    if table.size and (table.min() < 0 or table.max() > 8):
        raise ValueError("program: actions must be in 0..8")
    header = kernels.frozen(np.array([table.shape[1]]), np.int64)
    return PolicyProgram(
        KIND_SEQUENCE, header, _unused((0, 2), np.int64), 1.0,
        _unused((table.shape[0], 0), np.float64), table,
    )


def field_program(fields: NDArray[Any], nx: int, ny: int, cell: float) -> PolicyProgram:
    """Force fields ``fields (n, 2 nx ny)``: (preferred speed, preferred heading) of each
    square cell of side ``cell`` units, cell (ix, iy) at ``2 (iy nx + ix)``."""
    w = _frozen(fields, np.float64, 2, "fields")
    if nx < 1 or ny < 1 or not cell > 0.0 or w.shape[1] != 2 * nx * ny:
        raise ValueError(
            f"program: a field of {nx} x {ny} cells needs {2 * nx * ny} genes and a cell > 0, "
            f"got {w.shape[1]} and {cell}"
        )
    header = kernels.frozen(np.array([nx, ny]), np.int64)
    return PolicyProgram(
        KIND_FIELD, header, _unused((0, 2), np.int64), float(cell), w,
        _unused((w.shape[0], 0), np.int64),
    )


def _individual(program: PolicyProgram, individual: NDArray[Any], n_cars: int) -> IntArray:
    ind = kernels.frozen(individual, np.int64)
    if ind.shape != (n_cars,):
        raise ValueError(f"individual: expected shape ({n_cars},), got {ind.shape}")
    if n_cars and (ind.min() < 0 or ind.max() >= program.n_individuals):
        raise ValueError(
            f"individual: rows must be in 0..{program.n_individuals - 1}, got "
            f"{int(ind.min())}..{int(ind.max())}"
        )
    return ind


def _observed(obs: Any, name: str, shape: tuple[int, ...]) -> FloatArray:
    """``obs.<name>`` as float64, checked against ``shape`` (-1: any length) and to be
    finite."""
    a = np.ascontiguousarray(getattr(obs, name), dtype=np.float64)
    if a.ndim != len(shape) or any(s not in (-1, d) for s, d in zip(shape, a.shape, strict=True)):
        want = ", ".join("M" if s == -1 else str(s) for s in shape)
        raise ValueError(f"observation: {name} must be ({want}), got {a.shape}")
    if not np.isfinite(a).all():  # the kernels would decode a NaN as an action, without a word
        raise ValueError(f"observation: {name} holds a NaN or infinite value")
    return a


def program_actions(program: PolicyProgram, individual: NDArray[Any], obs: Any) -> IntArray:
    """Actions ``(N,)`` int64 of the N cars of ``obs``, car i driven by row ``individual[i]``.

    ``obs`` is any object with the attributes of :class:`arena.Observation` (numpy arrays
    over the cars); only the fields the program needs are read.

    Raises:
        ValueError: an observation field of the wrong shape or with a NaN or infinite value,
            or bad rows.
    """
    speed = _observed(obs, "speed", (-1,))
    return _actions(program, _individual(program, individual, speed.shape[0]), speed, obs)


class BoundProgram:
    """A program bound to the cars of a batch, rows checked once: car i is driven by row
    ``individual[i]``; :meth:`act` once per step."""

    def __init__(self, program: PolicyProgram, individual: NDArray[Any]) -> None:
        ind = np.array(individual, dtype=np.int64).reshape(-1)  # its own: the caller's may change
        self.program = program
        self.individual = _individual(program, ind, ind.shape[0])

    def act(self, obs: Any) -> IntArray:
        """Actions ``(N,)`` int64 for the N cars of ``obs`` (see :func:`program_actions`)."""
        speed = _observed(obs, "speed", (-1,))
        if speed.shape[0] != self.individual.shape[0]:
            raise ValueError(
                f"observation of {speed.shape[0]} cars for a program bound to "
                f"{self.individual.shape[0]}"
            )
        return _actions(self.program, self.individual, speed, obs)


def _actions(program: PolicyProgram, ind: IntArray, speed: FloatArray, obs: Any) -> IntArray:
    """:func:`program_actions` with checked rows ``ind`` and the cars' speeds."""
    n = speed.shape[0]
    reads = program.reads
    aim = step = x = y = heading = _EMPTY_F
    wall2, newt, opp = _EMPTY_F2, _EMPTY_F2, _EMPTY_F3
    if "wall" in reads:
        wall2 = _observed(obs, "wall", (n, -1))
        if wall2.shape[1] < program.n_wall_sensors:
            raise ValueError(
                f"observation: wall must be (N, {program.n_wall_sensors} or more: the first "
                f"are the driver's), got {wall2.shape}"
            )
    if "aim" in reads:
        aim = _observed(obs, "aim", (n,))
    if "newtonian" in reads:
        newt = _observed(obs, "newtonian", (n, 7))
    if "opponents" in reads:
        opp = _observed(obs, "opponents", (n, -1, 3))
    if "step" in reads:
        step = _observed(obs, "step", (n,))
    if "x" in reads:
        x, y, heading = (_observed(obs, f, (n,)) for f in ("x", "y", "heading"))
    out = np.empty(n, np.int64)
    kernels.actions_kernel(
        *program.fields,
        ind,
        speed,
        wall2,
        aim,
        newt,
        opp,
        step.astype(np.int64) if step.size else _EMPTY_I,
        x,
        y,
        heading,
        out,
    )
    return out


def race_units(world: World) -> tuple[IntArray, IntArray, IntArray]:
    """The races of a world as :func:`arena.kernels.races_kernel` takes them, built once.

    Returns:
        ``units (U, members)``: the cars of each race (the rows of ``World.race_groups``), then
        one row for each car alone, -1 beyond; ``pairs (P, 2)``: the world's pairs grouped
        by race, in their order within each race; ``pair_start (U + 1,)``: where each unit's
        pairs begin.
    """
    def build() -> tuple[IntArray, IntArray, IntArray]:
        groups = np.asarray(world.race_groups, dtype=np.int64)
        alone = np.flatnonzero(np.asarray(world.car_group) < 0)
        width = max(groups.shape[1] if groups.shape[0] else 1, 1)
        singles = np.full((alone.size, width), -1, np.int64)
        singles[:, 0] = alone
        units = np.ascontiguousarray(np.concatenate([groups.reshape(-1, width), singles]))
        pairs = np.asarray(world.pairs, dtype=np.int64).reshape(-1, 2)
        race = np.asarray(world.car_group, dtype=np.int64)[pairs[:, 0]]
        order = np.argsort(race, kind="stable")
        start = np.searchsorted(race[order], np.arange(units.shape[0] + 1))
        return (kernels.frozen(units, np.int64), kernels.frozen(pairs[order], np.int64),
                kernels.frozen(start, np.int64))

    return world.derived("race_units", build)


def trial_args(
    world: World,
    state: CarState,
    program: PolicyProgram,
    individual: NDArray[Any],
    wall_angles: NDArray[Any],
    wall_reaches: NDArray[Any],
    steps: int,
) -> tuple[tuple[Any, ...], tuple[Any, ...], tuple[Any, ...], tuple[Any, ...]]:
    """The arguments of the compiled trials and races (:func:`drive`), checked.

    Returns:
        ``common`` (the world's arrays and constants), ``drivers`` (the program's fields,
        each car's row, sensor angles and reaches, the steps), ``cars`` (the state's 16
        arrays of :func:`arena.kernels.trials_kernel`) and ``starts`` (start x, y, arc and
        the step number), in the kernels' order.

    Raises:
        ValueError: bad shapes, rows or steps; a state the world cannot drive
            (:func:`arena.state.check_state`).
    """
    check_state(world, state)
    n = state.n_cars
    steps = whole_number(steps, "drive: steps")
    ind = _individual(program, individual, n)
    angles = kernels.frozen(wall_angles, np.float64)
    reaches = kernels.frozen(wall_reaches, np.float64)
    if angles.ndim != 2 or angles.shape[0] != n or angles.shape != reaches.shape:
        raise ValueError(
            f"wall_angles, wall_reaches: expected equal shapes (N={n}, S), got "
            f"{angles.shape} and {reaches.shape}"
        )
    if angles.shape[1] < program.n_wall_sensors:
        raise ValueError(
            f"wall_angles: the program reads {program.n_wall_sensors} wall sensors, the cars "
            f"carry {angles.shape[1]}"
        )
    check_sensors(angles, reaches)
    core, sensors = step_args(world), sensor_args(world)
    common = (*core[:-2], core[-1], *sensors[1:5], sensors[9])
    drivers = (*program.fields, ind, angles, reaches, int(steps))
    cars = (
        state.x,
        state.y,
        state.vx,
        state.vy,
        state.heading,
        state.omega,
        state.next_checkpoint,
        state.checkpoints_passed,
        state.arc,
        state.progress,
        state.laps,
        state.finished,
        state.finish_step,
        state.wall_hits,
        state.car_hits,
        state.wall_contact,
    )
    starts = (state.start_x, state.start_y, state.start_arc, int(state.step))
    return common, drivers, cars, starts


def output_rows(n: int) -> tuple[FloatArray, IntArray, NDArray[np.bool_]]:
    """The compiled trials' and races' output blocks for n cars: float (8, n), int (7, n)
    and bool (3, n), rows ``arena.kernels.F_*``, ``I_*`` (and ``I_STEPS``) and ``B_*``."""
    return (np.empty((8, n)), np.empty((kernels.I_STEPS + 1, n), dtype=np.int64),
            np.empty((3, n), dtype=np.bool_))


def drive(
    world: World,
    state: CarState,
    program: PolicyProgram,
    individual: NDArray[Any],
    wall_angles: NDArray[Any],
    wall_reaches: NDArray[Any],
    steps: int,
    *,
    steps_out: NDArray[np.int64] | None = None,
) -> CarState:
    """``steps`` steps of every car, driven by ``program``, in one compiled call.

    Time trials (no pairs of cars that can touch) spread the cars over numba's threads
    (:func:`arena.kernels.trials_kernel`); races spread the races
    (:func:`arena.kernels.races_kernel`), each car seeing the opponents its program reads.

    Args:
        world: the world.
        state: the cars before the first step.
        program: the drivers.
        individual: (N,) the program row driving each car.
        wall_angles: (N, S) each car's wall sensor angles from the heading, rad.
        wall_reaches: (N, S) their reaches, units.
        steps: steps to run (>= 0).
        steps_out: (N,) int64, if given, filled with the steps each car was simulated:
            ``steps``, or fewer for a time-trial car that reached a fixed point (at rest, its
            action a function of its state alone), whose later steps would each leave it as
            it is and are skipped (:func:`arena.kernels.trial_car`).

    Returns:
        The cars after the last step (a new state), equal bit for bit to stepping
        :func:`arena.observe` (with the opponents the program reads),
        :func:`program_actions` and :func:`arena.step` ``steps`` times.

    Raises:
        ValueError: bad shapes, rows, steps or ``steps_out``, or wall sensors outside the forward
            half-plane or with reaches that are not finite numbers >= 0
            (:func:`arena.sensors.check_sensors`).
    """
    common, drivers, cars, starts = trial_args(world, state, program, individual,
                                               wall_angles, wall_reaches, steps)
    n = state.n_cars
    check_steps_out(steps_out, n)
    out_f, out_i, out_b = output_rows(n)
    units = race_units(world) if world.pairs.shape[0] else None
    # Threads take chunks of a few cars (or races) at a time, so that costly and cheap
    # drivers spread evenly (a static split gives one thread the costlier half of a
    # population whose rows are in order of fitness).
    # A batch of a few cars (or races) runs on one thread: waking the others costs more.
    tasks = n if units is None else units[0].shape[0]
    threads = numba.get_num_threads()
    numba.set_num_threads(max(1, min(threads, tasks // MIN_TASKS_PER_THREAD)))
    previous = numba.set_parallel_chunksize(max(1, tasks // (8 * numba.get_num_threads())))
    try:
        if units is not None:
            kernels.races_kernel(*common, *units, *drivers, *cars, state.car_contact, *starts,
                                 out_f, out_i, out_b)
        else:
            kernels.trials_kernel(*common, *drivers, *cars, *starts, out_f, out_i, out_b)
    finally:
        numba.set_parallel_chunksize(previous)
        numba.set_num_threads(threads)
    return trial_state(state, (out_f, out_i, out_b), steps, steps_out)


def trial_state(
    state: CarState,
    rows: tuple[NDArray[np.float64], NDArray[np.int64], NDArray[np.bool_]],
    steps: int,
    steps_out: NDArray[np.int64] | None,
) -> CarState:
    """The state ``steps`` steps after ``state``, read from a compiled trial's or race's
    output ``rows`` (:func:`output_rows`); ``steps_out`` (passed by :func:`check_steps_out`),
    if given, filled with each car's simulated steps (row ``I_STEPS``)."""
    out_f, out_i, out_b = rows
    if steps_out is not None:
        steps_out[:] = out_i[kernels.I_STEPS]
    return state_from_rows(state, out_f, out_i, out_b, state.step + int(steps))


def check_steps_out(steps_out: NDArray[np.int64] | None, n_cars: int) -> None:
    """``drive``'s ``steps_out``: None or an (N,) int64 array.

    Raises:
        ValueError: anything else.
    """
    if steps_out is not None and (not isinstance(steps_out, np.ndarray)
                                  or steps_out.dtype != np.int64
                                  or steps_out.shape != (n_cars,)):
        got = (f"{steps_out.dtype} {steps_out.shape}" if isinstance(steps_out, np.ndarray)
               else type(steps_out).__name__)
        raise ValueError(f"steps_out: expected an int64 array of shape ({n_cars},), got {got}")


__all__ = [
    "BoundProgram",
    "PolicyProgram",
    "check_steps_out",
    "drive",
    "field_program",
    "mlp_program",
    "output_rows",
    "program_actions",
    "race_units",
    "sequence_program",
    "trial_args",
    "trial_state",
]
