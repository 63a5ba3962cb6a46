"""A track compiled into the arrays the simulation reads on every step.

Built once per track by :func:`compile_track` and cached on the :class:`tracks.Track`
(``track.compiled``). Every array is read-only. Grids are indexed ``[iy, ix]`` with cell
``(ix, iy)`` covering ``[ix * cell, (ix + 1) * cell) x [iy * cell, (iy + 1) * cell)`` in track
units (screen convention: x right, y down); a grid value describes the cell's centre.

Two progress measures are compiled, one per scoring mode of ``rules.md``:

* ``paper``: the aim points themselves (``aim_points``, ``checkpoint_radius``); the simulation
  measures straight-line distances to them, exactly as the paper did (glitch included).
* ``gates``: ``track_position``, the arc length along the reference line (the race line through
  every checkpoint, in race direction, starting at the finish = the last checkpoint) of the
  point of that line that is nearest *through the drivable area* (a geodesic Voronoi label).
  Because distance is measured around walls, progress cannot be earned from the wrong side of a
  wall. ``checkpoint_arc[i]`` is where checkpoint ``i`` lies on that line, so the last one is at
  ``lap_length``.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import shapely
from numpy.typing import NDArray
from shapely.geometry.base import BaseGeometry

from tracks.schema import CAR_WIDTH

if TYPE_CHECKING:
    from scipy.sparse import csr_matrix

# scipy is imported where it is used: importing it takes longer than the rest of the package,
# and reading, checking or listing tracks without compiling them needs none of it.

FloatArray = NDArray[np.float64]

#: Grid resolution in track units per cell.
GRID_CELL = 1.0
#: How strongly the reference line keeps away from walls (units): an edge of the grid graph
#: costs ``length * (1 + WALL_AVERSION / clearance)``, so the line runs near the corridors' middle.
WALL_AVERSION = 20.0


@dataclass(frozen=True, eq=False)
class CompiledTrack:
    """The arrays of one track. Shapes: H = ceil(height / cell), W = ceil(width / cell),
    S wall segments, C checkpoints, P reference-line points, K start slots."""

    name: str
    """The track's name."""
    width: float
    """Track width in units (x extent)."""
    height: float
    """Track height in units (y extent)."""
    cell: float
    """Grid cell size in units."""
    wall_mask: NDArray[np.bool_]
    """(H, W) True where the cell centre is not drivable (inside a wall or outside the boundary)."""
    sdf: NDArray[np.float32]
    """(H, W) signed distance in units from the cell centre to the nearest wall surface: positive
    in the drivable area, negative inside walls. Exact within 3 cells of a wall, grid-accurate
    farther away."""
    segments: FloatArray
    """(S, 4) every wall edge as x0, y0, x1, y1 (boundary and obstacles)."""
    aim_points: FloatArray
    """(C, 2) checkpoint positions in race order: the aim point, or the midpoint of a gate."""
    checkpoint_radius: float
    """Aim points count as reached within this distance (``paper`` scoring), units."""
    gates: FloatArray
    """(C, 2, 2) each checkpoint as a segment across the track (given gates as written; aim
    points get the cross-section of the corridor through them, perpendicular to the line)."""
    reference_line: FloatArray
    """(P, 2) closed race line in race direction; point 0 is the finish (last checkpoint); the
    closing segment back to point 0 is implied."""
    reference_arc: FloatArray
    """(P,) arc length of each reference-line point from point 0, units."""
    lap_length: float
    """Length of the closed reference line, units."""
    checkpoint_arc: FloatArray
    """(C,) arc length of each checkpoint along the reference line; increasing, the last one
    (the finish) equals ``lap_length``."""
    track_position: NDArray[np.float32]
    """(H, W) arc length in [0, lap_length) of the geodesically nearest reference-line point;
    NaN in walls."""
    track_position_alt: NDArray[np.float32]
    """(A, H, W) where the race line passes twice or more close by (a corridor it runs along
    both ways, a crossing), the arc of the geodesically nearest point of another pass, as near
    as the nearest within ``PASS_TOLERANCE``; NaN elsewhere. A = 0 for a line that never comes
    back near itself. The simulation reads of these and ``track_position`` the one nearest along
    the line to where the car was (``rules.md``, "Scoring")."""
    start_poses: FloatArray
    """(K, 3) start grid, pole first: x, y (units), heading (radians, 0 = +x, pi/2 = +y)."""
    start_arc: FloatArray
    """(K,) ``track_position`` of each start slot, unwrapped into (checkpoint_arc[-2] - lap_length,
    checkpoint_arc[0]) so that checkpoint 0 is the first one ahead."""
    randomize: FloatArray
    """(3, 2) low, high offsets for x, y (units) and heading (radians) of randomised starts."""


class CompileError(ValueError):
    """A track that cannot be compiled; ``field`` is the format-1 field path to blame."""

    def __init__(self, field: str, reason: str) -> None:
        super().__init__(f"{field}: {reason}")
        self.field = field
        self.reason = reason



