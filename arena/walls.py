"""Wall contact: the car is a rectangle that never ends inside a wall or beyond one.

:func:`move` advances every car by its velocity and yaw rate over one step. Cars whose centre
is farther from every wall than the step can carry them (the track's signed distance field is
1-Lipschitz) move in one go. The others move in sub-steps in which no point of the car travels
farther than ``CarParams.max_substep_travel`` (well below half the thinnest wall), the length of
each sub-step chosen from the car's own current speed and spin, so nothing tunnels and a car's
result never depends on the other cars of the batch. After each sub-step :func:`push_out`
finds the deepest contact:

* points on the rectangle's outline (corners and points along the edges, at most
  ``perimeter_spacing`` apart) against the bilinearly interpolated signed distance field, whose
  gradient is the wall normal;
* the walls' convex corners (:func:`wall_corners`) against the rectangle, which catches a
  sharp corner poking between two outline points;

and pushes the car out along the contact normal. With ``impulse=True`` the velocity into the
wall at the contact point is reflected with ``wall_restitution`` and Coulomb friction
(``wall_friction``) acts along the wall, both applied at the contact point, so an off-centre hit
spins the car (angular impulse ``r x J`` over the rectangle's moment of inertia).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
from numpy.typing import NDArray

from arena.params import CarParams
from arena.state import SDF_PAD
from tracks.compiled import CompiledTrack

if TYPE_CHECKING:
    from arena.state import World

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IntpArray = NDArray[np.intp]

#: Cars are kept this far off walls (units). Inside a wall near its convex corner the bilinear
#: distance field reads up to about a quarter of a cell too high; the skin absorbs that, so a
#: car's outline never ends inside a wall by more than a few hundredths of a unit.
CONTACT_SKIN = 0.3
#: Extra distance added to the broad-phase test, in cells: the value at a cell centre may be
#: off by up to half a cell diagonal from the value at the car's centre.
BROAD_MARGIN_CELLS = 0.75
#: Depth into the skin (units) below which a car counts as clear of the wall: the bilinear
#: field is not exactly linear, so pushing out converges towards the skin, never quite onto it.
CONTACT_TOLERANCE = 1e-3
#: Passes of :func:`push_out` after each sub-step (a car in a corner touches two walls).
PASSES_PER_SUBSTEP = 2
#: A wall vertex counts as a corner that can poke into a car when the wall's angle there is
#: below 180 degrees minus this (smooth curves of many small bends are left to the outline).
CORNER_MIN_TURN = math.radians(10.0)


class Motion(NamedTuple):
    """The cars after :func:`move`; every field (N,)."""

    x: FloatArray
    """Centre x, units."""
    y: FloatArray
    """Centre y, units."""
    heading: FloatArray
    """Heading, rad."""
    vx: FloatArray
    """Velocity x, units / step."""
    vy: FloatArray
    """Velocity y, units / step."""
    omega: FloatArray
    """Yaw rate, rad / step."""
    touched: BoolArray
    """True for cars that touched a wall during the step."""
    wall_nx: FloatArray
    """Normal x (out of the wall) of the car's last wall contact, 0 for none."""
    wall_ny: FloatArray
    """Normal y of the car's last wall contact, 0 for none."""


def outline(car: CarParams) -> FloatArray:
    """(P, 2) points on the car's rectangle in its own frame (forward, right), units.

    The four corners first, then points along each edge at most ``perimeter_spacing`` apart.
    """
    hl, hw = 0.5 * car.length, 0.5 * car.width
    corners = np.array([[hl, hw], [hl, -hw], [-hl, -hw], [-hl, hw]])
    pts = [corners]
    for a, b in zip(corners, np.roll(corners, -1, axis=0), strict=True):
        n_seg = max(1, math.ceil(float(np.hypot(*(b - a))) / car.perimeter_spacing))
        t = np.arange(1, n_seg)[:, None] / n_seg
        pts.append(a + t * (b - a))
    return np.vstack(pts)


