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
from typing import Any

import numba
import numpy as np
from numpy.typing import NDArray

from arena.scoring import track_position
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
        self._xy_flat, self._dir_flat = self._xy.reshape(-1, 2), self._dir.reshape(-1)
        self._track_id = _plain(world.track_id, np.int64)
        #: (N,) cars on a track whose race line passes by itself: they steer from their own
        #: pass (their ``arc``), not from the nearest point of the line.
        self._passes = np.array([t.track_position_alt.shape[0] > 0 for t in world.tracks],
                                dtype=bool)[world.track_id]
        self._lap_length = _plain(world.car_lap_length, np.float64)
        self._tuning = np.array([p.lookahead, p.lookahead_per_speed, p.deadband,
                                 p.corner_speed, p.straight_speed, p.brake_horizon,
                                 p.sample_spacing, p.stuck_speed, float(p.stuck_steps),
                                 float(p.reverse_steps)])
        n = world.n_cars
        self._slow = np.zeros(n, np.int64)  # steps in a row below stuck_speed
        self._backing = np.zeros(n, np.int64)  # steps of backing away left
        self._step = -1  # the step of the last state seen

    def act(self, state: CarState) -> NDArray[np.int64]:
        """(N,) discrete actions 0..8 for the cars of ``state``.

        Call it once a step with the world's consecutive states: a car that has made no
        headway for ``stuck_steps`` steps (nose against a wall, or wedged among cars) backs
        away for ``reverse_steps`` steps before driving on. A state that does not follow the
        last one seen (a reset) starts the counts afresh; the same state again leaves them.
        """
        world = self.world
        position = track_position(world, state.x, state.y)
        if self._passes.any():  # a line that passes by itself: the car's own pass
            lap = world.car_lap_length[self._passes]
            position[self._passes] = np.asarray(state.arc)[self._passes] % lap
        if state.step != self._step:
            if state.step != self._step + 1:
                self._slow[:] = 0
                self._backing[:] = 0
            self._step = int(state.step)
            count = True
        else:
            count = False
        out = np.empty(state.n_cars, dtype=np.int64)
        _pursuit_kernel(
            self._tuning, self._xy_flat, self._dir_flat, self._n, self._width, self._track_id,
            self._lap_length, position,
            *(_plain(v, np.float64)
              for v in (state.x, state.y, state.vx, state.vy, state.heading, state.arc)),
            _plain(state.finished, np.bool_), count, self._slow, self._backing, out,
        )
        return out


def _plain(a: NDArray[Any], dtype: Any) -> NDArray[Any]:
    """``a`` as a writable C-contiguous array of ``dtype`` (itself when it is one): the kernel
    sees one argument type, so it is compiled once."""
    if a.dtype == dtype and a.flags.c_contiguous and a.flags.writeable:
        return a
    return np.array(a, dtype=dtype)


@numba.njit(cache=True)
def _wrap(a: float) -> float:
    """An angle wrapped into (-pi, pi], as :func:`arena.sensors.wrap_angle` (a copy of
    :func:`arena.kernels.wrap`'s result: a cached kernel here would not notice a change to a
    helper in that module)."""
    t = (math.pi - a) % (2.0 * math.pi)
    return math.pi - (0.0 if t == 2.0 * math.pi else t)


@numba.njit(cache=True)
def _pursuit_kernel(tuning, xy, dirs, n_points, width, track_id, lap_length, position,
                    x, y, vx, vy, heading, arc, finished, count, slow, backing, out):
    """Every car's action (``out``), and with ``count`` its stuck counts (``slow``,
    ``backing``, updated in place) advanced one step; see :class:`PurePursuitDriver`.

    ``tuning``: the :class:`PursuitParams` in their order; ``xy`` (T * width, 2) and ``dirs``
    (T * width,) the tracks' resampled lines and their directions, ``n_points`` (T,) the
    points of each; ``position`` (N,) each car's track position (NaN in a wall).
    """
    lookahead, per_speed, deadband, corner, straight, horizon_steps, spacing, stuck_speed = \
        tuning[0], tuning[1], tuning[2], tuning[3], tuning[4], tuning[5], tuning[6], tuning[7]
    stuck_steps, reverse_steps = int(tuning[8]), int(tuning[9])
    for i in range(x.shape[0]):
        t = track_id[i]
        base, n = t * width, n_points[t]
        s = position[i]
        if math.isnan(s):
            s = arc[i] % lap_length[i]
        speed = math.hypot(vx[i], vy[i])
        if count:
            if backing[i] > 0:
                backing[i] -= 1
                slow[i] = 0
            elif speed < stuck_speed and not finished[i]:
                slow[i] += 1
            else:
                slow[i] = 0
            if slow[i] >= stuck_steps:
                backing[i] = reverse_steps
                slow[i] = 0
        k = base + math.floor((s + (lookahead + per_speed * speed)) / spacing) % n
        angle = _wrap(math.atan2(xy[k, 1] - y[i], xy[k, 0] - x[i]) - heading[i])
        steer = 0 if angle < -deadband else (2 if angle > deadband else 1)
        # The sharpest change of direction of the line within the braking horizon.
        here = dirs[base + math.floor(s / spacing) % n]
        reach = horizon_steps * max(speed, 1.0)
        turn = 0.0
        for frac in (0.25, 0.5, 0.75, 1.0):
            ahead = dirs[base + math.floor((s + frac * reach) / spacing) % n]
            turn = max(turn, abs(_wrap(ahead - here)))
        bend = min(max(turn / (0.5 * math.pi), 0.0), 1.0)
        limit = straight + (corner - straight) * bend
        drive = 0 if speed > limit + 0.5 else (1 if speed > limit else 2)
        if abs(angle) > 0.5 * math.pi:
            drive = 2
        if backing[i] > 0:  # a reversing car turns the other way: steer away from the target
            drive, steer = 0, 2 - steer
        out[i] = drive * 3 + steer


def _direction(xy: FloatArray) -> FloatArray:
    """(P,) direction of travel of a closed resampled line at each point, unwrapped, rad."""
    ahead = np.roll(xy, -3, axis=0) - np.roll(xy, 3, axis=0)
    return np.unwrap(np.arctan2(ahead[:, 1], ahead[:, 0]))
