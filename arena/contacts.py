"""Car-to-car contact: rectangles, impulses along the contact normal, within a race only.

Only the pairs of :attr:`World.pairs` can touch (cars of the same race, collisions on). For
each overlapping pair, :func:`box_contact` runs the separating axis test on the four axes of the
two rectangles: the axis of least overlap gives the contact normal and depth, and the incident
edge clipped to the reference face gives the contact point (the middle of the touching
stretch, so a square head-on hit does not spin and an off-centre one does). :func:`apply`
then applies an impulse along the normal at that point, equal and opposite on the two cars,
with restitution ``car_restitution`` <= 1 (momentum is conserved, kinetic energy never grows),
and moves each car half the depth apart. :func:`resolve` repeats this over all pairs in rounds
of pairs that share no car (so each impulse sees the velocities the previous ones left), then
pushes the moved cars out of walls, for up to ``contact_iterations`` passes.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

import numpy as np
from numpy.typing import NDArray

from arena.params import CarParams
from arena.walls import settle

if TYPE_CHECKING:
    from arena.state import World

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IntpArray = NDArray[np.intp]

#: Cars are moved this much farther apart than the overlap, each (units), so touching is not
#: overlapping after a step.
SEPARATION_SLOP = 1e-6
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
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
    """Separating-axis contact between pairs of car rectangles.

    Args:
        car: the car (its length and width).
        xa, ya, ha: (p,) centre and heading of the first car of each pair.
        xb, yb, hb: (p,) the same for the second car.

    Returns:
        depth (p,) overlap along the normal (<= 0: apart, by at least that much along the
        best separating axis), normal x, y (p,) unit, pointing from the first car to the
        second, and the contact point x, y (p,) in world coordinates.
    """
    hl, hw = 0.5 * car.length, 0.5 * car.width
    ca, sa, cb, sb = np.cos(ha), np.sin(ha), np.cos(hb), np.sin(hb)
    dx, dy = xb - xa, yb - ya
    cos_d = np.abs(ca * cb + sa * sb)
    sin_d = np.abs(sa * cb - ca * sb)
    along = hl + hl * cos_d + hw * sin_d  # both half-extents on a forward axis
    across = hw + hl * sin_d + hw * cos_d  # on a sideways axis
    # Axes: A forward, A right, B forward, B right; projections of the centre offset.
    proj = np.stack(
        [dx * ca + dy * sa, dy * ca - dx * sa, dx * cb + dy * sb, dy * cb - dx * sb], axis=1
    )
    overlap = np.stack([along, across, along, across], axis=1) - np.abs(proj)
    k = np.argmin(overlap, axis=1)
    rows = np.arange(len(k))
    depth = overlap[rows, k]
    axis_x = np.choose(k, [ca, -sa, cb, -sb])
    axis_y = np.choose(k, [sa, ca, sb, cb])
    sgn = np.where(proj[rows, k] >= 0.0, 1.0, -1.0)
    nx, ny = axis_x * sgn, axis_y * sgn  # from A to B

    # Reference box R owns the axis; the incident box I is the other one. n_r points from R
    # towards I.
    ref_is_a = k < 2
    rx_c, ry_c = np.where(ref_is_a, xa, xb), np.where(ref_is_a, ya, yb)
    ix_c, iy_c = np.where(ref_is_a, xb, xa), np.where(ref_is_a, yb, ya)
    nrx, nry = np.where(ref_is_a, nx, -nx), np.where(ref_is_a, ny, -ny)
    tx, ty = -nry, nrx
    ref_half_n = np.where(k % 2 == 0, hl, hw)
    ref_half_t = np.where(k % 2 == 0, hw, hl)
    face = rx_c * nrx + ry_c * nry + ref_half_n
    ref_t = rx_c * tx + ry_c * ty
    # Incident edge: the edge of I whose outward normal points most against n_r.
    ci, si = np.where(ref_is_a, cb, ca), np.where(ref_is_a, sb, sa)
    f_dot, r_dot = ci * nrx + si * nry, -si * nrx + ci * nry
    use_f = np.abs(f_dot) >= np.abs(r_dot)
    against = np.where(np.where(use_f, f_dot, r_dot) >= 0.0, -1.0, 1.0)
    fn_x = np.where(use_f, ci, -si) * against
    fn_y = np.where(use_f, si, ci) * against
    half_n = np.where(use_f, hl, hw)
    half_e = np.where(use_f, hw, hl)
    ex, ey = -fn_y, fn_x  # edge direction
    mx, my = ix_c + fn_x * half_n, iy_c + fn_y * half_n
    # Clip the edge [m - half_e e, m + half_e e] to the reference face's extent along t.
    m_t = mx * tx + my * ty
    e_t = ex * tx + ey * ty  # |e_t| >= 1/sqrt(2) by the choice of edge
    lam_a = (ref_t - ref_half_t - m_t) / e_t
    lam_b = (ref_t + ref_half_t - m_t) / e_t
    lo = np.maximum(np.minimum(lam_a, lam_b), -half_e)
    hi = np.minimum(np.maximum(lam_a, lam_b), half_e)
    empty = lo > hi
    lo = np.where(empty, np.clip(lo, -half_e, half_e), lo)
    hi = np.where(empty, lo, hi)
    p1x, p1y = mx + lo * ex, my + lo * ey
    p2x, p2y = mx + hi * ex, my + hi * ey
    sep1 = face - (p1x * nrx + p1y * nry)  # > 0: this end is inside R
    sep2 = face - (p2x * nrx + p2y * nry)
    keep1 = sep1 > 0.0
    keep2 = sep2 > 0.0
    both = keep1 & keep2
    only1 = keep1 & ~keep2
    only2 = keep2 & ~keep1
    # With no end inside (touching or apart), the deeper end stands for the contact.
    deeper1 = sep1 >= sep2
    w1 = np.where(both, 0.5, np.where(only1, 1.0, np.where(only2, 0.0, deeper1 * 1.0)))
    w2 = 1.0 - w1
    sep = w1 * sep1 + w2 * sep2
    px = w1 * p1x + w2 * p2x + nrx * (0.5 * sep)
    py = w1 * p1y + w2 * p2y + nry * (0.5 * sep)
    return depth, nx, ny, px, py


def apply(
    car: CarParams,
    a: tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray],
    b: tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray],
    contact: tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray],
    share_a: FloatArray | float = 0.5,
) -> tuple[tuple[FloatArray, ...], tuple[FloatArray, ...]]:
    """Impulse and separation of pairs of cars in contact.

    Args:
        car: the car (mass, inertia, restitution).
        a: (x, y, vx, vy, omega) of the first cars, each (p,).
        b: the same for the second cars.
        contact: (depth, normal x, normal y, point x, point y) from :func:`box_contact`.
        share_a: (p,) or scalar, the part of the separation the first car makes (the second
            makes the rest); 0.5 splits it equally.

    Returns:
        The new (x, y, vx, vy, omega) of the first and of the second cars. Pairs with depth
        <= 0 are unchanged; an impulse acts only while the cars close along the normal.
    """
    xa, ya, vxa, vya, wa = a
    xb, yb, vxb, vyb, wb = b
    depth, nx, ny, px, py = contact
    inv_m, inv_i = 1.0 / car.mass, 1.0 / car.inertia
    rax, ray = px - xa, py - ya
    rbx, rby = px - xb, py - yb
    # Relative velocity of the contact point (B's minus A's), v + omega x r.
    rvx = (vxb - wb * rby) - (vxa - wa * ray)
    rvy = (vyb + wb * rbx) - (vya + wa * rax)
    vn = rvx * nx + rvy * ny
    ran = rax * ny - ray * nx
    rbn = rbx * ny - rby * nx
    touching = depth > 0.0
    closing = touching & (vn < 0.0)
    j = np.where(closing, -(1.0 + car.car_restitution) * vn, 0.0)
    j = j / (2.0 * inv_m + (ran * ran + rbn * rbn) * inv_i)
    jx, jy = j * nx, j * ny
    shift = np.where(touching, depth + 2.0 * SEPARATION_SLOP, 0.0)
    shift_a = shift * share_a
    shift_b = shift - shift_a
    new_a = (
        xa - nx * shift_a,
        ya - ny * shift_a,
        vxa - jx * inv_m,
        vya - jy * inv_m,
        wa - ran * j * inv_i,
    )
    new_b = (
        xb + nx * shift_b,
        yb + ny * shift_b,
        vxb + jx * inv_m,
        vyb + jy * inv_m,
        wb + rbn * j * inv_i,
    )
    return new_a, new_b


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

    Each pass finds the overlapping pairs (separating axis test) and resolves them in rounds
    of pairs that share no car (each pair in the first round where neither of its cars is
    taken by an earlier pair), so each impulse sees the velocities the previous rounds left;
    then it pushes the moved cars out of walls. A car held against a wall (its wall normal
    opposes the push) does not yield: the other car makes the whole separation. Passes stop
    when nothing overlaps, at most ``contact_iterations``. Cars that still overlap then (a jam
    of many cars pushing into a corner) go back to where they were at the start of the step,
    keeping their new velocities, and so do the cars that this makes them overlap, until
    nothing does: a step never ends with two cars overlapping when it began with none.

    Args:
        world: the world (its pairs of cars that can touch, the car parameters).
        start: (x, y, heading) (N,) at the start of the step.
        x, y, heading, vx, vy, omega: (N,) after the wall stage.
        wall_nx, wall_ny: (N,) normal of each car's last wall contact this step (0: none).

    Returns:
        The cars after the contacts, which touched another car, which were pushed into a wall.
    """
    n = x.shape[0]
    touched = np.zeros(n, dtype=bool)
    walled = np.zeros(n, dtype=bool)
    pairs = world.pairs
    if pairs.shape[0] == 0:
        return CarContacts(x, y, heading, vx, vy, omega, touched, walled)
    car = world.params.car
    reach2 = (2.0 * car.half_diagonal) ** 2
    ia, ib = pairs[:, 0], pairs[:, 1]
    near = np.flatnonzero((x[ib] - x[ia]) ** 2 + (y[ib] - y[ia]) ** 2 < reach2)
    if not near.size:
        return CarContacts(x, y, heading, vx, vy, omega, touched, walled)
    x, y, heading = x.copy(), y.copy(), heading.copy()
    vx, vy, omega = vx.copy(), vy.copy(), omega.copy()
    wall_nx, wall_ny = wall_nx.copy(), wall_ny.copy()
    state = (x, y, vx, vy, omega)
    first = np.empty(n, dtype=np.intp)
    over = _overlapping(car, pairs, near, x, y, heading)
    for _ in range(car.contact_iterations):
        if not over.size:
            break
        touched[ia[over]] = True
        touched[ib[over]] = True
        todo = over
        while todo.size:
            # A round: the pairs that come first for both of their cars (they share no car).
            pos = np.arange(todo.size)
            first[ia[todo]] = todo.size
            first[ib[todo]] = todo.size
            np.minimum.at(first, ia[todo], pos)
            np.minimum.at(first, ib[todo], pos)
            pick = (first[ia[todo]] == pos) & (first[ib[todo]] == pos)
            sel = todo[pick]
            todo = todo[~pick]
            a, b = ia[sel], ib[sel]
            contact = box_contact(car, x[a], y[a], heading[a], x[b], y[b], heading[b])
            _, nx, ny, _, _ = contact
            held_a = wall_nx[a] * nx + wall_ny[a] * ny > HELD_COSINE
            held_b = wall_nx[b] * nx + wall_ny[b] * ny < -HELD_COSINE
            share_a = np.where(held_a & ~held_b, 0.0, np.where(held_b & ~held_a, 1.0, 0.5))
            new_a, new_b = apply(
                car, tuple(v[a] for v in state), tuple(v[b] for v in state), contact, share_a
            )
            for arr, va, vb in zip(state, new_a, new_b, strict=True):
                arr[a] = va
                arr[b] = vb
        # Cars pushed by other cars must not end in a wall.
        moved = np.unique(pairs[over])
        x[moved], y[moved], vx[moved], vy[moved], omega[moved], hit, wnx, wny, _ = settle(
            world,
            moved,
            x[moved],
            y[moved],
            heading[moved],
            vx[moved],
            vy[moved],
            omega[moved],
            car.contact_iterations,
        )
        walled[moved] |= hit
        wall_nx[moved[hit]], wall_ny[moved[hit]] = wnx[hit], wny[hit]
        near = np.flatnonzero((x[ib] - x[ia]) ** 2 + (y[ib] - y[ia]) ** 2 < reach2)
        over = _overlapping(car, pairs, near, x, y, heading)
    # Last resort: what still overlaps stays where it was (an overlap-free, wall-free pose).
    x0, y0, h0 = start
    back = np.zeros(n, dtype=bool)
    while over.size:
        cars = np.unique(pairs[over])
        fresh = cars[~back[cars]]
        if not fresh.size:
            break  # the start poses overlapped already (a pile-up placed by hand)
        back[fresh] = True
        x[fresh], y[fresh], heading[fresh] = x0[fresh], y0[fresh], h0[fresh]
        near = np.flatnonzero((x[ib] - x[ia]) ** 2 + (y[ib] - y[ia]) ** 2 < reach2)
        over = _overlapping(car, pairs, near, x, y, heading)
    return CarContacts(x, y, heading, vx, vy, omega, touched, walled)


