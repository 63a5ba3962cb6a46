"""Car-to-car contact: rectangles, impulses along the contact normal, within a race only.

Only the pairs of :attr:`World.pairs` can touch (cars of the same race, collisions on). For
each overlapping pair, :func:`box_contact` runs the separating axis test on the four axes of the
two rectangles: the axis along which the cars came together during the step (of the
rectangles' axes at the start and at the end of the step, the last on which a gap at the
start closed; else the axis of least overlap) gives the
contact normal and depth, and the incident edge clipped to the reference face gives the
contact point (the middle of the touching stretch, so a square head-on hit does not spin and
an off-centre one does). An impulse along the normal at that point, equal and opposite on
the two cars, with restitution ``car_restitution`` <= 1 (momentum is conserved, kinetic
energy never grows), follows, and each car moves half the depth (and
:data:`SEPARATION_SLOP`) apart; a car that the pushes of a pass carry more than a wall
sub-step towards a wall makes the move again in wall-settled sub-steps.
:func:`resolve` repeats this over the overlapping pairs one after the other (so each
impulse sees the velocities the previous ones left), then pushes the moved cars out of
walls, for up to ``car_contact_iterations`` passes; a jam left after them moves on as one body
(:func:`arena.kernels.move_jams`). The pair loop is the compiled
:func:`arena.kernels.resolve_cars` (a serial loop: races are small).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

import numpy as np
from numpy.typing import NDArray

from arena import kernels
from arena.params import CarParams
from arena.walls import wall_args

if TYPE_CHECKING:
    from arena.state import World

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IntpArray = NDArray[np.intp]

#: Cars are moved this much farther apart than the overlap, each (units): the gap of twice
#: this lets a chain of cars pushing each other come apart in a few passes (with no gap, each
#: pass only halves what the next car of the chain pushes back).
SEPARATION_SLOP = 0.05
#: Halvings of a jam's move in :func:`arena.kernels.move_jams` (the move is found to 1/256).
JAM_BISECTIONS = 8
#: A car counts as held by a wall when the push of a contact points into the wall's normal by
#: more than this cosine.
HELD_COSINE = 0.3


class CarContacts(NamedTuple):
    """The cars after :func:`resolve`; every field (N,)."""

    x: FloatArray
    """Centre x, units."""
    y: FloatArray
    """Centre y, units."""
    heading: FloatArray
    """Heading, rad (changed only for cars put back at their start of step)."""
    vx: FloatArray
    """Velocity x, units / step."""
    vy: FloatArray
    """Velocity y, units / step."""
    omega: FloatArray
    """Yaw rate, rad / step."""
    touched: BoolArray
    """True for cars that touched another car during the step."""
    walled: BoolArray
    """True for cars that another car pushed into a wall."""


def box_contact(
    car: CarParams,
    xa: FloatArray,
    ya: FloatArray,
    ha: FloatArray,
    xb: FloatArray,
    yb: FloatArray,
    hb: FloatArray,
    start: tuple[FloatArray, ...] | None = None,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
    """Separating-axis contact between pairs of car rectangles.

    The normal is the axis of least overlap; given where the cars were at the start of the
    step, it is the axis along which they came together: of the rectangles' axes at the start
    and at the end, on which they were apart then, the one whose gap closed last (pairs that
    overlapped on every axis take the least overlap). A car that closes by more than a side's
    overlap in one step, as in a rear-end or head-on hit at speed, is so stopped along its
    way instead of being shifted sideways past the other.

    Args:
        car: the car (its length and width).
        xa, ya, ha: (p,) centre and heading of the first car of each pair.
        xb, yb, hb: (p,) the same for the second car.
        start: ``(xa, ya, ha, xb, yb, hb)`` (p,) each, the pairs' poses at the start of the
            step; None: not known (the least overlap).

    Returns:
        depth (p,) overlap along the normal (<= 0: apart, by at least that much along the
        best separating axis), normal x, y (p,) unit, pointing from the first car to the
        second, and the contact point x, y (p,) in world coordinates.
    """
    arrays = [kernels.floats(a) for a in (xa, ya, ha, xb, yb, hb)]
    p = arrays[0].shape[0]
    if start is None:
        swept = [np.full(p, np.nan), np.full(p, np.nan), np.zeros(p), np.zeros(p)]
    else:
        xa0, ya0, ha0, xb0, yb0, hb0 = (np.broadcast_to(kernels.floats(a), (p,)) for a in start)
        swept = [xb0 - xa0, yb0 - ya0, ha0, hb0]
    arrays += [np.ascontiguousarray(a) for a in swept]
    out = np.empty((5, p))
    kernels.box_contact_kernel(0.5 * car.length, 0.5 * car.width, *arrays, out)
    return out[0], out[1], out[2], out[3], out[4]


def resolve(
    world: World,
    start: tuple[FloatArray, FloatArray, FloatArray],
    x: FloatArray,
    y: FloatArray,
    heading: FloatArray,
    vx: FloatArray,
    vy: FloatArray,
    omega: FloatArray,
    wall_nx: FloatArray,
    wall_ny: FloatArray,
) -> CarContacts:
    """Resolve every car-to-car contact of the step (and the wall contacts that this causes).

    Each pass finds the overlapping pairs (separating axis test) and resolves them one after
    the other in the order of :attr:`World.pairs` (lexicographic in the car indices), so each
    impulse sees the velocities the previous ones left and, with three or more cars in
    contact, the order of the cars matters (``docs/rules.md``, "Crowds"); then it pushes the
    moved cars out of walls. A car held against a wall (its wall normal opposes the push) does
    not yield: the other car makes the whole separation. Passes stop when nothing overlaps, at most
    ``car_contact_iterations``. Cars that still overlap then (a jam: cars wedged into a
    narrowing, many cars pushing into a corner) go back to where they were at the start of
    the step, and so do the cars that this makes them overlap, until nothing does; then each
    group of them that touched shares its momentum and moves on from there as one body, as
    far as it can without overlapping (:func:`arena.kernels.move_jams`). A step never ends
    with two cars overlapping when it began with none.

    Args:
        world: the world (its pairs of cars that can touch, the car parameters).
        start: (x, y, heading) (N,) at the start of the step (free of walls and overlaps).
        x, y, heading, vx, vy, omega: (N,) after the wall stage.
        wall_nx, wall_ny: (N,) normal of each car's last wall contact this step (0: none).

    Returns:
        The cars after the contacts, which touched another car, which were pushed into a wall.
    """
    n = world.n_cars
    touched = np.zeros(n, dtype=bool)
    walled = np.zeros(n, dtype=bool)
    if world.pairs.shape[0] == 0:
        return CarContacts(x, y, heading, vx, vy, omega, touched, walled)
    xs, ys, hs, vxs, vys, oms, nxs, nys = (
        kernels.floats(a).copy() for a in (x, y, heading, vx, vy, omega, wall_nx, wall_ny)
    )
    kernels.resolve_kernel(
        *wall_args(world),
        pair_args(world),
        *(kernels.floats(a) for a in start),
        xs,
        ys,
        hs,
        vxs,
        vys,
        oms,
        nxs,
        nys,
        touched,
        walled,
    )
    return CarContacts(xs, ys, hs, vxs, vys, oms, touched, walled)


def pair_args(world: World) -> NDArray[np.int64]:
    """(K, 2) the world's pairs of cars that can touch (car indices), int64, read-only, built
    once per world."""
    return world.derived("pairs", lambda: kernels.frozen(world.pairs, np.int64))


def box_depth(
    car: CarParams,
    xa: FloatArray,
    ya: FloatArray,
    ha: FloatArray,
    xb: FloatArray,
    yb: FloatArray,
    hb: FloatArray,
) -> FloatArray:
    """(p,) the overlap depth of :func:`box_contact` alone (> 0: the rectangles overlap)."""
    arrays = [kernels.floats(a) for a in (xa, ya, ha, xb, yb, hb)]
    out = np.empty(arrays[0].shape[0])
    kernels.box_depth_kernel(0.5 * car.length, 0.5 * car.width, *arrays, out)
    return out
