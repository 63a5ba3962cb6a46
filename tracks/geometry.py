"""Track geometry: centre-line curves and ribbons, drivable areas, and the geometric checks.

Everything here works on plain numbers and shapely geometries; problems are raised as
:class:`tracks.schema.TrackError` naming the field (the file is filled in by :mod:`tracks.io`).
Units are track units, screen convention (x right, y down); headings in degrees.
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import shapely
from numpy.typing import NDArray
from shapely.geometry import LinearRing, MultiPolygon, Polygon
from shapely.geometry import Point as ShapelyPoint

from tracks.schema import (
    CAR_LENGTH,
    CAR_WIDTH,
    Centerline,
    Checkpoint,
    Point,
    Randomize,
    StartSlot,
    Track,
    TrackError,
    Walls,
)

FloatArray = NDArray[np.float64]

SAMPLE_SPACING = 2.0
"""Units between samples of a centre-line curve."""
CATMULL_ROM_ALPHA = 0.5
"""Centripetal Catmull-Rom: no cusps or self-loops within a segment."""
MIN_CHECKPOINT_GAP = 5.0
"""Units that consecutive checkpoints (their centres) must be apart."""
EDGE_TOLERANCE = 0.05
"""Units the drawn edges of a centre-line track may deviate from the exact offset curves."""
GRID_POLE_BEHIND = 12.0
"""Units from the finish line back to the pole car's centre (its nose 2 units behind the line)."""
GRID_STEP = 16.0
"""Units along the line between consecutive slots of the staggered grid (32 per side)."""
GRID_MARGIN = 20.0
"""Units kept free of generated checkpoints behind the last start slot."""
MIN_WALL_THICKNESS = 3.0
"""Thinnest wall, units. The simulation sees walls in a grid of 1-unit cells (a cell is wall
where its centre is) and checks a car against them every 1.25 units of travel (``SimParams``'
default ``max_substep_travel``): a wall under 1 unit may hold no cell centre, and a car's corner
that reaches past the middle of a wall under 2.5 units is pushed out on its far side. At 3 units
cars fired at a wall at every angle and speed stay out of it."""
THIN_WALL_LENGTH = 4.0
"""Longest piece of wall thinner than :data:`MIN_WALL_THICKNESS` a track may have, units: a
corner's tip (a corner of about 40 degrees or wider) or a short stub of a thicker wall, never a
thin wall between two parts of the track. A car's corner may reach about half a unit into a
corner of 40 to 60 degrees (its centre never crosses); from 90 degrees on, not at all."""
MIN_POST_WIDTH = 6.0
"""Narrowest a post (a wall standing on its own, touching no other, under
:data:`POST_LENGTH` long) may be, units, where it is widest. The cars' outlines are tested
against the walls' corners and the corners against the outlines' points, 2.5 units apart, so
a round post (no corners) can slip between the points: of 2,000 cars fired at round posts, 39
swallowed one 3 across, one 4 across reached 0.13 units into them, one 6 across none."""
POST_LENGTH = 10.0
"""A wall standing on its own shorter than this (its minimum rotated rectangle's longer side,
units) is a post; a longer one (a bar, an island) is held to :data:`MIN_WALL_THICKNESS`."""
_THIN_SLIVER = 1e-6
"""Units of the thin parts next to the thick walls left out before the parts are measured:
the slivers of rounding that the opening leaves along straight walls, which would join the
corners they run between into one long piece. A thin wall loses only its ends where it
meets a thicker one, however thin it is (eroding the parts instead would erase a wall under
twice this thick)."""
_NEAR = 1e-9
RANDOMIZE_HEADING_STEP = 2.0
"""Degrees between the headings at which the randomised starts' sweep is checked."""


def _where(p: Sequence[float] | FloatArray) -> str:
    return f"({p[0]:.4g}, {p[1]:.4g})"


def exact_number(v: float, sign: bool = False) -> str:
    """A number of a file as short as ``:g`` writes it where that is the value itself (``2000``,
    ``1e+09``, ``-2.5``), else in full, as Python's ``repr`` does (``2000.0001``, which ``:g``
    would show as the ``2000`` it lies beyond); with ``sign``, a ``+`` before a number that is
    not negative, as ``:+g`` writes it."""
    short = f"{float(v):+g}" if sign else f"{float(v):g}"
    if float(short) == float(v):
        return short
    full = repr(float(v))
    return f"+{full}" if sign and not full.startswith("-") else full


def exact_point(p: Sequence[float] | FloatArray) -> str:
    """A point of a file as ``(x, y)``, each coordinate as :func:`exact_number` writes it
    (``300.0000000001``, which ``:g`` would show as the ``300`` it lies beyond)."""
    return f"({exact_number(p[0])}, {exact_number(p[1])})"


# ---------------------------------------------------------------------------------------------
# Polygons (walls tracks)


def ring_problem(points: Sequence[Point]) -> str | None:
    """Why ``points`` is not a usable simple polygon, or None when it is."""
    xy = np.asarray(points, dtype=float)
    if len(xy) < 3:
        return f"a polygon needs at least 3 points, got {len(xy)}"
    closed = np.vstack([xy, xy[:1]])
    step = np.hypot(*np.diff(closed, axis=0).T)
    if np.any(step <= _NEAR):
        i = int(np.argmax(step <= _NEAR))
        problem = f"points {i} and {(i + 1) % len(xy)} are the same point {_where(xy[i])}"
        if i == len(xy) - 1:  # the first point written again at the end
            problem += "; a polygon closes itself, so leave the last point out"
        return problem
    centred = xy - xy.mean(axis=0)
    if np.linalg.matrix_rank(centred, tol=1e-9 * max(1.0, float(np.abs(centred).max()))) < 2:
        return "the polygon has no area (its points lie on a line)"
    where = first_crossing(LinearRing(xy))
    if where is not None:
        return f"the polygon crosses itself near ({where[0]:.4g}, {where[1]:.4g})"
    return None


