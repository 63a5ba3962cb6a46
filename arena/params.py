"""Frozen, documented parameters of the simulation: the car, scoring and the bundle of both.

Units: lengths in track units (one pixel of the paper's 400 x 300 arena), time in steps, mass in
car masses of the paper's model (10). Forces are in mass * units / step^2, so a force F changes
a car's velocity by F / mass units a step. Derived constants (top speed, moment of inertia) are
properties computed from these fields, never stored beside them. ``docs/rules.md`` explains
each value and how it was calibrated.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

ScoringMode = Literal["paper", "gates"]
"""``paper``: the paper's aim points and fitness (glitch included); ``gates``: progress along
the track's reference line, measured through the drivable area."""


def _require(ok: bool, name: str, reason: str) -> None:
    if not ok:
        raise ValueError(f"{name}: {reason}")


def whole_number(value: object, name: str, low: int = 0, high: int | None = None) -> int:
    """``value`` as an int, refused by ``name`` unless it is an integer ``>= low`` (and
    ``<= high`` where one is given).

    Python and numpy integers pass; a bool, a float (even ``2.0``) or a text does not, so a
    fractional count is never silently truncated.

    Raises:
        ValueError: ``"<name>: must be an integer >= <low>, got <value>"``, or with a ``high``
            ``"<name>: must be an integer in <low>..<high>, got <value>"``.
    """
    number = (None if isinstance(value, bool) or not isinstance(value, int | np.integer)
              else int(value))
    if number is None or number < low or (high is not None and number > high):
        span = f">= {low}" if high is None else f"in {low}..{high}"
        raise ValueError(f"{name}: must be an integer {span}, got {value!r}")
    return number