#: Cell size of the graph on which race lines and track positions are computed, units.
GRAPH_CELL = 2.0
#: Distances below this many cells of a wall are computed exactly rather than from the grid.
EXACT_BAND_CELLS = 3.0
#: A car 10 wide is kept 0.3 units off every wall (``arena.walls.CONTACT_SKIN``), so it
#: drives through a gap of about 10.6 units (it squeezes through from about 10.5) and its
#: centre stays about 5.3 from the walls. The race line (and with it the test that each
#: checkpoint can be driven to from the one before) runs only through graph cells whose
#: clearance (the least over the cell's grid points) is at least this, units. Measured at
#: grid points, beyond ``EXACT_BAND_CELLS`` of a wall in whole cells, a gap's clearance comes
#: out 0.5 to 2 units under that of its middle, depending on where it lies on the grid and
#: how it is turned: every gap under DRIVE_GAP_NEVER blocks the line, and every gap of
#: DRIVE_GAP_ALWAYS or more lets it through (measured over the grid's alignments, for slits
#: in walls and corridors, square to the grid and slanted 5 to 45 degrees; tests/tracks).
PASS_CLEARANCE = CAR_WIDTH / 2 - 0.4
DRIVE_GAP_NEVER = 11.0
DRIVE_GAP_ALWAYS = 13.5
#: What the messages of unreachable checkpoints and start slots say of gaps.
_DRIVE_GAPS = (f"only gaps a car can drive through count: a car is {CAR_WIDTH:g} wide and keeps "
               f"off the walls, so a gap under {DRIVE_GAP_NEVER:g} units never does, one of "
               f"{DRIVE_GAP_ALWAYS:g} always does")
#: Two points of the race line closer than this (units) and farther apart along it than
#: PASS_SEPARATION (units) show a line that passes by one place twice: for such a line, each
#: cell keeps the nearest point of every pass by it (``track_position_alt``).
PASS_RADIUS = 10.0
PASS_SEPARATION = 60.0
#: Another pass counts for a cell when its geodesic distance is within this of the nearest's,
#: and within PASS_REACH (units).
PASS_TOLERANCE = 50.0
PASS_REACH = 80.0
#: Most passes kept by one place, the nearest's included (the farthest others are left out).
MAX_PASSES = 4
#: How far (graph cells) a checkpoint may lie from the nearest cell the race line may take.
#: 2 cells served a clearance of 3.5; with PASS_CLEARANCE, 3 let a checkpoint stand as near a
#: wall as before (from about 1.2 units; measured on WALLS_DOC of tests/tracks).
NODE_REACH_CELLS = 3.0


def compile_track(
    *,
    name: str,
    size: tuple[float, float],
    drivable: BaseGeometry,
    checkpoints: Any,
    checkpoint_radius: float,
    start: Any,
    randomize: Any = ((0.0, 0.0), (0.0, 0.0), (0.0, 0.0)),
    reference_line: Any = None,
) -> CompiledTrack:
    """Compile a track's geometry into the simulation's arrays.

    Args:
        name: the track's name.
        size: (width, height) in units.
        drivable: the drivable area (shapely Polygon or MultiPolygon), walls everywhere else.
        checkpoints: C >= 2 checkpoints in race order, each an aim point ``(x, y)`` or a gate
            ``((x0, y0), (x1, y1))``; the last one is the finish line.
        checkpoint_radius: aim points count as reached within this distance, units.
        start: K start slots ``(x, y, heading_degrees)``, pole first.
        randomize: ``((x_lo, x_hi), (y_lo, y_hi), (heading_lo_deg, heading_hi_deg))`` offsets.
        reference_line: a closed race line in race direction (e.g. a smoothed centre line), or
            None to compute one through the checkpoints that keeps away from walls.

    Raises:
        CompileError: a checkpoint or start slot is off the drivable area or unreachable, or the
            checkpoints are not in order along the given reference line.
    """
    width, height = float(size[0]), float(size[1])
    cell = GRID_CELL
    wall_mask, sdf = _distance_grids(drivable, width, height, cell)
    segments = _wall_segments(drivable)
    aims, given_gates = _parse_checkpoints(checkpoints)
    if len(aims) < 2:
        raise CompileError("checkpoints", "a track needs at least 2 checkpoints")
    for i, (x, y) in enumerate(aims):
        if _lookup(sdf, cell, x, y) <= 0.0:
            raise CompileError(f"checkpoints[{i}]", f"({x:g}, {y:g}) is not in the drivable area")
    graph = _CoarseGraph(sdf, cell)
    if reference_line is None:
        line, checkpoint_vertex = graph.race_line(aims)
        arc = _arc_lengths(line)
        lap_length = float(arc[-1] + np.hypot(*(line[0] - line[-1])))
        checkpoint_arc = np.append(arc, lap_length)[checkpoint_vertex[1:]]
    else:
        given = np.asarray(reference_line, dtype=float)
        line, arc, lap_length, checkpoint_arc = _orient_line(given, aims)
    position, alternates = graph.track_position(line, arc, lap_length, wall_mask.shape)
    start_poses = np.array([[s[0], s[1], np.deg2rad(s[2])] for s in start], dtype=float)
    start_poses = start_poses.reshape(-1, 3)
    if reference_line is None:  # the race line keeps to gaps a car drives: so must the starts
        for k, (x, y, _) in enumerate(start_poses):
            if not graph.connected((x, y), aims[0]):
                raise CompileError(
                    f"start[{k}]",
                    f"checkpoint 0 cannot be reached from ({x:g}, {y:g}) through the drivable "
                    f"area ({_DRIVE_GAPS})",
                )
    start_arc = np.empty(len(start_poses))
    passes: dict[int, float] = {}  # slot -> its pass's arc, where the line passes it twice
    for k, (x, y, _) in enumerate(start_poses):
        iy, ix = _cell(y, cell, position.shape[0]), _cell(x, cell, position.shape[1])
        s = float(position[iy, ix])
        if not np.isfinite(s):
            raise CompileError(f"start[{k}]", f"({x:g}, {y:g}) is not in the drivable area")
        if np.isfinite(alternates[:, iy, ix]).any():
            s = passes[k] = start_position([s, *alternates[:, iy, ix]], start_poses[k, 2],
                                           checkpoint_arc, line, arc, lap_length)
        if s < checkpoint_arc[0]:
            start_arc[k] = s
        elif s > checkpoint_arc[-2]:
            start_arc[k] = s - lap_length
        else:
            j = int(np.searchsorted(checkpoint_arc, s, side="right")) - 1
            raise CompileError(
                f"start[{k}]",
                "checkpoint 0 must be the first checkpoint ahead of every start slot, but the "
                f"race line reaches ({x:g}, {y:g}) between checkpoints {j} and {j + 1}; if the "
                "way between two checkpoints is blocked, the line doubles back",
            )
    _check_start_headings(line, start_poses, [float(s[2]) for s in start], passes)
    gates = _gates(aims, given_gates, line, sdf, cell, width, height)
    rand = np.asarray(randomize, dtype=float).reshape(3, 2).copy()
    rand[2] = np.deg2rad(rand[2])
    arrays = [wall_mask, sdf, segments, aims, gates, line, arc, checkpoint_arc, position,
              alternates]
    arrays += [start_poses, start_arc, rand]
    for a in arrays:
        a.setflags(write=False)
    return CompiledTrack(
        name=name,
        width=width,
        height=height,
        cell=cell,
        wall_mask=wall_mask,
        sdf=sdf,
        segments=segments,
        aim_points=aims,
        checkpoint_radius=float(checkpoint_radius),
        gates=gates,
        reference_line=line,
        reference_arc=arc,
        lap_length=lap_length,
        checkpoint_arc=checkpoint_arc,
        track_position=position,
        track_position_alt=alternates,
        start_poses=start_poses,
        start_arc=start_arc,
        randomize=rand,
    )