def first_crossing(ring: LinearRing) -> FloatArray | None:
    """A point where a closed ring crosses or touches itself, or None if it is simple.

    A ring is simple exactly when the polygon it bounds is valid; GEOS's validity check stops
    at the first crossing, where ``is_simple`` finds every one (minutes for an edge that
    crosses itself a million times).
    """
    reason = shapely.is_valid_reason(Polygon(ring))
    if reason == "Valid Geometry":
        return None
    m = re.search(r"\[([-0-9.e+]+) ([-0-9.e+]+)\]", reason)
    if m:
        return np.array([float(m[1]), float(m[2])])
    return np.asarray(ring.coords[0], dtype=float)  # pragma: no cover - GEOS always says where


def outside_box(points: Sequence[Point], size: tuple[float, float]) -> int | None:
    """Index of the first point outside ``[0, w] x [0, h]``, or None."""
    for i, (x, y) in enumerate(points):
        if not (0.0 <= x <= size[0] and 0.0 <= y <= size[1]):
            return i
    return None


def check_walls(walls: Walls, size: tuple[float, float]) -> None:
    """Check the polygons of a walls track (simple, inside ``size``, obstacles inside the boundary).

    Raises:
        TrackError: naming ``walls.boundary`` or ``walls.obstacles[i]`` (and the point).
    """
    w, h = size
    box = f"the size area [0, {exact_number(w)}] x [0, {exact_number(h)}]"
    for path, pts in [("walls.boundary", walls.boundary)] + [
        (f"walls.obstacles[{i}]", o) for i, o in enumerate(walls.obstacles)
    ]:
        problem = ring_problem(pts)
        if problem:
            raise TrackError("", path, problem)
        j = outside_box(pts, size)
        if j is not None:
            raise TrackError("", f"{path}[{j}]", f"{exact_point(pts[j])} lies outside {box}")
    boundary = Polygon(walls.boundary)
    for i, obstacle in enumerate(walls.obstacles):
        if not boundary.covers(Polygon(obstacle)):
            j = next(
                (k for k, p in enumerate(obstacle) if not boundary.covers(ShapelyPoint(p))), None
            )
            where = f"walls.obstacles[{i}]" + (f"[{j}]" if j is not None else "")
            raise TrackError("", where, "the obstacle is not inside walls.boundary")


def walls_area(walls: Walls) -> Polygon | MultiPolygon:
    """The drivable area of a walls track: inside the boundary, outside every obstacle."""
    area = Polygon(walls.boundary)
    if walls.obstacles:
        area = area.difference(shapely.union_all([Polygon(o) for o in walls.obstacles]))
    return _polygonal(area)


def _polygonal(geom: shapely.Geometry) -> Polygon | MultiPolygon:
    parts = [g for g in shapely.get_parts(geom) if isinstance(g, Polygon) and not g.is_empty]
    if not parts:
        return Polygon()
    return parts[0] if len(parts) == 1 else MultiPolygon(parts)


# ---------------------------------------------------------------------------------------------
# Centre lines


@dataclass(frozen=True, eq=False)
class Curve:
    """A sampled closed centre line with its ribbon edges. N samples, closing segment implied."""

    points: FloatArray
    """(N, 2) samples in race direction; sample 0 is control point 0 (the finish line)."""
    widths: FloatArray
    """(N,) full track width at each sample, units."""
    arc: FloatArray
    """(N,) arc length from sample 0, units."""
    length: float
    """Length of the closed line, units."""
    control_arc: FloatArray
    """(P,) arc length of each control point."""
    left: FloatArray
    """(E, 2) the left edge in race direction, a closed ring (E = N for a smooth line; for
    straight segments, one mitred corner per control point where the line turns: see
    :func:`_corner_points`)."""
    right: FloatArray
    """(E, 2) the right edge, likewise."""

    def at(self, s: float) -> tuple[FloatArray, FloatArray, float]:
        """Point (2,), unit left normal (2,) and width at arc ``s`` (taken modulo the length)."""
        s = s % self.length
        arc = np.append(self.arc, self.length)
        closed = np.vstack([self.points, self.points[:1]])
        i = int(np.clip(np.searchsorted(arc, s, side="right") - 1, 0, len(self.arc) - 1))
        f = (s - arc[i]) / max(arc[i + 1] - arc[i], _NEAR)
        p = closed[i] + f * (closed[i + 1] - closed[i])
        t = closed[i + 1] - closed[i]
        t = t / max(float(np.hypot(*t)), _NEAR)
        widths = np.append(self.widths, self.widths[:1])
        return p, np.array([t[1], -t[0]]), float(widths[i] + f * (widths[i + 1] - widths[i]))

    def control_of(self, s: float) -> int:
        """The control point nearest along the line to arc ``s``."""
        d = np.abs((self.control_arc - s + self.length / 2) % self.length - self.length / 2)
        return int(np.argmin(d))

    def nearest_control(self, xy: Sequence[float] | FloatArray) -> int:
        """The control point nearest along the line to the sample nearest ``xy``."""
        i = int(np.argmin(np.hypot(*(self.points - np.asarray(xy, dtype=float)).T)))
        return self.control_of(float(self.arc[i]))