def _overlapping(
    car: CarParams,
    pairs: NDArray[np.intp],
    near: NDArray[np.intp],
    x: FloatArray,
    y: FloatArray,
    heading: FloatArray,
) -> NDArray[np.intp]:
    """Indices (into ``pairs``) of the pairs among ``near`` whose rectangles overlap."""
    a, b = pairs[near, 0], pairs[near, 1]
    return near[box_depth(car, x[a], y[a], heading[a], x[b], y[b], heading[b]) > 0.0]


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
    hl, hw = 0.5 * car.length, 0.5 * car.width
    ca, sa, cb, sb = np.cos(ha), np.sin(ha), np.cos(hb), np.sin(hb)
    dx, dy = xb - xa, yb - ya
    cos_d = np.abs(ca * cb + sa * sb)
    sin_d = np.abs(sa * cb - ca * sb)
    along = hl + hl * cos_d + hw * sin_d
    across = hw + hl * sin_d + hw * cos_d
    o1 = along - np.abs(dx * ca + dy * sa)
    o2 = across - np.abs(dy * ca - dx * sa)
    o3 = along - np.abs(dx * cb + dy * sb)
    o4 = across - np.abs(dy * cb - dx * sb)
    return np.minimum(np.minimum(o1, o2), np.minimum(o3, o4))
