"""The paper's Table 1 as data: its rows (controller kind, lesions), its numbers and figures.

Kept apart from :mod:`tournaments.reproduce`, which runs the table, so that the command line
can name the rows without importing the simulator.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

#: The regimes of the table: command-line name -> column name.
REGIMES: dict[str, str] = {"fixed": "fixed", "random": "randomized"}


@dataclass(frozen=True)
class Row:
    """One row of Table 1."""

    id: str
    """The row's name in ``table1.json`` and in folder names."""
    label: str
    """The row's name in the paper's table."""
    kind: str
    """Controller kind."""
    options: dict[str, Any]
    """Controller options (the lesions)."""
    paper_fixed: float
    """The paper's mean best fitness with fixed starts (Table 1)."""
    paper_randomized: float
    """The paper's mean best fitness with randomised starts (Table 1)."""
    figure: int
    """The paper's figure of this row's fitness curves."""
    trace_figure: int | None = None
    """The paper's figure of a movement trace of this row, if any."""


#: Table 1 of the paper, in its order, with its numbers.
ROWS: tuple[Row, ...] = (
    Row("action-sequence", "Action sequence", "action-sequence", {}, 2.23, 1.36, 2),
    Row("open-loop", "Open loop neural", "open-loop", {}, 2.72, 0.17, 3),
    Row("force-field", "Force field", "force-field", {}, 1.16, 0.16, 4, 5),
    Row("newtonian", "Newtonian neural", "newtonian", {}, 2.94, 1.84, 6, 7),
    Row("sensor-based", "Sensor-based", "sensor", {}, 13.59, 12.4, 9, 10),
    Row("no-wall-sensors", "No wall sensors", "sensor", {"wall_sensors": False}, 11.76, 7.02, 11),
    Row("no-aim-sensor", "No aim point sensor", "sensor", {"aim_sensor": False}, 10.97, 11.33, 12),
)
ROW_IDS = tuple(r.id for r in ROWS)


def row(row_id: str) -> Row:
    """The row named ``row_id``.

    Raises:
        ValueError: no such row.
    """
    for r in ROWS:
        if r.id == row_id:
            return r
    raise ValueError(f"unknown row {row_id!r} (rows: {', '.join(ROW_IDS)})")


__all__ = ["REGIMES", "ROWS", "ROW_IDS", "Row", "row"]