def wall_corners(track: CompiledTrack) -> FloatArray:
    """(V, 2) the wall vertices of a track that point into the drivable area (convex corners).

    A vertex of the wall outline qualifies when the drivable area occupies more than half the
    directions around it, i.e. the wall's angle there is below 180 - ``CORNER_MIN_TURN``
    degrees. Which side is wall is read from the signed distance field along the bisector.
    """
    seg = np.asarray(track.segments, dtype=float)
    if len(seg) == 0:
        return np.zeros((0, 2))
    starts = {(round(float(s[0]), 9), round(float(s[1]), 9)): i for i, s in enumerate(seg)}
    out = []
    for s in seg:
        key = (round(float(s[2]), 9), round(float(s[3]), 9))
        j = starts.get(key)
        if j is None:
            continue
        p = s[2:4]
        a = s[0:2] - p  # towards the previous vertex
        b = seg[j, 2:4] - p  # towards the next vertex
        la, lb = float(np.hypot(*a)), float(np.hypot(*b))
        if la < 1e-9 or lb < 1e-9:
            continue
        a, b = a / la, b / lb
        angle = math.acos(float(np.clip(a @ b, -1.0, 1.0)))  # the smaller angle, 0..pi
        if angle > math.pi - CORNER_MIN_TURN:
            continue
        bis = a + b
        bis = bis / float(np.hypot(*bis))
        probe = p + bis * min(2.0, 0.4 * la, 0.4 * lb)
        if _sdf_bilinear_one(track, float(probe[0]), float(probe[1])) < 0.0:
            out.append(p)  # the narrow side is wall: the corner points into the drivable area
    return np.array(out, dtype=float).reshape(-1, 2)


def _sdf_bilinear_one(track: CompiledTrack, x: float, y: float) -> float:
    h, w = track.sdf.shape
    fx, fy = x / track.cell - 0.5, y / track.cell - 0.5
    ix = min(max(math.floor(fx), 0), w - 2)
    iy = min(max(math.floor(fy), 0), h - 2)
    tx, ty = fx - ix, fy - iy
    g = track.sdf[iy : iy + 2, ix : ix + 2].astype(float)
    return float(
        (1 - tx) * (1 - ty) * g[0, 0]
        + tx * (1 - ty) * g[0, 1]
        + (1 - tx) * ty * g[1, 0]
        + tx * ty * g[1, 1]
    )


def car_outline(world: World) -> FloatArray:
    """The world's car outline (:func:`outline`), computed once per world."""
    cached = world._cache.get("outline")
    if cached is None:
        cached = outline(world.params.car)
        cached.setflags(write=False)
        world._cache["outline"] = cached
    return cached


def sdf_nearest(world: World, cars: IntpArray | slice, x: FloatArray, y: FloatArray) -> FloatArray:
    """Signed distance at the grid cell containing each point (no interpolation), units.

    Args:
        world: the world.
        cars: which cars the points belong to (index or slice into the world's cars).
        x, y: (n,) positions, units.
    """
    inv = world.car_inv_cell[cars]
    h, w = world.sdf_shape
    ix = np.clip(x * inv + SDF_PAD, 0.0, w - 1).astype(np.intp)
    iy = np.clip(y * inv + SDF_PAD, 0.0, h - 1).astype(np.intp)
    return world.sdf[world.car_sdf_base[cars] + iy * w + ix]


