"""Subcommands of ``racearena``: each module has ``register(subparsers)`` adding its parser and
setting ``func`` (``args -> exit status``) as the parser default; :func:`check_range` is
their one check of a number's bounds."""

from __future__ import annotations

import math

from tournaments.errors import UserError


def check_range(command: str, option: str, value: float | None, low: float,
                high: float = math.inf) -> None:
    """Refuse ``--option value`` outside ``[low, high]`` (NaN too) in one line; None passes
    (the option was not given).

    Raises:
        UserError: ``racearena COMMAND: --OPTION must be LOW..HIGH, got VALUE``.
    """
    if value is None or low <= value <= high:
        return
    span = f">= {_shown(low)}" if high == math.inf else f"{_shown(low)}..{_shown(high)}"
    raise UserError(f"racearena {command}: --{option} must be {span}, got {_shown(value)}")


def _shown(value: float) -> str:
    text = f"{value:g}" if isinstance(value, float) else str(value)
    return text if len(text) <= 30 else "a very large number"
