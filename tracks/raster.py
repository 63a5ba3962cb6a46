"""Compiled grid kernels of track compilation: which cell centres are drivable, and their exact
distances to the walls.

Both work on the walls as segments (an (E, 4) array of ``ax, ay, bx, by`` in units, every ring
of the drivable area, :func:`tracks.compiled._wall_segments`) and on the cell centres of a grid
of ``cell`` units, ``((ix + 0.5) * cell, (iy + 0.5) * cell)`` for row ``iy``, column ``ix``.

* :func:`inside_by_rows`: the even-odd rule along every row of centres. Away from the walls it
  is what a point-in-polygon test says; a centre within rounding of a wall may come out either
  way, so the caller checks the cells next to walls with shapely's exact predicate.
* :func:`distances_near`: for the cells flagged ``near``, the least distance to any segment
  within ``reach``, with GEOS's own point-to-segment formula, operation for operation (the
  values equal shapely's ``distance`` bit for bit); +inf where no segment is within reach.

Each segment visits only the cells within ``reach`` of it, row by row, so the work grows with
the length of the walls, not with the grid's area times the number of segments.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import NDArray


@numba.njit(cache=True)
def inside_by_rows(edges: NDArray[np.float64], n_y: int, n_x: int, cell: float
                   ) -> NDArray[np.bool_]:
    """(n_y, n_x) True where a cell centre is inside the rings by the even-odd rule.

    An edge crosses the row of centres at height ``py`` when one end is at or below ``py`` and
    the other above (half-open, so a vertex on the row is counted once); a centre is inside
    when an odd number of crossings lie left of it.
    """
    inside = np.zeros((n_y, n_x), dtype=np.bool_)
    crossings = np.empty(edges.shape[0])
    for iy in range(n_y):
        py = (iy + 0.5) * cell
        count = 0
        for k in range(edges.shape[0]):
            ax, ay, bx, by = edges[k, 0], edges[k, 1], edges[k, 2], edges[k, 3]
            if (ay <= py) != (by <= py):
                x = ax + (py - ay) * (bx - ax) / (by - ay)
                j = count  # insertion sort: a row has few crossings
                while j > 0 and crossings[j - 1] > x:
                    crossings[j] = crossings[j - 1]
                    j -= 1
                crossings[j] = x
                count += 1
        row = crossings
        for j in range(0, count - 1, 2):
            # Centres strictly between the j-th and the (j+1)-th crossing.
            first = max(0, math.floor(row[j] / cell - 0.5))
            last = min(n_x - 1, math.ceil(row[j + 1] / cell - 0.5))
            for ix in range(first, last + 1):
                px = (ix + 0.5) * cell
                if row[j] < px < row[j + 1]:
                    inside[iy, ix] = True
    return inside


@numba.njit(cache=True)
def _segment_distance(px: float, py: float, ax: float, ay: float, bx: float, by: float
                      ) -> float:
    """Distance from (px, py) to the segment a-b: GEOS's ``Distance::pointToSegment``."""
    if ax == bx and ay == by:
        return math.sqrt((px - ax) * (px - ax) + (py - ay) * (py - ay))
    dx, dy = bx - ax, by - ay
    len2 = dx * dx + dy * dy
    r = ((px - ax) * dx + (py - ay) * dy) / len2
    if r <= 0.0:
        return math.sqrt((px - ax) * (px - ax) + (py - ay) * (py - ay))
    if r >= 1.0:
        return math.sqrt((px - bx) * (px - bx) + (py - by) * (py - by))
    s = ((ay - py) * dx - (ax - px) * dy) / len2
    return abs(s) * math.sqrt(len2)


@numba.njit(cache=True)
def distances_near(edges: NDArray[np.float64], near: NDArray[np.bool_], cell: float,
                   reach: float) -> NDArray[np.float64]:
    """(n_y, n_x) least distance, units, from each ``near`` cell centre to the segments within
    ``reach`` units of it; +inf elsewhere and where no segment is that close."""
    n_y, n_x = near.shape
    out = np.full((n_y, n_x), np.inf)
    for k in range(edges.shape[0]):
        ax, ay, bx, by = edges[k, 0], edges[k, 1], edges[k, 2], edges[k, 3]
        low_y, high_y = min(ay, by) - reach, max(ay, by) + reach
        first_row = max(0, math.floor(low_y / cell - 0.5))
        last_row = min(n_y - 1, math.ceil(high_y / cell - 0.5))
        for iy in range(first_row, last_row + 1):
            py = (iy + 0.5) * cell
            # The part of the segment within reach of this row, by height; a centre within
            # reach of the segment is within reach of that part, so within its x-range +- reach.
            if ay == by:
                lo_x, hi_x = min(ax, bx), max(ax, bx)
            else:
                t0 = (py - reach - ay) / (by - ay)
                t1 = (py + reach - ay) / (by - ay)
                t_lo, t_hi = max(0.0, min(t0, t1)), min(1.0, max(t0, t1))
                if t_lo > t_hi:
                    continue
                x0, x1 = ax + t_lo * (bx - ax), ax + t_hi * (bx - ax)
                lo_x, hi_x = min(x0, x1), max(x0, x1)
            first = max(0, math.floor((lo_x - reach) / cell - 0.5))
            last = min(n_x - 1, math.ceil((hi_x + reach) / cell - 0.5))
            for ix in range(first, last + 1):
                if near[iy, ix]:
                    d = _segment_distance((ix + 0.5) * cell, py, ax, ay, bx, by)
                    if d < out[iy, ix]:
                        out[iy, ix] = d
    return out