def _catmull_rom(p: FloatArray, n_per: NDArray[np.intp]) -> tuple[FloatArray, NDArray[np.intp]]:
    """Dense samples of the closed centripetal Catmull-Rom spline through ``p`` (P, 2).

    Returns the samples (M, 2) and the sample index at which each control point lies.
    """
    n = len(p)
    pieces, starts, count = [], [], 0
    for i in range(n):
        p0, p1, p2, p3 = p[(i - 1) % n], p[i], p[(i + 1) % n], p[(i + 2) % n]
        t1 = float(np.hypot(*(p1 - p0))) ** CATMULL_ROM_ALPHA
        t2 = t1 + float(np.hypot(*(p2 - p1))) ** CATMULL_ROM_ALPHA
        t3 = t2 + float(np.hypot(*(p3 - p2))) ** CATMULL_ROM_ALPHA
        t = np.linspace(t1, t2, int(n_per[i]), endpoint=False)[:, None]
        a1 = ((t1 - t) * p0 + t * p1) / t1
        a2 = ((t2 - t) * p1 + (t - t1) * p2) / (t2 - t1)
        a3 = ((t3 - t) * p2 + (t - t2) * p3) / (t3 - t2)
        b1 = ((t2 - t) * a1 + t * a2) / t2
        b2 = ((t3 - t) * a2 + (t - t1) * a3) / (t3 - t1)
        seg = ((t2 - t) * b1 + (t - t1) * b2) / (t2 - t1)
        seg[0] = p1
        pieces.append(seg)
        starts.append(count)
        count += len(seg)
    return np.vstack(pieces), np.array(starts, dtype=np.intp)


def _resample(dense: FloatArray, starts: NDArray[np.intp]) -> tuple[FloatArray, NDArray[np.intp]]:
    """Re-sample each control-to-control stretch of a dense closed polyline evenly (about
    SAMPLE_SPACING apart), keeping the control points as samples."""
    closed = np.vstack([dense, dense[:1]])
    arc = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(closed, axis=0).T))])
    ends = np.append(starts[1:], len(dense))
    spans, idx, count = [], [], 0
    for a, b in zip(starts, ends, strict=True):
        lo, hi = arc[a], arc[b]
        m = max(1, math.ceil((hi - lo) / SAMPLE_SPACING))
        spans.append(lo + (hi - lo) * np.arange(m) / m)
        idx.append(count)
        count += m
    s = np.concatenate(spans)  # one interpolation for all stretches (one per stretch: O(n^2))
    return (np.stack([np.interp(s, arc, closed[:, 0]), np.interp(s, arc, closed[:, 1])], 1),
            np.array(idx, dtype=np.intp))


def sample_centerline(line: Centerline) -> Curve:
    """Sample a centre line as a closed curve about :data:`SAMPLE_SPACING` apart.

    Raises:
        TrackError: two consecutive control points coincide, a sharp corner turns back, or an
            edge runs backwards (a corner tighter than half the width there).
    """
    p = np.asarray(line.points, dtype=float)
    n = len(p)
    chord = np.hypot(*(np.roll(p, -1, axis=0) - p).T)
    if np.any(chord <= _NEAR):
        i = int(np.argmax(chord <= _NEAR))
        reason = f"is the same point as point {i}"
        if i == n - 1:  # the first point written again at the end
            reason += "; the line closes itself, so leave the last point out"
        raise TrackError("", f"centerline.points[{(i + 1) % n}]", reason)
    if line.smooth:
        # Dense first (about 4 samples a unit of chord), then even spacing along the curve.
        dense, starts = _catmull_rom(p, np.maximum(8, np.ceil(chord * 4)).astype(np.intp))
    else:
        dense, starts = p, np.arange(n, dtype=np.intp)
    pts, control = _resample(dense, starts)
    closed = np.vstack([pts, pts[:1]])
    step = np.diff(closed, axis=0)
    seg_len = np.hypot(*step.T)
    arc = np.concatenate([[0.0], np.cumsum(seg_len)[:-1]])
    length = float(seg_len.sum())
    tangent = step / np.maximum(seg_len, _NEAR)[:, None]
    seg_normal = np.stack([tangent[:, 1], -tangent[:, 0]], 1)  # left of the direction of travel
    before = np.roll(seg_normal, 1, axis=0)
    cos_turn = np.sum(before * seg_normal, axis=1)
    if np.any(cos_turn < -0.8):
        k = int(np.argmax(cos_turn < -0.8))
        cp = int(np.argmin(np.abs(control - k)))
        raise TrackError(
            "",
            f"centerline.points[{cp}]",
            "the line turns back on itself here (a corner sharper than about 145 degrees)",
        )
    # Offsets that keep the edges parallel to the line: the mitre of the two segment normals.
    normals = (before + seg_normal) / (1.0 + cos_turn)[:, None]
    widths_at_control = np.asarray(line.widths(), dtype=float)
    control_arc = arc[control]
    widths = np.interp(
        arc,
        np.append(control_arc, length),
        np.append(widths_at_control, widths_at_control[0]),
    )
    if line.smooth:  # every sample offset along its mitre
        half = (widths / 2)[:, None]
        left, right = pts + normals * half, pts - normals * half
        curve = Curve(pts, widths, arc, length, control_arc, left, right)
        _check_edges_run_forward(curve, pts, arc, widths / 2)
        return curve
    # Straight segments offset only their corners (samples inside a segment would fold back
    # near a sharp corner's inside), and a point on the straight between two corners is none:
    # its offset would stand inside the inset of a sharp corner next to it, behind the
    # corner's own.
    corner = _corner_points(p, widths_at_control / 2)
    centre, half_width = p[corner], widths_at_control[corner] / 2
    chord = np.roll(centre, -1, axis=0) - centre
    after = np.stack([chord[:, 1], -chord[:, 0]], 1) / np.hypot(*chord.T)[:, None]
    before = np.roll(after, 1, axis=0)
    mitre = (before + after) / (1.0 + np.sum(before * after, axis=1))[:, None]
    left = centre + mitre * half_width[:, None]
    right = centre - mitre * half_width[:, None]
    curve = Curve(pts, widths, arc, length, control_arc, left, right)
    _check_edges_run_forward(curve, centre, control_arc[corner], half_width)
    return curve


