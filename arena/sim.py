"""Reset and step: the simulation, composed of the pure stages and nothing else.

``step`` runs, for every car of every race on every track at once: dynamics
(:func:`arena.dynamics.accelerate`) -> wall contact, sub-stepped (:func:`arena.walls.move`)
-> car-to-car contact within races (:func:`arena.contacts.resolve`, when any race can touch)
-> scoring (:mod:`arena.scoring`). It returns a new :class:`CarState`; the old one is unchanged.

The whole step is one call of the compiled :func:`arena.kernels.step_kernel`, built from the same
per-car helpers as the stage functions (so each rule has one implementation); the new state's
arrays are rows of three blocks (float, int, bool) that the kernel fills.
"""

from __future__ import annotations

import math
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from arena import contacts, dynamics, kernels, render, scoring, walls
from arena.state import CarState, World, array_fields, check_state, state_of
from tracks.compiled import GRAPH_CELL

StartMode = Literal["fixed", "random"]

#: Rounds in which the cars of a race that random offsets moved onto another car of it draw new
#: offsets; cars still touching one after them start unmoved.
START_REDRAWS = 20


def _apart(world: World, unmoved: NDArray[np.float64], moved: NDArray[np.float64],
           lo: NDArray[np.float64], hi: NDArray[np.float64],
           rng: np.random.Generator) -> NDArray[np.float64]:
    """(N, 3) random start poses in which no two cars of a race overlap.

    ``moved`` is ``unmoved`` plus offsets drawn in ``[lo, hi)`` (N, 3). While a pair of cars
    that can touch overlaps, the later car of each such pair draws new offsets, at most
    :data:`START_REDRAWS` times; then the cars of pairs that still overlap stand on their
    unmoved poses (a track's start slots never overlap), until none does or only unmoved cars
    do (cars given one slot, or poses on each other, as :func:`reset` allows). Without such
    pairs (time trials, collisions off) ``moved`` is returned as it is and no more numbers are
    drawn.
    """
    pairs = world.pairs
    if not len(pairs):
        return moved
    a, b = pairs[:, 0], pairs[:, 1]
    car = world.params.car

    def clashing() -> NDArray[np.intp]:
        depth = contacts.box_depth(car, moved[a, 0], moved[a, 1], moved[a, 2], moved[b, 0],
                                   moved[b, 1], moved[b, 2])
        return np.flatnonzero(depth > 0.0)

    for _ in range(START_REDRAWS):
        hit = clashing()
        if not hit.size:
            return moved
        later = np.unique(b[hit])
        moved[later] = unmoved[later] + (lo[later] + rng.random((later.size, 3)) * (
            hi[later] - lo[later]))
    hit = clashing()
    while hit.size:
        both = np.unique(np.concatenate([a[hit], b[hit]]))
        fresh = both[np.any(moved[both] != unmoved[both], axis=1)]
        if not fresh.size:  # what still overlaps is unmoved: cars given the same slot or poses
            break
        moved[fresh] = unmoved[fresh]
        hit = clashing()
    return moved


def _pose_text(pose: NDArray[np.float64]) -> str:
    return f"({pose[0]:g}, {pose[1]:g}) heading {math.degrees(pose[2]):.4g} degrees"


def _check_on_tracks(world: World, poses: NDArray[np.float64], field: str) -> None:
    """Refuse a pose that is not finite or whose centre lies off its track's area (where the
    grids would read their edge cells). ``poses``: (N, 3) x, y (units), heading (rad)."""
    bad = np.flatnonzero(~np.isfinite(poses).all(axis=1))
    if bad.size:
        i = int(bad[0])
        raise ValueError(f"{field}: car {i} has a pose that is not finite: "
                         f"{_pose_text(poses[i])}")
    size = np.array([(t.width, t.height) for t in world.tracks])[world.track_id]
    x, y = poses[:, 0], poses[:, 1]
    off = np.flatnonzero((x < 0) | (y < 0) | (x > size[:, 0]) | (y > size[:, 1]))
    if off.size:
        i = int(off[0])
        t = world.tracks[int(world.track_id[i])]
        raise ValueError(f"{field}: car {i} at ({x[i]:g}, {y[i]:g}) is off track {t.name!r}, "
                         f"which spans [0, {t.width:g}] x [0, {t.height:g}]")


