"""What a track is: frozen dataclasses mirroring track format 1 (``docs/track-format.md``).

A :class:`Track` is built by :func:`tracks.parse` / :func:`tracks.load` (which validate it) or
by :func:`tracks.generate`; it is immutable. Everything a file may leave out is materialised:
generated checkpoints and start slots are stored as explicit values, and the short form they
came from (``{count: N}``, ``{slots: N}``) is remembered so that :meth:`Track.to_yaml` writes it
back. Coordinates are track units in screen convention (x right, y down); headings are degrees,
0 = +x, 90 = +y.
"""

from __future__ import annotations

import difflib
import json
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Literal

if TYPE_CHECKING:
    from shapely.geometry import MultiPolygon, Polygon

    from tracks.compiled import CompiledTrack

Point = tuple[float, float]
"""A position (x, y) in track units."""
Range = tuple[float, float]
"""A closed interval (low, high)."""

FORMAT_VERSION = 1
"""The track format this package reads and writes."""
DEFAULT_CHECKPOINT_RADIUS = 30.0
"""Units; aim points count as reached within this distance."""
DEFAULT_LAPS = 3
"""Default race length in laps."""
DEFAULT_CHECKPOINT_COUNT = 12
"""Gates generated along a centre line that lists no checkpoints."""
DEFAULT_START_SLOTS = 8
"""Start slots generated on a centre line that lists no start."""
CAR_LENGTH = 20.0
"""Units; the car footprint used to check start slots (the arena's car is about this size)."""
CAR_WIDTH = 10.0
"""Units; see :data:`CAR_LENGTH`."""


def closest(word: str, choices: Sequence[str], cutoff: float = 0.6) -> str | None:
    """The choice most like ``word`` (``difflib``'s ratio of at least ``cutoff``, compared
    without regard to case, so ``NAME`` finds ``name``), None for none."""
    lowered = {c.lower(): c for c in reversed(choices)}  # the first of equal lowerings wins
    close = difflib.get_close_matches(word.lower(), list(lowered), n=1, cutoff=cutoff)
    return lowered[close[0]] if close else None


def printable(text: str) -> str:
    """``text`` with its control characters escaped as Python writes them (a file name may
    hold a newline or a NUL: ``"a\\x00b"``); printable text, backslashes too, is kept."""
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)


def json_quoted(text: str) -> str:
    """``text`` in double quotes as JSON writes it, letters of any script as they are
    (``"piñata"``); a text with a character that does not print is written all in escapes."""
    return json.dumps(text, ensure_ascii=not text.isprintable())


def short_repr(value: Any, limit: int = 40) -> str:
    """``repr(value)`` cut to ``limit`` characters, and "a very large integer" for an int of
    more than 128 bits (39 digits; repr refuses 4,300 and more), so that a value from a file
    stays one short line in a message."""
    if isinstance(value, int) and value.bit_length() > 128:
        return "a very large integer"
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def describe_value(value: Any) -> str:
    """What ``value`` read from a file is, for an error message: ``the number 3``, ``the text
    "abc"`` (cut at 30 characters), ``a list of 2``, ``a very large number``..."""
    if value is None:
        return "nothing (null)"
    if isinstance(value, bool):
        return f"{str(value).lower()} (a boolean)"
    if isinstance(value, float):
        return f"the number {value!r}"
    if isinstance(value, int):
        return f"the number {value}" if abs(value) < 10**15 else "a very large number"
    if isinstance(value, str):
        shown = value if len(value) <= 30 else value[:27] + "..."
        return f"the text {json_quoted(shown)}"
    if isinstance(value, list):
        return f"a list of {len(value)}"
    if isinstance(value, dict):
        return "a mapping"
    return f"a {type(value).__name__}"


#: Most characters of a file error's field and reason: longer ones (a value from the file
#: shown whole, a key of a million letters) lose their middle, so that the line stays a line.
MAX_FIELD_CHARS = 200
MAX_REASON_CHARS = 600


def _cut(text: str, most: int) -> str:
    """``text``, its middle left out (``"ab ...[1000 characters]... yz"``) when longer than
    ``most`` characters."""
    if len(text) <= most:
        return text
    keep = most // 2 - 20
    return f"{text[:keep]} ...[{len(text) - 2 * keep} characters]... {text[-keep:]}"


class FileFieldError(ValueError):
    """A file that cannot be used: which file, which field, and the one-line reason.

    ``str(e)`` is ``"{file}: {field}: {reason}"``, or ``"{file}: {reason}"`` when the problem
    concerns the whole file (``field`` empty; an empty ``file``, not yet known, is left out
    too), control characters escaped (``a\\x00b.yaml``), a field or reason longer than
    :data:`MAX_FIELD_CHARS` or :data:`MAX_REASON_CHARS` cut in the middle.
    The base of the errors of track, tournament, driver and replay files; it pickles (a
    worker process may raise one).
    """

    def __init__(self, file: str | os.PathLike[str], field: str, reason: str) -> None:
        self.file = os.fspath(file)
        """The file (a path, a bundled name, or ``"<string>"``)."""
        self.field = _cut(field, MAX_FIELD_CHARS)
        """Field path such as ``walls.obstacles[1][3]``, ``line 7``, or ``""``."""
        self.reason = _cut(" ".join(reason.split()), MAX_REASON_CHARS)
        """What is wrong, on one line."""
        super().__init__(str(self))

    def __str__(self) -> str:
        parts = [part for part in (self.file, self.field) if part] + [self.reason]
        return ": ".join(printable(part) for part in parts)

    def __reduce__(self) -> tuple[Any, ...]:
        # A subclass keeps this three-argument form, or pickles itself.
        return (type(self), (self.file, self.field, self.reason))


