"""What a driver can sense (the paper, sections 7.1 and 8.1), over the whole batch.

* ``wall (N, S)``: sensor ``i`` of car ``n`` looks along ``heading + wall_angles[n, i]``
  (negative = to the car's left) at the 11 points ``reach * k / 11``, k = 1..11, from the car's
  centre, and returns ``1 / k`` for the first point inside a wall (the track's ``wall_mask``;
  outside the grid counts as wall), 0 when none is. A shorter reach resolves finer.
* ``aim (N,)``: signed angle in (-pi, pi] from the heading to the direction from the car's
  centre to its due checkpoint; negative when it is to the car's left.
* ``speed``, ``forward_speed`` (signed along the heading), units / step.
* ``newtonian (N, 7)``: 1, x, y, vx, vy, speed, heading, each scaled into [-10, 10]: x and y
  by the track's width and height (``20 * x / width - 10``), velocities and speed by the top
  speed (``10 * v / top_speed``, clipped), heading wrapped to (-pi, pi] times ``10 / pi``.
* ``opponents (N, M, 3)``: for the M nearest other cars of the same race (races with
  collisions on): distance (units), bearing (rad, signed like ``aim``) and closing speed
  (units / step, positive when approaching); zeros where there are fewer, and in time trials.

Every sensor is computed per car by the compiled kernels of :mod:`arena.kernels` (one
implementation of each; :func:`observe` runs them all in one call): a wall sensor steps along
its 11 points in float64 grid coordinates of one flat mask of all tracks, padded with a ring of
wall, and stops at the first point inside a wall.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any

import numpy as np
from numpy.typing import NDArray

from arena import kernels
from arena.params import whole_number
from arena.state import CarState, World, assemble, check_state

FloatArray = NDArray[np.float64]

#: Points along each wall sensor's ray (the paper's 11).
WALL_SAMPLES = 11
#: Wall sensor reaches are capped here (units); beyond the grid every point is wall anyway.
MAX_REACH = 10_000.0
#: Scale of the Newtonian inputs (the paper: range -10 to 10).
NEWTONIAN_SCALE = 10.0
#: The most opponents an observation reports (a race has at most a few dozen cars).
MAX_OPPONENTS = 32


@dataclass(frozen=True, eq=False)
class Observation:
    """Sensor readings of every car; N cars, S wall sensors, M opponents."""

    speed: FloatArray
    """(N,) |v|, units / step."""
    forward_speed: FloatArray
    """(N,) velocity along the heading, units / step (negative when reversing)."""
    wall: FloatArray
    """(N, S) wall sensors: 1 / k of the first of 11 points inside a wall, 0 for none."""
    aim: FloatArray
    """(N,) angle from the heading to the due checkpoint, rad in (-pi, pi]; < 0 on the left."""
    newtonian: FloatArray
    """(N, 7) bias 1, x, y, vx, vy, speed, heading, scaled into [-10, 10]."""
    opponents: FloatArray
    """(N, M, 3) distance, bearing, closing speed of the M nearest cars of the same race."""
    step: NDArray[np.int64]
    """(N,) steps since reset."""
    x: FloatArray
    """(N,) centre x, units."""
    y: FloatArray
    """(N,) centre y, units."""
    heading: FloatArray
    """(N,) heading, rad (not wrapped)."""
    vx: FloatArray
    """(N,) velocity x, units / step."""
    vy: FloatArray
    """(N,) velocity y, units / step."""


_OBSERVATION_FIELDS = tuple(f.name for f in fields(Observation))
"""Observation's fields in declaration order, as :func:`observe` fills them."""


def wrap_angle(a: NDArray[np.floating]) -> FloatArray:
    """Angles wrapped into (-pi, pi], radians: ``pi - (pi - a) mod 2 pi``, where a modulo
    rounded up to 2 pi (for a tiny negative ``pi - a``) counts as 0."""
    t = np.mod(math.pi - a, 2.0 * math.pi)
    return math.pi - np.where(t == 2.0 * math.pi, 0.0, t)