def check_clear(world: World, poses: NDArray[np.floating], field: str = "poses") -> None:
    """Refuse poses where a car would not stand clear: not finite, off its track, its body
    (``world.params.car``'s rectangle) touching or crossing a wall, or overlapping another car
    it can collide with (``world.pairs``). :func:`reset` itself accepts cars against walls
    and on each other (the tests of contacts place them so); a user's poses go through this
    first (``arena.parallel_env``'s ``options["poses"]``).

    Args:
        world: the world.
        poses: (N, 3) x, y (units), heading (rad).
        field: the name the message gives the poses.

    Raises:
        ValueError: one line naming ``field``, the car and its pose.
    """
    import shapely  # the tracks' geometry library; only needed here, off the hot path

    base = np.asarray(poses, dtype=np.float64)
    if base.shape != (world.n_cars, 3):
        raise ValueError(f"{field}: expected shape ({world.n_cars}, 3), got {base.shape}")
    _check_on_tracks(world, base, field)
    car = world.params.car
    bodies = shapely.polygons(render.car_corners(base[:, 0], base[:, 1], base[:, 2],
                                                 car.length, car.width))
    stuck = np.isnan(scoring.track_position(world, base[:, 0], base[:, 1]))  # centre in a wall
    for t, track in enumerate(world.tracks):
        cars = np.flatnonzero(world.track_id == t)
        walls = shapely.multilinestrings(track.segments.reshape(-1, 2, 2))
        stuck[cars] |= shapely.intersects(bodies[cars], walls)
    if stuck.any():
        i = int(np.flatnonzero(stuck)[0])
        raise ValueError(f"{field}: car {i} at {_pose_text(base[i])} touches a wall "
                         f"(the car is {car.length:g} x {car.width:g})")
    pairs = world.pairs
    if len(pairs):
        a, b = pairs[:, 0], pairs[:, 1]
        depth = contacts.box_depth(car, base[a, 0], base[a, 1], base[a, 2], base[b, 0],
                                   base[b, 1], base[b, 2])
        hit = np.flatnonzero(depth > 0.0)
        if hit.size:
            i, j = sorted((int(a[hit[0]]), int(b[hit[0]])))
            raise ValueError(f"{field}: car {j} at {_pose_text(base[j])} overlaps car {i} "
                             f"at {_pose_text(base[i])}")