def _corner_points(p: FloatArray, half_width: FloatArray) -> NDArray[np.intp]:
    """Indices, in order, of the control points ``p`` (P, 2) of a line of straight segments
    that make corners of its edges: every point but those on the straight between the corners
    either side of them, within ``EDGE_TOLERANCE / 2`` of it and with half-widths
    (``half_width``, (P,)) within as much of the even change between the corners' (so that
    leaving them out moves the edges by at most :data:`EDGE_TOLERANCE`).

    From the point farthest off the line between its neighbours (a corner), each straight is
    run on as far as it takes every point passed within the tolerance of it (the directions
    from its first corner within which each point passed stays close enough, and likewise the
    slopes of the half-width, narrow down as it goes: one pass round the loop).
    """
    n = len(p)
    tol = EDGE_TOLERANCE / 2
    ahead, behind = np.roll(p, -1, axis=0) - p, np.roll(p, 1, axis=0) - p
    span = ahead - behind
    off = np.abs(span[:, 0] * behind[:, 1] - span[:, 1] * behind[:, 0]) / np.maximum(
        np.hypot(*span.T), _NEAR)
    first = int(np.argmax(off))
    corners = [first]
    start = first
    angle, slope = [-math.inf, math.inf], [-math.inf, math.inf]
    farthest, reference = 0.0, None
    for k in range(first + 1, first + n):
        j, end = k % n, (k + 1) % n
        # Would the straight from ``start`` reach past j to the next point, taking j in?
        d_j, d_end = (max(float(np.hypot(*(p[i] - p[start]))), _NEAR) for i in (j, end))
        angle_j, slope_j, reference_j = list(angle), list(slope), reference
        if d_j > tol:
            if reference_j is None:
                reference_j = math.atan2(*(p[j] - p[start])[::-1])
            a = _turn(math.atan2(*(p[j] - p[start])[::-1]) - reference_j)
            spread = math.asin(tol / d_j)
            angle_j = [max(angle_j[0], a - spread), min(angle_j[1], a + spread)]
        rise = float(half_width[j] - half_width[start])
        slope_j = [max(slope_j[0], (rise - tol) / d_j), min(slope_j[1], (rise + tol) / d_j)]
        fits = d_end >= max(farthest, d_j) and slope_j[0] <= float(
            half_width[end] - half_width[start]) / d_end <= slope_j[1]
        if fits and reference_j is not None:
            a_end = _turn(math.atan2(*(p[end] - p[start])[::-1]) - reference_j)
            fits = angle_j[0] <= a_end <= angle_j[1]
        if fits:
            angle, slope, reference = angle_j, slope_j, reference_j
            farthest = max(farthest, d_j)
            continue
        corners.append(j)
        start = j
        angle, slope = [-math.inf, math.inf], [-math.inf, math.inf]
        farthest, reference = 0.0, None
    if len(corners) < 3:  # pragma: no cover - a closed loop wider than the tolerance
        corners = list(range(first, first + n))
    return np.sort(np.array(corners, dtype=np.intp) % n)


def _turn(a: float) -> float:
    """An angle difference in (-pi, pi], radians."""
    return (a + math.pi) % (2 * math.pi) - math.pi


def _check_edges_run_forward(
    curve: Curve, centre: FloatArray, centre_arc: FloatArray, half_width: FloatArray
) -> None:
    """Raise if an edge runs backwards somewhere: a corner whose radius is less than half the
    track width there folds its inner edge back (a loop, or a thin spike of wall where the loop
    is too small to cross itself). ``centre`` (E, 2) are the centre-line points the edge
    vertices are offset from, ``centre_arc`` (E,) their arc lengths and ``half_width`` (E,)
    their half-widths, units."""
    ahead = np.roll(centre, -1, axis=0) - centre
    for edge in (curve.left, curve.right):
        backwards = np.sum((np.roll(edge, -1, axis=0) - edge) * ahead, axis=1) < 0
        if backwards.any():
            k = int(np.argmax(backwards))
            raise TrackError(
                "",
                f"centerline.points[{curve.control_of(float(centre_arc[k]))}]",
                f"near {_where(edge[k])}: the track overlaps itself here: a corner tighter than "
                f"half the track width ({half_width[k]:.3g}), so its inner edge folds back",
            )


