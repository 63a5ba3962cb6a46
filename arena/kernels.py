"""Compiled kernels of the core: every rule of a step written once, per car, in numba.

The stage modules (:mod:`arena.dynamics`, :mod:`arena.walls`, :mod:`arena.contacts`,
:mod:`arena.sensors`, :mod:`arena.scoring`) keep their array functions and call the entry
kernels here (``*_kernel``); :func:`step_kernel` and :func:`observe_kernel` run a whole step,
or every sensor, in one call through the same per-car helpers (``*_car``, ``*_pair``,
``*_point``), so each rule has one implementation. A car's result depends only on its own
inputs (and, in a race with collisions on, on the cars of its race): loops run over cars one
at a time, in order, with no reduction across cars, so a batch of N gives bit for bit the
results of N batches of one, and the same inputs always give the same outputs. Arithmetic is
float64 throughout and never reassociated (no fast-math).

Parameters reach the kernels at run time as one float64 vector (:func:`car_constants`,
indexed by the constants below), never as compiled-in globals: a cached kernel
(``cache=True``) does not notice a changed constant in another module, a run-time vector
always holds the current values. Inside a kernel the vector becomes a tuple of floats
(:func:`unpack`). numba counts references of every array handed to a function that is
not inlined (an atomic increment on the way in and a decrement on the way out, per array and
call), so the helpers a car-step calls are inlined (below), and the rarer ones compiled as
calls take their arrays one by one or in small tuples.

For the same reason the helpers of a car's step (its program's action, its move with the wall
contacts, its scoring) are inlined into their callers by numba (``inline="always"``): as calls
they took a sixth of a time trial's time in reference counting alone, and inlined the trial
runs about 1.5 times as fast, with the same results. numba inlines only calls of at most 30
arguments (CPython passes more in a tuple, which its inliner refuses), so
:func:`program_action_car` takes the car's pose and sizes as tuples. Inlining lengthens the
cold compile (the cached kernels load as fast as before).

Threads: the kernels of a step and of the stages are serial, so ``NUMBA_NUM_THREADS`` changes
nothing there. The exceptions are :func:`trials_kernel` and :func:`races_kernel`, which run many
whole steps: each opens one parallel region per call (not per step) and spreads the cars (time
trials) or the races over numba's threads; those are independent, so the result does not
depend on the number of threads. A ``prange`` over the cars of every step was measured and
dropped: on a shared 2-core machine the second thread waited for a core at every
parallel region (``docs/performance.md``). Process-pool backends set one numba thread per
worker.

The file's sections, in order: the constant vector, shared helpers, dynamics, walls, car to
car, sensors, scoring, the whole step, and the driver programs with the time trials and races
that run them. It stays one file: a cached kernel is recompiled when its own module changes,
not when a helper it calls in another module does.
"""

from __future__ import annotations

import functools
import math
from typing import Any

import numba
import numpy as np
from numba.core.extending import overload
from numpy.typing import NDArray

from arena.params import CarParams

FloatArray = NDArray[np.float64]

#: Cells of signed distance added around every track's grid, so that a car's outline pushed a
#: little beyond the border still reads a correct (conservative) distance. The kernels compile
#: it in, so it lives here: a cached kernel notices a change to its own module only.
SDF_PAD = 4

#: The most sub-steps of one car's move in a step (:func:`substeps_car`): up to 4096 x
#: ``max_substep_travel`` (5,120 units a step by default, 700 times a car's top speed) a move
#: is checked against the walls all along; a faster one, which only a state set by hand can
#: hold, ends its step in one last sub-step, through any wall.
MAX_SUBSTEPS = 4096


def frozen(a: NDArray[Any], dtype: Any) -> NDArray[Any]:
    """A read-only C-contiguous view (or copy) of ``a``: kernels see one array type."""
    out = np.ascontiguousarray(a, dtype=dtype).view()
    out.setflags(write=False)
    return out


def floats(a: NDArray[Any] | float) -> FloatArray:
    """``a`` as a C-contiguous float64 array (no copy when it already is one)."""
    return np.ascontiguousarray(a, dtype=np.float64)

# --- the constant vector ------------------------------------------------------------------

HALF_LENGTH = 0
HALF_WIDTH = 1
INV_MASS = 2
INV_INERTIA = 3
DRAG = 4
MOTOR_FORWARD = 5
MOTOR_BACKWARD = 6
INV_TURNING_RADIUS = 7
MAX_YAW_CHANGE = 8
GRIP = 9
TAN_SLIP = 10
WALL_RESTITUTION = 11
WALL_FRICTION = 12
CAR_RESTITUTION = 13
MAX_SUBSTEP_TRAVEL = 14
REACH = 15
CONTACT_ITERATIONS = 16
CONTACT_SKIN = 17
CONTACT_TOLERANCE = 18
BROAD_MARGIN_CELLS = 19
PASSES_PER_SUBSTEP = 20
SEPARATION_SLOP = 21
HELD_COSINE = 22
PAIR_REACH2 = 23
WALL_SAMPLES = 24
MAX_REACH = 25
SPEED_SCALE = 26
HEADING_SCALE = 27
NEWTONIAN_SCALE = 28
CAR_CONTACT_ITERATIONS = 29
JAM_BISECTIONS = 30
SPIN_RECOVERY = 31
SPIN_THRESHOLD = 32
N_CONSTANTS = 33

#: Rows of the float output block of :func:`step_kernel`.
F_X, F_Y, F_VX, F_VY, F_HEADING, F_OMEGA, F_ARC, F_PROGRESS = range(8)
#: Rows of its int output block.
I_NEXT, I_PASSED, I_LAPS, I_FINISH_STEP, I_WALL_HITS, I_CAR_HITS = range(6)
#: The int block of :func:`trials_kernel` and :func:`races_kernel` has one row more: the steps
#: each car was simulated (a time-trial car at a fixed point stops early, :func:`trial_car`).
I_STEPS = 6
#: Rows of its bool output block.
B_FINISHED, B_WALL_CONTACT, B_CAR_CONTACT = range(3)
#: The largest wall sensor angle from the heading, rad: the forward half-plane, with room for
#: the rounding of pi / 2 written in degrees or as a fraction.
MAX_SENSOR_ANGLE = math.pi / 2 + 1e-9


@functools.lru_cache(maxsize=64)
def car_constants(car: CarParams) -> FloatArray:
    """(N_CONSTANTS,) the car's parameters and the stages' constants, as the kernels read them.

    Derived values are computed here exactly as the stages define them (``1 / mass``,
    ``tan(slip_threshold)``, ...), so a kernel does the same arithmetic.
    """
    from arena import contacts, sensors, walls

    k = np.zeros(N_CONSTANTS)
    k[HALF_LENGTH] = 0.5 * car.length
    k[HALF_WIDTH] = 0.5 * car.width
    k[INV_MASS] = 1.0 / car.mass
    k[INV_INERTIA] = 1.0 / car.inertia
    k[DRAG] = car.drag
    k[MOTOR_FORWARD] = car.motor_forward
    k[MOTOR_BACKWARD] = car.motor_backward
    k[INV_TURNING_RADIUS] = 1.0 / car.turning_radius
    k[MAX_YAW_CHANGE] = car.max_yaw_change
    k[GRIP] = car.grip
    k[TAN_SLIP] = np.tan(car.slip_threshold)
    k[WALL_RESTITUTION] = car.wall_restitution
    k[WALL_FRICTION] = car.wall_friction
    k[CAR_RESTITUTION] = car.car_restitution
    k[MAX_SUBSTEP_TRAVEL] = car.max_substep_travel
    k[REACH] = car.half_diagonal
    k[CONTACT_ITERATIONS] = car.contact_iterations
    k[CAR_CONTACT_ITERATIONS] = car.car_contact_iterations
    k[JAM_BISECTIONS] = contacts.JAM_BISECTIONS
    k[SPIN_RECOVERY] = car.spin_recovery
    k[SPIN_THRESHOLD] = car.spin_threshold
    k[CONTACT_SKIN] = walls.CONTACT_SKIN
    k[CONTACT_TOLERANCE] = walls.CONTACT_TOLERANCE
    k[BROAD_MARGIN_CELLS] = walls.BROAD_MARGIN_CELLS
    k[PASSES_PER_SUBSTEP] = walls.PASSES_PER_SUBSTEP
    k[SEPARATION_SLOP] = contacts.SEPARATION_SLOP
    k[HELD_COSINE] = contacts.HELD_COSINE
    k[PAIR_REACH2] = (2.0 * car.half_diagonal) ** 2
    k[WALL_SAMPLES] = sensors.WALL_SAMPLES
    k[MAX_REACH] = sensors.MAX_REACH
    k[SPEED_SCALE] = sensors.NEWTONIAN_SCALE / car.top_speed
    k[HEADING_SCALE] = sensors.NEWTONIAN_SCALE / math.pi
    k[NEWTONIAN_SCALE] = sensors.NEWTONIAN_SCALE
    k.setflags(write=False)
    return k


@numba.njit(cache=True)
def unpack(k):
    """The constant vector as a tuple of N_CONSTANTS floats (passed to helpers by value)."""
    return (
        k[0], k[1], k[2], k[3], k[4], k[5], k[6], k[7], k[8], k[9],
        k[10], k[11], k[12], k[13], k[14], k[15], k[16], k[17], k[18], k[19],
        k[20], k[21], k[22], k[23], k[24], k[25], k[26], k[27], k[28], k[29],
        k[30], k[31], k[32],
    )


# --- shared helpers -------------------------------------------------------------------------


@numba.njit(cache=True)
def wrap(a):
    """An angle wrapped into (-pi, pi]: ``pi - (pi - a) mod 2 pi``, the formula of
    :func:`arena.sensors.wrap_angle`, bit for bit (the modulo is skipped where it returns its
    argument; where it rounds up to 2 pi, for a tiny negative ``pi - a``, it counts as 0)."""
    t = math.pi - a
    if not (0.0 <= t < 2.0 * math.pi):
        t = t % (2.0 * math.pi)
        if t == 2.0 * math.pi:
            t = 0.0
    return math.pi - t


@numba.njit(cache=True)
def length(x, y):
    """|(x, y)| as ``sqrt(x * x + y * y)`` (a quarter of the cost of ``math.hypot``; the
    values here are far from overflow)."""
    return math.sqrt(x * x + y * y)


def floor(x):
    """``np.floor`` of a float as the kernels call it: ``np.floor`` itself on the CPU; numba's
    CUDA target has no ``np.floor``, and :mod:`arena.gpu` gives it the device's own floor
    (the same IEEE operation, bit for bit)."""
    return np.floor(x)


def rint(x):
    """``np.rint`` of a float as the kernels call it (see :func:`floor`)."""
    return np.rint(x)


def sign(x):
    """``np.sign`` of a float as the kernels call it (see :func:`floor`): -1, 1, or ``x``
    itself for a zero or NaN."""
    return np.sign(x)


@overload(floor, target="cpu")
def _floor_cpu(x):
    return lambda x: np.floor(x)


@overload(rint, target="cpu")
def _rint_cpu(x):
    return lambda x: np.rint(x)


@overload(sign, target="cpu")
def _sign_cpu(x):
    return lambda x: np.sign(x)


@numba.njit(cache=True)
def grid_index(v, top):
    """The cell of grid coordinate ``v`` (|v| < 2**63) clipped into [0, top].

    Truncation towards zero, then clipping the integer, gives the cell of the coordinate
    clipped into [0, top] without float comparisons (on x86 a NaN reads cell 0).
    """
    return min(max(int(v), 0), top)


@numba.njit(cache=True)
def state_problem(car_n_cp, next_checkpoint, x, y, vx, vy, heading, omega):
    """The first car whose state the kernels cannot read, and why: ``(i, 1)`` a dynamics
    value that is not finite, ``(i, 2)`` a next checkpoint outside ``0..car_n_cp[i] - 1``;
    ``(-1, 0)`` for none. All (N,)."""
    for i in range(x.shape[0]):
        if not (math.isfinite(x[i]) and math.isfinite(y[i]) and math.isfinite(vx[i])
                and math.isfinite(vy[i]) and math.isfinite(heading[i])
                and math.isfinite(omega[i])):
            return i, 1
        if next_checkpoint[i] < 0 or next_checkpoint[i] >= car_n_cp[i]:
            return i, 2
    return -1, 0


# --- dynamics -------------------------------------------------------------------------------