def reset(
    world: World,
    rng: np.random.Generator,
    *,
    start: StartMode = "fixed",
    slots: NDArray[np.integer] | None = None,
    poses: NDArray[np.floating] | None = None,
) -> CarState:
    """Cars at rest on their start slots (or given poses), with nothing scored.

    Args:
        world: the world.
        rng: the only source of randomness (used by ``start="random"``).
        start: ``"fixed"``: exactly on the slot; ``"random"``: plus uniform offsets within
            the track's ``randomize`` ranges, drawn in one (N, 3) call.
        slots: (N,) start slot of each car on its track, pole = 0; default all 0 (time trials).
        poses: (N, 3) x, y (units), heading (rad) instead of slots; random offsets still apply.

    Cars of a race placed on each other (one slot for several, overlapping poses) are pushed
    apart by the contacts of the first steps, but a stack may stay jammed there for good: six
    or more on one spot on a wide track, three already in a corridor 36 units wide
    (``twisty``). :func:`check_clear` refuses such poses, as the env does with its ``poses``.

    Raises:
        ValueError: a slot beyond its track's grid, a pose that is not finite, off its track's
            area or with its centre in a wall (read on the track's progress grid of
            ``GRAPH_CELL`` = 2-unit cells, so a centre within a cell of a wall counts too: no car
            stands there clear of the wall), or a wrong shape.
    """
    n = world.n_cars
    tid = world.track_id
    if poses is not None:
        base = np.asarray(poses, dtype=np.float64)
        if base.shape != (n, 3):
            raise ValueError(f"poses: expected shape ({n}, 3), got {base.shape}")
        _check_on_tracks(world, base, "poses")
        base = base.copy()
    else:
        slot = np.zeros(n, np.int64) if slots is None else np.asarray(slots, np.int64)
        if slot.shape != (n,):
            raise ValueError(f"slots: expected shape ({n},), got {slot.shape}")
        if n and slot.min() < 0:
            raise ValueError("slots: must not be negative")
        base = world.start_poses[tid, np.minimum(slot, world.start_poses.shape[1] - 1)]
        bad = np.flatnonzero(np.isnan(base[:, 0]) | (slot >= world.start_poses.shape[1]))
        if bad.size:
            i = int(bad[0])
            name = world.tracks[int(tid[i])].name
            raise ValueError(
                f"slots: car {i} asks for slot {int(slot[i])} of track {name!r}, "
                "which has fewer start slots"
            )
        base = base.copy()
    if start == "random":
        if not isinstance(rng, np.random.Generator):
            raise ValueError(f"rng: a numpy Generator (np.random.default_rng(seed)) for random "
                             f"starts, got {type(rng).__name__}")
        lo = world.randomize[tid, :, 0]
        hi = world.randomize[tid, :, 1]
        base = _apart(world, base, base + (lo + rng.random((n, 3)) * (hi - lo)), lo, hi, rng)
    elif start != "fixed":
        raise ValueError(f"start: must be 'fixed' or 'random', not {start!r}")
    x, y, heading = base[:, 0], base[:, 1], base[:, 2]
    s = scoring.start_position(world, x, y, heading)
    if np.any(np.isnan(s)):
        i = int(np.flatnonzero(np.isnan(s))[0])
        raise ValueError(f"poses: car {i} at ({x[i]:g}, {y[i]:g}) has its centre in a wall or "
                         f"within a cell of one (the track's progress grid has "
                         f"{GRAPH_CELL:g}-unit cells)")
    start_arc = scoring.unwrap_start(world, s)
    zeros_i = np.zeros(n, np.int64)
    return CarState(
        x=x.copy(),
        y=y.copy(),
        vx=np.zeros(n),
        vy=np.zeros(n),
        heading=heading.copy(),
        omega=np.zeros(n),
        next_checkpoint=zeros_i.copy(),
        checkpoints_passed=zeros_i.copy(),
        arc=start_arc.copy(),
        progress=np.zeros(n),
        laps=zeros_i.copy(),
        finished=np.zeros(n, dtype=bool),
        finish_step=np.full(n, -1, np.int64),
        wall_hits=zeros_i.copy(),
        car_hits=zeros_i.copy(),
        wall_contact=np.zeros(n, dtype=bool),
        car_contact=np.zeros(n, dtype=bool),
        start_x=x.copy(),
        start_y=y.copy(),
        start_arc=start_arc,
        step=0,
    )


_NO_ACTIONS = np.zeros(0, dtype=np.int64)
_NO_FLOATS = np.zeros(0)


def step_args(world: World) -> tuple[Any, ...]:
    """The world's arrays in the order :func:`arena.kernels.step_kernel` takes them."""
    def build() -> tuple[Any, ...]:
        score = scoring.score_args(world)
        return (
            *walls.wall_args(world),
            *score[:6],  # without car_inv_cell, which comes with the walls
            *score[7:],
            kernels.frozen(world.laps, np.int64),
            contacts.pair_args(world),
            world.params.scoring.mode == "paper",
        )

    return world.derived("step_args", build)