def check_sensors(angles: NDArray[np.float64], reaches: NDArray[np.float64]) -> None:
    """Refuse wall sensors outside the forward half-plane (an angle beyond
    ``arena.kernels.MAX_SENSOR_ANGLE``, pi / 2) or with a reach that is not a finite number
    >= 0: a negative reach looks backwards.

    Raises:
        ValueError: naming the first such sensor, as :func:`refuse_sensor`.
    """
    ok = (np.abs(angles) <= kernels.MAX_SENSOR_ANGLE) & (reaches >= 0.0) & (reaches < np.inf)
    if not ok.all():
        refuse_sensor(angles, reaches, int(np.argmin(ok.reshape(-1))))


def refuse_sensor(angles: NDArray[np.float64], reaches: NDArray[np.float64], bad: int) -> None:
    """Raise the ``ValueError`` of the wall sensor at flat index ``bad`` of (N, S) ``angles``
    and ``reaches``: car ``bad // S``, its sensor ``bad % S``."""
    i, j = divmod(bad, angles.shape[1])
    raise ValueError(
        f"wall_angles, wall_reaches: car {i}, sensor {j}: angle {float(angles[i, j])!r} rad, "
        f"reach {float(reaches[i, j])!r}: angles lie in [-pi/2, pi/2] and reaches are finite "
        "and not "
        "negative (units)"
    )


def sensor_args(world: World) -> tuple[Any, ...]:
    """The world's sensor arrays as :func:`arena.kernels.observe_kernel` takes them.

    ``(constants, wall_mask, mask_h, mask_w, car_mask_base, car_inv_cell, aim_x, aim_y,
    car_cp_base, car_size, race_groups, car_group)``, built once per world.
    """
    return world.derived("sensor_args", lambda: (
        kernels.car_constants(world.params.car),
        kernels.frozen(world.wall_mask, np.bool_),
        int(world.grid_shape[0] + 2),
        int(world.grid_shape[1] + 2),
        kernels.frozen(world.car_mask_base, np.int64),
        kernels.frozen(world.car_inv_cell, np.float64),
        kernels.frozen(world.aim_x, np.float64),
        kernels.frozen(world.aim_y, np.float64),
        kernels.frozen(world.car_cp_base, np.int64),
        kernels.frozen(world.car_size, np.float64),
        kernels.frozen(world.race_groups, np.int64),
        kernels.frozen(world.car_group, np.int64),
    ))


def observe(
    world: World,
    state: CarState,
    wall_angles: NDArray[np.floating],
    wall_reaches: NDArray[np.floating],
    n_opponents: int = 0,
) -> Observation:
    """Every sensor of every car.

    Args:
        world: the world.
        state: the cars.
        wall_angles: (N, S) wall sensor angles from the heading, rad (negative = left); S may
            be 0.
        wall_reaches: (N, S) reaches, units.
        n_opponents: M, the number of nearest opponents to report.

    Raises:
        ValueError: the sensor arrays do not have shape (N, S), or a sensor looks outside
            the forward half-plane or has a reach that is not a finite number >= 0
            (:func:`check_sensors`).
    """
    check_state(world, state)
    n_opponents = whole_number(n_opponents, "n_opponents", 0, MAX_OPPONENTS)
    angles = np.ascontiguousarray(wall_angles, dtype=np.float64)
    reaches = np.ascontiguousarray(wall_reaches, dtype=np.float64)
    n = state.n_cars
    if angles.ndim != 2 or angles.shape[0] != n or angles.shape != reaches.shape:
        raise ValueError(
            f"wall_angles, wall_reaches: expected equal shapes (N={n}, S), got "
            f"{angles.shape} and {reaches.shape}"
        )
    block = np.empty((3, n))  # speed, forward speed, aim
    wall = np.empty((n, angles.shape[1]))
    newtonian = np.empty((n, 7))
    opponents = np.empty((n, n_opponents, 3))
    bad = kernels.observe_kernel(
        *sensor_args(world),
        state.x,
        state.y,
        state.heading,
        state.vx,
        state.vy,
        state.next_checkpoint,
        angles,
        reaches,
        block[0],
        block[1],
        wall,
        block[2],
        newtonian,
        opponents,
    )
    if bad >= 0:
        refuse_sensor(angles, reaches, bad)
    return assemble(Observation, _OBSERVATION_FIELDS, (
        block[0], block[1], wall, block[2], newtonian, opponents,
        np.full(n, state.step, dtype=np.int64),
        # copies: a policy editing its observation in place leaves the state as it was
        state.x.copy(), state.y.copy(), state.heading.copy(), state.vx.copy(), state.vy.copy(),
    ))
