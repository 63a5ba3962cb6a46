"""The hand-written baseline: the arena's car step for one car at a time, in plain Python.

This is the simulator as a user would write it without the batched core: a ``Car`` object per
car, a ``for car in cars`` loop, ``math`` functions on Python floats and the track's arrays
turned into nested lists once. It runs the same step as :func:`arena.sim.step` with
collisions off (a time trial): the paper's car (:mod:`arena.dynamics`), sub-stepped wall
contact with push-out, bounce, friction and spin (:mod:`arena.walls`), scoring in both modes
(:mod:`arena.scoring`), and the sensors and tanh network that a sensor-based driver needs
(:mod:`arena.sensors`, :mod:`agents.mlp`). Given the same actions it follows the same
trajectory as the batched core to within floating-point rounding (tested over 200 steps), so
``racearena bench`` can compare the two honestly: same work, different way of doing it.

Differences that stay within that tolerance, and why: sums run left to right where numpy sums
pairwise, ``math`` and numpy may round the last bit of ``cos``/``hypot`` differently, and the
wall sensors step along their rays in float64 where the core uses float32 index arithmetic (a
sample lying within about 1e-5 cells of a cell border may read the neighbouring cell).

Static track data (the padded distance field, the wall masks, the walls' convex corners from
:func:`arena.walls.wall_corners`) is prepared once per track and is not part of a step.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from arena.kernels import ACTION_THRESHOLD, PASS_JUMP, PASS_LEAP, SDF_PAD
from arena.params import CarParams, ScoringMode
from arena.sensors import WALL_SAMPLES
from arena.walls import (
    BROAD_MARGIN_CELLS,
    CONTACT_SKIN,
    CONTACT_TOLERANCE,
    PASSES_PER_SUBSTEP,
    wall_corners,
)
from tracks.compiled import CompiledTrack, start_position


class NaiveTrack:
    """One compiled track as nested Python lists, read by the naive step.

    Args:
        track: the compiled track (``tracks.load(name).compiled``).
    """

    def __init__(self, track: CompiledTrack) -> None:
        h, w = track.sdf.shape
        self.cell = float(track.cell)
        self.inv_cell = 1.0 / self.cell
        self.width = w
        self.height = h
        sdf = track.sdf.astype(np.float64).tolist()
        # The distance field with SDF_PAD cells around it, extended as d(nearest) - distance.
        self.sdf_w = w + 2 * SDF_PAD
        self.sdf_h = h + 2 * SDF_PAD
        self.sdf: list[list[float]] = []
        for i in range(self.sdf_h):
            ic = min(max(i - SDF_PAD, 0), h - 1)
            row = []
            for j in range(self.sdf_w):
                jc = min(max(j - SDF_PAD, 0), w - 1)
                gap = math.hypot(i - SDF_PAD - ic, j - SDF_PAD - jc) * self.cell
                row.append(sdf[ic][jc] - gap)
            self.sdf.append(row)
        mask = track.wall_mask.tolist()
        # The wall mask with a ring of wall around it (outside the grid counts as wall).
        self.mask_w = w + 2
        self.mask_h = h + 2
        self.mask = [[True] * self.mask_w]
        self.mask += [[True, *mask[i], True] for i in range(h)]
        self.mask.append([True] * self.mask_w)
        self.track_position = track.track_position.astype(np.float64).tolist()
        self.other_positions = [g.astype(np.float64).tolist() for g in track.track_position_alt]
        self.compiled = track
        self.aim_points = [(float(p[0]), float(p[1])) for p in track.aim_points]
        self.radius = float(track.checkpoint_radius)
        self.checkpoint_arc = [float(a) for a in track.checkpoint_arc]
        self.lap_length = float(track.lap_length)
        self.corners = [(float(c[0]), float(c[1])) for c in wall_corners(track)]


class Car:
    """One car's state, as Python floats and ints (the fields of :class:`arena.CarState`)."""

    def __init__(self, track: NaiveTrack, x: float, y: float, heading: float) -> None:
        self.x = x
        self.y = y
        self.vx = 0.0
        self.vy = 0.0
        self.heading = heading
        self.omega = 0.0
        self.start_x = x
        self.start_y = y
        s = position_on_track(track, x, y)
        if math.isnan(s):
            raise ValueError(f"poses: ({x:g}, {y:g}) is inside a wall")
        others = other_positions_on_track(track, x, y)
        if others:  # the race line passes by more than once: the pass it starts on
            s = start_position([s, *others], heading, track.compiled.checkpoint_arc,
                               track.compiled.reference_line, track.compiled.reference_arc,
                               track.lap_length)
        self.start_arc = s if s < track.checkpoint_arc[0] else s - track.lap_length
        self.arc = self.start_arc
        self.next_checkpoint = 0
        self.checkpoints_passed = 0
        self.progress = 0.0
        self.laps = 0
        self.wall_hits = 0
        self.wall_contact = False