def ribbon(curve: Curve, size: tuple[float, float]) -> Polygon:
    """The drivable ribbon of a centre line: the band between its left and right edges.

    Raises:
        TrackError: the band overlaps itself (a corner tighter than half the width, or two
            parts of the track closer than their widths) or leaves the ``size`` area.
    """
    left, right = LinearRing(curve.left), LinearRing(curve.right)
    overlap = (
        "the track overlaps itself here: a corner tighter than half the track width, or two "
        "parts of the track closer than their widths"
    )
    for ring in (left, right):
        where = first_crossing(ring)
        if where is not None:
            raise TrackError(
                "",
                f"centerline.points[{curve.nearest_control(where)}]",
                f"near {_where(where)}: {overlap}",
            )
    if left.intersects(right):
        where = np.asarray(shapely.get_coordinates(left.intersection(right))[0])
        raise TrackError(
            "",
            f"centerline.points[{curve.nearest_control(where)}]",
            f"near {_where(where)}: {overlap}",
        )
    outer, inner = (left, right) if Polygon(left).area > Polygon(right).area else (right, left)
    if not Polygon(outer).contains(inner):
        raise TrackError("", "centerline", f"the track overlaps itself: {overlap}")
    band = Polygon(outer, [inner])
    edges = np.vstack([curve.left, curve.right])
    bad = (edges[:, 0] < 0) | (edges[:, 1] < 0) | (edges[:, 0] > size[0]) | (edges[:, 1] > size[1])
    if bad.any():
        k = int(np.argmax(bad))
        where = edges[k]
        raise TrackError(
            "",
            f"centerline.points[{curve.nearest_control(where)}]",
            f"the track edge near {_where(where)} lies outside the size area "
            f"[0, {exact_number(size[0])}] x [0, {exact_number(size[1])}]",
        )
    # Fewer vertices where the edges are nearly straight: the compiled distance field costs
    # time in proportion to them, and the edges move by at most EDGE_TOLERANCE.
    simple = band.simplify(EDGE_TOLERANCE, preserve_topology=True)
    if isinstance(simple, Polygon) and simple.is_valid and len(simple.interiors) == 1:
        return simple
    return band  # pragma: no cover - simplification keeps the topology


def grid_slots(curve: Curve, n: int) -> tuple[StartSlot, ...]:
    """A staggered two-wide grid of ``n`` slots behind the finish line (control point 0).

    The pole stands :data:`GRID_POLE_BEHIND` behind the line on the left half, the next car
    :data:`GRID_STEP` further back on the right half, and so on; every car faces along the line.

    Raises:
        TrackError: the grid would reach back half the lap or more (its last cars would be
            nearer the finish ahead of them than behind).
    """
    room = curve.length / 2 - GRID_POLE_BEHIND
    fit = max(0, math.ceil(room / GRID_STEP))  # slot k fits where its back < half the lap
    if n > fit:
        raise TrackError(
            "", "start.slots",
            f"{n} slots make a grid {GRID_POLE_BEHIND + GRID_STEP * (n - 1):.0f} units long, "
            f"more than half the lap ({curve.length:.0f} units) allows; at most {fit} fit",
        )
    slots = []
    for k in range(n):
        p, normal, width = curve.at(curve.length - GRID_POLE_BEHIND - GRID_STEP * k)
        side = 1.0 if k % 2 == 0 else -1.0
        x, y = p + normal * side * width / 4
        heading = math.degrees(math.atan2(normal[0], -normal[1]))
        slots.append(StartSlot(float(x), float(y), float(heading) % 360.0))
    return tuple(slots)


def _reserved(curve: Curve, start: Sequence[StartSlot]) -> float:
    """Units of line before the finish kept free of gates: back to the start slot farthest
    behind it (within half the lap; a slot further round counts as ahead of the finish) and
    :data:`GRID_MARGIN` more."""
    behind = 0.0
    for slot in start:
        s = float(curve.arc[int(np.argmin(np.hypot(*(curve.points - (slot.x, slot.y)).T)))])
        back = (curve.length - s) % curve.length
        if back < curve.length / 2:
            behind = max(behind, back)
    return behind + GRID_MARGIN if start else 0.0


def _gate_spacing(length: float, n: int, reserved: float) -> float:
    """The shortest arc between consecutive gates of :func:`even_gates` (the finish and gate 0
    too), units: the even spacing, or where that is shorter than ``reserved``, the rest of the
    lap shared by ``n - 1`` gates."""
    even = length / n
    return even if even >= reserved else (length - reserved) / (n - 1)


def even_gates(curve: Curve, n: int, start: Sequence[StartSlot]) -> tuple[Checkpoint, ...]:
    """``n`` gates across the ribbon, evenly along the line, the last at the finish line.

    When the start grid reaches further back than the even spacing, the first ``n - 1`` gates
    share the line in front of the grid (so checkpoint 0 is the first one ahead of every car).
    """
    reserved = _reserved(curve, start)
    even = curve.length / n
    if even >= reserved:
        arcs = [even * (i + 1) for i in range(n)]
    else:
        ahead = curve.length - reserved
        arcs = [ahead * (i + 1) / (n - 1) for i in range(n - 1)] + [curve.length]
    gates = []
    for s in arcs:
        p, normal, width = curve.at(s)
        a, b = p + normal * width / 2, p - normal * width / 2
        gates.append(Checkpoint((float(a[0]), float(a[1])), (float(b[0]), float(b[1]))))
    return tuple(gates)


# ---------------------------------------------------------------------------------------------
# Checks shared by both styles


def car_corners(
    x: float, y: float, heading: float, length: float = CAR_LENGTH, width: float = CAR_WIDTH
) -> list[tuple[float, float]]:
    """The four corners of a car (``length`` x ``width`` units, the default car's unless given)
    centred on (x, y) along ``heading`` (degrees), front left first, in order round the
    rectangle."""
    h = math.radians(heading)
    c, s = math.cos(h), math.sin(h)
    half_l, half_w = length / 2, width / 2
    corners = [(half_l, half_w), (half_l, -half_w), (-half_l, -half_w), (-half_l, half_w)]
    return [(x + c * u - s * v, y + s * u + c * v) for u, v in corners]


def car_footprint(slot: StartSlot) -> Polygon:
    """The car's rectangle (CAR_LENGTH x CAR_WIDTH, centred on the slot, along its heading)."""
    return Polygon(car_corners(slot.x, slot.y, slot.heading))


def _signed(v: float) -> str:
    return f"{v:+g}"