def start_position(candidates: Sequence[float], heading: float, checkpoint_arc: FloatArray,
                   line: FloatArray, arc: FloatArray, lap: float) -> float:
    """Of a start's track positions (its cell's ``track_position``, then those of the line's
    other passes by it, NaN for none), the first whose line runs the way the car faces
    (``heading``, radians, within 90 degrees) and that is on the way to checkpoint 0 (before
    it, or past the second-to-last checkpoint); else the first it faces along; else the
    first on the way; else the first."""
    closed = np.vstack([line, line[:1]])
    closed_arc = np.append(arc, lap)

    def faces(a: float) -> bool:
        ahead = [np.interp((a + d) % lap, closed_arc, closed[:, k]) for d in (-2.0, 2.0)
                 for k in (0, 1)]
        return bool((ahead[2] - ahead[0]) * np.cos(heading)
                    + (ahead[3] - ahead[1]) * np.sin(heading) > 0)

    found = [float(a) for a in candidates if np.isfinite(a)]
    on_way = [a for a in found if a < checkpoint_arc[0] or a > checkpoint_arc[-2]]
    facing = [a for a in found if faces(a)]
    for choice in ([a for a in on_way if a in facing], facing, on_way, found):
        if choice:
            return choice[0]
    return float(candidates[0])


def narrow_way(track: CompiledTrack) -> tuple[int, float, float] | None:
    """The first leg of ``track`` whose race line goes the long way round because the short
    way passes a gap too narrow for it: (the leg's checkpoint, x, y) as
    :meth:`_CoarseGraph.narrow_way` finds them (leg i runs from checkpoint i - 1, the finish
    for i = 0, to checkpoint i), or None."""
    graph = _CoarseGraph(track.sdf, track.cell)
    knots = np.concatenate([[0.0], track.checkpoint_arc])
    for i in range(len(track.aim_points)):
        found = graph.narrow_way(track.aim_points[i - 1], track.aim_points[i],
                                 float(knots[i + 1] - knots[i]))
        if found is not None:
            return (i, *found)
    return None


def _cell(v: float, cell: float, n: int) -> int:
    return int(min(max(v / cell, 0), n - 1))


def _lookup(grid: NDArray[Any], cell: float, x: float, y: float) -> float:
    return float(grid[_cell(y, cell, grid.shape[0]), _cell(x, cell, grid.shape[1])])


