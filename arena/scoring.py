"""Progress, laps, finishing and ranks, in both scoring modes (``rules.md``, "Scoring").

Computed from the new positions after the physics of a step.

``paper`` (the paper's aim points, section 2.2): the next aim point counts as reached when the
car's centre is within ``checkpoint_radius`` of it; then ``checkpoints_passed`` grows by one and
the one after becomes due. ``progress = passed + clip(1 - d(car, next) / d(ref, next), 0, 1)``
with straight-line distances, ``ref`` the previous aim point (the car's start for the first
leg). The glitch of section 7.2 is kept: getting closer to an aim point through a wall counts.

``gates`` (the default): the car's position along the reference line is the track's
``track_position`` (the geodesically nearest point of the line), unwrapped step by step into
``arc``. ``progress`` maps ``arc`` piecewise linearly through the knots (start -> 0,
``checkpoint_arc[0]`` -> 1, ..., ``checkpoint_arc[C-1]`` = lap length -> C, then C more per
lap). Reversing lowers ``arc`` and so progress; ``checkpoints_passed = max(floor(progress), 0)``.

Both: ``laps = checkpoints_passed // C``; a car finishes when ``laps`` reaches its race's laps
(never for 0), once. :func:`ranks` orders the cars of each race.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    from arena.state import CarState, World

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]


def aim_point(world: World, next_checkpoint: IntArray) -> tuple[FloatArray, FloatArray]:
    """(N,) x and (N,) y of each car's due aim point, units."""
    at = world.car_cp_base + next_checkpoint
    return world.aim_x[at], world.aim_y[at]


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
    ax, ay = aim_point(world, next_checkpoint)
    reached = np.hypot(ax - x, ay - y) < world.car_radius
    passed = checkpoints_passed + reached
    nxt = np.where(reached, next_checkpoint + 1, next_checkpoint)
    nxt = np.where(nxt >= world.car_n_checkpoints, 0, nxt)
    ax, ay = aim_point(world, nxt)
    prev = nxt - 1
    prev = np.where(prev < 0, world.car_n_checkpoints - 1, prev)
    px, py = aim_point(world, prev)
    first = passed == 0
    rx = np.where(first, start_x, px)
    ry = np.where(first, start_y, py)
    d_car = np.hypot(ax - x, ay - y)
    d_ref = np.maximum(np.hypot(ax - rx, ay - ry), 1e-9)
    fraction = np.clip(1.0 - d_car / d_ref, 0.0, 1.0)
    return nxt, passed, passed + fraction


def track_position(world: World, x: FloatArray, y: FloatArray) -> FloatArray:
    """(N,) ``track_position`` of the grid cell containing each car centre (NaN in a wall)."""
    inv = world.car_inv_cell
    gmax = world.car_grid_max
    ix = np.clip((x * inv).astype(np.intp), 0, gmax[:, 0])
    iy = np.clip((y * inv).astype(np.intp), 0, gmax[:, 1])
    return world.track_position[world.car_grid_base + iy * world.grid_shape[1] + ix]


def unwrap_start(world: World, s: FloatArray) -> FloatArray:
    """Start arcs: track positions unwrapped so that checkpoint 0 is the first one due.

    A position before checkpoint 0 stays; one past the second-to-last checkpoint (a grid
    behind the finish line) becomes negative; anywhere else it counts a lap back, so the car
    still has to reach checkpoint 0 first.
    """
    return np.where(s < world.car_knots[1], s, s - world.car_lap_length)


def advance_arc(world: World, arc: FloatArray, x: FloatArray, y: FloatArray) -> FloatArray:
    """Unwrapped reference-line position after a move (a step moves far less than half a lap).

    Args:
        world: the world.
        arc: (N,) unwrapped position before the move, units.
        x, y: (N,) car centres after the move.
    """
    lap = world.car_lap_length
    inv = world.car_inv_lap
    old = arc - np.floor(arc * inv) * lap
    s = track_position(world, x, y)
    delta = np.where(np.isnan(s), 0.0, s - old)
    return arc + (delta - np.rint(delta * inv) * lap)


