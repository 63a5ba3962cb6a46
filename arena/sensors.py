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

The wall sensors are the usual bottleneck: the 11 points of every ray are computed in
fixed-point grid coordinates (1/4096 of a cell) over (11, N * S) at once, gathered from one flat
mask of all tracks padded with a ring of wall, and the first hit is read from a table of the
11-bit hit patterns.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from arena.scoring import aim_point
from arena.state import CarState, World

FloatArray = NDArray[np.float64]

#: Points along each wall sensor's ray (the paper's 11).
WALL_SAMPLES = 11
#: Fractional bits of the fixed-point sample coordinates of the wall sensors.
FIXED_BITS = 12
FIXED_ONE = 1 << FIXED_BITS
#: Wall sensor reaches are capped here (units); beyond the grid every point is wall anyway.
MAX_REACH = 10_000.0
#: Scale of the Newtonian inputs (the paper: range -10 to 10).
NEWTONIAN_SCALE = 10.0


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


def wrap_angle(a: NDArray[np.floating]) -> FloatArray:
    """Angles wrapped into (-pi, pi]."""
    return math.pi - np.mod(math.pi - a, 2.0 * math.pi)


def wall_sensors(
    world: World,
    x: FloatArray,
    y: FloatArray,
    heading: FloatArray,
    wall_angles: NDArray[np.floating],
    wall_reaches: NDArray[np.floating],
) -> FloatArray:
    """The paper's wall sensors.

    Args:
        world: the world.
        x, y, heading: (N,) car poses.
        wall_angles: (N, S) sensor angles relative to the heading, rad (negative = left).
        wall_reaches: (N, S) sensor reaches, units.

    Returns:
        (N, S) ``1 / k`` for the first of the 11 points inside a wall, 0 where none is.
    """
    n, s_count = wall_angles.shape
    if s_count == 0 or n == 0:
        return np.zeros((n, s_count))
    h_pad, w_pad = world.grid_shape[0] + 2, world.grid_shape[1] + 2
    inv = world.car_inv_cell
    # Fixed-point grid coordinates (FIXED_BITS fractional bits), shifted by the ring of
    # padding; layout (sample, car * sensor) for long inner loops.
    theta = (heading[:, None] + wall_angles).astype(np.float32)
    reach = np.minimum(wall_reaches, MAX_REACH) * (inv * (FIXED_ONE / WALL_SAMPLES))[:, None]
    reach32 = reach.astype(np.float32)
    dx = np.rint(np.cos(theta) * reach32).astype(np.int32).ravel()
    dy = np.rint(np.sin(theta) * reach32).astype(np.int32).ravel()
    ox = np.repeat(np.rint((x * inv + 1.0) * FIXED_ONE).astype(np.int32), s_count)
    oy = np.repeat(np.rint((y * inv + 1.0) * FIXED_ONE).astype(np.int32), s_count)
    k = np.arange(1, WALL_SAMPLES + 1, dtype=np.int32)[:, None]
    gx = k * dx
    gx += ox
    np.clip(gx, 0, w_pad * FIXED_ONE - 1, out=gx)
    gx >>= FIXED_BITS
    gy = k * dy
    gy += oy
    np.clip(gy, 0, h_pad * FIXED_ONE - 1, out=gy)
    gy >>= FIXED_BITS
    gy *= w_pad
    gy += gx
    gy += np.repeat(world.car_mask_base.astype(np.int32), s_count)
    hit = world.wall_mask[gy.astype(np.intp)].view(np.uint8)  # (11, N * S)
    code = hit[0].astype(np.uint16)  # bit k - 1 set: point k is in a wall
    for i in range(1, WALL_SAMPLES):
        code |= hit[i].astype(np.uint16) << i
    return _FIRST_HIT[code].reshape(n, s_count)


def _first_hit_table() -> FloatArray:
    """1 / k of the lowest set bit k (1-based) of every 11-bit pattern, 0 for none."""
    codes = np.arange(1 << WALL_SAMPLES)
    lowest = np.zeros(codes.shape, dtype=np.int64)
    for k in range(WALL_SAMPLES, 0, -1):
        lowest = np.where(codes & (1 << (k - 1)), k, lowest)
    table = np.where(lowest > 0, 1.0 / np.maximum(lowest, 1), 0.0)
    table.setflags(write=False)
    return table


_FIRST_HIT = _first_hit_table()


