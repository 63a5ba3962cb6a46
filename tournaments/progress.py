"""A small progress bar on stderr for long work: done / total, a bar, and named figures.

On a terminal the bar is redrawn in place (carriage return), cut to the terminal's width so
that it stays one row; elsewhere (logs, pipes, tests) it
prints one line at most every ``log_interval`` seconds, and always the last one, so logs stay
short. No dependency beyond the standard library.
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Callable
from typing import TextIO


def write(stream: TextIO, text: str) -> bool:
    """Write ``text`` to ``stream`` and flush; False where no one reads it any more (a closed
    pipe, as under ``| head``): the work goes on without its progress."""
    try:
        stream.write(text)
        stream.flush()
    except (OSError, ValueError):  # a closed pipe or stream; EIO: the terminal hung up
        return False
    return True


def _columns(stream: TextIO) -> int:
    """The width of the terminal ``stream`` draws on, in characters (80 where it cannot be
    told)."""
    try:
        return os.get_terminal_size(stream.fileno()).columns or 80
    except (AttributeError, OSError, ValueError):
        return 80


def _duration(seconds: float) -> str:
    """Seconds as a person reads a wait: ``42s``, ``17 min``, ``3.5 h``, ``12 days``, or
    ``over a year``."""
    if seconds < 600:
        return f"{seconds:.0f}s"
    if seconds < 3 * 3600:
        return f"{seconds / 60:.0f} min"
    if seconds < 2 * 86400:
        return f"{seconds / 3600:.1f} h"
    if seconds < 365 * 86400:
        return f"{seconds / 86400:.0f} days"
    return "over a year"


class ProgressBar:
    """Progress of ``total`` units of work (generations, runs).

    Args:
        total: units of work in all.
        label: printed before the bar (for example the run's name).
        stream: where to draw (default: ``sys.stderr``).
        width: characters of the bar itself.
        log_interval: seconds between lines when ``stream`` is not a terminal.
    """

    def __init__(
        self,
        total: int,
        *,
        label: str = "",
        stream: TextIO | None = None,
        width: int = 24,
        log_interval: float = 5.0,
    ) -> None:
        self.total = max(int(total), 1)
        self.label = label
        self.stream = stream if stream is not None else sys.stderr
        self.width = width
        self.log_interval = log_interval
        self._tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self._last_log = -float("inf")
        self._open = False
        self._gone = False  # the reader left: draw nothing more
        self._started = time.perf_counter()
        self._first: tuple[int, float] | None = None  # (done, when) at the first update

    def line(self, done: int, **figures: float) -> str:
        """The text of the bar after ``done`` units, with ``figures`` as ``name value``, the
        seconds since it began and, once the work has gone on since the first update (a
        resumed run begins part done; the first unit often compiles), the seconds left at
        the rate since then."""
        fraction = min(max(done / self.total, 0.0), 1.0)
        filled = round(fraction * self.width)
        bar = "#" * filled + "-" * (self.width - filled)
        parts = [f"{self.label} " if self.label else "", f"[{bar}] {done}/{self.total}"]
        parts += [f"  {name} {value:.2f}" for name, value in figures.items()]
        now = time.perf_counter()
        parts.append(f"  {now - self._started:.0f}s")
        if self._first is not None and self._first[0] < done < self.total:
            rate = (done - self._first[0]) / max(now - self._first[1], 1e-9)
            parts.append(f" (about {_duration((self.total - done) / rate)} left)")
        return "".join(parts)

    def update(self, done: int, **figures: float) -> None:
        """Show that ``done`` units are finished, with figures such as ``best=`` and ``mean=``."""
        if self._gone:
            return
        if self._first is None:
            self._first = (done, time.perf_counter())
        text = self.line(done, **figures)
        now = time.perf_counter()
        if self._tty:  # one row: a line wrapped past the width would leave a row a redraw
            columns = _columns(self.stream)
            if len(text) >= columns:
                text = text[: max(columns - 2, 0)] + "~"  # the last column unused: no wrap
            self._gone = not write(self.stream, "\r" + text + "\x1b[K")
            self._open = True
        elif done >= self.total or now - self._last_log >= self.log_interval:
            self._gone = not write(self.stream, text + "\n")
            self._last_log = now

    def close(self) -> None:
        """End the bar's line (on a terminal)."""
        if self._open and not self._gone:
            write(self.stream, "\n")
        self._open = False


class LateProgress:
    """A :class:`ProgressBar` for work that is often short: drawn only once the work has run
    ``after`` seconds (so short work prints nothing), then at most every ``every`` seconds (so
    the work keeps its speed), and closed with its last state if it was ever drawn.

    Args:
        total: units of work in all.
        label: printed before the bar.
        after: seconds before the first line.
        every: seconds between lines after it.
        stream: where to draw (default: ``sys.stderr``).
    """

    def __init__(
        self,
        total: int,
        *,
        label: str = "",
        after: float = 1.0,
        every: float = 0.25,
        stream: TextIO | None = None,
    ) -> None:
        self.bar = ProgressBar(total, label=label, stream=stream)
        self.every = every
        self.done = 0
        self.shown = False
        self._next = time.perf_counter() + after

    def update(
        self, done: int, total: int | None = None, *, label: str | Callable[[], str] | None = None
    ) -> None:
        """Record that ``done`` units are finished (of ``total``, when it changes); draws now
        and then. ``label`` may be a function, called only when a line is drawn."""
        self.done = done
        if total is not None:
            self.bar.total = max(int(total), 1)
        now = time.perf_counter()
        if now < self._next:
            return
        self._next = now + self.every
        self.shown = True
        self._draw(label)

    def close(
        self, done: int | None = None, *, total: int | None = None,
        label: str | Callable[[], str] | None = None,
    ) -> None:
        """The last line (with ``total`` for work that ended early), if any line was drawn."""
        if done is not None:
            self.done = done
        if not self.shown:
            return
        if total is not None:
            self.bar.total = max(int(total), 1)
        self._draw(label)
        self.bar.close()

    def _draw(self, label: str | Callable[[], str] | None) -> None:
        if label is not None:
            self.bar.label = label() if callable(label) else label
        self.bar.update(self.done)