@dataclass(frozen=True)
class NaiveDriver:
    """One sensor-based network as lists: weights and wall sensors of a single driver."""

    w1: tuple[tuple[float, ...], ...]
    """(H, I) input -> hidden weights; inputs ``[1, speed, wall_0 .. wall_{S-1}, aim]``."""
    w2: tuple[tuple[float, ...], ...]
    """(2, H) hidden -> output weights (drive, steer)."""
    angles: tuple[float, ...]
    """(S,) wall sensor angles from the heading, rad (negative = left)."""
    reaches: tuple[float, ...]
    """(S,) wall sensor reaches, units."""


def drivers_from_genomes(
    genomes: NDArray[np.float64], n_inputs: int, n_hidden: int, angles: NDArray[np.float64],
    reaches: NDArray[np.float64],
) -> list[NaiveDriver]:
    """Sensor-based drivers (no biases, no opponents) from flat genomes, one per row.

    Args:
        genomes: (n, G) genomes laid out as :mod:`agents.mlp` and :mod:`agents.sensor_driver`
            describe (``W1 (H, I)``, ``W2 (2, H)``, then sensor genes, ignored here).
        n_inputs: I.
        n_hidden: H.
        angles, reaches: (n, S) each driver's wall sensors (``Controller.sensor_spec``).
    """
    out = []
    for g, a, r in zip(genomes.tolist(), angles.tolist(), reaches.tolist(), strict=True):
        w1 = tuple(tuple(g[k * n_inputs : (k + 1) * n_inputs]) for k in range(n_hidden))
        at = n_hidden * n_inputs
        w2 = tuple(tuple(g[at + k * n_hidden : at + (k + 1) * n_hidden]) for k in range(2))
        out.append(NaiveDriver(w1=w1, w2=w2, angles=tuple(a), reaches=tuple(r)))
    return out


# --- the track's fields, one point at a time ---------------------------------------------------


def _grid_cell(track: NaiveTrack, x: float, y: float) -> tuple[int, int]:
    """(iy, ix) of the grid cell containing (x, y), clipped into the grid."""
    ix = min(max(int(x * track.inv_cell), 0), track.width - 1)
    iy = min(max(int(y * track.inv_cell), 0), track.height - 1)
    return iy, ix


def position_on_track(track: NaiveTrack, x: float, y: float) -> float:
    """``track_position`` of the cell containing (x, y); NaN in a wall."""
    iy, ix = _grid_cell(track, x, y)
    return track.track_position[iy][ix]


def other_positions_on_track(track: NaiveTrack, x: float, y: float) -> list[float]:
    """The ``track_position_alt`` values of the cell containing (x, y) (other passes of the
    race line by it), NaN left out."""
    iy, ix = _grid_cell(track, x, y)
    return [g[iy][ix] for g in track.other_positions if not math.isnan(g[iy][ix])]


def distance_nearest(track: NaiveTrack, x: float, y: float) -> float:
    """Signed distance of the cell containing (x, y), units."""
    ix = int(min(max(x * track.inv_cell + SDF_PAD, 0.0), track.sdf_w - 1))
    iy = int(min(max(y * track.inv_cell + SDF_PAD, 0.0), track.sdf_h - 1))
    return track.sdf[iy][ix]