def _raw_progress(world: World, u: FloatArray, cars: NDArray[np.intp] | slice) -> FloatArray:
    """Checkpoint count of arc ``u`` of ``cars``, with the finish line (arc 0) as progress 0."""
    lap = world.car_lap_length[cars]
    m = np.floor(u * world.car_inv_lap[cars])
    r = u - m * lap
    r = np.where(r >= lap, 0.0, r)  # rounding of a value just below a whole lap
    knots = world.car_knots[:, cars]  # (Cmax + 1, n): 0, checkpoint_arc, padding past the lap
    j = np.zeros(r.shape, dtype=np.intp)  # checkpoints at or behind r, 0..C-1
    for row in knots[1:]:
        j += row <= r
    flat = knots.reshape(-1)
    at = j * r.shape[0] + np.arange(r.shape[0])
    lo, hi = flat[at], flat[at + r.shape[0]]
    return m * world.car_n_checkpoints[cars] + j + (r - lo) / (hi - lo)


def gates_progress(world: World, arc: FloatArray, start_arc: FloatArray) -> FloatArray:
    """(N,) progress of unwrapped arcs, with each car's start arc as progress 0.

    The first leg runs linearly from the start (0) to checkpoint 0 (1); past it, every leg
    between two checkpoints counts 1; behind the start, legs count back from 0.
    """
    cp0 = world.car_knots[1]
    progress = _raw_progress(world, arc, slice(None))
    first = (arc < cp0) & (arc >= start_arc)
    progress = np.where(first, (arc - start_arc) / (cp0 - start_arc), progress)
    behind = np.flatnonzero(arc < start_arc)
    if behind.size:
        progress[behind] -= _raw_progress(world, start_arc[behind], behind)
    return progress


def gates_update(
    world: World, x: FloatArray, y: FloatArray, arc: FloatArray, start_arc: FloatArray
) -> tuple[IntArray, IntArray, FloatArray, FloatArray]:
    """Gates scoring after a move.

    Returns:
        next_checkpoint, checkpoints_passed, arc, progress (N,).
    """
    new_arc = advance_arc(world, arc, x, y)
    progress = gates_progress(world, new_arc, start_arc)
    passed = np.maximum(np.floor(progress), 0.0).astype(np.int64)
    return passed % world.car_n_checkpoints, passed, new_arc, progress


def finish(
    world: World,
    checkpoints_passed: IntArray,
    finished: BoolArray,
    finish_step: IntArray,
    step: int,
) -> tuple[IntArray, BoolArray, IntArray]:
    """Laps, finished flags and finish steps after step number ``step``.

    A car finishes when its laps reach its race's laps (races of 0 laps never finish); the
    finish step is recorded once and the flag stays set.

    Returns:
        laps, finished, finish_step (N,).
    """
    laps = checkpoints_passed // world.car_n_checkpoints
    now = ~finished & (world.laps > 0) & (laps >= world.laps)
    return laps, finished | now, np.where(now, step, finish_step)


def ranks(state: CarState, race_id: NDArray[np.integer] | None = None) -> IntArray:
    """(N,) rank of each car within its race (1 = best), competition ranking (1, 1, 3).

    Cars that finished come first, by the step they finished on; the others follow by
    progress, highest first. Equal finish steps, or equal progress, tie.

    Args:
        state: the cars (``finished``, ``finish_step``, ``progress`` are read).
        race_id: (N,) race of each car; default: all in one race.
    """
    finished, finish_step, progress = state.finished, state.finish_step, state.progress
    n = progress.shape[0]
    race_id = np.zeros(n, np.int64) if race_id is None else np.asarray(race_id)
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    key = np.where(finished, finish_step.astype(np.float64), -progress)
    cls = (~finished).astype(np.int64)
    order = np.lexsort((key, cls, race_id))
    r, c, k = race_id[order], cls[order], key[order]
    pos = np.arange(n)
    new_race = np.concatenate([[True], r[1:] != r[:-1]])
    new_value = new_race | np.concatenate([[True], (c[1:] != c[:-1]) | (k[1:] != k[:-1])])
    race_start = np.maximum.accumulate(np.where(new_race, pos, 0))
    value_start = np.maximum.accumulate(np.where(new_value, pos, 0))
    out = np.empty(n, dtype=np.int64)
    out[order] = value_start - race_start + 1
    return out
