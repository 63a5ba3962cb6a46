"""Shared helpers of the arena tests: reference geometry built independently of the arena."""

from __future__ import annotations

import numpy as np
import shapely
from shapely.geometry import box

from arena.state import CarState
from tracks.compiled import CompiledTrack, compile_track

CLASSIC_AIMS = [(50, 250), (200, 250), (350, 150), (200, 75), (50, 50)]


def classic_area() -> shapely.Polygon:
    """The paper's arena as rules.md describes it, built from rectangles with shapely."""
    walls = [
        box(100, 100, 300, 105),
        box(100, 195, 300, 200),
        box(100, 100, 105, 200),
        box(295, 100, 300, 130),
        box(295, 170, 300, 200),
        box(195, 0, 205, 60),
    ]
    return box(0, 0, 400, 300).difference(shapely.union_all(walls))


def classic_track() -> CompiledTrack:
    """``classic`` compiled from :func:`classic_area` (independent of the bundled file)."""
    return compile_track(
        name="classic",
        size=(400, 300),
        drivable=classic_area(),
        checkpoints=CLASSIC_AIMS,
        checkpoint_radius=30,
        start=[(50, 150, 90), (70, 130, 90), (30, 110, 90), (70, 90, 90)],
        randomize=((-10, 10), (-30, 30), (-30, 30)),
    )


def open_area() -> shapely.Polygon:
    """A 1000 x 1000 box with nothing in it: contacts far from any wall."""
    return box(0, 0, 1000, 1000)


def open_track() -> CompiledTrack:
    """A square loop of aim points in :func:`open_area`."""
    return compile_track(
        name="open",
        size=(1000, 1000),
        drivable=open_area(),
        checkpoints=[(800, 500), (500, 800), (200, 500), (500, 200)],
        checkpoint_radius=30,
        start=[(700, 300, 45)],
    )


#: A U of corridors 80 wide round a block standing on the top wall, raced out and back: down
#: the left arm, along the bottom and up the right arm to checkpoint 2, then back the same way
#: to the finish across the left arm. The race line runs along every corridor twice.
OUT_AND_BACK = """format: 1
name: out-and-back
size: [300, 300]
walls:
  boundary: [[0, 0], [300, 0], [300, 300], [0, 300]]
  obstacles:
    - [[80, 0], [220, 0], [220, 220], [80, 220]]
checkpoints:
  - [40, 260]
  - [260, 260]
  - [260, 40]
  - [[0, 100], [80, 100]]
checkpoint_radius: 25
start:
  - [40, 130, 90]
  - [40, 160, 90]
laps: 1
"""

#: A square ring round an island, its first two checkpoints listed in the wrong order: the
#: race line runs east along the top to checkpoint 0 at the top right, back west to
#: checkpoint 1 at the top left, then east again and round the ring.
SWAPPED_RING = """format: 1
name: swapped-ring
size: [300, 300]
walls:
  boundary: [[0, 0], [300, 0], [300, 300], [0, 300]]
  obstacles:
    - [[80, 80], [220, 80], [220, 220], [80, 220]]
checkpoints:
  - [260, 40]
  - [40, 40]
  - [[220, 150], [300, 150]]
  - [150, 260]
  - [[0, 150], [80, 150]]
checkpoint_radius: 25
start:
  - [30, 165, 270]
laps: 1
"""


def car_polygons(
    x: np.ndarray, y: np.ndarray, heading: np.ndarray, length: float = 20.0, width: float = 10.0
) -> np.ndarray:
    """(N,) shapely rectangles of cars, built from the poses alone."""
    c, s = np.cos(heading), np.sin(heading)
    corners = []
    for a, b in ((1, 1), (1, -1), (-1, -1), (-1, 1)):
        corners.append(
            np.stack(
                [
                    x + a * length / 2 * c - b * width / 2 * s,
                    y + a * length / 2 * s + b * width / 2 * c,
                ],
                axis=1,
            )
        )
    return shapely.polygons(np.stack(corners, axis=1))


def state_polygons(state: CarState) -> np.ndarray:
    """(N,) shapely rectangles of a state's cars."""
    return car_polygons(state.x, state.y, state.heading)


def wall_depth(polygons: np.ndarray, drivable: shapely.Geometry) -> np.ndarray:
    """(N,) how far each rectangle reaches into the walls (0 when inside the drivable area)."""
    out = np.zeros(len(polygons))
    inside = shapely.covered_by(polygons, drivable)
    for i in np.flatnonzero(~inside):
        ring = polygons[i].exterior.segmentize(0.1)
        pts = shapely.points(np.asarray(ring.coords))
        out[i] = shapely.distance(pts, drivable).max()
    return out


def kinetic_energy(vx, vy, omega, mass: float, inertia: float) -> float:
    """Total linear plus angular kinetic energy."""
    return float(0.5 * mass * np.sum(vx**2 + vy**2) + 0.5 * inertia * np.sum(omega**2))
