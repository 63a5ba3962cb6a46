"""Progress, laps, finishing and ranks, in both scoring modes (``rules.md``, "Scoring").

Computed from the new positions after the physics of a step, per car, by the compiled helpers
of :mod:`arena.kernels` (which :func:`arena.sim.step` calls directly).

``paper`` (the paper's aim points, section 2.2): the next aim point counts as reached when the
car's centre is within ``checkpoint_radius`` of it; then ``checkpoints_passed`` grows by one and
the one after becomes due. ``progress = passed + clip(1 - d(car, next) / d(ref, next), 0, 1)``
with straight-line distances, ``ref`` the previous aim point (the car's start for the first
leg). Getting closer to an aim point through a wall counts, so a partial analogue of the
glitch of section 7.2 is kept (``rules.md``, "Scoring").

``gates`` (the default): the car's position along the reference line is the track's
``track_position`` (the geodesically nearest point of the line), unwrapped step by step into
``arc``. ``progress`` maps ``arc`` piecewise linearly through the knots (start -> 0,
``checkpoint_arc[0]`` -> 1, ..., ``checkpoint_arc[C-1]`` = lap length -> C, then C more per
lap). Reversing lowers ``arc`` and so progress; ``checkpoints_passed = max(floor(progress), 0)``.

Both: ``laps = checkpoints_passed // C``; a car finishes when ``laps`` reaches its race's laps
(never for 0), once. :func:`ranks` orders the cars of each race.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from arena import kernels
from arena.state import id_array

if TYPE_CHECKING:
    from arena.state import CarState, World

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


def score_args(world: World) -> tuple[Any, ...]:
    """The world's scoring arrays as the scoring kernels take them, built once per world.

    ``(track_position, grid_w, planes, plane, car_grid_base, car_grid_max, car_inv_cell,
    aim_x, aim_y, checkpoint_arc, Cmax, car_cp_base, car_radius, car_n_checkpoints,
    car_lap_length, car_inv_lap)``: ``planes`` grids of ``plane`` values a track
    (:attr:`World.track_planes`); a car's knots (:attr:`World.car_knots`) are 0 and its
    track's ``checkpoint_arc``, read from the latter.
    """
    return world.derived("score_args", lambda: (
        kernels.frozen(world.track_position, np.float32),
        int(world.grid_shape[1]),
        int(world.track_planes),
        int(world.grid_shape[0] * world.grid_shape[1]),
        kernels.frozen(world.car_grid_base, np.int64),
        kernels.frozen(world.car_grid_max, np.int64),
        kernels.frozen(world.car_inv_cell, np.float64),
        kernels.frozen(world.aim_x, np.float64),
        kernels.frozen(world.aim_y, np.float64),
        kernels.frozen(world.checkpoint_arc, np.float64),
        int(world.car_knots.shape[0] - 1),
        kernels.frozen(world.car_cp_base, np.int64),
        kernels.frozen(world.car_radius, np.float64),
        kernels.frozen(world.car_n_checkpoints, np.int64),
        kernels.frozen(world.car_lap_length, np.float64),
        kernels.frozen(world.car_inv_lap, np.float64),
    ))


#: Entries of :func:`score_args` that hold one value (a row for car_grid_max) per car.
_PER_CAR = (4, 5, 6, 11, 12, 13, 14, 15)


def _score_args_for(world: World, n: int) -> tuple[Any, ...]:
    """:func:`score_args` for n cars: a world of one car stands for each of n (broadcast)."""
    args = score_args(world)
    if n == world.n_cars:
        return args
    if world.n_cars != 1:
        raise ValueError(f"arrays of {n} cars do not fit a world of {world.n_cars}")
    out = list(args)
    for i in _PER_CAR:
        out[i] = kernels.frozen(np.repeat(args[i], n, axis=0), args[i].dtype)
    return tuple(out)


_NO_FLOATS = np.zeros(0)
_NO_INTS = np.zeros(0, dtype=np.int64)


def _score(
    world: World,
    what: int,
    *,
    x: FloatArray = _NO_FLOATS,
    y: FloatArray = _NO_FLOATS,
    arc: FloatArray = _NO_FLOATS,
    start_arc: FloatArray = _NO_FLOATS,
    next_checkpoint: IntArray = _NO_INTS,
    passed: IntArray = _NO_INTS,
    start_x: FloatArray = _NO_FLOATS,
    start_y: FloatArray = _NO_FLOATS,
) -> tuple[FloatArray, IntArray]:
    """Run one stage of :func:`arena.kernels.scoring_kernel` over every car."""
    floats = [
        np.ascontiguousarray(a, dtype=np.float64) for a in (x, y, arc, start_arc, start_x, start_y)
    ]
    ints = [np.ascontiguousarray(a, dtype=np.int64) for a in (next_checkpoint, passed)]
    n = max(a.shape[0] for a in (*floats, *ints))
    # Inputs of one car stand for every car, as numpy would broadcast them.
    floats = [_widen(a, n) for a in floats]
    ints = [_widen(a, n) for a in ints]
    out_f = np.empty((2, n))
    out_i = np.empty((2, n), dtype=np.int64)
    kernels.scoring_kernel(
        *_score_args_for(world, n), what, *floats[:4], *ints, *floats[4:], out_f, out_i
    )
    return out_f, out_i


def _widen(a: NDArray[Any], n: int) -> NDArray[Any]:
    """``a`` (1,) repeated to (n,); other arrays as they are."""
    return np.ascontiguousarray(np.broadcast_to(a, (n,))) if 0 < a.shape[0] < n else a


def paper_progress(
    world: World,
    x: FloatArray,
    y: FloatArray,
    next_checkpoint: IntArray,
    checkpoints_passed: IntArray,
    start_x: FloatArray,
    start_y: FloatArray,
) -> tuple[IntArray, IntArray, FloatArray]:
    """The paper's aim-point scoring after a move.

    Args:
        world: the world (aim points and radius of each car's track).
        x, y: (N,) car centres, units.
        next_checkpoint, checkpoints_passed: (N,) before the move.
        start_x, start_y: (N,) start positions (the reference of the first leg).

    Returns:
        next_checkpoint, checkpoints_passed, progress (N,) after the move.
    """
    out_f, out_i = _score(
        world,
        kernels.SCORE_PAPER,
        x=x,
        y=y,
        next_checkpoint=next_checkpoint,
        passed=checkpoints_passed,
        start_x=start_x,
        start_y=start_y,
    )
    return out_i[0], out_i[1], out_f[1]


def track_position(world: World, x: FloatArray, y: FloatArray, plane: int = 0) -> FloatArray:
    """(N,) ``track_position`` of the grid cell containing each car centre (NaN in a wall),
    or with ``plane`` p >= 1 that of grid p - 1 of ``track_position_alt`` (NaN where it holds
    none, and for p >= :attr:`World.track_planes`)."""
    if plane < 0:
        raise ValueError(f"plane: must be >= 0, got {plane}")
    x, y = kernels.frozen(x, np.float64), kernels.frozen(y, np.float64)  # one array type
    out = np.empty(x.shape[0])
    if plane >= world.track_planes:
        out.fill(np.nan)
        return out
    kernels.track_position_kernel(*_score_args_for(world, x.shape[0])[:7], plane, x, y, out)
    if plane > 0:
        out[out < 0.0] = np.nan  # the world's -1: a cell without another pass
    return out


def start_position(world: World, x: FloatArray, y: FloatArray, heading: FloatArray
                   ) -> FloatArray:
    """(N,) the track positions of cars placed at (x, y) facing ``heading`` (rad) to start a
    race (NaN in a wall): where the race line passes by a car's cell more than once, the pass
    chosen as :func:`tracks.compiled.start_position` chooses it (on the way to checkpoint 0,
    running the way the car faces)."""
    s = track_position(world, x, y)
    if world.track_planes == 1:
        return s
    from tracks.compiled import start_position as choose

    others = np.stack([track_position(world, x, y, p) for p in range(1, world.track_planes)])
    for i in np.flatnonzero(np.isfinite(others).any(axis=0) & np.isfinite(s)):
        t = world.tracks[int(world.track_id[i])]
        s[i] = choose([s[i], *others[:, i]], float(heading[i]), t.checkpoint_arc,
                      t.reference_line, t.reference_arc, t.lap_length)
    return s


def unwrap_start(world: World, s: FloatArray) -> FloatArray:
    """(N,) start arcs, units: the track positions ``s`` (N,) of the cars' starts, unwrapped so
    that checkpoint 0 is the first one due.

    A position before checkpoint 0 stays; one past the second-to-last checkpoint (a grid
    behind the finish line) becomes negative; anywhere else it counts a lap back, so the car
    still has to reach checkpoint 0 first.
    """
    return np.where(s < world.car_knots[1], s, s - world.car_lap_length)


def advance_arc(world: World, arc: FloatArray, x: FloatArray, y: FloatArray) -> FloatArray:
    """Unwrapped reference-line position after a move (a step moves far less than half a lap):
    of the cell's track positions (its other passes' too), the one nearest along the line.

    Args:
        world: the world.
        arc: (N,) unwrapped position before the move, units.
        x, y: (N,) car centres after the move.
    """
    return _score(world, kernels.SCORE_ARC, x=x, y=y, arc=arc)[0][0]


def gates_progress(world: World, arc: FloatArray, start_arc: FloatArray) -> FloatArray:
    """(N,) progress of unwrapped arcs, with each car's start arc as progress 0.

    The first leg runs linearly from the start (0) to checkpoint 0 (1); past it, every leg
    between two checkpoints counts 1; behind the start, legs count back from 0.
    """
    return _score(world, kernels.SCORE_PROGRESS, arc=arc, start_arc=start_arc)[0][1]


def ranks(state: CarState, race_id: NDArray[np.integer] | None = None) -> IntArray:
    """(N,) rank of each car within its race (1 = best), competition ranking (1, 1, 3).

    Cars that finished come first, by the step they finished on; the others follow by
    progress, highest first. Equal finish steps, or equal progress, tie.

    Args:
        state: the cars (``finished``, ``finish_step``, ``progress`` are read).
        race_id: (N,) race of each car; default: all in one race.
    """
    n = state.progress.shape[0]
    rid = np.zeros(n, np.int64) if race_id is None else id_array(race_id, "race_id", n)
    out = np.empty(n, dtype=np.int64)
    kernels.ranks_kernel(
        np.ascontiguousarray(state.finished, dtype=np.bool_),
        np.ascontiguousarray(state.finish_step, dtype=np.int64),
        np.ascontiguousarray(state.progress, dtype=np.float64),
        np.ascontiguousarray(rid),
        out,
    )
    return out