def _distance_grids(
    drivable: BaseGeometry, width: float, height: float, cell: float
) -> tuple[NDArray[np.bool_], NDArray[np.float32]]:
    """Wall mask and signed distance field of a drivable area on the grid.

    Which centres are drivable comes from the rows' even-odd rule (:mod:`tracks.raster`), with
    the cells next to a wall (the exact band) checked by shapely's predicate; distances are
    the grid's (from a Euclidean distance transform) beyond the band and exact within it.
    """
    from scipy import ndimage

    from tracks import raster

    n_x, n_y = int(np.ceil(width / cell)), int(np.ceil(height / cell))
    edges = np.ascontiguousarray(_wall_segments(drivable), dtype=np.float64)
    inside = raster.inside_by_rows(edges, n_y, n_x, cell)

    def approximate() -> tuple[FloatArray, NDArray[np.bool_]]:
        # Pad with a ring of wall: everything outside the grid is wall.
        padded = np.pad(inside, 1, constant_values=False)
        to_wall = ndimage.distance_transform_edt(padded)[1:-1, 1:-1]
        to_free = ndimage.distance_transform_edt(~padded)[1:-1, 1:-1]
        approx = np.where(inside, to_wall - 0.5, -(to_free - 0.5)) * cell
        return approx, np.abs(approx) < EXACT_BAND_CELLS * cell

    approx, near = approximate()
    iy, ix = np.nonzero(near)
    exact_inside = shapely.contains_xy(drivable, (ix + 0.5) * cell, (iy + 0.5) * cell)
    if not np.array_equal(exact_inside, inside[iy, ix]):  # a centre within rounding of a wall
        inside[iy, ix] = exact_inside
        approx, near = approximate()
    # Within the band a centre is at most half a cell further from the walls than the grid's
    # estimate (the wall passes between it and the nearest centre of the other side), so
    # every segment it is nearest to lies within the reach.
    exact = raster.distances_near(edges, near, cell, (EXACT_BAND_CELLS + 1.0) * cell)[near]
    approx[near] = np.where(inside[near], exact, -exact)
    return ~inside, approx.astype(np.float32)


def _wall_segments(drivable: BaseGeometry) -> FloatArray:
    rings = shapely.get_rings(shapely.get_parts(drivable))
    segs = []
    for ring in rings:
        xy = np.asarray(ring.coords, dtype=float)
        segs.append(np.hstack([xy[:-1], xy[1:]]))
    return np.vstack(segs) if segs else np.zeros((0, 4))


def _parse_checkpoints(checkpoints: Any) -> tuple[FloatArray, list[FloatArray | None]]:
    aims: list[FloatArray] = []
    gates: list[FloatArray | None] = []
    for cp in checkpoints:
        a = np.asarray(cp, dtype=float)
        if a.shape == (2,):
            aims.append(a)
            gates.append(None)
        elif a.shape == (2, 2):
            aims.append(a.mean(axis=0))
            gates.append(a)
        else:
            raise CompileError("checkpoints", "each checkpoint is a point or a gate of two points")
    return np.array(aims, dtype=float).reshape(-1, 2), gates


def _arc_lengths(line: FloatArray) -> FloatArray:
    return np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(line, axis=0).T))])


def _orient_line(
    line: FloatArray, aims: FloatArray
) -> tuple[FloatArray, FloatArray, float, FloatArray]:
    """Start a given closed race line at the finish and place the checkpoints on it."""
    if len(line) > 1 and np.allclose(line[0], line[-1]):
        line = line[:-1]
    closed = np.vstack([line, line[:1]])
    ring = shapely.LineString(closed)
    lap = float(ring.length)
    finish = float(ring.project(shapely.Point(aims[-1])))
    # Re-sample so that the finish becomes vertex 0 exactly.
    arc = _arc_lengths(closed)
    rel = (arc[:-1] - finish) % lap
    order = np.argsort(rel, kind="stable")
    new_line = np.vstack([np.asarray(ring.interpolate(finish).coords)[0], line[order]])
    new_arc = np.concatenate([[0.0], rel[order]])
    keep = np.concatenate([[True], new_arc[1:] > 1e-9])
    new_line, new_arc = new_line[keep], new_arc[keep]
    cp_arc = np.array([(float(ring.project(shapely.Point(p))) - finish) % lap for p in aims])
    cp_arc[-1] = lap
    if np.any(np.diff(cp_arc) <= 0):
        bad = int(np.argmax(np.diff(cp_arc) <= 0)) + 1
        raise CompileError(
            f"checkpoints[{bad}]", "checkpoints must follow the race direction along the track"
        )
    return new_line, new_arc, lap, cp_arc


