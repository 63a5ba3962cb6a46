"""Warnings about a valid track that is probably not what its author meant.

A track that passes every check of the format can still surprise: a wall that blocks the way
ahead (the race line then doubles back to reach the next checkpoint, and the lap runs twice
along some corridors), checkpoints listed out of order (the same), a gate that does not reach
across the track (progress is measured along the race line, so it still counts, but its
picture misleads), or an aim-point radius too small for a car to pass within it. ``racearena tracks
validate`` prints these under the file's ``ok`` line, and the commands that race or evolve on
a track file print them as warnings; none of them makes a track invalid.
"""

from __future__ import annotations

import numpy as np
import shapely
from shapely import STRtree
from shapely.geometry import LineString, Point
from shapely.geometry.base import BaseGeometry

from tracks.compiled import DRIVE_GAP_ALWAYS, narrow_way
from tracks.schema import Track

#: Two stretches of the race line this close (units) and running opposite ways double back.
RETRACE_DISTANCE = 3.0
#: ... when they lie at least this far apart along the line (units), so a bend is not one.
RETRACE_SEPARATION = 60.0
#: A gate end farther inside the drivable area than this (units), and than a quarter of the
#: gate's length, does not reach a wall (one ending near a wall's corner does).
GATE_REACH = 2.0
#: A gate whose line meets the walls this many times farther apart than the line across it
#: (through its middle) runs along the way, not across it.
GATE_ALONG_RATIO = 2.0
#: Aim points with a smaller radius (units) are rarely passed close enough to count.
SMALL_RADIUS = 2.0


def lint(track: Track) -> list[str]:
    """One-line warnings, each naming the field to look at; empty when none applies."""
    found = []
    retrace = _retrace(track)
    if retrace is not None:
        found.append(retrace)
    found += _short_gates(track)
    if (any(cp.end is None for cp in track.checkpoints)
            and track.checkpoint_radius < SMALL_RADIUS):
        found.append(
            f"checkpoint_radius: {track.checkpoint_radius:g} is so small that a car rarely "
            "passes that close to an aim point (paper scoring counts only those it does)"
        )
    return found


def _retrace(track: Track) -> str | None:
    """Where the race line runs back along itself, or None."""
    compiled = track.compiled
    p = np.asarray(compiled.reference_line)
    q = np.roll(p, -1, axis=0)
    step = q - p
    length = np.hypot(step[:, 0], step[:, 1])
    direction = step / np.maximum(length, 1e-12)[:, None]
    arc = np.concatenate([[0.0], np.cumsum(length)[:-1]])
    lap = float(length.sum())
    segments = shapely.linestrings(np.stack([p, q], axis=1))
    a, b = STRtree(segments).query(segments, predicate="dwithin", distance=RETRACE_DISTANCE)
    apart = np.abs(arc[a] - arc[b])
    apart = np.minimum(apart, lap - apart)
    back = (apart > RETRACE_SEPARATION) & (np.einsum("ij,ij->i", direction[a],
                                                     direction[b]) < -0.9)
    if not back.any():
        return None
    first = int(a[back].min())
    doubled = float(length[np.unique(a[back])].sum()) / 2
    ahead = int(np.searchsorted(compiled.checkpoint_arc, arc[first], side="right"))
    ahead = min(ahead, len(track.checkpoints) - 1)
    before = (ahead - 1) % len(track.checkpoints)
    x, y = p[first]
    start = (f"checkpoints: the race line from checkpoint {before} to checkpoint {ahead} runs "
             f"back along itself for {doubled:.0f} units, from near ({x:.0f}, {y:.0f})")
    narrow = narrow_way(compiled)
    if narrow is not None:
        leg, gx, gy = narrow
        return (f"{start}, for the way from checkpoint {(leg - 1) % len(track.checkpoints)} "
                f"to checkpoint {leg} would be shorter through a gap near ({gx:.0f}, {gy:.0f}) "
                f"too narrow for the race line (under {DRIVE_GAP_ALWAYS:g} units), so the line "
                "goes the other way round: widen the gap, or are the checkpoints out of order?")
    return (f"{start}: is the way ahead blocked by a wall or a gap too narrow for the race "
            f"line (under {DRIVE_GAP_ALWAYS:g} units), or are the checkpoints out of order?")


def _chord(area: BaseGeometry, centre: np.ndarray, direction: np.ndarray, reach: float) -> float:
    """Length (units) of the straight piece of the drivable ``area`` through ``centre`` along
    ``direction`` (a unit vector): from wall to wall."""
    line = LineString([centre - direction * reach, centre + direction * reach])
    pieces = line.intersection(area)
    parts = getattr(pieces, "geoms", [pieces])
    at = Point(centre)
    return max((float(p.length) for p in parts if p.distance(at) < 1e-6), default=0.0)


def _gate(track: Track, i: int, end: int | None = None) -> str:
    """The field of gate ``i`` (its ``end``, 0 or 1) as the file has it: gates the loader
    placed along a centre line (``checkpoints: {count: ...}``) by their number, as its errors
    name them."""
    if track.checkpoint_count is not None:
        return f"checkpoints: gate {i} of the generated gates"
    return f"checkpoints[{i}]" + ("" if end is None else f"[{end}]")


def _short_gates(track: Track) -> list[str]:
    """Gates that run along the race instead of across it, and gates with an end inside the
    drivable area, short of the walls."""
    area = track.drivable_area()
    edge = area.boundary
    reach = 2.0 * float(np.hypot(*track.size))
    out = []
    for i, cp in enumerate(track.checkpoints):
        if cp.end is None:
            continue
        gate = np.subtract(cp.end, cp.point, dtype=float)
        gate /= max(float(np.hypot(*gate)), 1e-12)
        centre = np.asarray(cp.center, dtype=float)
        along = _chord(area, centre, gate, reach)
        across = _chord(area, centre, np.array([-gate[1], gate[0]]), reach)
        placed = ""  # what to change where the loader placed the gate on a sharp bend
        if track.checkpoint_count is not None:
            placed = ("; the finish is at the line's first point: list the points from one off "
                      "the bend" if i == len(track.checkpoints) - 1 else
                      "; the loader placed it on a bend: ask for another number of gates "
                      "(checkpoints: {count: N}), or list them")
        if along > GATE_ALONG_RATIO * across:
            out.append(
                f"{_gate(track, i)}: the gate runs along the way, not across it: from wall to "
                f"wall its line is {along:.0f} units long here, the line across it "
                f"{across:.0f}; a gate reaches across the track{placed}"
            )
            continue
        slack = max(GATE_REACH, 0.25 * float(np.hypot(cp.end[0] - cp.point[0],
                                                      cp.end[1] - cp.point[1])))
        for j, end in enumerate((cp.point, cp.end)):
            at = Point(end)
            inside = edge.distance(at)
            if area.contains(at) and inside > slack:
                out.append(
                    f"{_gate(track, i, j)}: the gate's end ({end[0]:g}, {end[1]:g}) stops "
                    f"{inside:.0f} units short of a wall; a gate reaches across the track "
                    "(progress is measured along the race line, so it counts across the "
                    f"whole width all the same){placed}"
                )
                break
    return out