@numba.njit(cache=True)
def decode_action(a):
    """Drive and steer in {-1, 0, 1} of a discrete action ``drive * 3 + steer``."""
    return float(a // 3 - 1), float(a % 3 - 1)


@numba.njit(cache=True)
def accelerate_car(kt, vx, vy, c, s, omega, drive, steer):
    """One car's velocity and yaw rate after motor, drag, steering and tyres (see dynamics);
    ``c``, ``s``: the cosine and sine of its heading."""
    v_fwd = vx * c + vy * s
    v_lat = vy * c - vx * s
    target = steer * v_fwd * kt[INV_TURNING_RADIUS]
    limit = kt[MAX_YAW_CHANGE]
    if abs(omega) > abs(v_fwd) * kt[INV_TURNING_RADIUS] + kt[SPIN_THRESHOLD]:
        limit = kt[SPIN_RECOVERY]  # spinning past what the tyres hold: they slide
    new_omega = omega + min(max(target - omega, -limit), limit)
    force = drive * (kt[MOTOR_FORWARD] if drive > 0.0 else kt[MOTOR_BACKWARD])
    inv_m = kt[INV_MASS]
    v_fwd = v_fwd + (force - kt[DRAG] * v_fwd) * inv_m
    v_lat = v_lat - kt[DRAG] * v_lat * inv_m
    abs_lat = abs(v_lat)
    if abs_lat <= abs(v_fwd) * kt[TAN_SLIP]:
        kept = 0.0  # rolling tyres remove all sideways velocity
    else:
        kept = max(abs_lat - kt[GRIP] * inv_m, 0.0)
    v_lat = math.copysign(kept, v_lat)
    return v_fwd * c - v_lat * s, v_fwd * s + v_lat * c, new_omega


@numba.njit(cache=True)
def controls_kernel(actions, drive, steer):
    """Decode (n,) int64 actions into drive, steer (n,); returns the first bad index or -1."""
    for i in range(actions.shape[0]):
        if actions[i] < 0 or actions[i] > 8:
            return i
    for i in range(actions.shape[0]):
        drive[i], steer[i] = decode_action(actions[i])
    return -1


@numba.njit(cache=True)
def accelerate_kernel(k, vx, vy, heading, omega, drive, steer, out):
    """:func:`accelerate_car` over (n,) arrays into ``out`` (3, n): vx, vy, omega."""
    kt = unpack(k)
    for i in range(vx.shape[0]):
        out[0, i], out[1, i], out[2, i] = accelerate_car(
            kt, vx[i], vy[i], math.cos(heading[i]), math.sin(heading[i]), omega[i], drive[i],
            steer[i],
        )


# --- walls ----------------------------------------------------------------------------------


@numba.njit(cache=True)
def sdf_nearest_point(sdf, base, inv, h, w, x, y):
    """Signed distance of the padded-grid cell containing (x, y) (no interpolation)."""
    ix = grid_index(x * inv + SDF_PAD, w - 1)
    iy = grid_index(y * inv + SDF_PAD, h - 1)
    return sdf[np.uint64(base + iy * w + ix)]  # unsigned: no negative-index wraparound


@numba.njit(cache=True)
def bilinear_cell(sdf, base, inv, h, stride, px, py):
    """The cell of (px, py) for bilinear interpolation: its corner values d00, d10, d01,
    d11 and the fractions tx, ty of the point across it."""
    fx = px * inv + (SDF_PAD - 0.5)
    fy = py * inv + (SDF_PAD - 0.5)
    ix = min(max(floor(fx), 0.0), stride - 2.0)
    iy = min(max(floor(fy), 0.0), h - 2.0)
    i00 = np.uint64(base + int(iy) * stride + int(ix))  # unsigned: no wraparound test
    d00 = sdf[i00]
    d10 = sdf[i00 + np.uint64(1)]
    d01 = sdf[i00 + np.uint64(stride)]
    d11 = sdf[i00 + np.uint64(stride + 1)]
    return d00, d10, d01, d11, fx - ix, fy - iy


@numba.njit(cache=True)
def sdf_distance_point(sdf, base, inv, h, stride, px, py):
    """Bilinear signed distance at (px, py), the value of :func:`sdf_bilinear_point`."""
    d00, d10, d01, d11, tx, ty = bilinear_cell(sdf, base, inv, h, stride, px, py)
    top = d00 + tx * (d10 - d00)
    bottom = d01 + tx * (d11 - d01)
    return top + ty * (bottom - top)


@numba.njit(cache=True, inline="always")
def bilinear_at(sdf, i00, stride, tx, ty):
    """The bilinear value across the cell whose first corner is ``sdf[i00]`` (row length
    ``stride``) at fractions ``tx, ty``: :func:`sdf_distance_point` of a point whose cell and
    fractions are known."""
    i = np.uint64(i00)  # unsigned: no wraparound test
    d00 = sdf[i]
    d10 = sdf[i + np.uint64(1)]
    d01 = sdf[i + np.uint64(stride)]
    d11 = sdf[i + np.uint64(stride + 1)]
    top = d00 + tx * (d10 - d00)
    bottom = d01 + tx * (d11 - d01)
    return top + ty * (bottom - top)


@numba.njit(cache=True)
def sdf_bilinear_point(sdf, base, inv, h, stride, px, py):
    """Bilinear signed distance at (px, py) and its gradient x, y."""
    d00, d10, d01, d11, tx, ty = bilinear_cell(sdf, base, inv, h, stride, px, py)
    top = d00 + tx * (d10 - d00)
    bottom = d01 + tx * (d11 - d01)
    dist = top + ty * (bottom - top)
    grad_x = ((d10 - d00) + ty * ((d11 - d01) - (d10 - d00))) * inv
    grad_y = (bottom - top) * inv
    return dist, grad_x, grad_y


@numba.njit(cache=True)
def outline_scratch(ox, oy):
    """The ``outline`` the wall contacts take: the car's outline points ``ox, oy`` (P,) in
    its frame, and room for one car's points where it stands: their cells (P,) int64 and
    their places across those cells (2, P) (the fractions in x and y). One per thread: a
    car's contact test writes the room."""
    return ox, oy, np.empty(ox.shape[0], np.int64), np.empty((2, ox.shape[0]))


@numba.njit(cache=True, inline="always")
def push_out_car(
    kt, outline, sdf, sdf_h, sdf_w, base, inv, corners, t, x, y, c, s, vx, vy, omega, impulse
):
    """One car's deepest wall contact, resolved once (see :func:`arena.walls.push_out`).

    Args:
        kt: the constants tuple.
        outline: the outline points (P,) x and y in the car's frame, and room for the
            points' cells (P,) int64 and their places (2, P) (:func:`outline_scratch`).
        sdf, sdf_h, sdf_w: the padded distance fields and their shape.
        base, inv: the car's offset in ``sdf`` and 1 / cell of its track.
        corners, t: (T, V, 2) the walls' convex corners, and the car's track.
        x, y: centre; c, s: cosine and sine of the heading; vx, vy, omega: velocities.
        impulse: bounce as well as push out.

    Returns:
        x, y, vx, vy, omega, contact found, normal x, y (0 without contact).
    """
    skin = kt[CONTACT_SKIN]
    ox, oy, cell, place = outline
    n_points = ox.shape[0]
    # Outline points against the distance field: the deepest one, and the penetration-
    # weighted centre of the points in the skin (a square hit acts through the middle). The
    # points' cells are found in one pass of their own, with no branch and no load, which
    # LLVM can vectorise, before the field is read: turning a position into a cell is most of
    # the cost of a point, and one point's reads do not wait on the next one's conversions.
    for p in range(n_points):
        rx = c * ox[p] - s * oy[p]
        ry = s * ox[p] + c * oy[p]
        fx = (x + rx) * inv + (SDF_PAD - 0.5)
        fy = (y + ry) * inv + (SDF_PAD - 0.5)
        ix = grid_index(fx, sdf_w - 2)
        iy = grid_index(fy, sdf_h - 2)
        cell[p] = base + iy * sdf_w + ix
        place[0, p] = fx - ix
        place[1, p] = fy - iy
    best = 0.0
    deepest = 0
    w_sum = w_rx = w_ry = 0.0
    for p in range(n_points):
        d = bilinear_at(sdf, cell[p], sdf_w, place[0, p], place[1, p])
        if p == 0 or d < best:
            best = d
            deepest = p
        if not d >= skin:  # a point out of the skin adds weight 0 (NaN adds as it would)
            w = max(skin - d, 0.0)
            w_sum += w
            w_rx += w * (c * ox[p] - s * oy[p])
            w_ry += w * (s * ox[p] + c * oy[p])
    depth_p = skin - best

    # Wall corners inside the rectangle: depth to the nearest face, normal = that face's.
    # A corner farther from the centre than the rectangle's (skin-grown) corners cannot be
    # inside it; the margin covers the rounding of the rotation.
    hl_skin = kt[HALF_LENGTH] + skin
    hw_skin = kt[HALF_WIDTH] + skin
    reach2 = (hl_skin * hl_skin + hw_skin * hw_skin) * (1.0 + 1e-9)
    depth_c = -np.inf
    pf_j = pr_j = lf_j = lr_j = dx_j = dy_j = 0.0
    for v in range(corners.shape[1]):
        dx = corners[t, v, 0] - x
        dy = corners[t, v, 1] - y
        if dx * dx + dy * dy >= reach2:
            continue
        lf = dx * c + dy * s
        lr = dy * c - dx * s
        pen_f = hl_skin - abs(lf)
        pen_r = hw_skin - abs(lr)
        if pen_f > 0.0 and pen_r > 0.0:
            dv = min(pen_f, pen_r)
            if dv > depth_c:  # the first of the deepest
                depth_c, pf_j, pr_j, lf_j, lr_j, dx_j, dy_j = dv, pen_f, pen_r, lf, lr, dx, dy

    use_c = depth_c > depth_p
    depth = depth_c if use_c else depth_p
    if not depth > kt[CONTACT_TOLERANCE]:
        return x, y, vx, vy, omega, False, 0.0, 0.0
    if use_c:
        # The car moves away from the corner: against the normal of the face it entered.
        along_f = pf_j <= pr_j
        side = sign(lf_j) if along_f else sign(lr_j)
        nx = -side * (c if along_f else -s)
        ny = -side * (s if along_f else c)
        px, py = dx_j, dy_j
    else:
        # The field's gradient at the deepest point is the wall normal.
        rx = c * ox[deepest] - s * oy[deepest]
        ry = s * ox[deepest] + c * oy[deepest]
        _, nx, ny = sdf_bilinear_point(sdf, base, inv, sdf_h, sdf_w, x + rx, y + ry)
        norm = length(nx, ny)
        if norm < 1e-9:  # a vanishing gradient (never seen in practice): towards the centre
            nx, ny = -rx, -ry
            norm = length(nx, ny)
        nx = nx / norm
        ny = ny / norm
        total = max(w_sum, 1e-300)
        px = w_rx / total
        py = w_ry / total
    new_x = x + nx * depth
    new_y = y + ny * depth
    if not impulse:
        return new_x, new_y, vx, vy, omega, True, nx, ny

    inv_m = kt[INV_MASS]
    inv_i = kt[INV_INERTIA]
    vpx = vx - omega * py  # velocity of the contact point: v + omega x r
    vpy = vy + omega * px
    vn = vpx * nx + vpy * ny
    rn = px * ny - py * nx
    jn = -(1.0 + kt[WALL_RESTITUTION]) * vn if vn < 0.0 else 0.0
    jn = jn / (inv_m + rn * rn * inv_i)
    vx1 = vx + jn * nx * inv_m
    vy1 = vy + jn * ny * inv_m
    om1 = omega + rn * jn * inv_i
    # Coulomb friction along the wall, from the velocity after the normal impulse.
    tx, ty = -ny, nx
    vt = (vx1 - om1 * py) * tx + (vy1 + om1 * px) * ty
    rt = px * ty - py * tx
    jt = -vt / (inv_m + rt * rt * inv_i)
    limit = kt[WALL_FRICTION] * jn
    jt = min(max(jt, -limit), limit)
    vx2 = vx1 + jt * tx * inv_m
    vy2 = vy1 + jt * ty * inv_m
    om2 = om1 + rt * jt * inv_i
    return new_x, new_y, vx2, vy2, om2, True, nx, ny


@numba.njit(cache=True, inline="always")
def settle_car(
    kt, outline, sdf, sdf_h, sdf_w, base, inv, corners, t, x, y, heading, vx, vy, omega,
    passes, impulse,
):
    """:func:`push_out_car` repeated while the car touches, at most ``passes`` times.

    Returns:
        x, y, vx, vy, omega, touched at all, the last contact normal x, y, and whether the
        car still touched in the last pass.
    """
    c = math.cos(heading)
    s = math.sin(heading)
    touched = False
    wnx = wny = 0.0
    close = True
    for _ in range(passes):
        if not close:
            break
        x, y, vx, vy, omega, hit, nx, ny = push_out_car(
            kt, outline, sdf, sdf_h, sdf_w, base, inv, corners, t, x, y, c, s, vx, vy, omega,
            impulse,
        )
        close = hit
        if hit:
            touched = True
            wnx, wny = nx, ny
    return x, y, vx, vy, omega, touched, wnx, wny, close


@numba.njit(cache=True)
def settle_car_call(
    kt, outline, sdf, sdf_h, sdf_w, base, inv, corners, t, x, y, heading, vx, vy, omega,
    passes, impulse,
):
    """:func:`settle_car` as a call, for the rarer settlings (a car wedged between walls, a
    car another pushed towards a wall): one compiled copy shared by every kernel instead of
    one inlined in each, which would only lengthen the compile."""
    return settle_car(kt, outline, sdf, sdf_h, sdf_w, base, inv, corners, t, x, y, heading, vx,
                      vy, omega, passes, impulse)


@numba.njit(cache=True, inline="always")
def substeps_car(
    kt, outline, sdf, sdf_h, sdf_w, base, inv, corners, t, x, y, heading, vx, vy, omega
):
    """The sub-stepped move of one car near a wall; each sub-step follows its own speed.

    A car that its settling against the walls leaves inside one (pushed from wall to wall, in
    a pocket about as deep as the car is long) stays where it started the step, at rest, when
    that start was clear of the walls (a car that started the step in one, placed so or left
    there by other cars' pushes, moves on as before, to work its way out).

    A step has at most :data:`MAX_SUBSTEPS` sub-steps, the last one taking what is left of
    the step: no car reaches such speeds (7 units a step at most, with pushes a little more),
    but a state set by hand may hold any speed or spin, and must still end its step.

    Returns:
        x, y, heading, vx, vy, omega, touched a wall, the last contact normal x, y.
    """
    reach = kt[REACH]
    limit = kt[MAX_SUBSTEP_TRAVEL]
    passes = int(kt[PASSES_PER_SUBSTEP])
    x0, y0, heading0 = x, y, heading
    remaining = 1.0
    touched = False
    unsettled = False
    wnx = wny = 0.0
    substeps = 0
    while remaining > 0.0:
        speed = length(vx, vy) + abs(omega) * reach
        substeps += 1
        if substeps >= MAX_SUBSTEPS:  # only a hand-set speed or spin gets here: end the step
            dt = remaining
        else:
            dt = min(remaining, limit / max(speed, 1e-12))
        x += vx * dt
        y += vy * dt
        heading += omega * dt
        remaining = 0.0 if dt >= remaining else remaining - dt
        unsettled = False
        # Only a car whose centre is within reach of a wall can touch one.
        if near_wall(kt, sdf, sdf_h, sdf_w, base, inv, x, y, 0.0, 0.0, 0.0):
            x, y, vx, vy, omega, hit, nx, ny, still = settle_car(
                kt, outline, sdf, sdf_h, sdf_w, base, inv, corners, t, x, y, heading, vx, vy,
                omega, passes, True,
            )
            touched = touched or hit
            unsettled = still
            if hit:
                wnx, wny = nx, ny
    if unsettled:  # wedged between walls: settle it before the step ends
        x, y, vx, vy, omega, hit, nx, ny, still = settle_car_call(
            kt, outline, sdf, sdf_h, sdf_w, base, inv, corners, t, x, y, heading, vx, vy, omega,
            int(kt[CONTACT_ITERATIONS]), True,
        )
        if hit:
            wnx, wny = nx, ny
        tolerance = kt[CONTACT_TOLERANCE]
        if (still and wall_depth_call(kt, outline, sdf, sdf_h, sdf_w, base, inv, corners, t, x,
                                      y, heading) > tolerance
                and wall_depth_call(kt, outline, sdf, sdf_h, sdf_w, base, inv, corners, t, x0,
                                    y0, heading0) <= tolerance):
            x, y, heading, vx, vy, omega = x0, y0, heading0, 0.0, 0.0, 0.0
            wnx = wny = 0.0  # no wall holds it there
    return x, y, heading, vx, vy, omega, touched, wnx, wny


@numba.njit(cache=True)
def wall_depth_call(kt, outline, sdf, sdf_h, sdf_w, base, inv, corners, t, x, y, heading):
    """How far the car reaches into a wall as :func:`push_out_car` measures it (its push out
    less the skin it keeps), units; 0 or less: not at all. A call, for the rare car still
    touching after it was settled."""
    c = math.cos(heading)
    s = math.sin(heading)
    out_x, out_y, _, _, _, hit, _, _ = push_out_car(
        kt, outline, sdf, sdf_h, sdf_w, base, inv, corners, t, x, y, c, s, 0.0, 0.0, 0.0, False,
    )
    return length(out_x - x, out_y - y) - kt[CONTACT_SKIN] if hit else 0.0


@numba.njit(cache=True)
def near_wall(kt, sdf, sdf_h, sdf_w, base, inv, x, y, vx, vy, omega):
    """The broad phase: can the car touch a wall during the step? (The field is 1-Lipschitz,
    so a car farther from every wall than the step carries its outline cannot.) With zero
    velocities: can the car touch a wall where it stands?"""
    reach = kt[REACH]
    margin = reach + kt[CONTACT_SKIN] + kt[BROAD_MARGIN_CELLS] / inv
    point_speed = length(vx, vy) + abs(omega) * reach
    return sdf_nearest_point(sdf, base, inv, sdf_h, sdf_w, x, y) < margin + point_speed


@numba.njit(cache=True)
def sdf_nearest_kernel(sdf, h, w, base, inv, x, y, out):
    """:func:`sdf_nearest_point` over (n,) points with their (n,) bases and 1 / cell."""
    for j in range(x.shape[0]):
        out[j] = sdf_nearest_point(sdf, base[j], inv[j], h, w, x[j], y[j])


@numba.njit(cache=True)
def sdf_bilinear_kernel(sdf, h, w, base, inv, px, py, out):
    """:func:`sdf_bilinear_point` over (n, P) points into ``out`` (3, n, P)."""
    for j in range(px.shape[0]):
        for p in range(px.shape[1]):
            out[0, j, p], out[1, j, p], out[2, j, p] = sdf_bilinear_point(
                sdf, base[j], inv[j], h, w, px[j, p], py[j, p]
            )


@numba.njit(cache=True)
def push_out_kernel(
    k, ox, oy, sdf, sdf_h, sdf_w, corners, track_id, car_sdf_base, car_inv_cell,
    cars, x, y, heading, vx, vy, omega, impulse, out, hit,
):
    """:func:`push_out_car` over (n,) cars; ``out`` (7, n): x, y, vx, vy, omega, nx, ny."""
    kt = unpack(k)
    outline = outline_scratch(ox, oy)
    for j in range(cars.shape[0]):
        i = cars[j]
        r = push_out_car(
            kt, outline, sdf, sdf_h, sdf_w, car_sdf_base[i], car_inv_cell[i], corners,
            track_id[i], x[j], y[j], math.cos(heading[j]), math.sin(heading[j]), vx[j], vy[j],
            omega[j], impulse,
        )
        out[0, j], out[1, j], out[2, j], out[3, j], out[4, j] = r[0], r[1], r[2], r[3], r[4]
        hit[j] = r[5]
        out[5, j], out[6, j] = r[6], r[7]


@numba.njit(cache=True)
def move_kernel(
    k, ox, oy, sdf, sdf_h, sdf_w, corners, track_id, car_sdf_base, car_inv_cell,
    x, y, heading, vx, vy, omega, out, touched,
):
    """The move of every car (see :func:`arena.walls.move`); ``out`` (8, N): x, y, heading,
    vx, vy, omega, nx, ny."""
    kt = unpack(k)
    outline = outline_scratch(ox, oy)
    for i in range(x.shape[0]):
        base, inv = car_sdf_base[i], car_inv_cell[i]
        if near_wall(kt, sdf, sdf_h, sdf_w, base, inv, x[i], y[i], vx[i], vy[i], omega[i]):
            r = substeps_car(kt, outline, sdf, sdf_h, sdf_w, base, inv, corners, track_id[i],
                             x[i], y[i], heading[i], vx[i], vy[i], omega[i])
            out[0, i], out[1, i], out[2, i], out[3, i], out[4, i], out[5, i] = r[:6]
            touched[i] = r[6]
            out[6, i], out[7, i] = r[7], r[8]
        else:
            out[0, i], out[1, i], out[2, i] = x[i] + vx[i], y[i] + vy[i], heading[i] + omega[i]
            out[3, i], out[4, i], out[5, i] = vx[i], vy[i], omega[i]
            touched[i] = False
            out[6, i], out[7, i] = 0.0, 0.0


# --- car to car -----------------------------------------------------------------------------


@numba.njit(cache=True)
def box_depth_pair(hl, hw, xa, ya, ca, sa, xb, yb, cb, sb):
    """Overlap depth of two car rectangles on the best separating axis (> 0: overlapping).

    Args:
        hl, hw: half length and half width; xa, ya, ca, sa: centre, cosine and sine of the
            heading of car A; xb, yb, cb, sb: of car B.
    """
    dx, dy = xb - xa, yb - ya
    cos_d = abs(ca * cb + sa * sb)
    sin_d = abs(sa * cb - ca * sb)
    along = hl + hl * cos_d + hw * sin_d
    across = hw + hl * sin_d + hw * cos_d
    o1 = along - abs(dx * ca + dy * sa)
    o2 = across - abs(dy * ca - dx * sa)
    o3 = along - abs(dx * cb + dy * sb)
    o4 = across - abs(dy * cb - dx * sb)
    return min(min(o1, o2), min(o3, o4))


@numba.njit(cache=True, inline="always")
def box_extent(hl, hw, ux, uy, c, s):
    """Half the extent along the unit axis ``(ux, uy)`` of a car rectangle of heading
    cosine and sine ``c, s``."""
    return hl * abs(ux * c + uy * s) + hw * abs(uy * c - ux * s)


@numba.njit(cache=True)
def box_contact_pair(hl, hw, xa, ya, ca, sa, xb, yb, cb, sb, dx0, dy0, ca0, sa0, cb0, sb0):
    """Separating-axis contact of two car rectangles (see :func:`arena.contacts.box_contact`);
    arguments as for :func:`box_depth_pair`, and ``dx0, dy0``: B's centre less A's at the
    start of the step (NaN: not known), ``ca0, sa0, cb0, sb0``: the cosines and sines of the
    headings then.

    The normal is the axis along which the cars came together: of the 8 axes of the two
    rectangles at the start and at the end of the step, on which the cars were apart (or
    just touching) at the start, the one whose gap closed last (where the overlap began;
    each gap measured with the rectangles as they were at the start, each overlap as they
    are at the end). So a car that closes by more than a side's overlap in one step (a
    rear-end or a head-on hit at speed, also while turning) is stopped along its way, not
    shifted sideways past the other. Cars that overlapped on every axis at the start (or
    without ``dx0, dy0``) take the axis of least overlap.

    Where an axis of A and one of B tie (cars of the same heading have the same axes), the
    car with the lower centre (x, then y) owns it, so the contact does not depend on which
    index each car has: the rectangle that owns the axis is the reference whose face the
    contact point is clipped to.

    Returns:
        depth (along the normal, > 0: overlapping), normal x, y (unit, from A to B), contact
        point x, y.
    """
    dx, dy = xb - xa, yb - ya
    cos_d = abs(ca * cb + sa * sb)
    sin_d = abs(sa * cb - ca * sb)
    along = hl + hl * cos_d + hw * sin_d  # both half-extents on a forward axis
    across = hw + hl * sin_d + hw * cos_d  # on a sideways axis
    # Axes: A forward, A right, B forward, B right (at the end; then at the start).
    kk = -1
    proj = depth = axis_x = axis_y = 0.0
    entered = -1.0
    a_owns_ties = xa < xb or (xa == xb and ya < yb)
    if dx0 == dx0 and dy0 == dy0:  # swept: the axis of the last gap to close
        axes = ((ca, sa), (-sa, ca), (cb, sb), (-sb, cb),
                (ca0, sa0), (-sa0, ca0), (cb0, sb0), (-sb0, cb0))
        for k in range(8):
            ux, uy = axes[k]
            p0 = dx0 * ux + dy0 * uy
            gap = abs(p0) - (box_extent(hl, hw, ux, uy, ca0, sa0)
                             + box_extent(hl, hw, ux, uy, cb0, sb0))
            if gap >= 0.0:
                toward = 1.0 if p0 >= 0.0 else -1.0
                # The overlap at the end, seen from the side B came from.
                o = (box_extent(hl, hw, ux, uy, ca, sa) + box_extent(hl, hw, ux, uy, cb, sb)
                     - toward * (dx * ux + dy * uy))
                t = gap / (gap + o) if o > 0.0 else 2.0
                if t > entered or (t == entered and (k % 4 < 2) == a_owns_ties
                                   and (kk % 4 < 2) != a_owns_ties):
                    kk, proj, depth, axis_x, axis_y, entered = k, p0, o, ux, uy, t
        kk = kk % 4 if kk >= 0 else kk  # a start axis: the faces of the same rectangle
    if kk < 0:  # the least overlap gives the normal
        kk = 0
        proj = dx * ca + dy * sa
        depth = along - abs(proj)
        axis_x, axis_y = ca, sa
        p = dy * ca - dx * sa
        o = across - abs(p)
        if o < depth:
            kk, proj, depth, axis_x, axis_y = 1, p, o, -sa, ca
        p = dx * cb + dy * sb
        o = along - abs(p)
        if o < depth or (o == depth and not a_owns_ties):
            kk, proj, depth, axis_x, axis_y = 2, p, o, cb, sb
        p = dy * cb - dx * sb
        o = across - abs(p)
        if o < depth or (o == depth and not a_owns_ties and kk < 2):
            kk, proj, depth, axis_x, axis_y = 3, p, o, -sb, cb
    sgn = 1.0 if proj >= 0.0 else -1.0
    nx, ny = axis_x * sgn, axis_y * sgn  # from A to B

    # Reference box R owns the axis; the incident box I is the other one; n_r: R towards I.
    if kk < 2:
        rx_c, ry_c, ix_c, iy_c, nrx, nry, ci, si = xa, ya, xb, yb, nx, ny, cb, sb
    else:
        rx_c, ry_c, ix_c, iy_c, nrx, nry, ci, si = xb, yb, xa, ya, -nx, -ny, ca, sa
    tx, ty = -nry, nrx
    if kk % 2 == 0:
        ref_half_n, ref_half_t = hl, hw
    else:
        ref_half_n, ref_half_t = hw, hl
    face = rx_c * nrx + ry_c * nry + ref_half_n
    ref_t = rx_c * tx + ry_c * ty
    # Incident edge: the edge of I whose outward normal points most against n_r.
    f_dot = ci * nrx + si * nry
    r_dot = -si * nrx + ci * nry
    use_f = abs(f_dot) >= abs(r_dot)
    against = -1.0 if (f_dot if use_f else r_dot) >= 0.0 else 1.0
    if use_f:
        fn_x, fn_y, half_n, half_e = ci * against, si * against, hl, hw
    else:
        fn_x, fn_y, half_n, half_e = -si * against, ci * against, hw, hl
    ex, ey = -fn_y, fn_x  # edge direction
    mx, my = ix_c + fn_x * half_n, iy_c + fn_y * half_n
    # Clip the edge [m - half_e e, m + half_e e] to the reference face's extent along t.
    m_t = mx * tx + my * ty
    e_t = ex * tx + ey * ty  # |e_t| >= 1/sqrt(2) by the choice of edge
    lam_a = (ref_t - ref_half_t - m_t) / e_t
    lam_b = (ref_t + ref_half_t - m_t) / e_t
    lo = max(min(lam_a, lam_b), -half_e)
    hi = min(max(lam_a, lam_b), half_e)
    if lo > hi:
        lo = min(max(lo, -half_e), half_e)
        hi = lo
    p1x, p1y = mx + lo * ex, my + lo * ey
    p2x, p2y = mx + hi * ex, my + hi * ey
    sep1 = face - (p1x * nrx + p1y * nry)  # > 0: this end is inside R
    sep2 = face - (p2x * nrx + p2y * nry)
    if sep1 > 0.0 and sep2 > 0.0:
        w1 = 0.5
    elif sep1 > 0.0:
        w1 = 1.0
    elif sep2 > 0.0:
        w1 = 0.0
    else:  # touching or apart: the deeper end stands for the contact
        w1 = 1.0 if sep1 >= sep2 else 0.0
    w2 = 1.0 - w1
    sep = w1 * sep1 + w2 * sep2
    px = w1 * p1x + w2 * p2x + nrx * (0.5 * sep)
    py = w1 * p1y + w2 * p2y + nry * (0.5 * sep)
    return depth, nx, ny, px, py


@numba.njit(cache=True)
def apply_pair(kt, xa, ya, vxa, vya, wa, xb, yb, vxb, vyb, wb, contact, share_a):
    """Impulse and separation of one pair in contact (``rules.md``, "Car to car").

    Returns:
        x, y, vx, vy, omega of A, then of B.
    """
    depth, nx, ny, px, py = contact
    inv_m = kt[INV_MASS]
    inv_i = kt[INV_INERTIA]
    rax, ray = px - xa, py - ya
    rbx, rby = px - xb, py - yb
    # Relative velocity of the contact point (B's minus A's), v + omega x r.
    rvx = (vxb - wb * rby) - (vxa - wa * ray)
    rvy = (vyb + wb * rbx) - (vya + wa * rax)
    vn = rvx * nx + rvy * ny
    ran = rax * ny - ray * nx
    rbn = rbx * ny - rby * nx
    touching = depth > 0.0
    j = -(1.0 + kt[CAR_RESTITUTION]) * vn if (touching and vn < 0.0) else 0.0
    j = j / (2.0 * inv_m + (ran * ran + rbn * rbn) * inv_i)
    jx, jy = j * nx, j * ny
    shift = depth + 2.0 * kt[SEPARATION_SLOP] if touching else 0.0
    shift_a = shift * share_a
    shift_b = shift - shift_a
    return (
        xa - nx * shift_a,
        ya - ny * shift_a,
        vxa - jx * inv_m,
        vya - jy * inv_m,
        wa - ran * j * inv_i,
        xb + nx * shift_b,
        yb + ny * shift_b,
        vxb + jx * inv_m,
        vyb + jy * inv_m,
        wb + rbn * j * inv_i,
    )


@numba.njit(cache=True)
def settle_pushed(kt, outline, sdf, sdf_h, sdf_w, corners, track_id, car_sdf_base,
                  car_inv_cell, c, x_from, y_from, x, y, h, vx, vy, om, wnx, wny, walled,
                  passes):
    """Car ``c``, pushed by the contacts of a pass from ``(x_from, y_from)`` to
    ``(x[c], y[c])``, settled against the walls (with their bounce). A push longer than
    ``max_substep_travel`` that can reach a wall is made again in sub-steps of at most that,
    each settled, as the move of a step is: the pushes of a pass may add up to more than half
    the thinnest wall, and a car pushed straight there would be settled out on its far side.
    Updates ``x, y, vx, vy, om, wnx, wny, walled`` (N,) at ``c`` in place."""
    dx = x[c] - x_from
    dy = y[c] - y_from
    base, inv, t = car_sdf_base[c], car_inv_cell[c], track_id[c]
    n = math.ceil(length(dx, dy) / kt[MAX_SUBSTEP_TRAVEL])
    if n > 1 and near_wall(kt, sdf, sdf_h, sdf_w, base, inv, x_from, y_from, dx, dy, 0.0):
        step_x, step_y = dx / n, dy / n
        px, py = x_from, y_from
        for _ in range(n):
            px += step_x
            py += step_y
            if near_wall(kt, sdf, sdf_h, sdf_w, base, inv, px, py, 0.0, 0.0, 0.0):
                px, py, vx[c], vy[c], om[c], hit, nx, ny, _ = settle_car_call(
                    kt, outline, sdf, sdf_h, sdf_w, base, inv, corners, t, px, py, h[c],
                    vx[c], vy[c], om[c], passes, True,
                )
                if hit:
                    walled[c] = True
                    wnx[c], wny[c] = nx, ny
        x[c], y[c] = px, py
    elif near_wall(kt, sdf, sdf_h, sdf_w, base, inv, x[c], y[c], 0.0, 0.0, 0.0):
        x[c], y[c], vx[c], vy[c], om[c], hit, nx, ny, _ = settle_car_call(
            kt, outline, sdf, sdf_h, sdf_w, base, inv, corners, t, x[c], y[c], h[c], vx[c],
            vy[c], om[c], passes, True,
        )
        if hit:
            walled[c] = True
            wnx[c], wny[c] = nx, ny


@numba.njit(cache=True)
def find_overlaps(kt, pairs, x, y, c, s, over):
    """Write the indices of the overlapping pairs into ``over`` in order; returns their count.

    Only pairs whose centres are within two half-diagonals are tested; ``c``, ``s`` (N,) are
    the cosines and sines of the headings.
    """
    hl, hw, reach2 = kt[HALF_LENGTH], kt[HALF_WIDTH], kt[PAIR_REACH2]
    count = 0
    for q in range(pairs.shape[0]):
        a, b = pairs[q, 0], pairs[q, 1]
        dx = x[b] - x[a]
        dy = y[b] - y[a]
        if dx * dx + dy * dy < reach2:
            if box_depth_pair(hl, hw, x[a], y[a], c[a], s[a], x[b], y[b], c[b], s[b]) > 0.0:
                over[count] = q
                count += 1
    return count


@numba.njit(cache=True)
def find_root(root, i):
    """The representative of car ``i``'s group in the union-find forest ``root`` (N,)."""
    while root[i] != i:
        i = root[i]
    return i


@numba.njit(cache=True)
def join(root, a, b):
    """Put cars ``a`` and ``b`` in one group (the smaller representative stands for it)."""
    ra = find_root(root, a)
    rb = find_root(root, b)
    if ra != rb:
        root[max(ra, rb)] = min(ra, rb)


@numba.njit(cache=True)
def resolve_cars(
    kt, outline, sdf, sdf_h, sdf_w, corners, track_id, car_sdf_base, car_inv_cell,
    pairs, cars, x0, y0, h0, x, y, h, vx, vy, om, wnx, wny, touched, walled,
    cos_h, sin_h, over, mark, moved, root,
):
    """Every car-to-car contact of a step, in place (see :func:`arena.contacts.resolve`).

    Each pass resolves the overlapping pairs one after the other in the order of ``pairs``,
    lexicographic in the car indices (each sees the velocities the ones before it left, so
    with three or more cars in contact the order of the cars matters), then settles the moved cars
    against walls (:func:`settle_pushed`, from where each stood before the pass). What still
    overlaps after ``car_contact_iterations`` passes is a jam, which :func:`move_jams` moves
    as one body.

    Args:
        kt: the constants tuple; outline ... car_inv_cell: the wall geometry (``outline``:
            :func:`outline_scratch`, whose room is written); pairs: (P, 2), the pairs of cars
            that can touch; cars: (K,) every car of those pairs.
        x0, y0, h0: (N,) poses at the start of the step.
        x, y, h, vx, vy, om, wnx, wny: (N,) after the wall stage, updated in place.
        touched, walled: (N,) flags set in place (touched a car, pushed into a wall).
        cos_h, sin_h: (N,) scratch (the headings' cosines and sines); over: (>= P,) scratch;
            mark: (N,) all False, left so; moved: (>= K,) scratch; root: (N,) int scratch.
    """
    n_pairs = pairs.shape[0]
    if n_pairs == 0:
        return
    for j in range(cars.shape[0]):
        i = cars[j]
        cos_h[i] = math.cos(h[i])
        sin_h[i] = math.sin(h[i])
    n_over = find_overlaps(kt, pairs, x, y, cos_h, sin_h, over)
    if n_over == 0:
        return
    for j in range(cars.shape[0]):
        root[cars[j]] = cars[j]
    hl, hw, held = kt[HALF_LENGTH], kt[HALF_WIDTH], kt[HELD_COSINE]
    settle_passes = int(kt[CONTACT_ITERATIONS])
    pass_x = np.empty(cars.shape[0])
    pass_y = np.empty(cars.shape[0])
    for _ in range(int(kt[CAR_CONTACT_ITERATIONS])):
        if n_over == 0:
            break
        n_moved = 0
        for q in range(n_over):
            a, b = pairs[over[q], 0], pairs[over[q], 1]
            touched[a] = True
            touched[b] = True
            join(root, a, b)
            for e in range(2):
                c = pairs[over[q], e]
                if not mark[c]:
                    mark[c] = True
                    moved[n_moved] = c
                    pass_x[n_moved], pass_y[n_moved] = x[c], y[c]
                    n_moved += 1
        for q in range(n_over):
            a, b = pairs[over[q], 0], pairs[over[q], 1]
            contact = box_contact_pair(
                hl, hw, x[a], y[a], cos_h[a], sin_h[a], x[b], y[b], cos_h[b], sin_h[b],
                x0[b] - x0[a], y0[b] - y0[a], math.cos(h0[a]), math.sin(h0[a]),
                math.cos(h0[b]), math.sin(h0[b]),
            )
            nx, ny = contact[1], contact[2]
            held_a = wnx[a] * nx + wny[a] * ny > held
            held_b = wnx[b] * nx + wny[b] * ny < -held
            share_a = 0.5
            if held_a and not held_b:
                share_a = 0.0  # A is held by a wall: B makes the whole separation
            elif held_b and not held_a:
                share_a = 1.0
            (x[a], y[a], vx[a], vy[a], om[a], x[b], y[b], vx[b], vy[b], om[b]) = apply_pair(
                kt, x[a], y[a], vx[a], vy[a], om[a], x[b], y[b], vx[b], vy[b], om[b],
                contact, share_a,
            )
        # Cars pushed by other cars must not end in a wall, nor pass through one.
        for m in range(n_moved):
            c = moved[m]
            mark[c] = False
            settle_pushed(kt, outline, sdf, sdf_h, sdf_w, corners, track_id, car_sdf_base,
                          car_inv_cell, c, pass_x[m], pass_y[m], x, y, h, vx, vy, om, wnx,
                          wny, walled, settle_passes)
        n_over = find_overlaps(kt, pairs, x, y, cos_h, sin_h, over)
    if n_over > 0:
        move_jams(kt, outline, sdf, sdf_h, sdf_w, corners, track_id, car_sdf_base,
                  car_inv_cell, pairs, cars.shape[0], x0, y0, h0, x, y, h, vx, vy, om, wnx,
                  wny, cos_h, sin_h, over, n_over, mark, moved, root)


@numba.njit(cache=True)
def place_jams(kt, outline, sdf, sdf_h, sdf_w, corners, track_id, car_sdf_base, car_inv_cell,
               pairs, x0, y0, h, vx, vy, om, x, y, cos_h, sin_h, over, jam, n_jam, group,
               dx, dy, t):
    """Put the ``n_jam`` cars ``jam`` at their start poses moved by ``t`` times their group's
    displacement ``dx[group], dy[group]``, settled off walls (positions only); returns whether
    no pair of ``pairs`` overlaps then."""
    for m in range(n_jam):
        c = jam[m]
        x[c] = x0[c] + t * dx[group[m]]
        y[c] = y0[c] + t * dy[group[m]]
        if t > 0.0 and near_wall(kt, sdf, sdf_h, sdf_w, car_sdf_base[c], car_inv_cell[c], x[c],
                                 y[c], 0.0, 0.0, 0.0):
            x[c], y[c], _, _, _, _, _, _, _ = settle_car_call(
                kt, outline, sdf, sdf_h, sdf_w, car_sdf_base[c], car_inv_cell[c], corners,
                track_id[c], x[c], y[c], h[c], vx[c], vy[c], om[c],
                int(kt[CONTACT_ITERATIONS]), False,
            )
    return find_overlaps(kt, pairs, x, y, cos_h, sin_h, over) == 0


@numba.njit(cache=True)
def move_jams(
    kt, outline, sdf, sdf_h, sdf_w, corners, track_id, car_sdf_base, car_inv_cell,
    pairs, n_cars, x0, y0, h0, x, y, h, vx, vy, om, wnx, wny, cos_h, sin_h, over, n_over,
    mark, moved, root,
):
    """The last resort of :func:`resolve_cars` for the ``n_over`` pairs ``over`` that still
    overlap: each jam moves on as one body.

    The cars of those pairs go back to their start poses, and so do the cars that this makes
    overlap, until nothing does (the start poses are free of walls and, unless placed so by
    hand, of overlaps). The cars put back that touched or overlapped each other during the
    step form a group, which shares its momentum (a perfectly inelastic collision: momentum is kept,
    kinetic energy falls) and moves from its start poses by its mean displacement, less what
    of either points into the walls its cars were pressed against, so a jam slides along a
    wall. If that overlaps anything, the move of the race's jams is halved ``JAM_BISECTIONS``
    times to the longest one that does not; with none, they stay at their start poses. Each
    race does so on its own, so the races of one batch never change one another.

    Args: as for :func:`resolve_cars`; ``n_cars``: K, the most cars that can go back.
    """
    jam = moved  # the cars put back, in order
    dx_end = np.empty(n_cars)
    dy_end = np.empty(n_cars)
    n_jam = 0
    while n_over > 0:
        fresh = 0
        for q in range(n_over):
            join(root, pairs[over[q], 0], pairs[over[q], 1])
            for e in range(2):
                c = pairs[over[q], e]
                if not mark[c]:
                    mark[c] = True
                    jam[n_jam] = c
                    dx_end[n_jam] = x[c] - x0[c]
                    dy_end[n_jam] = y[c] - y0[c]
                    n_jam += 1
                    x[c], y[c], h[c] = x0[c], y0[c], h0[c]
                    cos_h[c], sin_h[c] = math.cos(h0[c]), math.sin(h0[c])
                    fresh += 1
        if fresh == 0:
            break  # the start poses overlapped already (a pile-up placed by hand)
        n_over = find_overlaps(kt, pairs, x, y, cos_h, sin_h, over)
    for m in range(n_jam):
        mark[jam[m]] = False
    # Groups: cars put back whose representatives agree; group[m] indexes the sums below.
    group = np.empty(n_jam, np.int64)
    head = np.empty(n_jam, np.int64)
    gvx, gvy = np.zeros(n_jam), np.zeros(n_jam)
    gdx, gdy = np.zeros(n_jam), np.zeros(n_jam)
    size = np.zeros(n_jam)
    n_groups = 0
    for m in range(n_jam):
        r = find_root(root, jam[m])
        g = 0
        while g < n_groups and head[g] != r:
            g += 1
        if g == n_groups:
            head[g] = r
            n_groups += 1
        group[m] = g
        c = jam[m]
        gvx[g] += vx[c]
        gvy[g] += vy[c]
        gdx[g] += dx_end[m]
        gdy[g] += dy_end[m]
        size[g] += 1.0
    for g in range(n_groups):
        gvx[g] /= size[g]
        gvy[g] /= size[g]
        gdx[g] /= size[g]
        gdy[g] /= size[g]
    for m in range(n_jam):
        c, g = jam[m], group[m]
        nx, ny = wnx[c], wny[c]  # (0, 0) for a car that met no wall
        into = gdx[g] * nx + gdy[g] * ny
        if into < 0.0:
            gdx[g] -= into * nx
            gdy[g] -= into * ny
        into = gvx[g] * nx + gvy[g] * ny
        if into < 0.0:
            gvx[g] -= into * nx
            gvy[g] -= into * ny
    for m in range(n_jam):
        vx[jam[m]] = gvx[group[m]]
        vy[jam[m]] = gvy[group[m]]
    # Each race finds its jams' move on its own: races never touch one another, so a jam
    # blocked in one race must not shorten another race's. A race is a connected set of
    # ``pairs`` (every two cars of a race are a pair); with one race this is one search.
    race = np.arange(x.shape[0])
    for q in range(pairs.shape[0]):
        join(race, pairs[q, 0], pairs[q, 1])
    placed = np.zeros(n_jam, np.bool_)
    race_jam = np.empty(n_jam, np.int64)
    race_group = np.empty(n_jam, np.int64)
    race_pairs = np.empty_like(pairs)
    for first in range(n_jam):
        if placed[first]:
            continue
        r = find_root(race, jam[first])
        k = 0
        for m in range(first, n_jam):
            if not placed[m] and find_root(race, jam[m]) == r:
                placed[m] = True
                race_jam[k], race_group[k] = jam[m], group[m]
                k += 1
        n_pairs = 0
        for q in range(pairs.shape[0]):
            if find_root(race, pairs[q, 0]) == r:
                race_pairs[n_pairs, 0], race_pairs[n_pairs, 1] = pairs[q, 0], pairs[q, 1]
                n_pairs += 1
        args = (kt, outline, sdf, sdf_h, sdf_w, corners, track_id, car_sdf_base, car_inv_cell,
                race_pairs[:n_pairs], x0, y0, h, vx, vy, om, x, y, cos_h, sin_h, over, race_jam,
                k, race_group, gdx, gdy)
        if place_jams(*args, 1.0):
            continue
        lo, hi = 0.0, 1.0
        for _ in range(int(kt[JAM_BISECTIONS])):
            t = 0.5 * (lo + hi)
            if place_jams(*args, t):
                lo = t
            else:
                hi = t
        place_jams(*args, lo)


@numba.njit(cache=True)
def box_contact_kernel(hl, hw, xa, ya, ha, xb, yb, hb, dx0, dy0, ha0, hb0, out):
    """:func:`box_contact_pair` over (p,) pairs into ``out`` (5, p)."""
    for q in range(xa.shape[0]):
        r = box_contact_pair(hl, hw, xa[q], ya[q], math.cos(ha[q]), math.sin(ha[q]), xb[q],
                             yb[q], math.cos(hb[q]), math.sin(hb[q]), dx0[q], dy0[q],
                             math.cos(ha0[q]), math.sin(ha0[q]), math.cos(hb0[q]),
                             math.sin(hb0[q]))
        out[0, q], out[1, q], out[2, q], out[3, q], out[4, q] = r


@numba.njit(cache=True)
def box_depth_kernel(hl, hw, xa, ya, ha, xb, yb, hb, out):
    """:func:`box_depth_pair` over (p,) pairs into ``out`` (p,)."""
    for q in range(xa.shape[0]):
        out[q] = box_depth_pair(hl, hw, xa[q], ya[q], math.cos(ha[q]), math.sin(ha[q]), xb[q],
                                yb[q], math.cos(hb[q]), math.sin(hb[q]))


@numba.njit(cache=True)
def resolve_kernel(
    k, ox, oy, sdf, sdf_h, sdf_w, corners, track_id, car_sdf_base, car_inv_cell,
    pairs, x0, y0, h0, x, y, h, vx, vy, om, wnx, wny, touched, walled,
):
    """:func:`resolve_cars` from the constant vector."""
    n = x.shape[0]
    resolve_cars(unpack(k), outline_scratch(ox, oy), sdf, sdf_h, sdf_w, corners, track_id,
                 car_sdf_base, car_inv_cell, pairs, np.arange(n), x0, y0, h0, x, y, h, vx, vy,
                 om, wnx, wny, touched, walled, np.empty(n), np.empty(n),
                 np.empty(pairs.shape[0], np.int64), np.zeros(n, np.bool_),
                 np.empty(n, np.int64), np.empty(n, np.int64))


# --- sensors --------------------------------------------------------------------------------


@numba.njit(cache=True)
def wall_ray(kt, mask, base, inv, mask_h, mask_w, x, y, ux, uy, reach):
    """``1 / k`` for the first of the samples along one ray (unit direction ``(ux, uy)``)
    inside a wall, 0 for none.

    The padded masks have a ring of wall, so a point off the grid, clipped onto the ring,
    reads wall.
    """
    samples = int(kt[WALL_SAMPLES])
    step = min(reach, kt[MAX_REACH]) * (inv / samples)
    dx = ux * step
    dy = uy * step
    gx0 = x * inv + 1.0
    gy0 = y * inv + 1.0
    for j in range(1, samples + 1):
        gx = grid_index(dx * j + gx0, mask_w - 1)
        gy = grid_index(dy * j + gy0, mask_h - 1)
        if mask[np.uint64(base + gy * mask_w + gx)]:
            return 1.0 / j
    return 0.0


@numba.njit(cache=True)
def ray_direction(cos_h, sin_h, cos_a, sin_a):
    """The unit direction of a sensor at angle a from a heading h, from their cosines and
    sines: the heading's direction turned by a."""
    return cos_h * cos_a - sin_h * sin_a, sin_h * cos_a + cos_h * sin_a


@numba.njit(cache=True)
def aim_car(ax, ay, x, y, heading):
    """Signed angle from the heading to the point (ax, ay), rad in (-pi, pi]."""
    return wrap(math.atan2(ay - y, ax - x) - heading)


@numba.njit(cache=True)
def newtonian_car(kt, width, height, x, y, vx, vy, heading, out, i):
    """The 7 Newtonian inputs of one car into row i of ``out`` (N, 7), clipped to +-10."""
    top = kt[NEWTONIAN_SCALE]
    speed_scale = kt[SPEED_SCALE]
    out[i, 0] = 1.0
    out[i, 1] = x / width * 20.0 - 10.0
    out[i, 2] = y / height * 20.0 - 10.0
    out[i, 3] = vx * speed_scale
    out[i, 4] = vy * speed_scale
    out[i, 5] = length(vx, vy) * speed_scale
    out[i, 6] = wrap(heading) * kt[HEADING_SCALE]
    for f in range(7):
        out[i, f] = min(max(out[i, f], -top), top)


@numba.njit(cache=True)
def opponents_car(groups, g, i, x, y, heading, vx, vy, taken, dist2, out, row):
    """The opponent sensors of car i in race row g into ``out[row]`` (M, 3): distance,
    bearing and closing speed of the M nearest cars of the race, nearest first (equal
    distances: in the race's order), zeros where there are fewer. ``taken``, ``dist2``
    (members,) are scratch."""
    members = groups.shape[1]
    for slot in range(out.shape[1]):
        out[row, slot, 0] = out[row, slot, 1] = out[row, slot, 2] = 0.0
    for m in range(members):
        j = groups[g, m]
        taken[m] = j < 0 or j == i
        if not taken[m]:
            dist2[m] = (x[j] - x[i]) ** 2 + (y[j] - y[i]) ** 2  # the order of the distances
    for slot in range(out.shape[1]):
        best = -1
        for m in range(members):
            if not taken[m] and (best < 0 or dist2[m] < dist2[best]):
                best = m
        if best < 0:
            break
        taken[best] = True
        j = groups[g, best]
        ddx, ddy = x[j] - x[i], y[j] - y[i]
        dvx, dvy = vx[j] - vx[i], vy[j] - vy[i]
        best_d = length(ddx, ddy)
        out[row, slot, 0] = best_d
        out[row, slot, 1] = wrap(math.atan2(ddy, ddx) - heading[i])
        out[row, slot, 2] = -(ddx * dvx + ddy * dvy) / max(best_d, 1e-9)


@numba.njit(cache=True)
def opponents_kernel(groups, car_group, x, y, heading, vx, vy, out):
    """:func:`opponents_car` of every car into ``out`` (N, M, 3); zeros for cars alone in
    their race."""
    out[:] = 0.0
    members = groups.shape[1]
    taken = np.zeros(members, np.bool_)
    dist2 = np.zeros(members)
    for i in range(x.shape[0]):
        g = car_group[i]
        if g >= 0:
            opponents_car(groups, g, i, x, y, heading, vx, vy, taken, dist2, out, i)


@numba.njit(cache=True)
def observe_kernel(
    k, mask, mask_h, mask_w, car_mask_base, car_inv_cell, aim_x, aim_y, car_cp_base, car_size,
    groups, car_group, x, y, heading, vx, vy, next_checkpoint, angles, reaches,
    speed, forward, wall, aim, newtonian, opponents,
):
    """Every sensor of every car in one call (see :func:`arena.sensors.observe`).

    Outputs: speed, forward speed, aim (N,), wall (N, S), newtonian (N, 7), opponents
    (N, M, 3).

    Returns:
        -1, or ``i * S + j`` for the first wall sensor (car i, sensor j) whose angle lies
        outside ``[-MAX_SENSOR_ANGLE, MAX_SENSOR_ANGLE]`` or whose reach is not a finite
        number >= 0 (NaN included).
    """
    kt = unpack(k)
    bad = -1
    for i in range(x.shape[0]):
        h = heading[i]
        ch, sh = math.cos(h), math.sin(h)
        speed[i] = length(vx[i], vy[i])
        forward[i] = vx[i] * ch + vy[i] * sh
        base, inv = car_mask_base[i], car_inv_cell[i]
        for j in range(angles.shape[1]):
            if bad < 0 and not (abs(angles[i, j]) <= MAX_SENSOR_ANGLE
                                and 0.0 <= reaches[i, j] < np.inf):
                bad = i * angles.shape[1] + j
            ux, uy = ray_direction(ch, sh, math.cos(angles[i, j]), math.sin(angles[i, j]))
            wall[i, j] = wall_ray(kt, mask, base, inv, mask_h, mask_w, x[i], y[i], ux, uy,
                                  reaches[i, j])
        at = car_cp_base[i] + next_checkpoint[i]
        aim[i] = aim_car(aim_x[at], aim_y[at], x[i], y[i], h)
        newtonian_car(kt, car_size[i, 0], car_size[i, 1], x[i], y[i], vx[i], vy[i], h,
                      newtonian, i)
    if opponents.shape[1] > 0 and groups.shape[0] > 0:
        opponents_kernel(groups, car_group, x, y, heading, vx, vy, opponents)
    else:
        opponents[:] = 0.0
    return bad


# --- scoring --------------------------------------------------------------------------------

#: A track position that moves farther than this along the line (units) in one step is taken
#: for the car's cell seen from another pass of the line, where the track has another pass
#: there (``tracks.compiled.PASS_SEPARATION / 2``; a car moves at most a few units a step).
PASS_JUMP = 30.0
#: On a track whose race line passes by itself, a car's track position that would move
#: farther than this in one step (units) stays where it was: the car has left the route, for
#: example skipping a stretch the line runs along there and back, and counts no checkpoint
#: for it (a car's position moves up to about 100 units at a sharp inside corner).
PASS_LEAP = 150.0


@numba.njit(cache=True)
def cell_position(tpos, grid_w, base, inv, gmax_x, gmax_y, x, y):
    """``track_position`` of the grid cell containing (x, y) on a car's track (NaN in walls):
    of the grid at ``base`` (a track's first, or ``plane`` further on one of its others)."""
    ix = min(max(int(x * inv), 0), gmax_x)
    iy = min(max(int(y * inv), 0), gmax_y)
    return float(tpos[base + iy * grid_w + ix])


@numba.njit(cache=True)
def advance_arc_car(arc, s, lap, inv_lap):
    """Unwrapped reference-line position after a move to track position ``s`` (NaN: a wall
    cell, no change); a step moves far less than half a lap."""
    old = arc - floor(arc * inv_lap) * lap
    delta = 0.0 if math.isnan(s) else s - old
    return arc + (delta - rint(delta * inv_lap) * lap)


@numba.njit(cache=True, inline="always")
def track_arc_car(tpos, grid, base, inv, gmax_x, gmax_y, x, y, arc, lap, inv_lap):
    """The unwrapped reference-line position of a car that moved to (x, y) from ``arc``: the
    cell's ``track_position`` when that moves it on by at most :data:`PASS_JUMP`. Otherwise,
    where the track's line passes by the cell more than once (``grid`` = (row length,
    ``planes``, ``plane``): the other passes' positions in the ``planes - 1`` grids after it,
    ``plane`` values apart, as :attr:`arena.World.track_position` holds them): the pass that
    moves it on the least, by at most :data:`PASS_JUMP` (it keeps its pass, and turns where
    the line turns back on itself); without one, a short move back (it reverses); without
    that, the pass nearest along the line, unless even that moves it more than
    :data:`PASS_LEAP`: then ``arc`` stays (the car has left the route)."""
    grid_w, planes, plane = grid
    new_arc = advance_arc_car(arc, cell_position(tpos, grid_w, base, inv, gmax_x, gmax_y, x,
                                                 y), lap, inv_lap)
    move = new_arc - arc
    if planes == 1 or 0.0 <= move <= PASS_JUMP:
        return new_arc
    if math.isnan(cell_position(tpos, grid_w, base + plane, inv, gmax_x, gmax_y, x, y)):
        return new_arc  # the car's track has no other passes (or the cell is a wall)
    ahead, ahead_arc = math.inf, new_arc  # the pass a short move on, the least
    best, nearest = abs(move), new_arc  # the pass nearest along the line
    for p in range(1, planes):
        s = cell_position(tpos, grid_w, base + p * plane, inv, gmax_x, gmax_y, x, y)
        if s >= 0.0:
            other = advance_arc_car(arc, s, lap, inv_lap)
            d = other - arc
            if 0.0 <= d < ahead and d <= PASS_JUMP:
                ahead, ahead_arc = d, other
            if abs(d) < best:
                best, nearest = abs(d), other
    if ahead <= PASS_JUMP:
        return ahead_arc
    if -PASS_JUMP <= move < 0.0:
        return new_arc  # a short move back, no pass running on
    return arc if best > PASS_LEAP else nearest  # off the route: its place stays


@numba.njit(cache=True)
def knot(cp_arc, cp_base, j):
    """Knot j of a car's ``gates`` progress: 0 (the finish line), then its checkpoint arcs."""
    return 0.0 if j == 0 else cp_arc[cp_base + j - 1]


@numba.njit(cache=True)
def raw_progress_car(cp_arc, cp_base, c_max, n_cp, lap, inv_lap, u):
    """Checkpoint count of arc ``u``, with the finish line (arc 0) as progress 0."""
    m = floor(u * inv_lap)
    r = u - m * lap
    if r >= lap:  # u * inv_lap rounded just below a whole number: u is m + 1 laps or more
        r -= lap
        m += 1
    elif r < 0.0:  # rounded just above it
        r += lap
        m -= 1
    j = 0  # checkpoints at or behind r, 0..C-1 (the padding lies past the lap)
    for c in range(c_max):
        if cp_arc[cp_base + c] <= r:
            j += 1
    lo = knot(cp_arc, cp_base, j)
    hi = knot(cp_arc, cp_base, j + 1)
    return m * n_cp + j + (r - lo) / (hi - lo)


@numba.njit(cache=True, inline="always")
def gates_progress_car(cp_arc, cp_base, c_max, n_cp, lap, inv_lap, arc, start_arc):
    """Progress of an unwrapped arc, with the car's start arc as progress 0."""
    cp0 = cp_arc[cp_base]
    if arc < cp0 and arc >= start_arc:  # the first leg, start (0) to checkpoint 0 (1)
        return (arc - start_arc) / (cp0 - start_arc)
    progress = raw_progress_car(cp_arc, cp_base, c_max, n_cp, lap, inv_lap, arc)
    if arc < start_arc:  # behind the start, legs count back from 0
        progress -= raw_progress_car(cp_arc, cp_base, c_max, n_cp, lap, inv_lap, start_arc)
    return progress


@numba.njit(cache=True, inline="always")
def paper_car(aim_x, aim_y, cp_base, n_cp, radius, x, y, next_checkpoint, passed,
              start_x, start_y):
    """The paper's aim-point scoring of one car after a move: next checkpoint, passed,
    progress."""
    at = cp_base + next_checkpoint
    if length(aim_x[at] - x, aim_y[at] - y) < radius:
        passed += 1
        next_checkpoint += 1
    if next_checkpoint >= n_cp:
        next_checkpoint = 0
    prev = next_checkpoint - 1
    if prev < 0:
        prev = n_cp - 1
    ax, ay = aim_x[cp_base + next_checkpoint], aim_y[cp_base + next_checkpoint]
    if passed == 0:
        rx, ry = start_x, start_y  # the first leg runs from the start
    else:
        rx, ry = aim_x[cp_base + prev], aim_y[cp_base + prev]
    d_car = length(ax - x, ay - y)
    d_ref = max(length(ax - rx, ay - ry), 1e-9)
    fraction = min(max(1.0 - d_car / d_ref, 0.0), 1.0)
    return next_checkpoint, passed, passed + fraction


@numba.njit(cache=True)
def finish_car(n_cp, race_laps, passed, finished, finish_step, step):
    """Laps, finished flag and finish step of one car after step number ``step``."""
    laps = passed // n_cp
    if not finished and race_laps > 0 and laps >= race_laps:
        return laps, True, step
    return laps, finished, finish_step


@numba.njit(cache=True)
def track_position_kernel(tpos, grid_w, planes, plane, car_grid_base, car_grid_max,
                          car_inv_cell, p, x, y, out):
    """:func:`cell_position` of every car's centre into ``out`` (N,), from grid ``p`` of the
    car's track's ``planes`` (0: ``track_position``; 1 on: ``track_position_alt``)."""
    for i in range(x.shape[0]):
        out[i] = cell_position(tpos, grid_w, car_grid_base[i] + p * plane, car_inv_cell[i],
                               car_grid_max[i, 0], car_grid_max[i, 1], x[i], y[i])


#: The stages :func:`scoring_kernel` runs (its ``what``).
SCORE_ARC = 0
SCORE_PROGRESS = 1
SCORE_PAPER = 2


@numba.njit(cache=True)
def scoring_kernel(
    tpos, grid_w, planes, plane, car_grid_base, car_grid_max, car_inv_cell, aim_x, aim_y,
    cp_arc, c_max, car_cp_base, car_radius, car_n_cp, car_lap, car_inv_lap,
    what, x, y, arc, start_arc, next_checkpoint, passed, start_x, start_y, out_f, out_i,
):
    """One scoring stage over every car, into ``out_f`` (2, N) and ``out_i`` (2, N).

    ``what``: :data:`SCORE_ARC`, :func:`track_arc_car` (out_f[0]: arc); :data:`SCORE_PROGRESS`,
    :func:`gates_progress_car` of ``arc`` (out_f[1]: progress); :data:`SCORE_PAPER`,
    :func:`paper_car` (out_i: next checkpoint, passed; out_f[1]: progress). Inputs a stage does
    not read may be empty.
    """
    for i in range(out_f.shape[1]):
        cp_base, n_cp, lap, inv_lap = car_cp_base[i], car_n_cp[i], car_lap[i], car_inv_lap[i]
        if what == SCORE_PAPER:
            out_i[0, i], out_i[1, i], out_f[1, i] = paper_car(
                aim_x, aim_y, cp_base, n_cp, car_radius[i], x[i], y[i], next_checkpoint[i],
                passed[i], start_x[i], start_y[i],
            )
            continue
        a = arc[i]
        if what == SCORE_ARC:
            a = track_arc_car(tpos, (grid_w, planes, plane), car_grid_base[i],
                              car_inv_cell[i], car_grid_max[i, 0], car_grid_max[i, 1], x[i],
                              y[i], a, lap, inv_lap)
            out_f[0, i] = a
        else:
            progress = gates_progress_car(cp_arc, cp_base, c_max, n_cp, lap, inv_lap, a,
                                          start_arc[i])
            out_f[1, i] = progress


@numba.njit(cache=True)
def before(race_id, cls, key, i, j):
    """Car i sorts strictly before car j: by race, then class, then key (NaN last, as numpy
    sorts)."""
    if race_id[i] != race_id[j]:
        return race_id[i] < race_id[j]
    if cls[i] != cls[j]:
        return cls[i] < cls[j]
    return key[i] < key[j] or (math.isnan(key[j]) and not math.isnan(key[i]))


@numba.njit(cache=True)
def ranks_kernel(finished, finish_step, progress, race_id, out):
    """Competition ranks (1, 1, 3) within races: finishers by finish step, then by progress.

    A stable bottom-up merge sort orders the cars by (race, class, key), class 0 for the
    finishers (key: finish step) and 1 for the others (key: -progress); equal (race, class,
    key) tie.
    """
    n = progress.shape[0]
    if n == 0:
        return
    key = np.empty(n)
    cls = np.empty(n, np.int64)
    for i in range(n):
        key[i] = float(finish_step[i]) if finished[i] else -progress[i]
        cls[i] = 0 if finished[i] else 1
    order = np.arange(n)
    spare = np.empty(n, np.int64)
    width = 1
    while width < n:
        for lo in range(0, n, 2 * width):
            mid = min(lo + width, n)
            hi = min(lo + 2 * width, n)
            a, b = lo, mid
            for o in range(lo, hi):
                # Take from the right run only when strictly before: equal keys keep order.
                if b < hi and (a >= mid or before(race_id, cls, key, order[b], order[a])):
                    spare[o] = order[b]
                    b += 1
                else:
                    spare[o] = order[a]
                    a += 1
        order, spare = spare, order
        width *= 2
    race_start = 0
    value_start = 0
    for p in range(n):
        i = order[p]
        if p == 0 or race_id[i] != race_id[order[p - 1]]:
            race_start = p
            value_start = p
        elif cls[i] != cls[order[p - 1]] or key[i] != key[order[p - 1]]:
            value_start = p
        out[i] = value_start - race_start + 1


# --- the whole step -------------------------------------------------------------------------


@numba.njit(cache=True, inline="always")
def move_car(kt, outline, sdf, sdf_h, sdf_w, corners, t, base, inv, x, y, heading, c, s, vx,
             vy, omega, drive, steer):
    """The dynamics and the move of one car with its wall contacts (sub-stepped near a wall);
    ``c``, ``s``: the cosine and sine of its heading.

    Returns:
        x, y, heading, vx, vy, omega after the move, touched a wall, the last contact normal
        x, y (0, 0 without contact).
    """
    nvx, nvy, nom = accelerate_car(kt, vx, vy, c, s, omega, drive, steer)
    if near_wall(kt, sdf, sdf_h, sdf_w, base, inv, x, y, nvx, nvy, nom):
        return substeps_car(kt, outline, sdf, sdf_h, sdf_w, base, inv, corners, t, x, y,
                            heading, nvx, nvy, nom)
    return x + nvx, y + nvy, heading + nom, nvx, nvy, nom, False, 0.0, 0.0


@numba.njit(cache=True, inline="always")
def score_car(tpos, grid, grid_base, grid_max_x, grid_max_y, inv, aim_x, aim_y, cp_arc,
              c_max, cp_base, radius, n_cp, lap, inv_lap, race_laps, paper, x, y, arc,
              progress, next_checkpoint, passed, start_x, start_y, start_arc, finished,
              finish_step, step):
    """The scoring of one car at (x, y) after step number ``step``; ``arc`` ... ``finish_step``
    are its scoring before the step; ``grid``: (row length, planes, plane) of ``tpos`` (see
    :func:`track_arc_car`). A car that has finished keeps the scoring of its finish (pushed
    back by others, it would lose laps it completed).

    Returns:
        arc, progress, next checkpoint, checkpoints passed, laps, finished, finish step.
    """
    if finished:
        return arc, progress, next_checkpoint, passed, passed // n_cp, finished, finish_step
    new_arc = track_arc_car(tpos, grid, grid_base, inv, grid_max_x, grid_max_y, x, y, arc,
                            lap, inv_lap)
    if paper:
        nxt, done, progress = paper_car(aim_x, aim_y, cp_base, n_cp, radius, x, y,
                                        next_checkpoint, passed, start_x, start_y)
    else:
        progress = gates_progress_car(cp_arc, cp_base, c_max, n_cp, lap, inv_lap, new_arc,
                                      start_arc)
        done = int(max(floor(progress), 0.0))
        nxt = done % n_cp
    laps, fin, fin_step = finish_car(n_cp, race_laps, done, finished, finish_step, step)
    return new_arc, progress, nxt, done, laps, fin, fin_step


@numba.njit(cache=True)
def step_kernel(
    k, ox, oy, sdf, sdf_h, sdf_w, corners, track_id, car_sdf_base, car_inv_cell,
    tpos, grid_w, planes, plane, car_grid_base, car_grid_max, aim_x, aim_y, cp_arc, c_max,
    car_cp_base, car_radius, car_n_cp, car_lap, car_inv_lap, race_laps, pairs, paper,
    actions, drive, steer,
    x, y, vx, vy, heading, omega, next_checkpoint, passed, arc, progress, finished,
    finish_step, wall_hits, car_hits, wall_contact, car_contact, start_x, start_y, start_arc,
    step,
    out_f, out_i, out_b,
):
    """One whole step of every car (see :func:`arena.sim.step`): per car the dynamics and the
    move with its wall contacts; in races the car-to-car contacts over ``pairs``; then per car
    the scoring, the laps and the hit counts.

    Args:
        actions: (N,) int64 discrete actions, or (0,) when ``drive`` and ``steer`` (N,) are
            given instead (continuous, already clipped).
        step: the number of the step being taken (the state's step + 1).
        out_f: (8, N) float output rows ``F_*``; out_i (6, N) int rows ``I_*``; out_b (3, N)
            bool rows ``B_*``.

    Returns:
        -1, or the index of the first discrete action outside 0..8 (nothing is computed).
    """
    kt = unpack(k)
    outline = outline_scratch(ox, oy)
    n = x.shape[0]
    discrete = actions.shape[0] == n and n > 0
    if discrete:
        for i in range(n):
            if actions[i] < 0 or actions[i] > 8:
                return i
    race = pairs.shape[0] > 0
    wnx = np.zeros(n if race else 0)
    wny = np.zeros(n if race else 0)
    for i in range(n):
        if discrete:
            d, s = decode_action(actions[i])
        else:
            d, s = drive[i], steer[i]
        nx_, ny_, nh, nvx, nvy, nom, touched, wx, wy = move_car(
            kt, outline, sdf, sdf_h, sdf_w, corners, track_id[i], car_sdf_base[i],
            car_inv_cell[i], x[i], y[i], heading[i], math.cos(heading[i]),
            math.sin(heading[i]), vx[i], vy[i], omega[i], d, s,
        )
        if race:
            wnx[i], wny[i] = wx, wy
        out_f[F_X, i], out_f[F_Y, i], out_f[F_HEADING, i] = nx_, ny_, nh
        out_f[F_VX, i], out_f[F_VY, i], out_f[F_OMEGA, i] = nvx, nvy, nom
        out_b[B_WALL_CONTACT, i] = touched
        out_b[B_CAR_CONTACT, i] = False
    if race:
        walled = np.zeros(n, np.bool_)
        resolve_cars(kt, outline, sdf, sdf_h, sdf_w, corners, track_id, car_sdf_base,
                     car_inv_cell, pairs, np.arange(n), x, y, heading, out_f[F_X], out_f[F_Y],
                     out_f[F_HEADING], out_f[F_VX], out_f[F_VY], out_f[F_OMEGA], wnx, wny,
                     out_b[B_CAR_CONTACT], walled, np.empty(n), np.empty(n),
                     np.empty(pairs.shape[0], np.int64), np.zeros(n, np.bool_),
                     np.empty(n, np.int64), np.empty(n, np.int64))
        for i in range(n):
            out_b[B_WALL_CONTACT, i] = out_b[B_WALL_CONTACT, i] or walled[i]
    for i in range(n):
        new_arc, new_progress, nxt, done, laps, fin, fin_step = score_car(
            tpos, (grid_w, planes, plane), car_grid_base[i], car_grid_max[i, 0],
            car_grid_max[i, 1], car_inv_cell[i], aim_x, aim_y, cp_arc, c_max, car_cp_base[i],
            car_radius[i], car_n_cp[i], car_lap[i], car_inv_lap[i], race_laps[i], paper,
            out_f[F_X, i], out_f[F_Y, i], arc[i], progress[i], next_checkpoint[i], passed[i],
            start_x[i], start_y[i], start_arc[i], finished[i], finish_step[i], step,
        )
        out_f[F_ARC, i] = new_arc
        out_f[F_PROGRESS, i] = new_progress
        out_i[I_NEXT, i] = nxt
        out_i[I_PASSED, i] = done
        out_i[I_LAPS, i] = laps
        out_i[I_FINISH_STEP, i] = fin_step
        out_b[B_FINISHED, i] = fin
        out_i[I_WALL_HITS, i] = wall_hits[i] + (out_b[B_WALL_CONTACT, i] and not wall_contact[i])
        out_i[I_CAR_HITS, i] = car_hits[i] + (out_b[B_CAR_CONTACT, i] and not car_contact[i])
    return -1


# --- driver programs ------------------------------------------------------------------------
#
# A driver program (see :class:`arena.programs.PolicyProgram`) is plain data: a kind, a small
# integer header, the inputs of a network, and per-individual float and integer tables. The
# helpers below turn one car's inputs into its action, and :func:`trials_kernel` drives every
# car of a time trial for many steps in one call, with the same per-car rules as
# :func:`step_kernel` and :func:`observe_kernel` (so a compiled trial gives, bit for bit, what a
# loop of ``observe``, the policy and ``step`` gives). They live in this file because numba's
# cache is invalidated by an edit of the file a kernel is defined in, not of the files of the
# helpers it calls.
#
# Kinds (``KIND_*``) and the header each reads:
#
# * ``KIND_MLP``: ``header = [I, H, O, biases]``, a tanh network with one hidden layer over the
#   flat weights of ``weights[row]`` (layout of :mod:`agents.mlp`); ``sources (I, 2)`` says what
#   each input is (``SOURCE_*``, argument). Outputs 0 and 1 are decoded by the +-0.3
#   thresholds into drive and steer.
# * ``KIND_SEQUENCE``: ``header = [L]``, action ``table[row, step]`` for steps 0..L-1, neutral
#   after.
# * ``KIND_FIELD``: ``header = [nx, ny]``, ``scale`` = cell side (units): forward below the
#   cell's preferred speed ``weights[row, 2 c]``, backward otherwise; right when the preferred
#   heading ``weights[row, 2 c + 1]`` is to the right of the heading, left otherwise.

KIND_MLP = 0
KIND_SEQUENCE = 1
KIND_FIELD = 2

SOURCE_ONE = 0
"""The constant input 1."""
SOURCE_SPEED = 1
"""|v|, units per step."""
SOURCE_WALL = 2
"""Wall sensor number ``argument`` (0 or 1/k)."""
SOURCE_AIM = 3
"""Signed angle heading -> next checkpoint, rad."""
SOURCE_NEWTONIAN = 4
"""Newtonian input number ``argument`` (0..6, scaled to +-10)."""
SOURCE_STEP = 5
"""Steps since reset divided by the program's ``scale``."""
SOURCE_OPPONENT = 6
"""Opponent value ``argument`` (= 3 m + f: opponent m, value f); 0 where there is none."""

ACTION_THRESHOLD = 0.3
"""Network outputs beyond +-this mean forward/backward (output 0), right/left (output 1)."""

NEUTRAL = 4
"""The action "neutral drive, steer centre" (drive 1 * 3 + steer 1): an exhausted action
sequence's, and a car's that no policy drives."""


@numba.njit(cache=True)
def level(out):
    """0, 1 or 2 for a network output below -0.3, in between, above 0.3."""
    return (1 if out > ACTION_THRESHOLD else 0) + (1 if out >= -ACTION_THRESHOLD else 0)


@numba.njit(cache=True)
def tanh(x):
    """``tanh(x)`` as ``(e - 1) / (e + 1)`` with ``e = exp(2 x)``: within 3e-16 of the exact
    value everywhere (absolute error; measured against ``math.tanh`` in the tests), in half
    the time of the library's, and exactly 0 at 0 and +-1 beyond +-20."""
    if x > 20.0:
        return 1.0
    if x < -20.0:
        return -1.0
    e = math.exp(2.0 * x)
    return (e - 1.0) / (e + 1.0)


#: ``tanh(x)`` lies above ``ACTION_THRESHOLD`` exactly when ``x`` lies above its atanh. Farther
#: than ``OUTPUT_GUARD`` from it (where tanh's slope is 0.91, so tanh is farther than 9e-10 from
#: the threshold, far beyond :func:`tanh`'s error) the comparison of ``x`` decides the level.
OUTPUT_EDGE = math.atanh(ACTION_THRESHOLD)
OUTPUT_GUARD = 1e-9


@numba.njit(cache=True)
def output_level(x):
    """``level(tanh(x))`` of a network output's sum ``x``, without tanh unless ``|x|`` is
    within ``OUTPUT_GUARD`` of ``OUTPUT_EDGE`` (or NaN)."""
    a = abs(x)
    if a - OUTPUT_EDGE > OUTPUT_GUARD or OUTPUT_EDGE - a > OUTPUT_GUARD:
        return 2 if x > OUTPUT_EDGE else (0 if x < -OUTPUT_EDGE else 1)
    return level(tanh(x))


@numba.njit(cache=True, inline="always")
def mlp_action(header, weights, row, x, hidden):
    """The action of network ``weights[row]`` for inputs ``x (I,)``; ``hidden (H,)`` is
    scratch. Sums run in input order, each bias added after its sum."""
    n_in, n_hid, n_out, biases = header[0], header[1], header[2], header[3]
    at = 0
    for h in range(n_hid):
        acc = 0.0
        for i in range(n_in):
            acc += weights[row, at + i] * x[i]
        hidden[h] = acc
        at += n_in
    if biases:
        for h in range(n_hid):
            hidden[h] += weights[row, at + h]
        at += n_hid
    for h in range(n_hid):
        hidden[h] = tanh(hidden[h])
    bias_at = at + n_out * n_hid
    drive = steer = 1
    for o in range(min(n_out, 2)):
        acc = 0.0
        for h in range(n_hid):
            acc += weights[row, at + o * n_hid + h] * hidden[h]
        if biases:
            acc += weights[row, bias_at + o]
        if o == 0:
            drive = output_level(acc)
        else:
            steer = output_level(acc)
    return drive * 3 + steer


@numba.njit(cache=True)
def wrap_below(a):
    """An angle wrapped into [-pi, pi): ``(a + pi) mod 2 pi - pi`` (a modulo rounded up to
    2 pi counts as 0)."""
    t = (a + math.pi) % (2.0 * math.pi)
    if t == 2.0 * math.pi:
        t = 0.0
    return t - math.pi


@numba.njit(cache=True)
def field_action(header, scale, weights, row, x, y, speed, heading):
    """The force-field action of field ``weights[row]`` for a car at (x, y) with its speed
    and heading."""
    nx, ny = header[0], header[1]
    ix = int(min(max(floor(x / scale), 0.0), nx - 1.0))
    iy = int(min(max(floor(y / scale), 0.0), ny - 1.0))
    cell = iy * nx + ix
    drive = 2 if speed < weights[row, 2 * cell] else 0
    steer = 2 if wrap_below(weights[row, 2 * cell + 1] - heading) > 0.0 else 0
    return drive * 3 + steer


@numba.njit(cache=True)
def sequence_action(header, table, row, step):
    """Action ``table[row, step]``, neutral outside the sequence."""
    if 0 <= step < header[0]:
        return table[row, step]
    return NEUTRAL


@numba.njit(cache=True)
def actions_kernel(kind, header, sources, scale, weights, table, individual, speed, wall,
                   aim, newtonian, opponents, step, x, y, heading, out):
    """The action of every car (N,) into ``out`` from observation arrays (arrays a program
    does not read may be empty): car i is driven by row ``individual[i]``."""
    x_in = np.empty(sources.shape[0])
    hidden = np.empty(header[1] if kind == KIND_MLP else 0)
    for i in range(out.shape[0]):
        row = individual[i]
        if kind == KIND_SEQUENCE:
            out[i] = sequence_action(header, table, row, step[i])
        elif kind == KIND_FIELD:
            out[i] = field_action(header, scale, weights, row, x[i], y[i], speed[i],
                                  heading[i])
        else:
            for c in range(sources.shape[0]):
                src, arg = sources[c, 0], sources[c, 1]
                if src == SOURCE_ONE:
                    v = 1.0
                elif src == SOURCE_SPEED:
                    v = speed[i]
                elif src == SOURCE_WALL:
                    v = wall[i, arg]
                elif src == SOURCE_AIM:
                    v = aim[i]
                elif src == SOURCE_NEWTONIAN:
                    v = newtonian[i, arg]
                elif src == SOURCE_STEP:
                    v = step[i] / scale
                else:
                    m = arg // 3
                    v = opponents[i, m, arg % 3] if m < opponents.shape[1] else 0.0
                x_in[c] = v
            out[i] = mlp_action(header, weights, row, x_in, hidden)


@numba.njit(cache=True, inline="always")
def program_action_car(
    kt, kind, header, sources, scale, weights, table, row, step, pose, aim_x, aim_y,
    at, mask, m_base, inv, mask_shape, cos_a, sin_a, reaches, size, need_newtonian,
    opp, x_in, hidden, newt,
):
    """The action of one car driven by program row ``row`` at step number ``step`` (its
    sensors read as :func:`observe_kernel` reads them).

    ``pose``: its x, y, vx, vy, heading and the heading's cosine and sine; ``at``: the index
    of its due checkpoint in ``aim_x``, ``aim_y``; ``mask_shape``: the padded masks' height
    and width; ``cos_a``, ``sin_a``, ``reaches`` (S,): its wall sensors; ``size``: its
    track's width and height; ``opp`` (1, M, 3): its opponent sensors; ``x_in`` (I,),
    ``hidden`` (H,), ``newt`` (1, 7): scratch.
    """
    x, y, vx, vy, h, ch, sh = pose
    mask_h, mask_w = mask_shape
    width, height = size
    if kind == KIND_SEQUENCE:
        action = sequence_action(header, table, row, step)
    elif kind == KIND_FIELD:
        action = field_action(header, scale, weights, row, x, y, length(vx, vy), h)
    else:
        if need_newtonian:
            newtonian_car(kt, width, height, x, y, vx, vy, h, newt, 0)
        for c in range(sources.shape[0]):
            src, arg = sources[c, 0], sources[c, 1]
            if src == SOURCE_ONE:
                v = 1.0
            elif src == SOURCE_SPEED:
                v = length(vx, vy)
            elif src == SOURCE_WALL:
                ux, uy = ray_direction(ch, sh, cos_a[arg], sin_a[arg])
                v = wall_ray(kt, mask, m_base, inv, mask_h, mask_w, x, y, ux, uy, reaches[arg])
            elif src == SOURCE_AIM:
                v = aim_car(aim_x[at], aim_y[at], x, y, h)
            elif src == SOURCE_NEWTONIAN:
                v = newt[0, arg]
            elif src == SOURCE_STEP:
                v = step / scale
            else:
                m = arg // 3
                v = opp[0, m, arg % 3] if m < opp.shape[1] else 0.0
            x_in[c] = v
        action = mlp_action(header, weights, row, x_in, hidden)
    return action


@numba.njit(cache=True)
def reads_source(sources, source):
    """Whether any input of a network is of kind ``source`` (a ``SOURCE_*``)."""
    for c in range(sources.shape[0]):
        if sources[c, 0] == source:
            return True
    return False


@numba.njit(cache=True)
def opponent_slots(sources):
    """M, the opponent sensors a network reads (one more than the highest opponent)."""
    m = 0
    for c in range(sources.shape[0]):
        if sources[c, 0] == SOURCE_OPPONENT:
            m = max(m, sources[c, 1] // 3 + 1)
    return m


@numba.njit(cache=True, parallel=True)
def trials_kernel(
    k, ox, oy, sdf, sdf_h, sdf_w, corners, track_id, car_sdf_base, car_inv_cell,
    tpos, grid_w, planes, plane, car_grid_base, car_grid_max, aim_x, aim_y, cp_arc, c_max,
    car_cp_base, car_radius, car_n_cp, car_lap, car_inv_lap, race_laps, paper,
    mask, mask_h, mask_w, car_mask_base, car_size,
    kind, header, sources, scale, weights, table, individual, angles, reaches, steps,
    x0, y0, vx0, vy0, heading0, omega0, next0, passed0, arc0, progress0, laps0, finished0,
    finish_step0, wall_hits0, car_hits0, wall_contact0, start_x, start_y, start_arc, step0,
    out_f, out_i, out_b,
):
    """``steps`` whole steps of every car of a time trial (no car-to-car contact), each car
    driven by its program row: per step its sensors as :func:`arena.kernels.observe_kernel`
    reads them, its action, then the step of :func:`arena.kernels.step_kernel`.

    Cars are independent, so the loop over cars runs on numba's threads and the result does
    not depend on their number. The state arrays ``*0`` (N,) are read, the outputs ``out_f``
    (8, N), ``out_i`` (7, N) and ``out_b`` (3, N) (rows ``F_*``, ``I_*``, ``B_*``) written.

    A car whose step left its whole state as it was (at rest, no new contact), driven by a
    program whose action depends on the state alone (not on the step number), would repeat
    that step to the end: its trial stops there, with the same result (row ``I_STEPS`` counts
    the steps it was simulated).
    """
    kt = unpack(k)
    world = (ox, oy, sdf, sdf_h, sdf_w, corners, track_id, car_sdf_base, car_inv_cell, tpos,
             grid_w, planes, plane, car_grid_base, car_grid_max, aim_x, aim_y, cp_arc, c_max,
             car_cp_base, car_radius, car_n_cp, car_lap, car_inv_lap, race_laps, paper, mask,
             mask_h, mask_w, car_mask_base, car_size)
    drivers = (kind, header, sources, scale, weights, table, individual, angles, reaches, steps)
    cars = (x0, y0, vx0, vy0, heading0, omega0, next0, passed0, arc0, progress0, laps0,
            finished0, finish_step0, wall_hits0, car_hits0, wall_contact0, start_x, start_y,
            start_arc, step0)
    n_rays = angles.shape[1]
    for i in numba.prange(x0.shape[0]):
        x_in = np.empty(sources.shape[0])
        hidden = np.empty(header[1] if kind == KIND_MLP else 0)
        newt = np.empty((1, 7))
        opp = np.zeros((1, 0, 3))  # no opponents in a time trial
        cos_a = np.empty(n_rays)
        sin_a = np.empty(n_rays)
        _, _, cell, place = outline_scratch(ox, oy)
        trial_car(kt, world, drivers, cars, i, (x_in, hidden, newt, opp, cos_a, sin_a, cell,
                                                place), out_f, out_i, out_b)


@numba.njit(cache=True, inline="always")
def trial_car(kt, world, drivers, cars, i, scratch, out_f, out_i, out_b):
    """Car i's whole time trial (:func:`trials_kernel`, and the GPU's kernel in
    :mod:`arena.gpu`), into column i of the output blocks.

    ``world``, ``drivers`` and ``cars``: :func:`trials_kernel`'s arguments in its order, in
    three tuples (the world's arrays and constants; the program, rows, sensors and steps; the
    cars' state, starts and first step number); ``scratch``: the car's network inputs (I,),
    hidden neurons (H,), Newtonian inputs (1, 7), opponents (1, M, 3, zeros), its sensors'
    cosines and sines (S,), and room for its outline points' cells (P,) int64 and places
    (2, P) (:func:`outline_scratch`) (any contents: each is written before it is read).
    """
    (ox, oy, sdf, sdf_h, sdf_w, corners, track_id, car_sdf_base, car_inv_cell, tpos, grid_w,
     planes, plane, car_grid_base, car_grid_max, aim_x, aim_y, cp_arc, c_max, car_cp_base,
     car_radius, car_n_cp, car_lap, car_inv_lap, race_laps, paper, mask, mask_h, mask_w,
     car_mask_base, car_size) = world
    kind, header, sources, scale, weights, table, individual, angles, reaches, steps = drivers
    (x0, y0, vx0, vy0, heading0, omega0, next0, passed0, arc0, progress0, laps0, finished0,
     finish_step0, wall_hits0, car_hits0, wall_contact0, start_x, start_y, start_arc,
     step0) = cars
    x_in, hidden, newt, opp, cos_a, sin_a, cell, place = scratch
    outline = (ox, oy, cell, place)
    need_newtonian = reads_source(sources, SOURCE_NEWTONIAN)
    timeless = kind == KIND_FIELD or (kind == KIND_MLP and not reads_source(sources, SOURCE_STEP))
    for j in range(angles.shape[1]):
        cos_a[j], sin_a[j] = math.cos(angles[i, j]), math.sin(angles[i, j])
    row = individual[i]
    t_id, base, inv = track_id[i], car_sdf_base[i], car_inv_cell[i]
    x, y, vx, vy, h, om = x0[i], y0[i], vx0[i], vy0[i], heading0[i], omega0[i]
    nxt, done, arc, fin, fin_step = next0[i], passed0[i], arc0[i], finished0[i], \
        finish_step0[i]
    progress, laps = progress0[i], laps0[i]
    hits, contact = wall_hits0[i], wall_contact0[i]
    simulated = 0
    for t in range(steps):
        step = step0 + t
        simulated = t + 1
        ch, sh = math.cos(h), math.sin(h)
        a = program_action_car(
            kt, kind, header, sources, scale, weights, table, row, step,
            (x, y, vx, vy, h, ch, sh), aim_x, aim_y, car_cp_base[i] + nxt, mask,
            car_mask_base[i], inv, (mask_h, mask_w), cos_a, sin_a, reaches[i],
            (car_size[i, 0], car_size[i, 1]), need_newtonian, opp, x_in, hidden, newt,
        )
        d, s = decode_action(a)
        px, py, ph, pvx, pvy, pom = x, y, h, vx, vy, om
        pnxt, pdone, parc, pprog, plaps, pfin, pfin_step = (nxt, done, arc, progress, laps,
                                                            fin, fin_step)
        x, y, h, vx, vy, om, touched, _, _ = move_car(
            kt, outline, sdf, sdf_h, sdf_w, corners, t_id, base, inv, x, y, h, ch, sh, vx, vy,
            om, d, s,
        )
        arc, progress, nxt, done, laps, fin, fin_step = score_car(
            tpos, (grid_w, planes, plane), car_grid_base[i], car_grid_max[i, 0],
            car_grid_max[i, 1], inv, aim_x, aim_y, cp_arc, c_max, car_cp_base[i], car_radius[i],
            car_n_cp[i], car_lap[i], car_inv_lap[i], race_laps[i], paper, x, y, arc, progress,
            nxt, done,
            start_x[i], start_y[i], start_arc[i], fin, fin_step, step + 1,
        )
        still = (x == px and y == py and h == ph and vx == pvx and vy == pvy and om == pom
                 and nxt == pnxt and done == pdone and arc == parc and progress == pprog
                 and laps == plaps and fin == pfin and fin_step == pfin_step
                 and touched == contact)
        hits += touched and not contact
        contact = touched
        if still and (timeless or (kind == KIND_SEQUENCE and step >= header[0])):
            break  # a fixed point: every later step is this one again
    out_f[F_X, i], out_f[F_Y, i], out_f[F_HEADING, i] = x, y, h
    out_f[F_VX, i], out_f[F_VY, i], out_f[F_OMEGA, i] = vx, vy, om
    out_f[F_ARC, i], out_f[F_PROGRESS, i] = arc, progress
    out_i[I_NEXT, i], out_i[I_PASSED, i], out_i[I_LAPS, i] = nxt, done, laps
    out_i[I_FINISH_STEP, i], out_i[I_WALL_HITS, i] = fin_step, hits
    out_i[I_CAR_HITS, i], out_i[I_STEPS, i] = car_hits0[i], simulated
    out_b[B_FINISHED, i], out_b[B_WALL_CONTACT, i] = fin, contact
    out_b[B_CAR_CONTACT, i] = False


@numba.njit(cache=True, parallel=True)
def races_kernel(
    k, ox, oy, sdf, sdf_h, sdf_w, corners, track_id, car_sdf_base, car_inv_cell,
    tpos, grid_w, planes, plane, car_grid_base, car_grid_max, aim_x, aim_y, cp_arc, c_max,
    car_cp_base, car_radius, car_n_cp, car_lap, car_inv_lap, race_laps, paper,
    mask, mask_h, mask_w, car_mask_base, car_size, units, unit_pairs, pair_start,
    kind, header, sources, scale, weights, table, individual, angles, reaches, steps,
    x0, y0, vx0, vy0, heading0, omega0, next0, passed0, arc0, progress0, laps0, finished0,
    finish_step0, wall_hits0, car_hits0, wall_contact0, car_contact0, start_x, start_y,
    start_arc, step0, out_f, out_i, out_b,
):
    """``steps`` whole steps of every race, each car driven by its program row, as a loop of
    :func:`observe_kernel` (with the opponents the program reads), the actions and
    :func:`step_kernel` would run them: per step every car of a race chooses its action from
    the state at the start of the step, then each moves with its wall contacts, then the
    race's car-to-car contacts are resolved (:func:`resolve_cars`), then each is scored.

    ``units`` (U, members): the cars of each race (rows of ``World.race_groups``, then one
    row for each car alone), -1 beyond; ``unit_pairs`` (P, 2): the pairs of the races in
    order, those of unit u at ``pair_start[u]:pair_start[u + 1]``. Races are independent, so
    the loop over them runs on numba's threads, with the same result for any number.
    Inputs and outputs as :func:`trials_kernel`.
    """
    kt = unpack(k)
    n = x0.shape[0]
    need_newtonian = reads_source(sources, SOURCE_NEWTONIAN)
    n_opp = opponent_slots(sources)
    n_rays = angles.shape[1]
    x, y, vx, vy, h, om = x0.copy(), y0.copy(), vx0.copy(), vy0.copy(), heading0.copy(), \
        omega0.copy()
    # Per car, shared by the races (each writes only its own cars).
    xs, ys, hs = np.empty(n), np.empty(n), np.empty(n)
    wnx, wny = np.zeros(n), np.zeros(n)
    car_c, walled = np.zeros(n, np.bool_), np.zeros(n, np.bool_)
    cos_h, sin_h, mark = np.empty(n), np.empty(n), np.zeros(n, np.bool_)
    root = np.empty(n, np.int64)
    members_max = units.shape[1]
    for u in numba.prange(units.shape[0]):
        count = 0
        for m in range(members_max):
            if units[u, m] >= 0:
                count += 1
        cars = units[u, :count].copy()  # writable like step_kernel's: one resolve_cars
        pairs = unit_pairs[pair_start[u]:pair_start[u + 1]]
        over = np.empty(pairs.shape[0], np.int64)
        moved = np.empty(count, np.int64)
        acts = np.empty(count, np.int64)
        taken = np.zeros(members_max, np.bool_)
        dist2 = np.zeros(members_max)
        x_in = np.empty(sources.shape[0])
        hidden = np.empty(header[1] if kind == KIND_MLP else 0)
        newt = np.empty((1, 7))
        opp = np.zeros((1, n_opp, 3))
        cos_a = np.empty((count, n_rays))
        sin_a = np.empty((count, n_rays))
        outline = outline_scratch(ox, oy)
        nxt = next0[cars].copy()
        done = passed0[cars].copy()
        arc = arc0[cars].copy()
        progress = progress0[cars].copy()
        laps = laps0[cars].copy()
        fin = finished0[cars].copy()
        fin_step = finish_step0[cars].copy()
        w_hits = wall_hits0[cars].copy()
        c_hits = car_hits0[cars].copy()
        w_contact = wall_contact0[cars].copy()
        c_contact = car_contact0[cars].copy()
        touched = np.zeros(count, np.bool_)
        for m in range(count):
            i = cars[m]
            for j in range(n_rays):
                cos_a[m, j], sin_a[m, j] = math.cos(angles[i, j]), math.sin(angles[i, j])
        for t in range(steps):
            step = step0 + t
            for m in range(count):
                i = cars[m]
                if n_opp > 0:
                    opponents_car(units, u, i, x, y, h, vx, vy, taken, dist2, opp, 0)
                acts[m] = program_action_car(
                    kt, kind, header, sources, scale, weights, table, individual[i], step,
                    (x[i], y[i], vx[i], vy[i], h[i], math.cos(h[i]), math.sin(h[i])), aim_x,
                    aim_y, car_cp_base[i] + nxt[m], mask, car_mask_base[i], car_inv_cell[i],
                    (mask_h, mask_w), cos_a[m], sin_a[m], reaches[i],
                    (car_size[i, 0], car_size[i, 1]), need_newtonian, opp, x_in, hidden, newt,
                )
            for m in range(count):
                i = cars[m]
                d, s = decode_action(acts[m])
                xs[i], ys[i], hs[i] = x[i], y[i], h[i]
                x[i], y[i], h[i], vx[i], vy[i], om[i], touched[m], wnx[i], wny[i] = move_car(
                    kt, outline, sdf, sdf_h, sdf_w, corners, track_id[i], car_sdf_base[i],
                    car_inv_cell[i], x[i], y[i], h[i], math.cos(h[i]), math.sin(h[i]), vx[i],
                    vy[i], om[i], d, s,
                )
                car_c[i] = False
                walled[i] = False
            resolve_cars(kt, outline, sdf, sdf_h, sdf_w, corners, track_id, car_sdf_base,
                         car_inv_cell, pairs, cars, xs, ys, hs, x, y, h, vx, vy, om, wnx, wny,
                         car_c, walled, cos_h, sin_h, over, mark, moved, root)
            for m in range(count):
                i = cars[m]
                wall_now = touched[m] or walled[i]
                arc[m], progress[m], nxt[m], done[m], laps[m], fin[m], fin_step[m] = score_car(
                    tpos, (grid_w, planes, plane), car_grid_base[i], car_grid_max[i, 0],
                    car_grid_max[i, 1], car_inv_cell[i], aim_x, aim_y, cp_arc, c_max,
                    car_cp_base[i], car_radius[i], car_n_cp[i], car_lap[i], car_inv_lap[i],
                    race_laps[i], paper, x[i], y[i], arc[m], progress[m], nxt[m], done[m],
                    start_x[i], start_y[i], start_arc[i], fin[m], fin_step[m], step + 1,
                )
                w_hits[m] += wall_now and not w_contact[m]
                c_hits[m] += car_c[i] and not c_contact[m]
                w_contact[m] = wall_now
                c_contact[m] = car_c[i]
        for m in range(count):
            i = cars[m]
            out_f[F_X, i], out_f[F_Y, i], out_f[F_HEADING, i] = x[i], y[i], h[i]
            out_f[F_VX, i], out_f[F_VY, i], out_f[F_OMEGA, i] = vx[i], vy[i], om[i]
            out_f[F_ARC, i], out_f[F_PROGRESS, i] = arc[m], progress[m]
            out_i[I_NEXT, i], out_i[I_PASSED, i], out_i[I_LAPS, i] = nxt[m], done[m], laps[m]
            out_i[I_FINISH_STEP, i] = fin_step[m]
            out_i[I_WALL_HITS, i], out_i[I_CAR_HITS, i] = w_hits[m], c_hits[m]
            out_i[I_STEPS, i] = steps
            out_b[B_FINISHED, i] = fin[m]
            out_b[B_WALL_CONTACT, i], out_b[B_CAR_CONTACT, i] = w_contact[m], c_contact[m]