class _CoarseGraph:
    """8-connected graph over the drivable cells of a coarser grid (GRAPH_CELL units)."""

    def __init__(self, sdf: NDArray[np.float32], cell: float) -> None:
        k = max(1, round(GRAPH_CELL / cell))
        self.k, self.cell = k, cell * k
        n_y, n_x = sdf.shape[0] // k, sdf.shape[1] // k
        blocks = sdf[: n_y * k, : n_x * k].reshape(n_y, k, n_x, k)
        clearance = blocks.min(axis=(1, 3))
        self.clearance = clearance
        free = clearance > 0
        self.free = free
        self.index = -np.ones(free.shape, dtype=np.intp)
        self.n = int(free.sum())
        self.index[free] = np.arange(self.n)
        iy, ix = np.nonzero(free)
        self.iy, self.ix = iy, ix
        rows, cols, lengths, clear = [], [], [], []
        for dy, dx in ((0, 1), (1, 0), (1, 1), (1, -1)):
            ny, nx = iy + dy, ix + dx
            ok = (ny < n_y) & (nx >= 0) & (nx < n_x)
            ok[ok] &= free[ny[ok], nx[ok]]
            if dy and dx:  # no diagonal step that squeezes past a wall corner
                ok[ok] &= free[iy[ok] + dy, ix[ok]] & free[iy[ok], ix[ok] + dx]
            a, b = self.index[iy[ok], ix[ok]], self.index[ny[ok], nx[ok]]
            rows.append(a)
            cols.append(b)
            lengths.append(np.full(len(a), np.hypot(dy, dx) * self.cell))
            clear.append(np.minimum(clearance[iy[ok], ix[ok]], clearance[ny[ok], nx[ok]]))
        self.rows = np.concatenate(rows)
        self.cols = np.concatenate(cols)
        self.lengths = np.concatenate(lengths)
        self.edge_clearance = np.concatenate(clear)
        # A car fits through an edge when both its cells are passable (so is the cell passed by
        # a diagonal step: its clearance is at least the lesser of theirs on a 1-Lipschitz field,
        # within the slack of PASS_CLEARANCE).
        self.passable = free & (clearance >= PASS_CLEARANCE)
        self.edge_passable = self.edge_clearance >= PASS_CLEARANCE
        self._parts: NDArray[np.int32] | None = None  # connected() finds them when first asked

    def _matrix(self, weights: FloatArray, edges: NDArray[np.bool_] | None = None
                ) -> csr_matrix:
        """The graph of ``edges`` (default all) weighted by ``weights`` (E,), each edge both
        ways, so that a search takes it as directed: scipy's undirected search transposes the
        matrix on every call, which took most of a track's compile time when a long line's
        pieces, or a thousand legs, each searched it."""
        from scipy.sparse import csr_matrix

        keep = slice(None) if edges is None else edges
        one_way = csr_matrix((weights[keep], (self.rows[keep], self.cols[keep])),
                             shape=(self.n, self.n))
        return (one_way + one_way.T).tocsr()

    @functools.cached_property
    def length_matrix(self) -> csr_matrix:
        """The graph weighted by the edges' lengths, built once."""
        return self._matrix(self.lengths)

    @functools.cached_property
    def aversion_matrix(self) -> csr_matrix:
        """The graph weighted by :meth:`aversion_cost`, built once."""
        return self._matrix(self.aversion_cost())

    def aversion_cost(self) -> FloatArray:
        """(E,) each edge's cost for the race line: its length, more near walls."""
        return self.lengths * (1.0 + WALL_AVERSION / np.maximum(self.edge_clearance, 0.5))

    @staticmethod
    def path(pred: NDArray[np.intp], src: int, dst: int) -> NDArray[np.intp]:
        """The nodes from ``src`` to ``dst`` along a search's predecessors ``pred``."""
        nodes = [dst]
        while nodes[-1] != src:
            nodes.append(int(pred[nodes[-1]]))
        return np.array(nodes[::-1])

    def node_of(self, x: float, y: float) -> int:
        """Nearest passable node to a point (the point's own cell when it is passable), within
        NODE_REACH_CELLS cells; -1 for none."""
        cy = _cell(y, self.cell, self.free.shape[0])
        cx = _cell(x, self.cell, self.free.shape[1])
        if self.passable[cy, cx]:
            return int(self.index[cy, cx])
        d = (self.iy - y / self.cell + 0.5) ** 2 + (self.ix - x / self.cell + 0.5) ** 2
        d[~self.passable[self.iy, self.ix]] = np.inf
        j = int(np.argmin(d))
        if d[j] > NODE_REACH_CELLS**2:
            return -1
        return j

    def narrow_way(self, a: FloatArray, b: FloatArray, leg: float
                   ) -> tuple[float, float] | None:
        """Where the way from ``a`` to ``b`` (the race line's, ``leg`` units long) would be
        shorter through a gap too narrow for the line: (x, y) of the least clearance on it,
        or None when no way through such gaps is shorter by a fifth. Searched as
        :meth:`race_line` searches, every free cell allowed."""
        from scipy.sparse.csgraph import dijkstra

        src, dst = self.node_of(*a), self.node_of(*b)
        if src < 0 or dst < 0 or src == dst:
            return None
        _, pred = dijkstra(self.aversion_matrix, directed=True, indices=src,
                           return_predecessors=True)
        if pred[dst] < 0:
            return None
        nodes = self.path(pred, src, dst)
        xy = self.centre(nodes)
        if float(np.hypot(*np.diff(xy, axis=0).T).sum()) > 0.8 * leg:
            return None
        clear = self.clearance[self.iy[nodes], self.ix[nodes]]
        k = int(np.argmin(clear))
        if clear[k] >= PASS_CLEARANCE:
            return None
        return float(xy[k, 0]), float(xy[k, 1])

    def connected(self, a: Sequence[float] | FloatArray, b: Sequence[float] | FloatArray
                  ) -> bool:
        """Whether a car can drive from point ``a`` to point ``b``: both have a passable node
        (:meth:`node_of`) and a path of passable edges joins them (the edges
        :meth:`race_line` takes)."""
        from scipy.sparse.csgraph import connected_components

        src, dst = self.node_of(*a), self.node_of(*b)
        if src < 0 or dst < 0:
            return False
        if self._parts is None:
            matrix = self._matrix(self.lengths, self.edge_passable)
            self._parts = connected_components(matrix, directed=False)[1]
        return bool(self._parts[src] == self._parts[dst])

    def centre(self, nodes: NDArray[np.intp]) -> FloatArray:
        return np.stack([(self.ix[nodes] + 0.5) * self.cell, (self.iy[nodes] + 0.5) * self.cell], 1)

    def race_line(
        self, aims: FloatArray, stop_early: bool = True
    ) -> tuple[FloatArray, NDArray[np.intp]]:
        """A closed line through the checkpoints, starting at the last one, keeping off walls.

        ``stop_early``: each leg's search stops at a bound on its path's cost first (the same
        line, found sooner on long tracks with many checkpoints).

        Returns the line (P, 2) and, for each of the C + 1 visits (last, 0, 1, ..., C-2, back to
        last), the index of its vertex in the line (the closing visit is index P).
        """
        from scipy.sparse.csgraph import connected_components, dijkstra

        cost = self.aversion_cost()
        m = self.edge_passable  # an edge too narrow for a car is no edge
        graph = self._matrix(cost, m)
        order = [len(aims) - 1, *range(len(aims))]
        nodes = [self.node_of(*aims[i]) for i in order]
        for i, nd in zip(order, nodes, strict=True):
            if nd < 0:
                raise CompileError(f"checkpoints[{i}]", f"({aims[i][0]:g}, {aims[i][1]:g}) is "
                                   f"too close to a wall to be driven to (a car is "
                                   f"{CAR_WIDTH:g} wide)")
        # The first checkpoint cut off from checkpoint 0 is the one named (the legs below run
        # from the last checkpoint, which would blame checkpoint 0 for a cut-off last one).
        _, part = connected_components(graph, directed=False)
        cut_off = [i for i in range(len(aims)) if part[nodes[i + 1]] != part[nodes[1]]]
        if cut_off:
            raise CompileError(f"checkpoints[{cut_off[0]}]", f"cannot be reached from "
                               f"checkpoint 0 through the drivable area ({_DRIVE_GAPS})")
        pieces: list[FloatArray] = []
        vertex = [0]
        # Each leg's search stops at a cost limit, first twice the least the straight distance
        # (plus 4 cells) can cost, then doubled until the search reaches the next checkpoint
        # or passes what a path three times as long could cost next to the walls, then on the
        # whole graph. Within its limit a stopped search settles the same nodes in the same
        # order as a full one, so the path is the same; a tight limit settles far fewer of
        # them on a large open track (a whole search a leg took minutes for 1,000 legs).
        cheapest = float(np.min(cost[m] / self.lengths[m])) if m.any() else 1.0  # per unit
        longest = 1.0 + WALL_AVERSION / 0.5  # the most an edge costs per unit of length
        for leg in range(len(aims)):
            src, dst = nodes[leg], nodes[leg + 1]
            apart = aims[order[leg + 1]] - aims[order[leg]]
            reach = float(np.hypot(apart[0], apart[1])) + 4.0 * self.cell
            limit = 2.0 * cheapest * reach if stop_early else np.inf
            while True:
                _, pred = dijkstra(graph, directed=True, indices=src, return_predecessors=True,
                                   limit=limit)
                if dst == src or pred[dst] >= 0 or limit == np.inf:
                    break
                limit = 2.0 * limit if limit < 3.0 * longest * reach else np.inf
            if dst != src and pred[dst] < 0:
                i = order[leg + 1]
                raise CompileError(
                    f"checkpoints[{i}]",
                    f"cannot be reached from checkpoint {order[leg]} through the drivable area "
                    f"({_DRIVE_GAPS})",
                )
            xy = self.centre(self.path(pred, src, dst))
            xy[0], xy[-1] = aims[order[leg]], aims[order[leg + 1]]
            if len(xy) < 2:  # both checkpoints in one cell of the graph
                xy = np.vstack([aims[order[leg]], aims[order[leg + 1]]])
            simple = np.asarray(shapely.LineString(xy).simplify(self.cell * 0.75).coords)
            if len(simple) < 2:
                simple = xy[[0, -1]]
            pieces.append(simple[:-1])
            vertex.append(vertex[-1] + len(simple) - 1)
        line = np.vstack(pieces)
        return line, np.array(vertex, dtype=np.intp)

    def track_position(
        self, line: FloatArray, arc: FloatArray, lap: float, shape: tuple[int, ...]
    ) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
        """For every fine cell, the arc of the geodesically nearest line point (NaN off the
        graph), and the ``(A, ...)`` arcs of other passes as near (see
        :attr:`CompiledTrack.track_position_alt`)."""
        closed = np.vstack([line, line[:1]])
        closed_arc = np.append(arc, lap)
        samples = np.arange(0.0, lap, self.cell * 0.5)
        xs = np.interp(samples, closed_arc, closed[:, 0])
        ys = np.interp(samples, closed_arc, closed[:, 1])
        cy = np.clip((ys / self.cell).astype(np.intp), 0, self.free.shape[0] - 1)
        cx = np.clip((xs / self.cell).astype(np.intp), 0, self.free.shape[1] - 1)
        ok = self.free[cy, cx]
        nodes = self.index[cy[ok], cx[ok]]
        label, dist = self._nearest(nodes, samples[ok])
        coarse = [label]
        if _passes_twice(xs[ok], ys[ok], samples[ok], lap):
            heading = np.arctan2(np.gradient(ys), np.gradient(xs))  # (S,) along the line
            coarse += self._other_passes(nodes, samples[ok], lap, label, dist,
                                         lambda a: heading[np.rint(a / (self.cell * 0.5))
                                                           .astype(np.intp) % len(samples)])
        grids = [self._fine(c, shape) for c in coarse]
        alternates = np.stack(grids[1:]) if len(grids) > 1 else np.zeros((0, *shape), np.float32)
        return grids[0], np.ascontiguousarray(alternates, dtype=np.float32)

    def _nearest(self, nodes: NDArray[np.intp], arcs: FloatArray,
                 limit: float = np.inf) -> tuple[FloatArray, FloatArray]:
        """Per coarse cell (free cells; NaN and inf elsewhere, and beyond ``limit`` units):
        the arc of the geodesically nearest of the line points ``arcs`` standing in graph
        ``nodes``, and its distance."""
        src_nodes, first = np.unique(nodes, return_index=True)
        src_arc = arcs[first]
        label = np.full(self.free.shape, np.nan)
        dist = np.full(self.free.shape, np.inf)
        if len(src_nodes):
            from scipy.sparse.csgraph import dijkstra

            d, _, sources = dijkstra(
                self.length_matrix, directed=True, indices=src_nodes, min_only=True,
                return_predecessors=True, limit=limit,
            )
            flat = np.full(self.n, np.nan)
            reached = sources >= 0
            lookup = np.full(self.n, np.nan)
            lookup[src_nodes] = src_arc
            flat[reached] = lookup[sources[reached]]
            label[self.free] = flat
            dist[self.free] = d
        return label, dist

    def _other_passes(self, nodes: NDArray[np.intp], arcs: FloatArray, lap: float,
                      label: FloatArray, dist: FloatArray,
                      heading: Callable[[FloatArray], FloatArray]) -> list[FloatArray]:
        """Coarse grids of the other passes of the line by each cell. The line is cut into
        pieces PASS_SEPARATION / 2 long, each labelling the cells within PASS_REACH of it
        (and within PASS_TOLERANCE of the nearest point's distance ``dist``). At a cell, the
        pieces that reach it one after the other along the line, the line running the same
        way (``heading``: its direction, radians, at arcs; it turns back at a checkpoint it
        runs out and back to), make one pass. Of every pass but the nearest point's (whose
        arc is ``label``), the nearest point is kept, nearest passes first, at most
        MAX_PASSES - 1 a cell."""
        piece = PASS_SEPARATION / 2
        n_cells = label.size
        most = 2 * MAX_PASSES  # passes tracked a cell (more are left out)
        run_arc = np.full((most, n_cells), np.nan)
        run_dist = np.full((most, n_cells), np.inf)
        nearest = np.zeros((most, n_cells), dtype=bool)  # the run holding ``label``
        runs = np.zeros(n_cells, dtype=np.intp)
        current = np.full(n_cells, -1)  # the run the last piece added to; -1: none
        last = np.full(n_cells, np.nan)  # its label
        first_reached = np.zeros(n_cells, dtype=bool)
        home = np.floor(label.reshape(-1) / piece)  # the piece of the nearest point
        cells = np.arange(n_cells)
        for j, start in enumerate(np.arange(0.0, lap, piece)):
            mine = (arcs >= start) & (arcs < start + piece)
            other, other_dist = np.full(n_cells, np.nan), np.full(n_cells, np.inf)
            if mine.any():
                grids = self._nearest(nodes[mine], arcs[mine], PASS_REACH)
                other, other_dist = grids[0].reshape(-1), grids[1].reshape(-1)
            reached = np.isfinite(other) & (other_dist <= dist.reshape(-1) + PASS_TOLERANCE)
            on = reached & (current >= 0)
            on[on] &= np.cos(heading(other[on]) - heading(last[on])) > -0.5
            new = reached & ~on & (runs < most)
            current[new] = runs[new]
            runs[new] += 1
            current[reached & ~on & ~new] = -1  # a cell with too many passes: left out
            if j == 0:
                first_reached = reached.copy()
            take = reached & (current >= 0)
            c, r = cells[take], current[take]
            better = other_dist[take] < run_dist[r, c]
            run_arc[r[better], c[better]] = other[take][better]
            run_dist[r[better], c[better]] = other_dist[take][better]
            nearest[r, c] |= home[take] == j
            last[take] = other[take]
            current[~reached] = -1
        # The line closes: a pass through the finish is one run, not two.
        wrap = first_reached & (current > 0)
        wrap[wrap] &= np.cos(heading(last[wrap]) - heading(run_arc[0, wrap])) > -0.5
        c, r = cells[wrap], current[wrap]
        closer = run_dist[r, c] < run_dist[0, c]
        run_arc[0, c[closer]] = run_arc[r, c][closer]
        run_dist[0, c[closer]] = run_dist[r, c][closer]
        nearest[0, c] |= nearest[r, c]
        run_dist[r, c] = np.inf
        run_dist[nearest] = np.inf
        order = np.argsort(run_dist, axis=0, kind="stable")[: MAX_PASSES - 1]
        kept_arc = np.take_along_axis(run_arc, order, axis=0)
        kept_dist = np.take_along_axis(run_dist, order, axis=0)
        kept = np.where(np.isfinite(kept_dist), kept_arc, np.nan)
        return [g.reshape(label.shape) for g in kept if np.isfinite(g).any()]

    def _fine(self, coarse: FloatArray, shape: tuple[int, ...]) -> NDArray[np.float32]:
        """A coarse grid of arcs on the fine grid of ``shape`` (float32)."""
        fine = np.repeat(np.repeat(coarse.astype(np.float32), self.k, axis=0), self.k, axis=1)
        out = np.full(shape, np.nan, dtype=np.float32)
        h, w = min(shape[0], fine.shape[0]), min(shape[1], fine.shape[1])
        out[:h, :w] = fine[:h, :w]
        # Edge rows/columns that the coarse grid does not cover copy their neighbours.
        if h < shape[0]:
            out[h:, :] = out[h - 1 : h, :]
        if w < shape[1]:
            out[:, w:] = out[:, w - 1 : w]
        return out


