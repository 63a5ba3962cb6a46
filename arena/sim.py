"""Reset and step: the simulation, composed of the pure stages and nothing else.

``step`` runs, for every car of every race on every track at once: dynamics
(:func:`arena.dynamics.accelerate`) -> wall contact, sub-stepped (:func:`arena.walls.move`)
-> car-to-car contact within races (:func:`arena.contacts.resolve`, when any race can touch)
-> scoring (:mod:`arena.scoring`). It returns a new :class:`CarState`; the old one is unchanged.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from numpy.typing import NDArray

from arena import contacts, dynamics, scoring, walls
from arena.state import CarState, World

StartMode = Literal["fixed", "random"]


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

    Raises:
        ValueError: a slot beyond its track's grid, a pose in a wall, or a wrong shape.
    """
    n = world.n_cars
    tid = world.track_id
    if poses is not None:
        base = np.asarray(poses, dtype=np.float64)
        if base.shape != (n, 3):
            raise ValueError(f"poses: expected shape ({n}, 3), got {base.shape}")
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
        lo = world.randomize[tid, :, 0]
        hi = world.randomize[tid, :, 1]
        base += lo + rng.random((n, 3)) * (hi - lo)
    elif start != "fixed":
        raise ValueError(f"start: must be 'fixed' or 'random', not {start!r}")
    x, y, heading = base[:, 0], base[:, 1], base[:, 2]
    s = scoring.track_position(world, x, y)
    if np.any(np.isnan(s)):
        i = int(np.flatnonzero(np.isnan(s))[0])
        raise ValueError(f"poses: car {i} at ({x[i]:g}, {y[i]:g}) is inside a wall")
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
        ValueError: actions of the wrong shape or out of range.
    """
    n = state.n_cars
    a = np.asarray(actions)
    if a.shape[:1] != (n,):
        raise ValueError(f"actions: expected {n} actions, got shape {a.shape}")
    drive, steer = dynamics.controls(a)
    car = world.params.car
    vx, vy, omega = dynamics.accelerate(
        car, state.vx, state.vy, state.heading, state.omega, drive, steer
    )
    x, y, heading, vx, vy, omega, wall_touch, wall_nx, wall_ny = walls.move(
        world, state.x, state.y, state.heading, vx, vy, omega
    )
    if world.pairs.shape[0]:
        x, y, heading, vx, vy, omega, car_touch, walled = contacts.resolve(
            world,
            (state.x, state.y, state.heading),
            x,
            y,
            heading,
            vx,
            vy,
            omega,
            wall_nx,
            wall_ny,
        )
        wall_touch = wall_touch | walled
    else:
        car_touch = np.zeros(n, dtype=bool)

    new_step = state.step + 1
    if world.params.scoring.mode == "paper":
        nxt, passed, progress = scoring.paper_progress(
            world,
            x,
            y,
            state.next_checkpoint,
            state.checkpoints_passed,
            state.start_x,
            state.start_y,
        )
        arc = scoring.advance_arc(world, state.arc, x, y)
    else:
        nxt, passed, arc, progress = scoring.gates_update(world, x, y, state.arc, state.start_arc)
    laps, finished, finish_step = scoring.finish(
        world, passed, state.finished, state.finish_step, new_step
    )
    return CarState(
        x=x,
        y=y,
        vx=vx,
        vy=vy,
        heading=heading,
        omega=omega,
        next_checkpoint=nxt,
        checkpoints_passed=passed,
        arc=arc,
        progress=progress,
        laps=laps,
        finished=finished,
        finish_step=finish_step,
        wall_hits=state.wall_hits + (wall_touch & ~state.wall_contact),
        car_hits=state.car_hits + (car_touch & ~state.car_contact),
        wall_contact=wall_touch,
        car_contact=car_touch,
        start_x=state.start_x,
        start_y=state.start_y,
        start_arc=state.start_arc,
        step=new_step,
    )
