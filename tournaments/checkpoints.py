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

:class:`PacedCheckpoint` does both for ``racearena evolve`` (:func:`tournaments.run.evolve`)
and the tournaments' evolutions (:mod:`tournaments.stages.evolution`).
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from tournaments.evolution import save_state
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
        self.columns = len(columns)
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


class PacedCheckpoint:
    """A run's checkpoint and history file, written as :class:`Pacer` says.

    :meth:`hold` takes the state after each generation (its arrays copies that later
    generations leave as they are) with the run's history rows so far, and writes it when due
    or when it is the last; :meth:`flush` writes what is held. A write is the checkpoint
    (atomically, :func:`tournaments.evolution.save_state`, the history rows in its entry
    ``history_key``), then the history file's new rows; when the run is stopped,
    ``flush(whole=True)`` writes the history file whole instead, as the last checkpoint has
    it, so the two agree wherever the stop fell (even between the two writes).
    """

    def __init__(self, path: Path, history: HistoryFile, history_key: str) -> None:
        self.path = path
        self.history = history
        self.history_key = history_key
        self.pacer = Pacer()
        self._pending: tuple[dict[str, Any], Sequence[Sequence[float]], int] | None = None
        self._written: tuple[Sequence[Sequence[float]], int] | None = None

    def hold(self, state: dict[str, Any], rows: Sequence[Sequence[float]], last: bool) -> None:
        """Hold ``state`` and the first ``len(rows)`` of ``rows`` (a list that only grows);
        write them now if due or ``last``."""
        self._pending = (state, rows, len(rows))
        if last or self.pacer.due():
            self.flush()

    def flush(self, whole: bool = False) -> None:
        """Write what is held, if anything; with ``whole`` (the run stopped), then the
        history file whole (atomically) as the last checkpoint written has it."""
        if self._pending is not None:
            state, rows, n = self._pending
            state[self.history_key] = np.asarray(rows[:n], dtype=np.float64).reshape(
                n, self.history.columns)
            self.path.parent.mkdir(parents=True, exist_ok=True)
            save_state(state, self.path)
            self._written = (rows, n)
            self._pending = None
            self.pacer.wrote()
            if not whole:
                self.history.extend(rows[:n])
        if whole and self._written is not None:
            rows, n = self._written
            self.history.rewrite(rows[:n])