def swept_start(
    slot: StartSlot, randomize: Randomize, length: float = CAR_LENGTH, width: float = CAR_WIDTH
) -> list[tuple[float, float, Polygon]]:
    """Polygons covering every car a random start can put on ``slot``, one for each step of
    the heading range: ``(the step's first and last heading offsets, polygon)``.

    At one heading the cars moved over the x, y ranges (a box) cover exactly the convex hull
    of the four cars at its corners (the Minkowski sum of the car and the box). Between two
    headings ``RANDOMIZE_HEADING_STEP`` apart a car's corners stay within ``r (1 - cos(step /
    2))`` of the chords between their end positions (r: half the car's diagonal), so the hull
    of both ends' eight cars, grown by that, covers every car in between.
    """
    lo, hi = randomize.heading
    steps = max(1, math.ceil((hi - lo) / RANDOMIZE_HEADING_STEP))
    step = (hi - lo) / steps
    bulge = 0.5 * math.hypot(length, width) * (1.0 - math.cos(math.radians(step) / 2))
    out = []
    for j in range(steps):
        # The hull of the cars is the hull of their corners.
        corners = [
            corner
            for h in (lo + j * step, lo + (j + 1) * step)
            for dx in randomize.x
            for dy in randomize.y
            for corner in car_corners(slot.x + dx, slot.y + dy, slot.heading + h, length, width)
        ]
        hull = shapely.convex_hull(shapely.multipoints(corners))
        grown = hull.buffer(bulge + 1e-9) if bulge > 0 else hull
        out.append((lo + j * step, lo + (j + 1) * step, grown))
    return out


def check_random_starts(
    area: Polygon | MultiPolygon,
    start: Sequence[StartSlot],
    randomize: Randomize,
    *,
    length: float = CAR_LENGTH,
    width: float = CAR_WIDTH,
) -> None:
    """Every car (``length`` x ``width`` units, the default car's unless given) that a random
    start can put on any slot stands clear of the walls.

    Raises:
        TrackError: naming ``randomize`` and the slot.
    """
    if randomize == Randomize():
        return
    shapely.prepare(area)
    for k, slot in enumerate(start):
        for h_lo, h_hi, swept in swept_start(slot, randomize, length, width):
            if not area.contains_properly(swept):
                x_lo, x_hi = randomize.x
                y_lo, y_hi = randomize.y
                lo, hi = randomize.heading
                of_range = ("" if (h_lo, h_hi) == (lo, hi)
                            else f" (of its range {_signed(lo)}..{_signed(hi)})")
                raise TrackError(
                    "",
                    "randomize",
                    f"a car on start[{k}] moved within x {_signed(x_lo)}..{_signed(x_hi)}, "
                    f"y {_signed(y_lo)}..{_signed(y_hi)}, heading {_signed(round(h_lo, 2))}.."
                    f"{_signed(round(h_hi, 2))} degrees{of_range} touches a wall; narrow the "
                    "ranges",
                )


def thin_wall(area: Polygon | MultiPolygon, size: tuple[float, float]
              ) -> tuple[FloatArray, str] | None:
    """Where a wall is too thin for the simulation to keep cars out of it: ``(point (2,) on
    it, why)``, None where no wall is.

    The walls are everything outside ``area`` (beyond the ``size`` area too, where the grid
    is wall). A post (a wall standing on its own, under :data:`POST_LENGTH` long) is too thin
    when it is nowhere :data:`MIN_POST_WIDTH` across. Elsewhere the thin parts are what an
    opening (erode, then dilate, by half of :data:`MIN_WALL_THICKNESS`) takes away: the pieces
    no disc of that thickness inside the walls reaches; a piece is too thin when it is longer than
    :data:`THIN_WALL_LENGTH` (its minimum rotated rectangle's longer side: a right-angled corner
    leaves one about 1.3 long, a wall 0.5 thick and 200 long one of 200). The first post, else
    the longest piece, is reported, at the point of it nearest its rectangle's middle.
    """
    pad = 2.0 * MIN_WALL_THICKNESS
    outside = shapely.box(-pad, -pad, size[0] + pad, size[1] + pad).difference(area)
    walls = np.asarray(shapely.get_parts(outside))
    # The wall around everything holds the padding's corner; every other part stands alone.
    alone = walls[~shapely.intersects_xy(walls, -pad, -pad)]
    posts = alone[_longer_sides(alone) < POST_LENGTH]
    narrow = posts[shapely.is_empty(shapely.buffer(posts, -(MIN_POST_WIDTH / 2 - 0.01)))]
    if len(narrow):
        return (_middle_of(narrow[0]), f"the post (a wall on its own, under {POST_LENGTH:g} "
                f"long) is nowhere {MIN_POST_WIDTH:g} units across")
    r = MIN_WALL_THICKNESS / 2 - 0.01  # a wall exactly the minimum survives the opening
    # Wall by wall: the walls are apart, so the opening of all is the walls' openings together
    # (a disc inside the walls lies inside one of them), and a wall's own opening is all that
    # can reach into it. Buffering the whole at once took a minute for 20,000 posts.
    opened = shapely.buffer(shapely.buffer(walls, -r), r)
    thin = shapely.difference(shapely.difference(walls, opened),
                              shapely.buffer(opened, _THIN_SLIVER))
    parts = np.asarray(shapely.get_parts(thin))
    parts = parts[~shapely.is_empty(parts)]
    if not len(parts):
        return None
    length = _longer_sides(parts) + 2 * _THIN_SLIVER
    k = int(np.argmax(length))
    if length[k] <= THIN_WALL_LENGTH + 4 * _THIN_SLIVER:
        return None
    shown = f"{length[k]:.0f}" if length[k] >= 10 else f"{length[k]:.1f}"
    return (_middle_of(parts[k]),
            f"the wall is under {MIN_WALL_THICKNESS:g} units thick for about {shown} units")