def _passes_twice(xs: FloatArray, ys: FloatArray, arcs: FloatArray, lap: float) -> bool:
    """Whether the line comes back near itself: two of its points closer than PASS_RADIUS and
    farther apart along it than PASS_SEPARATION."""
    from scipy.spatial import cKDTree

    pairs = cKDTree(np.stack([xs, ys], 1)).query_pairs(PASS_RADIUS, output_type="ndarray")
    if len(pairs) == 0:
        return False
    apart = np.abs(arcs[pairs[:, 0]] - arcs[pairs[:, 1]])
    return bool((np.minimum(apart, lap - apart) > PASS_SEPARATION).any())


#: The most a start slot's heading may differ from the race line's direction at the line's
#: nearest point, degrees: a slot before a corner may face across the line's next leg (90),
#: a grid turned round faces against it (180).
FACING_LIMIT = 135.0


def _heading_text(degrees: float) -> str:
    """A heading as written (``270``), with its value in [0, 360) after it where that differs
    (``-450 (270)``)."""
    turned = degrees % 360.0
    if turned == degrees:
        return f"{degrees:.4g}"
    return f"{degrees:.4g} ({turned:.4g})"


def _check_start_headings(
    line: FloatArray, start_poses: FloatArray, written: Sequence[float],
    passes: Mapping[int, float] | None = None,
) -> None:
    """Every slot faces along the race: within :data:`FACING_LIMIT` degrees of the race
    line's direction at the point of the line nearest to it (or, for a slot in ``passes``,
    which the line passes more than once, at the arc of the pass it starts on). ``written``
    holds the slots' headings in degrees as the file gives them (for the message).

    Raises:
        CompileError: naming the first slot that faces against the race.
    """
    ring = shapely.LineString(np.vstack([line, line[:1]]))
    for k, (x, y, heading) in enumerate(start_poses):
        at = (passes or {}).get(k)
        if at is None:
            at = ring.project(shapely.Point(x, y))
        a = np.asarray(ring.interpolate(at - 2.0).coords)[0]
        b = np.asarray(ring.interpolate(at + 2.0).coords)[0]
        along = np.degrees(np.arctan2(b[1] - a[1], b[0] - a[0]))
        turn = (np.degrees(heading) - along + 180.0) % 360.0 - 180.0
        if abs(turn) > FACING_LIMIT:
            raise CompileError(
                f"start[{k}]",
                f"heading {_heading_text(written[k])} faces against the race, which runs "
                f"towards heading {along % 360:.4g} here (degrees, 0 = +x, 90 = down; where "
                f"the way ahead is blocked, by a wall or a gap under {DRIVE_GAP_ALWAYS:g} "
                f"units, the race may run the other way round)",
            )