def sdf_bilinear(
    world: World, cars: IntpArray, px: FloatArray, py: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Bilinear signed distance and its gradient at points of cars.

    Args:
        world: the world.
        cars: (n,) car indices.
        px, py: (n, P) points, units.

    Returns:
        distance (n, P) units (negative inside walls), gradient x and y (n, P) per unit.
    """
    inv = world.car_inv_cell[cars][:, None]
    h, stride = world.sdf_shape
    fx = px * inv + (SDF_PAD - 0.5)
    fy = py * inv + (SDF_PAD - 0.5)
    ix = np.clip(np.floor(fx), 0, stride - 2).astype(np.intp)
    iy = np.clip(np.floor(fy), 0, h - 2).astype(np.intp)
    tx = fx - ix
    ty = fy - iy
    i00 = world.car_sdf_base[cars][:, None] + iy * stride + ix
    g = world.sdf
    d00 = g[i00]
    d10 = g[i00 + 1]
    d01 = g[i00 + stride]
    d11 = g[i00 + (stride + 1)]
    top = d00 + tx * (d10 - d00)
    bottom = d01 + tx * (d11 - d01)
    dist = top + ty * (bottom - top)
    grad_x = ((d10 - d00) + ty * ((d11 - d01) - (d10 - d00))) * inv
    grad_y = (bottom - top) * inv
    return dist, grad_x, grad_y


def push_out(
    world: World,
    cars: IntpArray,
    x: FloatArray,
    y: FloatArray,
    heading: FloatArray,
    vx: FloatArray,
    vy: FloatArray,
    omega: FloatArray,
    *,
    impulse: bool,
) -> tuple[
    FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, BoolArray, FloatArray, FloatArray
]:
    """Resolve each car's deepest wall contact once: push out, and bounce if ``impulse``.

    Args:
        world: the world.
        cars: (n,) car indices (for their tracks).
        x, y, heading, vx, vy, omega: (n,) the cars' poses and velocities.
        impulse: apply the bounce (restitution, friction, spin); False only moves the car out.

    Returns:
        x, y, vx, vy, omega (n,) after the contact, (n,) True where a contact was found, and the
        contact normal x, y (n,) (out of the wall; 0 without contact). Cars without contact are
        returned bit for bit unchanged.
    """
    car = world.params.car
    pts = car_outline(world)
    c = np.cos(heading)[:, None]
    s = np.sin(heading)[:, None]
    ox, oy = pts[:, 0], pts[:, 1]
    rx = c * ox - s * oy  # outline points relative to the centre, world frame (n, P)
    ry = s * ox + c * oy
    dist, gx, gy = sdf_bilinear(world, cars, x[:, None] + rx, y[:, None] + ry)
    k = np.argmin(dist, axis=1)
    rows = np.arange(len(cars))
    depth_p = CONTACT_SKIN - dist[rows, k]
    nx_p, ny_p = gx[rows, k], gy[rows, k]
    norm = np.hypot(nx_p, ny_p)
    # A vanishing gradient (never seen in practice) falls back to pushing towards the centre.
    bad = norm < 1e-9
    nx_p = np.where(bad, -rx[rows, k], nx_p)
    ny_p = np.where(bad, -ry[rows, k], ny_p)
    norm = np.hypot(nx_p, ny_p)
    nx_p, ny_p = nx_p / norm, ny_p / norm
    # The contact point is the penetration-weighted centre of the points in the skin: a
    # square hit acts through the middle of the face (no spin), a corner hit at the corner.
    weight = np.maximum(CONTACT_SKIN - dist, 0.0)
    total = np.maximum(weight.sum(axis=1), 1e-300)
    cx_p = (weight * rx).sum(axis=1) / total
    cy_p = (weight * ry).sum(axis=1) / total

    # Wall corners inside the rectangle: depth to the nearest face, normal = that face's.
    corners = world.corners[world.track_id[cars]]  # (n, V, 2)
    dx = corners[:, :, 0] - x[:, None]
    dy = corners[:, :, 1] - y[:, None]
    lf = dx * c + dy * s
    lr = dy * c - dx * s
    pen_f = (0.5 * car.length + CONTACT_SKIN) - np.abs(lf)
    pen_r = (0.5 * car.width + CONTACT_SKIN) - np.abs(lr)
    depth_v = np.where((pen_f > 0) & (pen_r > 0), np.minimum(pen_f, pen_r), -np.inf)
    j = np.argmax(depth_v, axis=1)
    depth_c = depth_v[rows, j]
    along_f = pen_f[rows, j] <= pen_r[rows, j]
    c1, s1 = c[:, 0], s[:, 0]
    sign = np.where(along_f, np.sign(lf[rows, j]), np.sign(lr[rows, j]))
    # The car moves away from the corner: against the face normal the corner entered through.
    nx_c = -sign * np.where(along_f, c1, -s1)
    ny_c = -sign * np.where(along_f, s1, c1)

    use_c = depth_c > depth_p
    depth = np.where(use_c, depth_c, depth_p)
    contact = depth > CONTACT_TOLERANCE
    if not contact.any():
        zero = np.zeros_like(x)
        return x, y, vx, vy, omega, contact, zero, zero
    nx = np.where(contact, np.where(use_c, nx_c, nx_p), 0.0)
    ny = np.where(contact, np.where(use_c, ny_c, ny_p), 0.0)
    px = np.where(use_c, dx[rows, j], cx_p)
    py = np.where(use_c, dy[rows, j], cy_p)

    push = np.where(contact, depth, 0.0)
    new_x = x + nx * push
    new_y = y + ny * push
    if not impulse:
        return new_x, new_y, vx, vy, omega, contact, nx, ny

    inv_m, inv_i = 1.0 / car.mass, 1.0 / car.inertia
    vpx = vx - omega * py  # velocity of the contact point: v + omega x r
    vpy = vy + omega * px
    vn = vpx * nx + vpy * ny
    rn = px * ny - py * nx
    jn = np.where(contact & (vn < 0.0), -(1.0 + car.wall_restitution) * vn, 0.0)
    jn = jn / (inv_m + rn * rn * inv_i)
    vx1 = vx + jn * nx * inv_m
    vy1 = vy + jn * ny * inv_m
    om1 = omega + rn * jn * inv_i
    # Coulomb friction along the wall, from the velocity after the normal impulse.
    tx, ty = -ny, nx
    vt = (vx1 - om1 * py) * tx + (vy1 + om1 * px) * ty
    rt = px * ty - py * tx
    jt = -vt / (inv_m + rt * rt * inv_i)
    limit = car.wall_friction * jn
    jt = np.clip(jt, -limit, limit)
    vx2 = vx1 + jt * tx * inv_m
    vy2 = vy1 + jt * ty * inv_m
    om2 = om1 + rt * jt * inv_i
    return (
        new_x,
        new_y,
        np.where(contact, vx2, vx),
        np.where(contact, vy2, vy),
        np.where(contact, om2, omega),
        contact,
        nx,
        ny,
    )


def settle(
    world: World,
    cars: IntpArray,
    x: FloatArray,
    y: FloatArray,
    heading: FloatArray,
    vx: FloatArray,
    vy: FloatArray,
    omega: FloatArray,
    passes: int,
    *,
    impulse: bool = True,
) -> tuple[
    FloatArray,
    FloatArray,
    FloatArray,
    FloatArray,
    FloatArray,
    BoolArray,
    FloatArray,
    FloatArray,
    BoolArray,
]:
    """Repeat :func:`push_out` (with bounce) on the cars still touching, up to ``passes`` times.

    Returns:
        Like :func:`push_out`: x, y, vx, vy, omega, touched at all, and the last contact normal;
        and (n,) True for cars that still touched in the last pass (not checked again).
    """
    x, y, vx, vy, omega = (a.copy() for a in (x, y, vx, vy, omega))
    touched = np.zeros(x.shape, dtype=bool)
    wnx, wny = np.zeros_like(x), np.zeros_like(x)
    close = np.arange(x.shape[0])
    for _ in range(passes):
        if not close.size:
            break
        x[close], y[close], vx[close], vy[close], omega[close], hit, nx, ny = push_out(
            world,
            cars[close],
            x[close],
            y[close],
            heading[close],
            vx[close],
            vy[close],
            omega[close],
            impulse=impulse,
        )
        close = close[hit]
        touched[close] = True
        wnx[close], wny[close] = nx[hit], ny[hit]
    unsettled = np.zeros(x.shape, dtype=bool)
    unsettled[close] = True
    return x, y, vx, vy, omega, touched, wnx, wny, unsettled


def move(
    world: World,
    x: FloatArray,
    y: FloatArray,
    heading: FloatArray,
    vx: FloatArray,
    vy: FloatArray,
    omega: FloatArray,
) -> Motion:
    """Advance every car by one step of its velocity and yaw rate, bouncing off walls.

    Args:
        world: the world (tracks of the cars, car parameters).
        x, y, heading, vx, vy, omega: (N,) poses and velocities after :func:`accelerate`.

    Returns:
        The cars at the end of the step, which of them touched a wall, and the normals.
    """
    car = world.params.car
    reach = car.half_diagonal
    point_speed = np.hypot(vx, vy) + np.abs(omega) * reach
    d_c = sdf_nearest(world, slice(None), x, y)
    margin = reach + CONTACT_SKIN + BROAD_MARGIN_CELLS / world.car_inv_cell
    near = d_c < margin + point_speed
    out_x = x + vx
    out_y = y + vy
    out_h = heading + omega
    touched = np.zeros(x.shape, dtype=bool)
    wnx, wny = np.zeros_like(x), np.zeros_like(x)
    if not near.any():
        return Motion(out_x, out_y, out_h, vx, vy, omega, touched, wnx, wny)
    idx = np.flatnonzero(near)
    sub = _substeps(world, idx, x[idx], y[idx], heading[idx], vx[idx], vy[idx], omega[idx])
    out_vx, out_vy, out_om = vx.copy(), vy.copy(), omega.copy()
    outs = Motion(out_x, out_y, out_h, out_vx, out_vy, out_om, touched, wnx, wny)
    for out, val in zip(outs, sub, strict=True):
        out[idx] = val
    return outs


def _substeps(
    world: World,
    cars: IntpArray,
    x: FloatArray,
    y: FloatArray,
    h: FloatArray,
    vx: FloatArray,
    vy: FloatArray,
    om: FloatArray,
) -> Motion:
    """Sub-stepped motion of the cars near walls; each car's sub-steps follow its own speed."""
    car = world.params.car
    reach = car.half_diagonal
    limit = car.max_substep_travel
    x, y, h, vx, vy, om = (a.copy() for a in (x, y, h, vx, vy, om))
    margin = reach + CONTACT_SKIN + BROAD_MARGIN_CELLS / world.car_inv_cell[cars]
    remaining = np.ones(len(cars))
    touched = np.zeros(len(cars), dtype=bool)
    unsettled = np.zeros(len(cars), dtype=bool)
    wnx, wny = np.zeros(len(cars)), np.zeros(len(cars))
    active = np.arange(len(cars))
    while active.size:
        a = active
        speed = np.hypot(vx[a], vy[a]) + np.abs(om[a]) * reach
        dt = np.minimum(remaining[a], limit / np.maximum(speed, 1e-12))
        x[a] += vx[a] * dt
        y[a] += vy[a] * dt
        h[a] += om[a] * dt
        left = remaining[a] - dt
        remaining[a] = np.where(dt >= remaining[a], 0.0, left)
        # Only cars whose centre is within reach of a wall can touch one.
        close = a[sdf_nearest(world, cars[a], x[a], y[a]) < margin[a]]
        unsettled[a] = False
        if close.size:
            x[close], y[close], vx[close], vy[close], om[close], hit, nx, ny, still = settle(
                world,
                cars[close],
                x[close],
                y[close],
                h[close],
                vx[close],
                vy[close],
                om[close],
                PASSES_PER_SUBSTEP,
            )
            touched[close] |= hit
            unsettled[close] = still
            wnx[close[hit]], wny[close[hit]] = nx[hit], ny[hit]
        active = a[remaining[a] > 0.0]
    # A car wedged between walls may still touch one: settle it before the step ends.
    close = np.flatnonzero(unsettled)
    if close.size:
        x[close], y[close], vx[close], vy[close], om[close], hit, nx, ny, _ = settle(
            world,
            cars[close],
            x[close],
            y[close],
            h[close],
            vx[close],
            vy[close],
            om[close],
            car.contact_iterations,
        )
        wnx[close[hit]], wny[close[hit]] = nx[hit], ny[hit]
    return Motion(x, y, h, vx, vy, om, touched, wnx, wny)