def aim_sensor(world: World, state: CarState) -> FloatArray:
    """(N,) signed angle from the heading to the due checkpoint, rad in (-pi, pi]."""
    ax, ay = aim_point(world, state.next_checkpoint)
    return wrap_angle(np.arctan2(ay - state.y, ax - state.x) - state.heading)


def newtonian_inputs(world: World, state: CarState) -> FloatArray:
    """(N, 7) the Newtonian inputs of section 7.1, each scaled into [-10, 10]."""
    top = world.params.car.top_speed
    size = world.car_size
    speed = np.hypot(state.vx, state.vy)
    cols = [
        np.ones_like(state.x),
        state.x / size[:, 0] * 20.0 - 10.0,
        state.y / size[:, 1] * 20.0 - 10.0,
        state.vx * (NEWTONIAN_SCALE / top),
        state.vy * (NEWTONIAN_SCALE / top),
        speed * (NEWTONIAN_SCALE / top),
        wrap_angle(state.heading) * (NEWTONIAN_SCALE / math.pi),
    ]
    return np.clip(np.stack(cols, axis=1), -NEWTONIAN_SCALE, NEWTONIAN_SCALE)


def opponent_sensors(world: World, state: CarState, n_opponents: int) -> FloatArray:
    """(N, M, 3) distance, bearing and closing speed of the M nearest cars of the same race.

    Only races whose cars can touch (collisions on, more than one car) have opponents;
    missing ones read zeros.
    """
    n = state.n_cars
    out = np.zeros((n, n_opponents, 3))
    groups = world.race_groups
    if n_opponents == 0 or groups.shape[0] == 0:
        return out
    valid = groups >= 0
    g = np.where(valid, groups, 0)
    px, py, vx, vy = state.x[g], state.y[g], state.vx[g], state.vy[g]  # (R, G)
    dx = px[:, None, :] - px[:, :, None]  # (R, G, G): from car i (axis 1) to car j (axis 2)
    dy = py[:, None, :] - py[:, :, None]
    dist = np.hypot(dx, dy)
    g_size = groups.shape[1]
    usable = valid[:, None, :] & valid[:, :, None] & ~np.eye(g_size, dtype=bool)[None]
    key = np.where(usable, dist, np.inf)
    m = min(n_opponents, g_size - 1)
    order = np.argsort(key, axis=2, kind="stable")[:, :, :m]
    d = np.take_along_axis(dist, order, axis=2)
    ok = np.take_along_axis(usable, order, axis=2)
    ddx = np.take_along_axis(dx, order, axis=2)
    ddy = np.take_along_axis(dy, order, axis=2)
    dvx = np.take_along_axis(vx[:, None, :] - vx[:, :, None], order, axis=2)
    dvy = np.take_along_axis(vy[:, None, :] - vy[:, :, None], order, axis=2)
    heading = state.heading[g][:, :, None]
    bearing = wrap_angle(np.arctan2(ddy, ddx) - heading)
    closing = -(ddx * dvx + ddy * dvy) / np.maximum(d, 1e-9)
    vals = np.stack([d, bearing, closing], axis=3) * ok[..., None]  # (R, G, m, 3)
    rows = groups[valid]
    out[rows, :m] = vals[valid]
    return out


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
        ValueError: the sensor arrays do not have shape (N, S).
    """
    angles = np.asarray(wall_angles, dtype=np.float64)
    reaches = np.asarray(wall_reaches, dtype=np.float64)
    n = state.n_cars
    if angles.ndim != 2 or angles.shape[0] != n or angles.shape != reaches.shape:
        raise ValueError(
            f"wall_angles, wall_reaches: expected equal shapes (N={n}, S), got "
            f"{angles.shape} and {reaches.shape}"
        )
    forward = state.vx * np.cos(state.heading) + state.vy * np.sin(state.heading)
    return Observation(
        speed=np.hypot(state.vx, state.vy),
        forward_speed=forward,
        wall=wall_sensors(world, state.x, state.y, state.heading, angles, reaches),
        aim=aim_sensor(world, state),
        newtonian=newtonian_inputs(world, state),
        opponents=opponent_sensors(world, state, n_opponents),
        step=np.full(n, state.step, dtype=np.int64),
        x=state.x,
        y=state.y,
        heading=state.heading,
        vx=state.vx,
        vy=state.vy,
    )
