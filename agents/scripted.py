"""A hand-written reference driver: batched pure pursuit along each track's reference line.

The driver finds where each car is along its track's reference line (``track_position``),
steers towards the point ``lookahead`` units further along it, and lifts off or brakes when
the line ahead turns more sharply than the car can follow at its speed. Its output is the
paper's 9 discrete actions. It is the reference entrant of races, the driver the car's
constants were calibrated with (``docs/rules.md``), and the check that every bundled track can
be driven.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from arena.scoring import track_position
from arena.sensors import wrap_angle
from arena.state import CarState, World

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class PursuitParams:
    """Tuning of :class:`PurePursuitDriver` (defaults calibrated on ``classic``)."""

    lookahead: float = 18.0
    """Distance along the line to the steering target at rest, units."""
    lookahead_per_speed: float = 3.0
    """Extra lookahead per unit of speed, steps."""
    deadband: float = 0.08
    """Steer straight when the target is within this angle of the heading, rad."""
    corner_speed: float = 4.8
    """Speed the car may carry into a right-angle bend, units / step."""
    straight_speed: float = 8.0
    """Speed allowed where the line ahead is straight, units / step."""
    brake_horizon: float = 6.0
    """How far ahead to look for bends, in steps at the current speed."""
    sample_spacing: float = 1.0
    """Resampling of the reference line, units."""


class PurePursuitDriver:
    """Pure pursuit along the reference line for every car of a world at once.

    Args:
        world: the world the cars drive in (its tracks' reference lines are resampled once).
        params: tuning; default :class:`PursuitParams()`.
    """

    def __init__(self, world: World, params: PursuitParams | None = None) -> None:
        self.world = world
        self.params = params if params is not None else PursuitParams()
        p = self.params
        lines, bends = [], []
        for t in world.tracks:
            closed = np.vstack([t.reference_line, t.reference_line[:1]])
            arc = np.append(t.reference_arc, t.lap_length)
            s = np.arange(0.0, t.lap_length, p.sample_spacing)
            xy = np.stack([np.interp(s, arc, closed[:, 0]), np.interp(s, arc, closed[:, 1])], 1)
            lines.append(xy)
            bends.append(_direction(xy))
        self._n = np.array([len(xy) for xy in lines], np.int64)
        width = int(self._n.max())
        self._xy = np.zeros((len(lines), width, 2))
        self._dir = np.zeros((len(lines), width))
        for k, (xy, d) in enumerate(zip(lines, bends, strict=True)):
            self._xy[k, : len(xy)] = xy
            self._dir[k, : len(xy)] = d
        self._width = width

    def _sample(self, tid: NDArray[np.int64], s: FloatArray) -> NDArray[np.int64]:
        """Flat index of the resampled point at arc ``s`` (wrapped) of each car's line."""
        i = np.floor(s / self.params.sample_spacing).astype(np.int64) % self._n[tid]
        return tid * self._width + i

    def act(self, state: CarState) -> NDArray[np.int64]:
        """(N,) discrete actions 0..8 for the cars of ``state``."""
        p = self.params
        world = self.world
        tid = world.track_id
        s = track_position(world, state.x, state.y)
        s = np.where(np.isnan(s), np.mod(state.arc, world.car_lap_length), s)
        speed = np.hypot(state.vx, state.vy)
        look = p.lookahead + p.lookahead_per_speed * speed
        target = self._xy.reshape(-1, 2)[self._sample(tid, s + look)]
        angle = wrap_angle(
            np.arctan2(target[:, 1] - state.y, target[:, 0] - state.x) - state.heading
        )
        steer = np.where(angle < -p.deadband, 0, np.where(angle > p.deadband, 2, 1))

        # The sharpest change of direction of the line within the braking horizon.
        dirs = self._dir.reshape(-1)
        here = dirs[self._sample(tid, s)]
        horizon = p.brake_horizon * np.maximum(speed, 1.0)
        turn = np.zeros_like(s)
        for frac in (0.25, 0.5, 0.75, 1.0):
            ahead = dirs[self._sample(tid, s + frac * horizon)]
            turn = np.maximum(turn, np.abs(wrap_angle(ahead - here)))
        bend = np.clip(turn / (0.5 * math.pi), 0.0, 1.0)
        limit = p.straight_speed + (p.corner_speed - p.straight_speed) * bend
        heading_off = np.abs(angle) > 0.5 * math.pi
        drive = np.where(speed > limit + 0.5, 0, np.where(speed > limit, 1, 2))
        drive = np.where(heading_off, 2, drive)
        return (drive * 3 + steer).astype(np.int64)


def _direction(xy: FloatArray) -> FloatArray:
    """(P,) direction of travel of a closed resampled line at each point, unwrapped, rad."""
    ahead = np.roll(xy, -3, axis=0) - np.roll(xy, 3, axis=0)
    return np.unwrap(np.arctan2(ahead[:, 1], ahead[:, 0]))