def step(world: World, state: CarState, actions: NDArray[np.generic]) -> CarState:
    """Advance every car by one step.

    Args:
        world: the world.
        state: the cars before the step.
        actions: (N,) ints 0..8 (``drive * 3 + steer``) or (N, 2) floats (drive, steer) in
            [-1, 1].

    Returns:
        The cars after the step (a new state).

    Raises:
        ValueError: actions of the wrong shape or out of range; a state the world cannot step
            (:func:`arena.state.check_state`).
    """
    check_state(world, state)
    n = state.n_cars
    a = np.asarray(actions)
    if a.shape[:1] != (n,):
        raise ValueError(f"actions: expected {n} actions, got shape {a.shape}")
    if a.ndim == 1 and a.dtype == np.int64:
        discrete, drive, steer = np.ascontiguousarray(a), _NO_FLOATS, _NO_FLOATS
    else:
        drive, steer = (np.ascontiguousarray(v) for v in dynamics.controls(a))
        discrete = _NO_ACTIONS
    out_f = np.empty((8, n))
    out_i = np.empty((6, n), dtype=np.int64)
    out_b = np.empty((3, n), dtype=np.bool_)
    new_step = state.step + 1
    bad = kernels.step_kernel(
        *step_args(world), discrete, drive, steer,
        state.x, state.y, state.vx, state.vy, state.heading, state.omega,
        state.next_checkpoint, state.checkpoints_passed, state.arc, state.progress,
        state.finished,
        state.finish_step, state.wall_hits, state.car_hits, state.wall_contact,
        state.car_contact, state.start_x, state.start_y, state.start_arc, new_step,
        out_f, out_i, out_b,
    )
    if bad >= 0:
        raise ValueError(f"actions[{bad}]: discrete actions must be in "
                         f"0..{dynamics.N_ACTIONS - 1}, got {int(discrete[bad])}")
    return state_from_rows(state, out_f, out_i, out_b, new_step)


#: Where each array field of :class:`CarState` but the three starts lies in a kernel's output
#: rows: (block, row), block 0 the floats, 1 the ints, 2 the bools.
_ROW_OF = {
    "x": (0, kernels.F_X), "y": (0, kernels.F_Y), "vx": (0, kernels.F_VX),
    "vy": (0, kernels.F_VY), "heading": (0, kernels.F_HEADING), "omega": (0, kernels.F_OMEGA),
    "next_checkpoint": (1, kernels.I_NEXT), "checkpoints_passed": (1, kernels.I_PASSED),
    "arc": (0, kernels.F_ARC), "progress": (0, kernels.F_PROGRESS), "laps": (1, kernels.I_LAPS),
    "finished": (2, kernels.B_FINISHED), "finish_step": (1, kernels.I_FINISH_STEP),
    "wall_hits": (1, kernels.I_WALL_HITS), "car_hits": (1, kernels.I_CAR_HITS),
    "wall_contact": (2, kernels.B_WALL_CONTACT), "car_contact": (2, kernels.B_CAR_CONTACT),
}
#: The same in the fields' declaration order, which :func:`arena.state.state_of` takes; the
#: starts, copied from the state before, are the last three fields.
_ROWS = tuple(_ROW_OF[name] for name in array_fields()[:-3])
assert array_fields()[-3:] == ("start_x", "start_y", "start_arc")


def state_from_rows(
    state: CarState,
    out_f: NDArray[np.float64],
    out_i: NDArray[np.int64],
    out_b: NDArray[np.bool_],
    new_step: int,
) -> CarState:
    """The state a kernel wrote into its output rows (``arena.kernels.F_*``, ``I_*``,
    ``B_*``: (8, N) floats, (6, N) ints or more, (3, N) bools), with the starts of ``state``."""
    blocks = (out_f, out_i, out_b)
    rows = [blocks[block][row] for block, row in _ROWS]
    rows += (state.start_x, state.start_y, state.start_arc)
    return state_of(rows, new_step)
