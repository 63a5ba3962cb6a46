"""The paper's car (section 2.1): controls -> forces -> new velocities, over the batch.

One step of length 1, semi-implicit Euler: velocities change by force / mass, then the move
(:func:`arena.walls.move`) advances positions by the new velocity and the heading by the new
yaw rate. In the car's frame (forward ``(cos h, sin h)``, right ``(-sin h, cos h)``):

* motor: ``drive * motor_forward`` forward (``drive * motor_backward`` when drive < 0);
* rolling resistance: ``-drag * v`` (so coasting decays as ``v_n = v_0 (1 - drag / mass)^n``
  and top speed is ``motor_forward / drag``);
* steering: the yaw rate moves towards ``steer * v_forward / turning_radius`` by at most
  ``max_yaw_change`` a step, so a car standing still does not turn and a reversing car turns
  the other way, as a real one does;
* spins: a hit that spins the car faster than full lock turns it at its forward speed, by
  more than ``spin_threshold``, makes its tyres slide: the yaw rate then moves by at most
  ``spin_recovery`` a step, so a bad crash can turn the car round;
* tyres: below the slip threshold the tyres roll and remove all sideways velocity; above it
  the car slides and they remove at most ``grip / mass`` a step (under-steer at speed).

The per-car arithmetic is :func:`arena.kernels.accelerate_car` (compiled), which
:func:`arena.sim.step` calls directly.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from arena import kernels
from arena.params import CarParams

FloatArray = NDArray[np.float64]

#: Discrete actions (rules.md): ``action = drive * 3 + steer``; drive 0 = backward,
#: 1 = neutral, 2 = forward; steer 0 = left, 1 = centre, 2 = right.
N_ACTIONS = 9


def controls(actions: NDArray[np.generic]) -> tuple[FloatArray, FloatArray]:
    """Drive and steer commands in [-1, 1] from actions.

    Args:
        actions: (N,) ints 0..8 (``drive * 3 + steer``), or (N, 2) floats (drive, steer) in
            [-1, 1], clipped. Steer -1 turns the car to its own left.

    Returns:
        drive (N,), steer (N,), float64.

    Raises:
        ValueError: a discrete action out of 0..8, a continuous one that is NaN or not a
            number, or an array of another shape.
    """
    a = np.asarray(actions)
    if a.ndim == 2 and a.shape[1] == 2:
        if a.dtype.kind not in "iuf":
            raise ValueError(f"actions: expected numbers (drive, steer), got dtype {a.dtype}")
        c = np.clip(a.astype(np.float64, copy=False), -1.0, 1.0)
        if np.isnan(c).any():
            raise ValueError("actions: a continuous action is NaN")
        return c[:, 0], c[:, 1]
    if a.ndim != 1:
        raise ValueError(f"actions: expected shape (N,) or (N, 2), got {a.shape}")
    if a.dtype.kind == "f":
        if not np.array_equal(a, np.round(a)):
            raise ValueError("actions: discrete actions must be whole numbers 0..8")
    elif a.dtype.kind not in "iu":  # not bools: True would be action 1
        raise ValueError(f"actions: expected integers 0..8, got dtype {a.dtype}")
    ai = np.ascontiguousarray(a, dtype=np.int64)
    drive = np.empty(ai.shape[0])
    steer = np.empty(ai.shape[0])
    if kernels.controls_kernel(ai, drive, steer) >= 0:
        raise ValueError(f"actions: discrete actions must be in 0..{N_ACTIONS - 1}")
    return drive, steer


def accelerate(
    car: CarParams,
    vx: FloatArray,
    vy: FloatArray,
    heading: FloatArray,
    omega: FloatArray,
    drive: FloatArray,
    steer: FloatArray,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """New velocities and yaw rates after one step of motor, drag, steering and tyres.

    Args:
        car: the car model.
        vx, vy: (N,) velocity, units / step.
        heading: (N,) rad.
        omega: (N,) yaw rate, rad / step.
        drive: (N,) in [-1, 1]; positive drives forward.
        steer: (N,) in [-1, 1]; negative turns to the car's left.

    Returns:
        vx, vy, omega (N,) after the step (positions are not moved here).
    """
    inputs = np.broadcast_arrays(vx, vy, heading, omega, drive, steer)
    shape = inputs[0].shape
    arrays = [np.ascontiguousarray(a, dtype=np.float64).reshape(-1) for a in inputs]
    out = np.empty((3, arrays[0].shape[0]))
    kernels.accelerate_kernel(kernels.car_constants(car), *arrays, out)
    return out[0].reshape(shape), out[1].reshape(shape), out[2].reshape(shape)
