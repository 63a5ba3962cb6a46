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

The functions here take and return arrays over cars; the per-car work is done by the compiled
helpers of :mod:`arena.kernels` (``push_out_car``, ``settle_car``, ``substeps_car``), which
:func:`arena.sim.step` calls directly.
"""

from __future__ import annotations

import math
import weakref
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from arena import kernels
from arena.params import CarParams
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


#: :func:`wall_corners` of the tracks in use, each found once (a world is built per race).
_CORNERS: weakref.WeakKeyDictionary[CompiledTrack, FloatArray] = weakref.WeakKeyDictionary()


def wall_corners(track: CompiledTrack) -> FloatArray:
    """(V, 2) the wall vertices of a track that point into the drivable area (convex corners),
    read-only (found once per track).

    A vertex of the wall outline qualifies when the drivable area occupies more than half the
    directions around it, i.e. the wall's angle there is below 180 - ``CORNER_MIN_TURN``
    degrees. Which side is wall is read from the signed distance field along the bisector.
    """
    corners = _CORNERS.get(track)
    if corners is None:
        corners = _find_corners(track)
        corners.setflags(write=False)
        _CORNERS[track] = corners
    return corners


def _find_corners(track: CompiledTrack) -> FloatArray:
    """:func:`wall_corners`, computed."""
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
    """(P, 2) the world's car outline (:func:`outline`: body-frame points, units), computed
    once per world."""
    return world.derived("outline", lambda: kernels.frozen(outline(world.params.car), np.float64))


def wall_args(world: World) -> tuple[Any, ...]:
    """The wall geometry as the wall kernels take it, built once per world.

    ``(constants, ox, oy, sdf, sdf_h, sdf_w, corners, track_id, car_sdf_base, car_inv_cell)``:
    the constant vector (:func:`arena.kernels.car_constants`), the outline points (P,) in
    the car's frame, and the world's arrays.
    """
    def build() -> tuple[Any, ...]:
        pts = car_outline(world)
        h, w = world.sdf_shape
        return (
            kernels.car_constants(world.params.car),
            kernels.frozen(pts[:, 0], np.float64),
            kernels.frozen(pts[:, 1], np.float64),
            kernels.frozen(world.sdf, np.float64),
            int(h),
            int(w),
            kernels.frozen(world.corners, np.float64),
            kernels.frozen(world.track_id, np.int64),
            kernels.frozen(world.car_sdf_base, np.int64),
            kernels.frozen(world.car_inv_cell, np.float64),
        )

    return world.derived("wall_args", build)


def _index(world: World, cars: IntpArray | slice) -> NDArray[np.int64]:
    return np.ascontiguousarray(np.arange(world.n_cars)[cars], dtype=np.int64)


def sdf_nearest(world: World, cars: IntpArray | slice, x: FloatArray, y: FloatArray) -> FloatArray:
    """Signed distance at the grid cell containing each point (no interpolation), units.

    Args:
        world: the world.
        cars: which cars the points belong to (index or slice into the world's cars).
        x, y: (n,) positions, units.
    """
    h, w = world.sdf_shape
    x, y = kernels.floats(x), kernels.floats(y)
    out = np.empty(x.shape[0])
    kernels.sdf_nearest_kernel(
        wall_args(world)[3],
        h,
        w,
        kernels.frozen(world.car_sdf_base[cars], np.int64),
        kernels.floats(world.car_inv_cell[cars]),
        x,
        y,
        out,
    )
    return out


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
    h, w = world.sdf_shape
    px = np.ascontiguousarray(px, dtype=np.float64)
    py = np.ascontiguousarray(py, dtype=np.float64)
    out = np.empty((3, *px.shape))
    kernels.sdf_bilinear_kernel(
        wall_args(world)[3],
        h,
        w,
        kernels.frozen(world.car_sdf_base[cars], np.int64),
        kernels.floats(world.car_inv_cell[cars]),
        px,
        py,
        out,
    )
    return out[0], out[1], out[2]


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
    idx = _index(world, cars)
    out = np.empty((7, idx.shape[0]))
    hit = np.empty(idx.shape[0], dtype=bool)
    kernels.push_out_kernel(
        *wall_args(world),
        idx,
        *(kernels.floats(a) for a in (x, y, heading, vx, vy, omega)),
        bool(impulse),
        out,
        hit,
    )
    return out[0], out[1], out[2], out[3], out[4], hit, out[5], out[6]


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
    n = world.n_cars
    out = np.empty((8, n))
    touched = np.empty(n, dtype=bool)
    kernels.move_kernel(
        *wall_args(world),
        *(kernels.floats(a) for a in (x, y, heading, vx, vy, omega)),
        out,
        touched,
    )
    return Motion(out[0], out[1], out[2], out[3], out[4], out[5], touched, out[6], out[7])
