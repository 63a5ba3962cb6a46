"""A hand-written reference driver: batched pure pursuit along each track's reference line.

The driver finds where each car is along its track's reference line (``track_position``),
steers towards the point ``lookahead`` units further along it, and lifts off or brakes when
the line ahead turns more sharply than the car can follow at its speed. A car that makes no
headway for a while (nose against a wall, wedged among cars) backs away before driving on, so
the driver keeps per-car counts from one step to the next. Its output is the paper's 9
discrete actions. It is the reference entrant of races, the driver the car's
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
    stuck_speed: float = 0.5
    """A car slower than this, units / step, is making no headway ..."""
    stuck_steps: int = 10
    """... and after this many such steps in a row, it backs away: ..."""
    reverse_steps: int = 15
    """... for this many steps, steering so that its nose swings towards the line ahead."""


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
        n = world.n_cars
        self._slow = np.zeros(n, np.int64)  # steps in a row below stuck_speed
        self._backing = np.zeros(n, np.int64)  # steps of backing away left
        self._step = -1  # the step of the last state seen

    def _sample(self, tid: NDArray[np.int64], s: FloatArray) -> NDArray[np.int64]:
        """Flat index of the resampled point at arc ``s`` (wrapped) of each car's line."""
        i = np.floor(s / self.params.sample_spacing).astype(np.int64) % self._n[tid]
        return tid * self._width + i

    def _count_stuck(self, state: CarState, speed: FloatArray) -> None:
        """Advance the per-car stuck counters to ``state`` (once per step; a state that does not
        follow the last one, such as a reset, starts them afresh)."""
        if state.step == self._step:
            return
        if state.step != self._step + 1:
            self._slow[:] = 0
            self._backing[:] = 0
        self._step = state.step
        p = self.params
        backing = self._backing > 0
        self._backing[backing] -= 1
        slow = ~backing & (speed < p.stuck_speed) & ~state.finished
        self._slow = np.where(slow, self._slow + 1, 0)
        stuck = self._slow >= p.stuck_steps
        self._backing[stuck] = p.reverse_steps
        self._slow[stuck] = 0

    def act(self, state: CarState) -> NDArray[np.int64]:
        """(N,) discrete actions 0..8 for the cars of ``state``.

        Call it once a step with the world's consecutive states: a car that has made no
        headway for ``stuck_steps`` steps (nose against a wall, or wedged among cars) backs
        away for ``reverse_steps`` steps before driving on.
        """
        p = self.params
        world = self.world
        tid = world.track_id
        s = track_position(world, state.x, state.y)
        s = np.where(np.isnan(s), np.mod(state.arc, world.car_lap_length), s)
        speed = np.hypot(state.vx, state.vy)
        self._count_stuck(state, speed)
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
        # Backing away: a reversing car turns the other way, so steer away from the target.
        backing = self._backing > 0
        drive = np.where(backing, 0, drive)
        steer = np.where(backing, 2 - steer, steer)
        return (drive * 3 + steer).astype(np.int64)


def _direction(xy: FloatArray) -> FloatArray:
    """(P,) direction of travel of a closed resampled line at each point, unwrapped, rad."""
    ahead = np.roll(xy, -3, axis=0) - np.roll(xy, 3, axis=0)
    return np.unwrap(np.arctan2(ahead[:, 1], ahead[:, 0]))