def distance_bilinear(track: NaiveTrack, px: float, py: float) -> tuple[float, float, float]:
    """Bilinear signed distance at (px, py) and its gradient (x, y)."""
    inv = track.inv_cell
    fx = px * inv + (SDF_PAD - 0.5)
    fy = py * inv + (SDF_PAD - 0.5)
    ix = min(max(math.floor(fx), 0), track.sdf_w - 2)
    iy = min(max(math.floor(fy), 0), track.sdf_h - 2)
    tx = fx - ix
    ty = fy - iy
    row0 = track.sdf[iy]
    row1 = track.sdf[iy + 1]
    d00, d10 = row0[ix], row0[ix + 1]
    d01, d11 = row1[ix], row1[ix + 1]
    top = d00 + tx * (d10 - d00)
    bottom = d01 + tx * (d11 - d01)
    dist = top + ty * (bottom - top)
    grad_x = ((d10 - d00) + ty * ((d11 - d01) - (d10 - d00))) * inv
    grad_y = (bottom - top) * inv
    return dist, grad_x, grad_y


def outline(car: CarParams) -> list[tuple[float, float]]:
    """Points of the car's rectangle in its own frame: corners, then points along the edges."""
    hl, hw = 0.5 * car.length, 0.5 * car.width
    corners = [(hl, hw), (hl, -hw), (-hl, -hw), (-hl, hw)]
    points = list(corners)
    for i in range(4):
        ax, ay = corners[i]
        bx, by = corners[(i + 1) % 4]
        n_seg = max(1, math.ceil(math.hypot(bx - ax, by - ay) / car.perimeter_spacing))
        for k in range(1, n_seg):
            t = k / n_seg
            points.append((ax + t * (bx - ax), ay + t * (by - ay)))
    return points


# --- the step -----------------------------------------------------------------------------------


