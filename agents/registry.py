"""Controller kinds by the names the command line and driver files use.

``make_controller("sensor", wall_sensors=False)`` builds a controller from its kind name and
options (the fields of the kind's parameter dataclass); :func:`cli_controller` maps the
command-line flags ``--no-wall-sensors`` / ``--no-aim-sensor`` onto the sensor kind's options.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable, Mapping
from typing import Any

from agents.action_sequence import ActionSequenceController, ActionSequenceParams
from agents.base import Controller
from agents.force_field import ForceFieldController, ForceFieldParams
from agents.newtonian import NewtonianController, NewtonianParams
from agents.open_loop import OpenLoopController, OpenLoopParams
from agents.sensor_driver import SensorDriver, SensorDriverParams

#: kind name -> (controller class, parameter dataclass).
KINDS: dict[str, tuple[Callable[[Any], Controller], type[Any]]] = {
    "sensor": (SensorDriver, SensorDriverParams),
    "newtonian": (NewtonianController, NewtonianParams),
    "open-loop": (OpenLoopController, OpenLoopParams),
    "action-sequence": (ActionSequenceController, ActionSequenceParams),
    "force-field": (ForceFieldController, ForceFieldParams),
}


def names() -> list[str]:
    """The kind names, sorted."""
    return sorted(KINDS)


def make_controller(kind: str, **options: Any) -> Controller:
    """A controller of ``kind`` with its parameters' defaults overridden by ``options``.

    Raises:
        ValueError: unknown kind, unknown option, option of the wrong type or out of range;
            the message is one line naming the kind and the option.
    """
    return controller_from_options(kind, options)


@functools.cache
def _option_names(kind: str) -> frozenset[str]:
    """The names of a kind's options (its parameter dataclass's fields)."""
    return frozenset(f.name for f in dataclasses.fields(KINDS[kind][1]))


def controller_from_options(kind: str, options: Mapping[str, Any]) -> Controller:
    """Like :func:`make_controller`, with the options as a mapping (as read from a file)."""
    if kind not in KINDS:
        raise ValueError(f"unknown controller kind {kind!r} (known: {', '.join(names())})")
    cls, params_cls = KINDS[kind]
    fields = _option_names(kind)
    for name in options:
        if name not in fields:
            raise ValueError(
                f"{kind}: unknown option {name!r} (known: {', '.join(sorted(fields))})"
            )
    return cls(params_cls(**options))  # the parameters check their own types and ranges


def cli_controller(
    kind: str,
    *,
    no_wall_sensors: bool = False,
    no_aim_sensor: bool = False,
    **options: Any,
) -> Controller:
    """The controller named on the command line, with the lesion flags of the sensor kind.

    Raises:
        ValueError: a lesion flag given with a kind other than ``sensor``, or as
            :func:`make_controller`.
    """
    if (no_wall_sensors or no_aim_sensor) and kind != "sensor":
        raise ValueError(f"--no-wall-sensors and --no-aim-sensor apply to 'sensor', not {kind!r}")
    if no_wall_sensors:
        options["wall_sensors"] = False
    if no_aim_sensor:
        options["aim_sensor"] = False
    return make_controller(kind, **options)