def _gates(
    aims: FloatArray,
    given: list[FloatArray | None],
    line: FloatArray,
    sdf: NDArray[np.float32],
    cell: float,
    width: float,
    height: float,
) -> FloatArray:
    """Gate segments: as given, or the corridor cross-section through each aim point."""
    ring = shapely.LineString(np.vstack([line, line[:1]]))
    out = np.zeros((len(aims), 2, 2))
    reach = np.arange(0.0, max(width, height), cell * 0.5)
    for i, p in enumerate(aims):
        if given[i] is not None:
            out[i] = given[i]
            continue
        s = ring.project(shapely.Point(p))
        a = np.asarray(ring.interpolate(s - 2.0).coords)[0]
        b = np.asarray(ring.interpolate(s + 2.0).coords)[0]
        t = b - a
        t = t / max(float(np.hypot(*t)), 1e-9)
        normal = np.array([-t[1], t[0]])
        half = reach <= 1.05 * max(_lookup(sdf, cell, *p), 1.0) + 2.0 * cell
        for side, sign in ((0, -1.0), (1, 1.0)):
            pts = p[None, :] + sign * reach[:, None] * normal[None, :]
            iy = np.clip((pts[:, 1] / cell).astype(np.intp), 0, sdf.shape[0] - 1)
            ix = np.clip((pts[:, 0] / cell).astype(np.intp), 0, sdf.shape[1] - 1)
            inside = (sdf[iy, ix] > 0) & (pts[:, 0] >= 0) & (pts[:, 1] >= 0)
            inside &= (pts[:, 0] < width) & (pts[:, 1] < height) & half
            stop = int(np.argmin(inside)) if not inside.all() else len(reach)
            out[i, side] = pts[max(stop - 1, 0)]
    return out