class NaiveSim:
    """Time trials stepped one car at a time.

    Args:
        track: the track every car drives on.
        car: the car model (the core's default unless given).
        scoring: ``"paper"`` or ``"gates"``, as :class:`arena.ScoringParams`.
    """

    def __init__(
        self, track: NaiveTrack, car: CarParams | None = None, scoring: ScoringMode = "gates"
    ) -> None:
        self.track = track
        self.params = car if car is not None else CarParams()
        self.scoring = scoring
        self.points = outline(self.params)
        self.reach = 0.5 * math.hypot(self.params.length, self.params.width)
        self.margin = self.reach + CONTACT_SKIN + BROAD_MARGIN_CELLS / track.inv_cell
        self.tan_slip = math.tan(self.params.slip_threshold)
        self.inertia = self.params.mass * (self.params.length**2 + self.params.width**2) / 12.0

    def step(self, car: Car, action: int) -> None:
        """Advance one car by one step under a discrete action 0..8 (``drive * 3 + steer``)."""
        p = self.params
        drive = float(action // 3 - 1)
        steer = float(action % 3 - 1)
        # Motor, drag, steering and tyres.
        c = math.cos(car.heading)
        s = math.sin(car.heading)
        v_fwd = car.vx * c + car.vy * s
        v_lat = car.vy * c - car.vx * s
        target = steer * v_fwd * (1.0 / p.turning_radius)
        limit = p.max_yaw_change
        if abs(car.omega) > abs(v_fwd) * (1.0 / p.turning_radius) + p.spin_threshold:
            limit = p.spin_recovery  # a spin from a hit, past what the tyres hold
        change = min(max(target - car.omega, -limit), limit)
        omega = car.omega + change
        force = drive * (p.motor_forward if drive > 0.0 else p.motor_backward)
        inv_m = 1.0 / p.mass
        v_fwd = v_fwd + (force - p.drag * v_fwd) * inv_m
        v_lat = v_lat - p.drag * v_lat * inv_m
        abs_lat = abs(v_lat)
        if abs_lat <= abs(v_fwd) * self.tan_slip:
            kept = 0.0
        else:
            kept = max(abs_lat - p.grip * inv_m, 0.0)
        v_lat = math.copysign(kept, v_lat)
        car.vx = v_fwd * c - v_lat * s
        car.vy = v_fwd * s + v_lat * c
        car.omega = omega
        # The move, sub-stepped near walls.
        touched = self.move(car)
        # Scoring.
        self.score(car)
        car.wall_hits += touched and not car.wall_contact
        car.wall_contact = touched

    def move(self, car: Car) -> bool:
        """Advance the car by its velocity and yaw rate; True when it touched a wall."""
        point_speed = math.hypot(car.vx, car.vy) + abs(car.omega) * self.reach
        if distance_nearest(self.track, car.x, car.y) >= self.margin + point_speed:
            car.x += car.vx
            car.y += car.vy
            car.heading += car.omega
            return False
        limit = self.params.max_substep_travel
        remaining = 1.0
        touched = False
        unsettled = False
        while True:
            speed = math.hypot(car.vx, car.vy) + abs(car.omega) * self.reach
            dt = min(remaining, limit / max(speed, 1e-12))
            car.x += car.vx * dt
            car.y += car.vy * dt
            car.heading += car.omega * dt
            remaining = 0.0 if dt >= remaining else remaining - dt
            unsettled = False
            if distance_nearest(self.track, car.x, car.y) < self.margin:
                hit, unsettled = self.settle(car, PASSES_PER_SUBSTEP)
                touched = touched or hit
            if remaining <= 0.0:
                break
        if unsettled:
            # Still touching after the last sub-step's passes (wedged): settle it fully.
            self.settle(car, self.params.contact_iterations)
        return touched

    def settle(self, car: Car, passes: int) -> tuple[bool, bool]:
        """Push the car out of walls (with bounce) up to ``passes`` times.

        Returns:
            Whether it touched a wall, and whether it still touched in the last pass.
        """
        hits = 0
        for _ in range(passes):
            if not self.push_out(car):
                break
            hits += 1
        return hits > 0, hits == passes

    def push_out(self, car: Car) -> bool:
        """Resolve the car's deepest wall contact once; False (car unchanged) without one."""
        p = self.params
        x, y = car.x, car.y
        c = math.cos(car.heading)
        s = math.sin(car.heading)
        # Outline points against the distance field.
        best = math.inf
        best_k = 0
        rel = []
        dists = []
        grads = []
        for k, (ox, oy) in enumerate(self.points):
            rx = c * ox - s * oy
            ry = s * ox + c * oy
            d, gx, gy = distance_bilinear(self.track, x + rx, y + ry)
            rel.append((rx, ry))
            dists.append(d)
            grads.append((gx, gy))
            if d < best:
                best, best_k = d, k
        depth_p = CONTACT_SKIN - best
        nx_p, ny_p = grads[best_k]
        norm = math.hypot(nx_p, ny_p)
        if norm < 1e-9:
            nx_p, ny_p = -rel[best_k][0], -rel[best_k][1]
            norm = math.hypot(nx_p, ny_p)
        nx_p, ny_p = nx_p / norm, ny_p / norm
        total = wx = wy = 0.0
        for (rx, ry), d in zip(rel, dists, strict=True):
            weight = max(CONTACT_SKIN - d, 0.0)
            total += weight
            wx += weight * rx
            wy += weight * ry
        total = max(total, 1e-300)
        cx_p, cy_p = wx / total, wy / total
        # Wall corners against the rectangle.
        depth_c = -math.inf
        best_corner = None
        half_l = 0.5 * p.length + CONTACT_SKIN
        half_w = 0.5 * p.width + CONTACT_SKIN
        for qx, qy in self.track.corners:
            dx = qx - x
            dy = qy - y
            lf = dx * c + dy * s
            lr = dy * c - dx * s
            pen_f = half_l - abs(lf)
            pen_r = half_w - abs(lr)
            if pen_f > 0.0 and pen_r > 0.0 and min(pen_f, pen_r) > depth_c:
                depth_c = min(pen_f, pen_r)
                best_corner = (dx, dy, lf, lr, pen_f, pen_r)
        if best_corner is not None and depth_c > depth_p:
            dx, dy, lf, lr, pen_f, pen_r = best_corner
            if pen_f <= pen_r:
                sign = _sign(lf)
                nx, ny = -sign * c, -sign * s
            else:
                sign = _sign(lr)
                nx, ny = sign * s, -sign * c
            depth, px, py = depth_c, dx, dy
        else:
            nx, ny, depth, px, py = nx_p, ny_p, depth_p, cx_p, cy_p
        if not depth > CONTACT_TOLERANCE:
            return False
        car.x = x + nx * depth
        car.y = y + ny * depth
        # Bounce at the contact point: restitution along the normal, Coulomb friction along it.
        inv_m, inv_i = 1.0 / p.mass, 1.0 / self.inertia
        vx, vy, om = car.vx, car.vy, car.omega
        vn = (vx - om * py) * nx + (vy + om * px) * ny
        rn = px * ny - py * nx
        jn = -(1.0 + p.wall_restitution) * vn if vn < 0.0 else 0.0
        jn = jn / (inv_m + rn * rn * inv_i)
        vx1 = vx + jn * nx * inv_m
        vy1 = vy + jn * ny * inv_m
        om1 = om + rn * jn * inv_i
        tx, ty = -ny, nx
        vt = (vx1 - om1 * py) * tx + (vy1 + om1 * px) * ty
        rt = px * ty - py * tx
        jt = -vt / (inv_m + rt * rt * inv_i)
        limit = p.wall_friction * jn
        jt = min(max(jt, -limit), limit)
        car.vx = vx1 + jt * tx * inv_m
        car.vy = vy1 + jt * ty * inv_m
        car.omega = om1 + rt * jt * inv_i
        return True

    def score(self, car: Car) -> None:
        """Progress, checkpoints and laps after the move (the reference-line position ``arc``
        is kept in both modes, as the core keeps it)."""
        t = self.track
        n_cp = len(t.aim_points)
        lap = t.lap_length
        old = car.arc % lap
        s = position_on_track(t, car.x, car.y)
        if math.isnan(s):
            s = old
        half = 0.5 * lap
        delta = (s - old + half) % lap - half
        if (t.other_positions and not 0.0 <= delta <= PASS_JUMP
                and not math.isnan(position_on_track(t, car.x, car.y))):
            ahead, nearest = math.inf, delta  # the least of a short move on; the nearest
            for other in other_positions_on_track(t, car.x, car.y):
                d = (other - old + half) % lap - half
                if 0.0 <= d < ahead and d <= PASS_JUMP:
                    ahead = d
                if abs(d) < abs(nearest):
                    nearest = d
            if ahead <= PASS_JUMP:
                delta = ahead
            elif not -PASS_JUMP <= delta < 0.0:  # not a short move back: the nearest pass
                delta = nearest if abs(nearest) <= PASS_LEAP else 0.0  # else off the route
        car.arc = car.arc + delta
        if self.scoring == "paper":
            ax, ay = t.aim_points[car.next_checkpoint]
            if math.hypot(ax - car.x, ay - car.y) < t.radius:
                car.checkpoints_passed += 1
                car.next_checkpoint = (car.next_checkpoint + 1) % n_cp
            ax, ay = t.aim_points[car.next_checkpoint]
            if car.checkpoints_passed == 0:
                rx, ry = car.start_x, car.start_y
            else:
                rx, ry = t.aim_points[car.next_checkpoint - 1]  # index -1: the last one
            d_car = math.hypot(ax - car.x, ay - car.y)
            d_ref = max(math.hypot(ax - rx, ay - ry), 1e-9)
            fraction = min(max(1.0 - d_car / d_ref, 0.0), 1.0)
            car.progress = car.checkpoints_passed + fraction
        else:
            cp0 = t.checkpoint_arc[0]
            if car.arc >= cp0:
                progress = self.raw_progress(car.arc)
            elif car.arc >= car.start_arc:
                progress = (car.arc - car.start_arc) / (cp0 - car.start_arc)
            else:
                progress = self.raw_progress(car.arc) - self.raw_progress(car.start_arc)
            car.progress = progress
            car.checkpoints_passed = max(math.floor(progress), 0)
            car.next_checkpoint = car.checkpoints_passed % n_cp
        car.laps = car.checkpoints_passed // n_cp

    def raw_progress(self, arc: float) -> float:
        """Checkpoint count of an unwrapped arc, with the finish line (arc 0) as progress 0."""
        t = self.track
        lap = t.lap_length
        m = math.floor(arc / lap)
        r = arc - m * lap
        if r >= lap:  # arc / lap rounded just below a whole number
            r -= lap
            m += 1
        elif r < 0.0:
            r += lap
            m -= 1
        j = bisect.bisect_right(t.checkpoint_arc, r)
        hi = t.checkpoint_arc[j]
        lo = t.checkpoint_arc[j - 1] if j > 0 else 0.0
        return m * len(t.checkpoint_arc) + j + (r - lo) / (hi - lo)

    # --- sensors and the driver ---------------------------------------------------------------

    def wall_sensor(self, car: Car, angle: float, reach: float) -> float:
        """``1 / k`` for the first of the 11 points along the ray inside a wall, else 0."""
        t = self.track
        theta = car.heading + angle
        step = reach * (t.inv_cell / WALL_SAMPLES)
        dx = math.cos(theta) * step
        dy = math.sin(theta) * step
        gx0 = car.x * t.inv_cell + 1.0
        gy0 = car.y * t.inv_cell + 1.0
        for k in range(1, WALL_SAMPLES + 1):
            gx = min(max(dx * k + gx0, 0.0), t.mask_w - 1)
            gy = min(max(dy * k + gy0, 0.0), t.mask_h - 1)
            if t.mask[int(gy)][int(gx)]:
                return 1.0 / k
        return 0.0

    def aim_sensor(self, car: Car) -> float:
        """Signed angle from the heading to the due checkpoint, rad in (-pi, pi]."""
        ax, ay = self.track.aim_points[car.next_checkpoint]
        a = math.atan2(ay - car.y, ax - car.x) - car.heading
        t = (math.pi - a) % (2.0 * math.pi)
        return math.pi - (0.0 if t == 2.0 * math.pi else t)  # a whole turn counts as 0

    def inputs(self, car: Car, driver: NaiveDriver) -> list[float]:
        """The sensor-based network's inputs ``[1, speed, wall_0 .. wall_{S-1}, aim]``."""
        x = [1.0, math.hypot(car.vx, car.vy)]
        for angle, reach in zip(driver.angles, driver.reaches, strict=True):
            x.append(self.wall_sensor(car, angle, reach))
        x.append(self.aim_sensor(car))
        return x

    def act(self, car: Car, driver: NaiveDriver) -> int:
        """The driver's action 0..8 for the car: the tanh network of section 3."""
        x = self.inputs(car, driver)
        hidden = [math.tanh(sum(w * v for w, v in zip(row, x, strict=True))) for row in driver.w1]
        levels = []
        for row in driver.w2:
            out = math.tanh(sum(w * v for w, v in zip(row, hidden, strict=True)))
            levels.append(2 if out > ACTION_THRESHOLD else (0 if out < -ACTION_THRESHOLD else 1))
        return levels[0] * 3 + levels[1]

    def run(self, cars: Sequence[Car], drivers: Sequence[NaiveDriver], steps: int) -> None:
        """Time trials: every step, each car in turn senses, decides and moves."""
        for _ in range(steps):
            for car, driver in zip(cars, drivers, strict=True):
                self.step(car, self.act(car, driver))


def _sign(v: float) -> float:
    """-1, 0 or 1 (numpy's ``sign``)."""
    return (v > 0.0) - (v < 0.0)