def _longer_sides(pieces: NDArray[np.object_]) -> FloatArray:
    """(P,) the longer side of each piece's minimum rotated rectangle, units."""
    if not len(pieces):
        return np.zeros(0)
    rects = shapely.minimum_rotated_rectangle(pieces)
    if (shapely.get_num_coordinates(rects) != 5).any():  # a piece without area: a segment

        def longest(rect: shapely.Geometry) -> float:
            c = shapely.get_coordinates(rect)
            return float(np.hypot(*np.diff(c, axis=0).T).max()) if len(c) > 1 else 0.0

        return np.array([longest(r) for r in rects])
    corners = shapely.get_coordinates(rects).reshape(len(pieces), 5, 2)[:, :3]
    return np.hypot(*np.diff(corners, axis=1).transpose(2, 0, 1)).max(axis=1)


def _middle_of(piece: shapely.Geometry) -> FloatArray:
    """(2,) the point of ``piece`` nearest the middle of its minimum rotated rectangle."""
    middle = shapely.centroid(shapely.minimum_rotated_rectangle(piece))
    return np.asarray(shapely.get_coordinates(shapely.shortest_line(piece, middle))[0])


def thin_wall_reason(where: FloatArray, why: str) -> str:
    """The reason a :func:`thin_wall` gives a track's error."""
    return (f"near {_where(where)}: {why}, where cars could drive into it or through it; "
            f"make walls at least {MIN_WALL_THICKNESS:g} thick (a thinner piece at most "
            f"{THIN_WALL_LENGTH:g} long, a post at least {MIN_POST_WIDTH:g} across), or blunt "
            f"a sharp corner")


def check_wall_thickness(walls: Walls, area: Polygon | MultiPolygon,
                         size: tuple[float, float]) -> None:
    """Refuse a walls track with a :func:`thin_wall`, naming the polygon nearest to it.

    Raises:
        TrackError: naming ``walls.boundary`` or ``walls.obstacles[i]``.
    """
    found = thin_wall(area, size)
    if found is None:
        return
    where = ShapelyPoint(found[0])
    rings = [("walls.boundary", walls.boundary)] + [
        (f"walls.obstacles[{i}]", o) for i, o in enumerate(walls.obstacles)]
    path = min(rings, key=lambda item: LinearRing(item[1]).distance(where))[0]
    raise TrackError("", path, thin_wall_reason(*found))


def check_placements(
    area: Polygon | MultiPolygon,
    checkpoints: Sequence[Checkpoint],
    start: Sequence[StartSlot],
    size: tuple[float, float],
    randomize: Randomize | None = None,
) -> None:
    """Every checkpoint in the drivable area; every start car clear of walls and of each other,
    also when a random start moves it (:func:`check_random_starts`).

    Raises:
        TrackError: naming ``checkpoints[i]``, ``start[k]`` or ``randomize``.
    """
    shapely.prepare(area)
    for i, cp in enumerate(checkpoints):
        if cp.end is not None:
            if math.dist(cp.point, cp.end) <= _NEAR:
                raise TrackError("", f"checkpoints[{i}]", "the gate's two ends are the same point")
            for j, p in enumerate((cp.point, cp.end)):
                if outside_box([p], size) is not None:
                    raise TrackError(
                        "",
                        f"checkpoints[{i}][{j}]",
                        f"{exact_point(p)} lies outside the size area "
                        f"[0, {exact_number(size[0])}] x [0, {exact_number(size[1])}]",
                    )
            if not area.contains(ShapelyPoint(cp.center)):
                raise TrackError(
                    "",
                    f"checkpoints[{i}]",
                    f"the middle of the gate {_where(cp.center)} is not in the drivable area",
                )
        elif not area.contains(ShapelyPoint(cp.point)):
            raise TrackError(
                "", f"checkpoints[{i}]", f"{_where(cp.point)} is not in the drivable area"
            )
    for i, cp in enumerate(checkpoints):
        before = checkpoints[i - 1]
        if i > 0 and math.dist(cp.center, before.center) < MIN_CHECKPOINT_GAP:
            raise TrackError(
                "",
                f"checkpoints[{i}]",
                f"is within {MIN_CHECKPOINT_GAP:g} units of checkpoints[{i - 1}]; consecutive "
                "checkpoints must be apart",
            )
    if len(checkpoints) > 1 and math.dist(checkpoints[0].center, checkpoints[-1].center) < (
        MIN_CHECKPOINT_GAP
    ):
        raise TrackError(
            "",
            "checkpoints[0]",
            f"is within {MIN_CHECKPOINT_GAP:g} units of the last checkpoint (the finish line)",
        )
    cars = [car_footprint(slot) for slot in start]
    for k, (slot, car) in enumerate(zip(start, cars, strict=True)):
        if not area.contains(ShapelyPoint(slot.x, slot.y)):
            raise TrackError(
                "", f"start[{k}]", f"{_where((slot.x, slot.y))} is not in the drivable area"
            )
        if not area.contains_properly(car):
            raise TrackError(
                "",
                f"start[{k}]",
                f"a car ({CAR_LENGTH:g} x {CAR_WIDTH:g}) standing at {_where((slot.x, slot.y))} "
                f"heading {slot.heading:.4g} touches a wall",
            )
        for j in range(k):
            if car.intersects(cars[j]):
                raise TrackError(
                    "",
                    f"start[{k}]",
                    f"a car standing here touches the car on start[{j}] "
                    f"(cars are {CAR_LENGTH:g} x {CAR_WIDTH:g})",
                )
    if randomize is not None:
        check_random_starts(area, start, randomize)


