"""When an evolution in progress writes its checkpoint, and the history file beside it.

Writing a checkpoint (an ``.npz`` archive built in memory, then a temporary file moved into
place) takes a few milliseconds, as long as a whole generation of a small run, and a history
file rewritten whole after every generation costs time in proportion to the generations so
far (about 67 ms a write at 5,000 generations), so that a long run spent more time on its
history than on its cars. So a run

* keeps the state of its latest generation in memory (a copy of the strategy's arrays, a few
  microseconds) and writes it when :data:`CHECKPOINT_SECONDS` have passed since the last
  write (:class:`Pacer`), after its first and its last generation, and when it is stopped
  in any other way (Ctrl-C, SIGTERM, an error): only a process killed outright (SIGKILL, a
  lost machine) loses work, at most that long;
* appends the new rows to ``history.csv`` after each checkpoint (:class:`HistoryFile`), and
  rewrites it whole from the checkpoint when it resumes, so the two always agree.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from pathlib import Path

from tracks.atomic import write_text_atomic

#: The longest a running evolution goes without writing its checkpoint, seconds of wall time.
CHECKPOINT_SECONDS = 1.0


class Pacer:
    """Says when a checkpoint is due: first at once, then once ``seconds`` (default
    :data:`CHECKPOINT_SECONDS`) have passed since the last one written (:meth:`wrote`)."""

    def __init__(self, seconds: float | None = None) -> None:
        self.seconds = CHECKPOINT_SECONDS if seconds is None else seconds
        self._last = -math.inf

    def due(self) -> bool:
        """Whether the next checkpoint should be written now."""
        return time.monotonic() - self._last >= self.seconds

    def wrote(self) -> None:
        """A checkpoint has just been written."""
        self._last = time.monotonic()


def history_line(row: Sequence[float], integers: int) -> str:
    """One row of a history file: its first ``integers`` values as integers, the others as
    the shortest text that reads back as the same float (``repr``), comma-separated."""
    return ",".join([*(str(int(v)) for v in row[:integers]),
                     *(repr(float(v)) for v in row[integers:])])


class HistoryFile:
    """A run's ``history.csv``: a header of ``columns``, then one line per generation.

    The file is written whole (atomically) by :meth:`rewrite`, and :meth:`extend` appends the
    rows beyond those already in it with one write; until the first write the file is not made,
    so a run stopped before its first generation leaves no file behind.
    """

    def __init__(self, path: Path, columns: Sequence[str], integers: int) -> None:
        self.path = path
        self.header = ",".join(columns)
        self.integers = integers
        self.rows = 0
        """How many rows the file holds."""

    def rewrite(self, rows: Sequence[Sequence[float]]) -> None:
        """Write the header and ``rows`` as the whole file."""
        lines = [self.header, *(history_line(r, self.integers) for r in rows)]
        write_text_atomic(self.path, "\n".join(lines) + "\n")
        self.rows = len(rows)

    def extend(self, rows: Sequence[Sequence[float]]) -> None:
        """Bring the file up to ``rows`` (every row so far, those in the file first): append
        the new ones, or write it whole the first time."""
        if self.rows == 0 or not self.path.is_file():
            self.rewrite(rows)
            return
        new = rows[self.rows:]
        if not new:
            return
        text = "".join(history_line(r, self.integers) + "\n" for r in new)
        with open(self.path, "a", encoding="utf-8") as f:
            f.write(text)
        self.rows = len(rows)