@dataclass(frozen=True)
class CarParams:
    """The car: body, motor, steering, tyres and contacts (``rules.md``, "The car")."""

    length: float = 20.0
    """Body length along the heading, units."""
    width: float = 10.0
    """Body width across the heading, units."""
    mass: float = 10.0
    """Mass; a force F changes the velocity by F / mass a step."""
    drag: float = 0.7
    """Rolling resistance: the force is ``-drag * velocity`` (proportional to velocity)."""
    motor_forward: float = 4.9
    """Motor force when driving forward; top speed is ``motor_forward / drag``."""
    motor_backward: float = 2.45
    """Motor force when driving backward; top reverse speed is ``motor_backward / drag``."""
    turning_radius: float = 25.0
    """Full steering turns at yaw rate ``forward speed / turning_radius`` rad a step, so a car
    standing still does not turn; units."""
    max_yaw_change: float = 0.1
    """The most the yaw rate moves towards the steering's target in one step, rad / step^2."""
    spin_threshold: float = 0.2
    """How much faster than full lock turns it at its forward speed
    (``|v_forward| / turning_radius``) a car may spin and its tyres still hold, rad / step:
    within it the steering's law applies; past it (only a hit spins a car so) they slide."""
    spin_recovery: float = 0.02
    """The most the yaw rate moves towards the steering's target in one step while the car
    spins past ``spin_threshold`` and its tyres slide, rad / step^2. Below
    ``max_yaw_change``, so a hard hit can spin the car round."""
    grip: float = 2.0
    """Sliding tyre traction: once the car slides, the tyres remove at most ``grip / mass``
    units a step of its sideways velocity (a force)."""
    slip_threshold: float = math.pi / 16
    """Slip angle (between heading and velocity) up to which the tyres roll without sliding
    and remove all sideways velocity; above it the car slides, held only by ``grip``, rad."""
    wall_restitution: float = 0.5
    """Fraction of the velocity into a wall (at the contact point) that is returned, 0..1."""
    wall_friction: float = 0.5
    """Coulomb friction of a wall contact: the tangential impulse is at most this times the
    normal impulse, so scraping a wall costs speed."""
    car_restitution: float = 0.5
    """Fraction of the closing velocity returned by a car-to-car contact, 0..1 (energy never
    grows)."""
    max_substep_travel: float = 1.25
    """Wall contact is checked in sub-steps in which no point of the car moves farther than
    this, units; it must stay well below half the thinnest wall (2.5 on ``classic``)."""
    perimeter_spacing: float = 2.5
    """Largest gap between the points of the car's outline tested against the walls, units
    (the corners of walls are tested against the car's rectangle as well)."""
    contact_iterations: int = 6
    """Most settling passes of a car against walls: for a car wedged between walls after its
    move, and for a car another car pushed."""
    car_contact_iterations: int = 20
    """Most passes of car-to-car resolution per step (a chain of cars pushing each other needs
    several; most contacts come apart in one or two)."""

    def __post_init__(self) -> None:
        for name in ("length", "width", "mass", "turning_radius", "max_substep_travel"):
            _require(getattr(self, name) > 0, f"CarParams.{name}", "must be positive")
        _require(self.perimeter_spacing > 0, "CarParams.perimeter_spacing", "must be positive")
        for name in ("drag", "motor_forward", "motor_backward", "grip", "max_yaw_change"):
            _require(getattr(self, name) >= 0, f"CarParams.{name}", "must not be negative")
        _require(self.spin_threshold >= 0, "CarParams.spin_threshold", "must not be negative")
        _require(self.spin_recovery > 0, "CarParams.spin_recovery",
                 "must be positive (at 0 a spin from a hit would never end)")
        _require(self.drag > 0, "CarParams.drag", "must be positive (it sets the top speed)")
        _require(self.motor_forward > 0, "CarParams.motor_forward",
                 "must be positive (it sets the top speed, by which the speed sensors are "
                 "scaled)")
        _require(
            0 <= self.slip_threshold < math.pi / 2,
            "CarParams.slip_threshold",
            "must be in [0, pi/2)",
        )
        for name in ("wall_restitution", "car_restitution"):
            _require(0 <= getattr(self, name) <= 1, f"CarParams.{name}", "must be in [0, 1]")
        _require(self.wall_friction >= 0, "CarParams.wall_friction", "must not be negative")
        for name in ("contact_iterations", "car_contact_iterations"):
            _require(getattr(self, name) >= 1, f"CarParams.{name}", "must be >= 1")

    @property
    def top_speed(self) -> float:
        """Terminal forward speed under full motor, units / step (``motor_forward / drag``)."""
        return self.motor_forward / self.drag

    @property
    def reverse_top_speed(self) -> float:
        """Terminal backward speed, units / step (``motor_backward / drag``)."""
        return self.motor_backward / self.drag

    @property
    def inertia(self) -> float:
        """Moment of inertia of the rectangle about its centre, ``m (l^2 + w^2) / 12``."""
        return self.mass * (self.length**2 + self.width**2) / 12.0

    @property
    def half_diagonal(self) -> float:
        """Distance from the centre to a corner, units (the reach of the body)."""
        return 0.5 * math.hypot(self.length, self.width)


@dataclass(frozen=True)
class ScoringParams:
    """How progress is measured (``rules.md``, "Scoring")."""

    mode: ScoringMode = "gates"
    """``gates`` (default: along the track, cannot be earned through a wall, reversing takes it
    back) or ``paper`` (the paper's aim points, glitch included)."""

    def __post_init__(self) -> None:
        _require(
            self.mode in ("paper", "gates"),
            "ScoringParams.mode",
            f"must be 'paper' or 'gates', not {self.mode!r}",
        )


@dataclass(frozen=True)
class SimParams:
    """Everything a simulation step depends on besides the tracks and the cars."""

    car: CarParams = field(default_factory=CarParams)
    """The car model (every car of a simulation is the same car)."""
    scoring: ScoringParams = field(default_factory=ScoringParams)
    """The scoring mode."""
    collisions: bool = False
    """Cars of the same race are solid to each other (races); False for time trials, where
    every car drives as if alone."""