def _gaps(checkpoints: Sequence[Checkpoint]) -> list[tuple[float, int, int]]:
    """``(distance, i, j)`` between the centres of each checkpoint ``i`` and the next ``j``,
    the last with the first too."""
    n = len(checkpoints)
    return [
        (math.dist(checkpoints[i].center, checkpoints[(i + 1) % n].center), i, (i + 1) % n)
        for i in range(n)
    ]


def fitting_radius(checkpoints: Sequence[Checkpoint], radius: float) -> float:
    """``radius``, or less where two consecutive checkpoints stand closer than twice it: half
    their distance, rounded down to half units (so :func:`check_checkpoint_spacing` passes)."""
    gap = min(d for d, _, _ in _gaps(checkpoints))
    return min(radius, max(math.floor(gap) / 2, 0.5))


def most_gates(curve: Curve, start: Sequence[StartSlot], gap: float, below: int) -> int:
    """The largest count under ``below`` of :func:`even_gates` whose consecutive centres (the
    finish and gate 0 too) all stand at least ``gap`` apart; 0 where not even 2 do.

    A straight line between two centres is never longer than the arc between them, so only
    counts whose arc spacing reaches ``gap`` are placed and measured.
    """
    reserved = _reserved(curve, start)
    for n in range(below - 1, 1, -1):
        if _gate_spacing(curve.length, n, reserved) < gap:
            continue
        if min(d for d, _, _ in _gaps(even_gates(curve, n, start))) >= gap:
            return n
    return 0


def check_generated_gates(
    curve: Curve, start: Sequence[StartSlot], gates: Sequence[Checkpoint], radius: float | None
) -> None:
    """Refuse a count of generated gates (:func:`even_gates`) too large for the lap, naming the
    most that fit: consecutive centres under :data:`MIN_CHECKPOINT_GAP` apart (the check of
    :func:`check_placements`), or, where the file gives ``radius``, under twice it (that of
    :func:`check_checkpoint_spacing`, which speaks alone where the radius is too large for
    every pair and for any count).

    Raises:
        TrackError: naming ``checkpoints.count``, or ``checkpoints`` for the radius.
    """
    n = len(gates)
    gaps = _gaps(gates)
    d, i, j = min(gaps)
    pair = "the finish line and gate 0" if j == 0 else f"gates {i} and {j}"
    if d < MIN_CHECKPOINT_GAP:
        most = most_gates(curve, start, MIN_CHECKPOINT_GAP, n)
        raise TrackError(
            "", "checkpoints.count",
            f"{n} gates do not fit this lap of {curve.length:.0f} units: {pair} would stand "
            f"{d:.3g} units apart, and consecutive checkpoints must be at least "
            f"{MIN_CHECKPOINT_GAP:g} apart; at most {most} fit",
        )
    if radius is None or d >= 2 * radius:
        return
    most = most_gates(curve, start, 2 * radius, n)
    if most < 2 and all(g < 2 * radius for g, _, _ in gaps):
        return  # the radius alone is at fault, and check_checkpoint_spacing names it
    fewer = f"give fewer gates (at most {most} at this radius) or " if most >= 2 else ""
    finish = {n - 1: " (the finish line)"}
    raise TrackError(
        "", "checkpoints",
        f"gate {j} of the generated gates{finish.get(j, '')}: is {d:.4g} units from gate "
        f"{i}{finish.get(i, '')}, less than twice "
        f"checkpoint_radius ({exact_number(radius)}): a car standing between them would reach "
        f"both without moving; {fewer}lower checkpoint_radius to at most "
        f"{exact_number(math.floor(d / 2 * 1000) / 1000)}",
    )


def check_checkpoint_spacing(checkpoints: Sequence[Checkpoint], radius: float) -> None:
    """Consecutive checkpoints (their centres, the last with the first too) at least
    ``2 * radius`` apart.

    The paper's scoring counts the due checkpoint (a gate by its middle) as reached when a car's
    centre is closer than ``radius`` to it, one per step. Two circles of that radius round
    points at least ``2 * radius`` apart do not overlap, so no car reaches two checkpoints in a
    row without moving (with a larger radius a car standing still scores laps).

    Raises:
        TrackError: naming ``checkpoint_radius`` when every pair is too close (the radius is
            at fault), else the first ``checkpoints[j]`` too close to the one before.
    """
    pairs = _gaps(checkpoints)
    close = [pair for pair in pairs if pair[0] < 2 * radius]
    if not close:
        return
    if len(close) == len(pairs):
        d, i, j = min(pairs)
        most = math.floor(d / 2 * 1000) / 1000
        raise TrackError(
            "",
            "checkpoint_radius",
            f"{exact_number(radius)} is more than half the distance between consecutive "
            f"checkpoints (checkpoints {i} and {j} are {d:.4g} units apart), so a car standing "
            f"still would reach them one after another; at most {exact_number(most)} here",
        )
    d, i, j = close[0]
    before = f"checkpoint {i}" + (" (the finish line)" if j == 0 else "")
    raise TrackError(
        "",
        f"checkpoints[{j}]",
        f"is {d:.4g} units from {before}, less than twice checkpoint_radius "
        f"({exact_number(radius)}): a car standing between them would reach both without "
        f"moving; move them at least {exact_number(2 * radius)} apart or lower "
        "checkpoint_radius",
    )


def drivable_area(track: Track) -> Polygon | MultiPolygon:
    """The drivable area of a (valid) track."""
    if track.walls is not None:
        return walls_area(track.walls)
    assert track.centerline is not None
    return ribbon(sample_centerline(track.centerline), track.size)