class TrackError(FileFieldError):
    """A track that cannot be used (see :class:`FileFieldError`); ``file`` is a path, a
    bundled name or ``"<string>"``, and YAML syntax errors name the line as the field
    (``"line 7"``)."""

    def in_file(self, file: str) -> TrackError:
        """The same error, naming ``file``."""
        return TrackError(file, self.field, self.reason)


@dataclass(frozen=True)
class Checkpoint:
    """One checkpoint: an aim point (``end`` is None) or a gate from ``point`` to ``end``."""

    point: Point
    """The aim point, or the first end of the gate."""
    end: Point | None = None
    """The second end of the gate; None for an aim point."""

    @property
    def is_gate(self) -> bool:
        """True for a gate (a segment crossed in race direction)."""
        return self.end is not None

    @property
    def center(self) -> Point:
        """The aim point, or the middle of the gate."""
        if self.end is None:
            return self.point
        return ((self.point[0] + self.end[0]) / 2, (self.point[1] + self.end[1]) / 2)

    def as_compile_input(self) -> Point | tuple[Point, Point]:
        """The form :func:`tracks.compiled.compile_track` takes: a point or a pair of points."""
        return self.point if self.end is None else (self.point, self.end)


@dataclass(frozen=True)
class StartSlot:
    """One grid slot: where the centre of a car stands at the start, and which way it faces."""

    x: float
    """Units."""
    y: float
    """Units."""
    heading: float
    """Degrees, 0 = +x (east), 90 = +y (down the screen)."""


@dataclass(frozen=True)
class Randomize:
    """Offsets added to every start slot in the randomised-start regime (uniform in each range)."""

    x: Range = (0.0, 0.0)
    """Units, low and high."""
    y: Range = (0.0, 0.0)
    """Units, low and high."""
    heading: Range = (0.0, 0.0)
    """Degrees, low and high."""


@dataclass(frozen=True)
class Walls:
    """Geometry given as polygons: drivable inside ``boundary`` and outside every obstacle."""

    boundary: tuple[Point, ...]
    """(B,) vertices of the outer wall, a simple polygon."""
    obstacles: tuple[tuple[Point, ...], ...] = ()
    """Inner walls, each a simple polygon inside the boundary."""


@dataclass(frozen=True)
class Centerline:
    """Geometry given as a closed centre line with a width."""

    points: tuple[Point, ...]
    """(P,) control points of the closed loop in race direction; point 0 is the finish line."""
    width: float | tuple[float, ...]
    """Full track width in units: one number, or one per control point (interpolated along
    the line between them)."""
    smooth: bool = True
    """True: a smooth closed curve through the points; False: straight segments between them."""

    def widths(self) -> tuple[float, ...]:
        """(P,) the width at every control point."""
        if isinstance(self.width, tuple):
            return self.width
        return (self.width,) * len(self.points)


@dataclass(frozen=True)
class Track:
    """One validated track (format 1). Immutable; compare with ``==`` (``source`` is ignored)."""

    name: str
    """Identifier, ``[a-z0-9][a-z0-9_-]*``; used on the command line."""
    size: tuple[float, float]
    """(width, height) in units; all geometry lies inside ``[0, width] x [0, height]``."""
    walls: Walls | None
    """Polygon geometry, or None for a centre-line track."""
    centerline: Centerline | None
    """Centre-line geometry, or None for a walls track."""
    checkpoints: tuple[Checkpoint, ...]
    """(C,) in race order; the last one is the finish line."""
    start: tuple[StartSlot, ...]
    """(K,) grid slots, pole first."""
    description: str = ""
    """One line for people."""
    checkpoint_radius: float = DEFAULT_CHECKPOINT_RADIUS
    """Units; aim points count as reached within this distance."""
    randomize: Randomize = Randomize()
    """Offsets for randomised starts."""
    laps: int = DEFAULT_LAPS
    """Default race length."""
    checkpoint_count: int | None = None
    """N when the checkpoints were generated from ``{count: N}`` (or left out); None when the
    file lists them."""
    start_slots: int | None = None
    """N when the start grid was generated from ``{slots: N}`` (or left out); None when the file
    lists the slots."""
    source: str = field(default="<string>", compare=False)
    """Where the track was read from: a path, ``"<string>"`` or ``"generated"``."""
    _cache: dict[str, Any] = field(
        default_factory=dict, init=False, compare=False, hash=False, repr=False
    )
    """Derived objects (drivable area, compiled arrays), built on first use."""

    @property
    def style(self) -> Literal["walls", "centerline"]:
        """Which geometry the track uses."""
        return "walls" if self.walls is not None else "centerline"

    def drivable_area(self) -> Polygon | MultiPolygon:
        """The area a car may drive on, as a shapely geometry (cached)."""
        if "drivable" not in self._cache:
            from tracks import geometry

            self._cache["drivable"] = geometry.drivable_area(self)
        area: Polygon | MultiPolygon = self._cache["drivable"]
        return area

    @property
    def compiled(self) -> CompiledTrack:
        """The arrays the simulation reads (compiled once, cached here and on disk)."""
        if "compiled" not in self._cache:
            from tracks import io

            self._cache["compiled"] = io.compile_checked(self)
        compiled: CompiledTrack = self._cache["compiled"]
        return compiled

    @property
    def lap_length(self) -> float:
        """Length of one lap along the reference line, units."""
        return float(self.compiled.lap_length)

    def to_yaml(self) -> str:
        """This track as a format-1 document; ``tracks.parse(t.to_yaml()) == t``."""
        from tracks import io

        return io.dump(self)
