"""Reading and writing track files (format 1), and every check the loader makes.

This is the only module that reads or writes YAML. Loading is safe: no tag constructs an
object, aliases are refused (so an alias bomb ends at once), documents are capped in size and
depth. Every problem is a :class:`tracks.TrackError` whose one-line message names the file, the
field path (``walls.obstacles[1][3]``) and the reason.
"""

from __future__ import annotations

import json
import math
import re
import unicodedata
import weakref
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, cast

import yaml
from yaml.composer import ComposerError
from yaml.constructor import ConstructorError
from yaml.nodes import MappingNode, Node, ScalarNode

from tracks import cache as track_cache
from tracks import geometry
from tracks.compiled import DRIVE_GAP_NEVER, CompiledTrack, CompileError, compile_track
from tracks.files import UnreadableFileError, read_limited
from tracks.schema import (
    CAR_WIDTH,
    DEFAULT_CHECKPOINT_COUNT,
    DEFAULT_CHECKPOINT_RADIUS,
    DEFAULT_LAPS,
    DEFAULT_START_SLOTS,
    FORMAT_VERSION,
    Centerline,
    Checkpoint,
    Point,
    Randomize,
    Range,
    StartSlot,
    Track,
    TrackError,
    Walls,
    closest,
    describe_value,
    json_quoted,
)

MAX_FILE_BYTES = 1_000_000
"""Track files larger than this are refused unread."""
MAX_DEPTH = 16
"""Deepest nesting of lists and mappings a track file may use (format 1 needs 4)."""
MAX_SIDE = 2000.0
"""Largest width or height, units (the compiled grid has one cell per unit)."""
MIN_WIDTH = DRIVE_GAP_NEVER
"""Narrowest centre-line width, units: a car 10 wide, kept off the walls, needs about 10.6,
and the race line takes no gap under this (:data:`tracks.compiled.DRIVE_GAP_NEVER`)."""
MAX_COORDINATE = 1e9
"""Numbers larger than this in magnitude are refused before any arithmetic."""
MAX_CHECKPOINTS = 1000
"""Most checkpoints a track may have."""
MAX_SLOTS = 256
"""Most start slots a track may have."""
MAX_LAPS = 1000
"""Longest default race."""
MAX_DESCRIPTION = 300
"""Most characters of a description."""
NAME_PATTERN = re.compile(r"[a-z0-9][a-z0-9_-]*")
"""What a track name looks like."""

TOP_KEYS = (
    "format",
    "name",
    "description",
    "size",
    "walls",
    "centerline",
    "checkpoints",
    "checkpoint_radius",
    "start",
    "randomize",
    "laps",
)
WALLS_KEYS = ("boundary", "obstacles")
CENTERLINE_KEYS = ("points", "width", "smooth")
RANDOMIZE_KEYS = ("x", "y", "heading")
DRIVER_FORMAT = "racearena-driver"
"""The ``format`` of a driver file (``agents.files.FORMAT``; tracks import nothing of agents)."""
DRIVER_KEYS = ("version", "kind", "options", "sensors", "genome")
"""Top-level keys of a driver file that no track file has."""


# ---------------------------------------------------------------------------------------------
# Safe YAML


class _Loader(yaml.SafeLoader):
    """SafeLoader without tags, aliases, merge keys or duplicate keys, with a depth limit,
    and reading ``1e5`` as a number (as YAML 1.2 does)."""

    _depth = 0

    def compose_node(self, parent: Node | None, index: Any) -> Node:
        if self.check_event(yaml.AliasEvent):
            mark = self.peek_event().start_mark
            raise ComposerError(
                None,
                None,
                "aliases (*name) are not allowed in track files; write the value out",
                mark,
            )
        event = self.peek_event()
        tag = getattr(event, "tag", None)
        # Any explicit tag: !!python/..., !custom, even !!float, and the bare "!" (YAML reads
        # "! 3" as the text "3", PyYAML as the number).
        if tag is not None:
            shown = tag.replace("tag:yaml.org,2002:", "!!")
            raise ComposerError(
                None,
                None,
                f"the tag {shown!r} is not allowed: track files hold plain values only",
                event.start_mark,
            )
        self._depth += 1
        try:
            if self._depth > MAX_DEPTH:
                mark = self.peek_event().start_mark
                raise ComposerError(None, None, f"nested deeper than {MAX_DEPTH} levels", mark)
            # a node, whichever PyYAML stubs say it may be None
            return cast(Node, super().compose_node(parent, index))
        finally:
            self._depth -= 1

    def construct_mapping(self, node: MappingNode, deep: bool = False) -> dict[Any, Any]:
        seen: set[tuple[str, str]] = set()
        for key_node, _ in node.value:
            if (isinstance(key_node, ScalarNode) and key_node.value == "<<"
                    and not key_node.style):  # YAML 1.1's merge key, not in 1.2 (plain: None
                # from PyYAML's parser, "" from libyaml's)
                raise ConstructorError(
                    None,
                    None,
                    "merge keys (<<) are not allowed in track files; write the keys out",
                    key_node.start_mark,
                )
            if isinstance(key_node, ScalarNode):
                key = (key_node.tag, key_node.value)
                if key in seen:
                    raise ConstructorError(
                        None,
                        None,
                        f"the key {key_node.value!r} appears twice",
                        key_node.start_mark,
                    )
                seen.add(key)
        return super().construct_mapping(node, deep=deep)


# Plain scalars as YAML 1.2's core schema reads them, not 1.1: ``040`` is 40 (not octal 32), and
# ``0x10``, ``0b1``, ``1_000`` and ``1:30`` (base 60) are text, which the field checks refuse;
# ``1e5`` is a number; only ``true`` and ``false`` are booleans (``yes``, ``on`` are text); and
# dates (``2024-01-01``), ``=`` and ``<<`` are text too (1.1's timestamps, value and merge keys).
_YAML_11_TAGS = tuple(f"tag:yaml.org,2002:{t}"
                      for t in ("int", "float", "bool", "timestamp", "value", "merge"))
_Loader.yaml_implicit_resolvers = {
    first: [(tag, rx) for tag, rx in resolvers if tag not in _YAML_11_TAGS]
    for first, resolvers in yaml.SafeLoader.yaml_implicit_resolvers.items()
}
_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:bool", re.compile(r"^(?:true|True|TRUE|false|False|FALSE)$"), list("tTfF")
)
_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:int", re.compile(r"^[-+]?[0-9]+$"), list("-+0123456789")
)
_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^(?:[-+]?(?:\.[0-9]+|[0-9]+(?:\.[0-9]*)?)(?:[eE][-+]?[0-9]+)?"
               r"|[-+]?\.(?:inf|Inf|INF)|\.(?:nan|NaN|NAN))$"),
    list("-+0123456789."),
)
#: Integers with more digits are read as 10 ** this (far beyond every limit of the format), so
#: the field's own check refuses them by name instead of Python's digit limit failing.
_MAX_INT_DIGITS = 300


def _construct_int(loader: yaml.SafeLoader, node: Node) -> int:
    """An integer the resolver above matched (``[-+]?[0-9]+``; explicit tags are refused)."""
    text = str(loader.construct_scalar(node))  # type: ignore[arg-type]
    digits = text.lstrip("+-")
    if len(digits) > _MAX_INT_DIGITS:
        return (-1 if text.startswith("-") else 1) * 10**_MAX_INT_DIGITS
    return int(text, 10)


_Loader.add_constructor("tag:yaml.org,2002:int", _construct_int)


def _fast_loader() -> type[_Loader] | None:
    """:class:`_Loader` reading its events from libyaml (about 4 times faster on a large file;
    the composing, and so every check above, stays :class:`_Loader`'s own), or None where
    PyYAML was built without libyaml."""
    if not yaml.__with_libyaml__:  # pragma: no cover
        return None
    from yaml.composer import Composer
    from yaml.constructor import SafeConstructor
    from yaml.cyaml import CParser  # type: ignore[attr-defined]
    from yaml.resolver import Resolver

    class FastLoader(CParser, _Loader):
        def __init__(self, stream: str) -> None:
            CParser.__init__(self, stream)
            Composer.__init__(self)
            SafeConstructor.__init__(self)
            Resolver.__init__(self)

        get_single_node = Composer.get_single_node
        compose_document = Composer.compose_document

    return FastLoader


_FAST_LOADER = _fast_loader()
#: Characters on which libyaml and PyYAML's own reader disagree (libyaml takes a tab between
#: tokens, ``1?`` as a text, a byte-order mark or a Unicode line break mid-file): a text with
#: one is read by PyYAML alone, so that it is refused or read as it always was.
_READERS_DIFFER = re.compile("[\t?\x85\u2028\u2029\ufeff]")


def load_yaml(text: str, source: str) -> Any:
    """Plain data from YAML text, safely: no tags (so nothing runs), no aliases, no duplicate
    keys, at most ``MAX_FILE_BYTES``; the project's one YAML loader (track files and
    tournament configs).

    Raises:
        TrackError: the text is not such YAML (naming ``source`` and where).
    """
    if len(text) > MAX_FILE_BYTES:
        raise TrackError(source, "", f"the file is larger than {MAX_FILE_BYTES} bytes")
    if _FAST_LOADER is not None and not _READERS_DIFFER.search(text):
        try:
            return yaml.load(text, Loader=_FAST_LOADER)
        except (yaml.YAMLError, ValueError, OverflowError):
            pass  # read again below, for PyYAML's own account of where and what
    try:
        return yaml.load(text, Loader=_Loader)
    except yaml.MarkedYAMLError as e:
        mark = e.problem_mark or e.context_mark
        reason = e.problem or e.context or "not valid YAML"
        opened = e.context_mark.line + 1 if e.context_mark is not None else None
        if e.context == "while scanning a simple key" and e.context_mark is not None:
            # PyYAML finds the missing ':' on the next line; the key is on this one.
            mark = e.context_mark
            reason = ("a key without its ':' (write 'key: value', a space after the colon)"
                      if reason == "could not find expected ':'" else reason)
        elif (e.context == "while scanning a quoted scalar" and e.context_mark is not None
              and reason == "found unexpected end of stream"):
            mark = e.context_mark  # not the end of the file: where the quote opens
            reason = "a quoted text starts here and is never closed"
        elif (e.context in ("while parsing a flow sequence", "while parsing a flow mapping")
              and opened is not None and mark is not None and opened != mark.line + 1):
            bracket = "[" if e.context.endswith("sequence") else "{"
            reason += f" (is the '{bracket}' of line {opened} closed?)"
        if reason == "found unhashable key":
            reason = "a list or a mapping as a key; keys are words (name: ...)"
        elif reason == "but found another document":
            reason = "a second YAML document starts here; a file holds one"
        elif reason == "found character '\\t' that cannot start any token":
            reason = "a tab here; the YAML reader takes tabs only inside quotes: use spaces"
        elif reason.startswith("expected <block end>, but found") and mark is not None:
            reason += f" ({_indentation_hint(text, mark.line)})"  # a block ends early
        line = f"line {mark.line + 1}" if mark is not None else ""
        raise TrackError(source, line, reason) from None
    except yaml.reader.ReaderError as e:
        at = text[: e.position].count("\n") + 1 if isinstance(e.position, int) else 0
        if isinstance(e.character, int):
            reason = f"character #x{e.character:04x} is not allowed in YAML"
        else:
            reason = "the file is not valid text"
        raise TrackError(source, f"line {at}" if at else "", reason) from None
    except yaml.YAMLError as e:
        raise TrackError(source, "", f"not valid YAML ({type(e).__name__})") from None
    except (ValueError, OverflowError) as e:  # a scalar YAML resolves but Python cannot build
        raise TrackError(source, "", f"a value cannot be read: {str(e)[:100]}") from None


def _indentation_hint(text: str, line: int) -> str:
    """Where to look for the indentation mistake that ends a block at 0-based ``line``: that
    line and the nearest line above it that holds more than a comment."""
    lines = text.splitlines()
    above = next((i for i in range(min(line, len(lines)) - 1, -1, -1)
                  if lines[i].strip() and not lines[i].lstrip().startswith("#")), None)
    if above is None:
        return f"check the indentation of line {line + 1}"
    return f"check the indentation of lines {above + 1} and {line + 1}"


# ---------------------------------------------------------------------------------------------
# Field checks. Each takes the value and its field path and returns a checked Python value.


_exact = geometry.exact_number
"""A number as the file gives it: short where ``:g`` writes it exactly, else in full (a limit
message never says ``2000 is larger than the limit 2000`` of 2000.0001)."""


def _wrong(path: str, expected: str, value: Any) -> TrackError:
    return TrackError("", path, f"expected {expected}, got {describe_value(value)}")


def _number(value: Any, path: str, most: float | None = None) -> float:
    """A number of the file as a float, refused by ``path`` unless it is finite, at most
    :data:`MAX_COORDINATE` in size and (where the field has one) at most ``most``."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise _wrong(path, "a number", value)
    if isinstance(value, float) and not math.isfinite(value):
        raise TrackError("", path, f"expected a finite number, got {value}")
    if isinstance(value, int):
        shown = str(value) if abs(value) < 10**15 else "a very large number"
    else:
        shown = _exact(value)
    if most is not None and value > most:  # the field's own limit, before the file's
        raise TrackError("", path, f"{shown} is larger than the limit {most:g}")
    if abs(value) > MAX_COORDINATE:
        raise TrackError("", path, f"{shown} is out of range for any track (a track's sides are "
                                   f"at most {MAX_SIDE:g} units; no number in its file may "
                                   f"pass {MAX_COORDINATE:g})")
    return float(value)


def _positive(value: Any, path: str, most: float | None = None) -> float:
    x = _number(value, path, most)
    if x <= 0:
        raise TrackError("", path, f"must be greater than 0, got {_exact(x)}")
    return x


def _width(value: Any, path: str) -> float:
    """A centre-line width: above 0, and at least :data:`MIN_WIDTH`, which a car can drive."""
    x = _positive(value, path)
    if x < MIN_WIDTH:
        raise TrackError("", path, f"{_exact(x)} is narrower than a car can drive through (a "
                                   f"car is {CAR_WIDTH:g} wide and keeps off the walls: at "
                                   f"least {MIN_WIDTH:g})")
    return x


def _whole(value: Any, path: str, low: int, high: int) -> int:
    """A whole number, written as an integer or as a decimal with nothing after the point
    (``3``, ``3.0``, ``3e0``)."""
    if isinstance(value, float) and value.is_integer():
        value = int(value)
    if isinstance(value, bool) or not isinstance(value, int):
        raise _wrong(path, "a whole number", value)
    if not low <= value <= high:
        shown = value if abs(value) < 10**15 else "a very large number"
        raise TrackError("", path, f"must be from {low} to {high}, got {shown}")
    return value


def _list(value: Any, path: str, what: str = "a list") -> list[Any]:
    if not isinstance(value, list):
        raise _wrong(path, what, value)
    return value


def _mapping(
    value: Any, path: str, keys: Sequence[str], required: Sequence[str] = ()
) -> dict[str, Any]:
    if not isinstance(value, dict):
        if not path:
            raise TrackError(
                "", "", f"a track file is a mapping (key: value lines), got {describe_value(value)}"
            )
        raise _wrong(path, "a mapping (key: value lines)", value)
    prefix = f"{path}." if path else ""
    for key in value:
        if key not in keys:
            if not isinstance(key, str):
                shown = yaml.safe_dump(key).split("\n")[0]
            elif not key or key.strip() != key or ":" in key or not key.isprintable():
                shown = json_quoted(key)  # "" or " x" would leave the field blank or unclear
            else:
                shown = key
            close = closest(str(key), keys)
            hint = f"; did you mean {close!r}?" if close else f"; allowed: {', '.join(keys)}"
            raise TrackError("", f"{prefix}{shown}", f"unknown key{hint}")
    for key in required:
        if key not in value:
            raise TrackError("", f"{prefix}{key}", "required key is missing")
    return value


def _point(value: Any, path: str) -> Point:
    items = _list(value, path, "a point [x, y]")
    if len(items) != 2:
        raise TrackError("", path, f"a point is [x, y]: expected 2 numbers, got {len(items)}")
    return (_number(items[0], f"{path}[0]"), _number(items[1], f"{path}[1]"))


def _points(value: Any, path: str, at_least: int, what: str) -> tuple[Point, ...]:
    items = _list(value, path, f"a list of points [[x, y], ...] ({what})")
    if len(items) < at_least:
        raise TrackError("", path, f"{what} needs at least {at_least} points, got {len(items)}")
    return tuple(_point(p, f"{path}[{i}]") for i, p in enumerate(items))


def _range(value: Any, path: str) -> Range:
    items = _list(value, path, "a range [low, high]")
    if len(items) != 2:
        raise TrackError("", path, f"a range is [low, high]: expected 2 numbers, got {len(items)}")
    low, high = _number(items[0], f"{path}[0]"), _number(items[1], f"{path}[1]")
    if low > high:
        raise TrackError("", path, f"low {_exact(low)} is greater than high {_exact(high)}")
    return (low, high)


def _size(value: Any) -> tuple[float, float]:
    items = _list(value, "size", "[width, height]")
    if len(items) != 2:
        raise TrackError("", "size", f"expected [width, height] (2 numbers), got {len(items)}")
    return (_positive(items[0], "size[0]", MAX_SIDE), _positive(items[1], "size[1]", MAX_SIDE))


def _walls(value: Any) -> Walls:
    doc = _mapping(value, "walls", WALLS_KEYS, required=("boundary",))
    boundary = _points(doc["boundary"], "walls.boundary", 3, "a polygon")
    obstacles = tuple(
        _points(o, f"walls.obstacles[{i}]", 3, "a polygon")
        for i, o in enumerate(_list(doc.get("obstacles", []), "walls.obstacles"))
    )
    return Walls(boundary, obstacles)


def _centerline(value: Any) -> Centerline:
    doc = _mapping(value, "centerline", CENTERLINE_KEYS, required=("points", "width"))
    points = _points(doc["points"], "centerline.points", 4, "a centre line")
    raw = doc["width"]
    width: float | tuple[float, ...]
    if isinstance(raw, list):
        if len(raw) != len(points):
            raise TrackError(
                "",
                "centerline.width",
                f"expected one width per point ({len(points)}), got {len(raw)}",
            )
        width = tuple(_width(w, f"centerline.width[{i}]") for i, w in enumerate(raw))
    elif isinstance(raw, bool) or not isinstance(raw, int | float):
        raise _wrong("centerline.width", "a number or a list of numbers", raw)
    else:
        width = _width(raw, "centerline.width")
    smooth = doc.get("smooth", True)
    if not isinstance(smooth, bool):
        raise _wrong("centerline.smooth", "true or false", smooth)
    return Centerline(points, width, smooth)


def _checkpoint(value: Any, path: str) -> Checkpoint:
    items = _list(value, path, "an aim point [x, y] or a gate [[x0, y0], [x1, y1]]")
    if len(items) == 2 and all(isinstance(v, list) for v in items):
        return Checkpoint(_point(items[0], f"{path}[0]"), _point(items[1], f"{path}[1]"))
    if any(isinstance(v, list) for v in items):
        raise TrackError("", path, "a gate is two points [[x0, y0], [x1, y1]]")
    return Checkpoint(_point(items, path))


def _count_spec(value: dict[str, Any], path: str, key: str, high: int, style: str) -> int:
    if style != "centerline":
        raise TrackError(
            "", path, f"{{{key}: N}} is for centerline tracks; a walls track lists them"
        )
    doc = _mapping(value, path, (key,), required=(key,))
    return _whole(doc[key], f"{path}.{key}", 1 if key == "slots" else 2, high)


def _checkpoints(value: Any, style: str) -> tuple[tuple[Checkpoint, ...], int | None]:
    if isinstance(value, dict):
        return (), _count_spec(value, "checkpoints", "count", MAX_CHECKPOINTS, style)
    items = _list(value, "checkpoints", "a list of checkpoints")
    if not 2 <= len(items) <= MAX_CHECKPOINTS:
        raise TrackError(
            "", "checkpoints", f"a track needs 2 to {MAX_CHECKPOINTS} checkpoints, got {len(items)}"
        )
    return tuple(_checkpoint(v, f"checkpoints[{i}]") for i, v in enumerate(items)), None


def _slot(value: Any, path: str) -> StartSlot:
    items = _list(value, path, "a start slot [x, y, heading]")
    if len(items) != 3:
        raise TrackError(
            "", path, f"a start slot is [x, y, heading]: expected 3 numbers, got {len(items)}"
        )
    x, y, heading = (_number(v, f"{path}[{i}]") for i, v in enumerate(items))
    return StartSlot(x, y, heading)


def _start(value: Any, style: str) -> tuple[tuple[StartSlot, ...], int | None]:
    if isinstance(value, dict):
        return (), _count_spec(value, "start", "slots", MAX_SLOTS, style)
    items = _list(value, "start", "a list of start slots")
    if not 1 <= len(items) <= MAX_SLOTS:
        raise TrackError(
            "", "start", f"a track needs 1 to {MAX_SLOTS} start slots, got {len(items)}"
        )
    return tuple(_slot(v, f"start[{i}]") for i, v in enumerate(items)), None


def _randomize(value: Any) -> Randomize:
    doc = _mapping(value, "randomize", RANDOMIZE_KEYS)
    ranges = {k: _range(doc[k], f"randomize.{k}") for k in RANDOMIZE_KEYS if k in doc}
    if "heading" in ranges:
        lo, hi = ranges["heading"]
        if hi - lo > 360.0:  # wider covers the same headings (and its check takes for ever)
            raise TrackError("", "randomize.heading",
                             f"{_exact(lo, sign=True)}..{_exact(hi, sign=True)} degrees is more "
                             "than a full turn; "
                             "at most 360 degrees wide")
        if max(abs(lo), abs(hi)) > 360.0:  # 1e9 degrees is a turn of 280, said obscurely
            raise TrackError("", "randomize.heading",
                             f"{_exact(lo, sign=True)}..{_exact(hi, sign=True)} degrees: the "
                             "offsets turn the car from its slot's heading, within -360..+360 "
                             "degrees")
    return Randomize(**ranges)


def _text(value: Any, path: str) -> str:
    if not isinstance(value, str):
        error = _wrong(path, "text", value)
        if isinstance(value, bool | int | float) or value is None:  # YAML read a bare word
            error = TrackError("", path, f"{error.reason}; put text that YAML reads as a "
                                         "value in quotes, such as \"2024\" or \"on\"")
        raise error
    return value


#: Characters a description may hold beyond those Python prints (``str.isprintable``): the
#: zero-width non-joiner and joiner, which join letters of some scripts and the emoji of a
#: sequence. Spaces of every kind (Unicode's category Zs) are allowed too.
_JOINERS = frozenset("\u200c\u200d")
_LINE_BREAKS = frozenset("\n\r\x0b\x0c\x85")
_KINDS = {"Cc": "a control character", "Cs": "a surrogate", "Co": "a private-use character",
          "Cn": "an unassigned code point"}


def _refused_character(text: str) -> str | None:
    """The first character of ``text`` a description may not hold, as ``N is U+XXXX (its
    name)`` (N counting from 1), or None. Refused: control characters (line breaks and tabs
    among them), line and paragraph separators, format characters other than the two
    joiners (a right-to-left override, U+202E, would show a terminal's text reordered),
    private-use and unassigned code points."""
    for i, c in enumerate(text):
        if c.isprintable() or c in _JOINERS or unicodedata.category(c) == "Zs":
            continue
        if c in _LINE_BREAKS:
            what = "a line break"
        elif c == "\t":
            what = "a tab"
        else:
            what = unicodedata.name(c, "") or _KINDS.get(unicodedata.category(c), "a character")
        return f"{i + 1} is U+{ord(c):04X} ({what})"
    return None


def _fields(doc: Any) -> dict[str, Any]:
    """Check the document's structure and types; return the Track fields it gives."""
    if doc is None:
        raise TrackError(
            "", "", "the file is empty; a track needs at least name, size, and walls or centerline"
        )
    if isinstance(doc, dict) and (
        doc.get("format") == DRIVER_FORMAT or sum(key in doc for key in DRIVER_KEYS) >= 2
    ):
        raise TrackError("", "", "a driver file, not a track file (give it as a driver, such "
                                 "as race --drivers)")
    if isinstance(doc, dict) and "format" in doc:  # first: a later format has other keys
        version = doc["format"]
        if isinstance(version, float) and version.is_integer():  # ``format: 1.0``
            version = int(version)
        if isinstance(version, bool) or not isinstance(version, int):
            raise _wrong("format", "the whole number 1", version)
        if version != FORMAT_VERSION:
            raise TrackError(
                "",
                "format",
                f"this file is track format {version}; this version reads format "
                f"{FORMAT_VERSION} only",
            )
    doc = _mapping(doc, "", TOP_KEYS, required=("name", "size"))
    name = _text(doc["name"], "name")
    if not NAME_PATTERN.fullmatch(name) or len(name) > 64:
        raise TrackError(
            "",
            "name",
            f"{json_quoted(name[:40])}{'...' if len(name) > 40 else ''} is not a track name "
            f"({len(name)} character{'' if len(name) == 1 else 's'}): use lower-case letters, "
            "digits, '-' and '_', starting with a letter or digit (at most 64)",
        )
    description = _text(doc.get("description", ""), "description")
    refused = _refused_character(description)
    if refused is not None:
        raise TrackError("", "description", f"character {refused}: a description is one line "
                         f"of at most {MAX_DESCRIPTION} printable characters (spaces of every "
                         "kind and the zero-width joiners U+200C and U+200D among them, no "
                         "control or format characters)")
    if len(description) > MAX_DESCRIPTION:
        raise TrackError("", "description", f"must be one line of at most {MAX_DESCRIPTION} "
                         f"printable characters, got {len(description)}")
    size = _size(doc["size"])
    has_walls, has_line = "walls" in doc, "centerline" in doc
    if has_walls == has_line:
        raise TrackError(
            "",
            "walls" if has_walls else "",
            "give exactly one of 'walls' or 'centerline'" + (", not both" if has_walls else ""),
        )
    style = "walls" if has_walls else "centerline"
    walls = _walls(doc["walls"]) if has_walls else None
    centerline = _centerline(doc["centerline"]) if has_line else None
    if style == "walls":
        for key in ("checkpoints", "start"):
            if key not in doc:
                raise TrackError("", key, "required key is missing (a walls track lists them)")
    checkpoints, count = _checkpoints(
        doc.get("checkpoints", {"count": DEFAULT_CHECKPOINT_COUNT}), style
    )
    start, slots = _start(doc.get("start", {"slots": DEFAULT_START_SLOTS}), style)
    radius = (
        _positive(doc["checkpoint_radius"], "checkpoint_radius")
        if "checkpoint_radius" in doc
        else None  # the default, chosen in _build once the checkpoints are known
    )
    randomize = _randomize(doc["randomize"]) if "randomize" in doc else Randomize()
    laps = _whole(doc["laps"], "laps", 1, MAX_LAPS) if "laps" in doc else DEFAULT_LAPS
    return dict(
        name=name,
        size=size,
        walls=walls,
        centerline=centerline,
        checkpoints=checkpoints,
        start=start,
        description=description,
        checkpoint_radius=radius,
        randomize=randomize,
        laps=laps,
        checkpoint_count=count,
        start_slots=slots,
    )


# ---------------------------------------------------------------------------------------------
# Geometry, materialisation and compilation


def _generated(path: str, what: str) -> Callable[[TrackError], TrackError]:
    """Re-word an error on a generated element so it names the key the file actually has."""

    def reword(e: TrackError) -> TrackError:
        # the reason may name a generated element too ("touches the car on start[0]", "a car
        # on start[0] moved within" of randomize)
        reason = re.sub(rf"\b{path}\[(\d+)\]", lambda n: what.format(n[1]), e.reason)
        m = re.fullmatch(rf"{path}\[(\d+)\](.*)", e.field)
        if m is None:
            return e if reason == e.reason else TrackError(e.file, e.field, reason)
        return TrackError(e.file, path, f"{what.format(m[1])}: {reason}")

    return reword


def _build(fields: dict[str, Any], source: str, compile: bool = True) -> Track:
    """Materialise, check and (with ``compile``) compile a track from checked fields."""
    size = fields["size"]
    cache: dict[str, Any] = {}
    if fields["walls"] is not None:
        geometry.check_walls(fields["walls"], size)
        area = geometry.walls_area(fields["walls"])
        if area.is_empty:
            raise TrackError("", "walls.obstacles", "the obstacles leave nothing to drive on")
        geometry.check_wall_thickness(fields["walls"], area, size)
    else:
        points = fields["centerline"].points
        j = geometry.outside_box(points, size)
        if j is not None:
            raise TrackError(
                "",
                f"centerline.points[{j}]",
                f"{geometry.exact_point(points[j])} lies outside the size area "
                f"[0, {_exact(size[0])}] x [0, {_exact(size[1])}]",
            )
        curve = geometry.sample_centerline(fields["centerline"])
        area = geometry.ribbon(curve, size)
        thin = geometry.thin_wall(area, size)
        if thin is not None:
            raise TrackError("", f"centerline.points[{curve.nearest_control(thin[0])}]",
                             geometry.thin_wall_reason(*thin))
        cache["curve"] = curve
        if fields["start_slots"] is not None:
            fields["start"] = geometry.grid_slots(curve, fields["start_slots"])
        if fields["checkpoint_count"] is not None:
            fields["checkpoints"] = geometry.even_gates(
                curve, fields["checkpoint_count"], fields["start"]
            )
            geometry.check_generated_gates(curve, fields["start"], fields["checkpoints"],
                                           fields["checkpoint_radius"])
    if fields["checkpoint_radius"] is None:
        radius = DEFAULT_CHECKPOINT_RADIUS
        if fields["checkpoint_count"] is not None:  # gates the loader placed: it fits them
            radius = geometry.fitting_radius(fields["checkpoints"], radius)
        fields["checkpoint_radius"] = radius
    rewords = []
    if fields["start_slots"] is not None:
        rewords.append(_generated("start", "slot {} of the generated grid"))
    if fields["checkpoint_count"] is not None:
        rewords.append(_generated("checkpoints", "gate {} of the generated gates"))
    track = Track(**fields, source=source)
    cache["drivable"] = area
    try:
        geometry.check_placements(area, track.checkpoints, track.start, size,
                                   track.randomize)
        geometry.check_checkpoint_spacing(track.checkpoints, track.checkpoint_radius)
        if compile:
            cache["compiled"] = _compile(track, cache)
    except TrackError as e:
        for reword in rewords:
            e = reword(e)
        raise e from None
    track._cache.update(cache)
    return track


#: Compiled tracks by their document (:func:`dump`), for as long as anything holds them: a
#: track read again in one process (a replay's copy of a bundled track, one file read twice)
#: is compiled once. Equal documents describe equal tracks, and compiled tracks are read-only.
_COMPILED: weakref.WeakValueDictionary[str, CompiledTrack] = weakref.WeakValueDictionary()


def _compile(track: Track, cache: dict[str, Any]) -> CompiledTrack:
    """The compiled track: one this process holds, else the disk cache's (:mod:`tracks.cache`),
    else compiled now (and stored there)."""
    key = dump(track)
    known = _COMPILED.get(key)
    if known is None:
        known = track_cache.load(key)
        if known is None:
            known = _compile_new(track, cache)
            track_cache.store(key, known)
        _COMPILED[key] = known
    return known


def _compile_new(track: Track, cache: dict[str, Any]) -> CompiledTrack:
    curve = cache.get("curve")
    if curve is None and track.centerline is not None:
        curve = geometry.sample_centerline(track.centerline)
    try:
        return compile_track(
            name=track.name,
            size=track.size,
            drivable=cache["drivable"],
            checkpoints=[cp.as_compile_input() for cp in track.checkpoints],
            checkpoint_radius=track.checkpoint_radius,
            start=[(s.x, s.y, s.heading) for s in track.start],
            randomize=(track.randomize.x, track.randomize.y, track.randomize.heading),
            reference_line=None if curve is None else curve.points,
        )
    except CompileError as e:
        raise TrackError("", e.field, e.reason) from None


def compile_checked(track: Track) -> CompiledTrack:
    """Compile a track (what ``track.compiled`` calls when its cache is empty).

    Raises:
        TrackError: naming the track's source and the field to blame.
    """
    cache: dict[str, Any] = {"drivable": track.drivable_area()}
    try:
        return _compile(track, cache)
    except TrackError as e:
        raise e.in_file(track.source) from None


def from_data(doc: Any, source: str = "<data>", *, compile: bool = True) -> Track:
    """A validated track from already-loaded YAML data (mappings, lists, numbers, text).

    Args:
        doc: the document's data.
        source: what error messages call the file.
        compile: also compile it now (the distance grids, and the checks that need them:
            every checkpoint reachable); with False that waits for the first use of
            ``track.compiled``, which raises what compiling finds.

    Raises:
        TrackError: naming ``source``, the field and the reason.
    """
    try:
        return _build(_fields(doc), source, compile)
    except TrackError as e:
        raise e.in_file(source) from None


def parse(text: str, source: str = "<string>") -> Track:
    """A validated track from the text of a format-1 document.

    Args:
        text: the YAML document.
        source: what error messages call the file.

    Raises:
        TrackError: the first problem found, as one line naming ``source``, field and reason.
    """
    if not isinstance(text, str):
        raise TrackError(source, "",
                         f"expected the text of a YAML document, got {describe_value(text)}")
    return from_data(load_yaml(text, source), source)


def read_file(path: str | Path) -> Track:
    """A validated track from a YAML file.

    Raises:
        TrackError: the file cannot be read or is not a valid track.
    """
    source = str(path)
    if not source:  # os.stat("") says "no such file", which a message ": no such file" hides
        raise TrackError('""', "", "the track name is empty; give a bundled track name or the "
                                   "path of a track file")
    try:
        raw = read_limited(path, "track file", MAX_FILE_BYTES)
    except UnreadableFileError as err:
        raise TrackError(source, "", str(err)) from None
    if raw.startswith(b"PK\x03\x04"):  # an .npz: a replay or a checkpoint
        raise TrackError(source, "", "a zip archive (a replay or a checkpoint), not a track "
                                     "file: a track is YAML text")
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        line = raw[: e.start].count(b"\n") + 1
        raise TrackError(source, f"line {line}", "the file is not UTF-8 text") from None
    return parse(text, source)


# ---------------------------------------------------------------------------------------------
# Writing


def _num(x: float) -> str:
    if x == int(x) and abs(x) < 1e15:
        return str(int(x))
    text = repr(float(x))
    if "e" in text and "." not in text:  # YAML 1.1 readers want 1.0e+20, not 1e+20
        mantissa, exponent = text.split("e")
        text = f"{mantissa}.0e{exponent}"
    return text


def _pt(p: Sequence[float]) -> str:
    return "[" + ", ".join(_num(v) for v in p) + "]"


def _flow(items: Sequence[str], indent: int, width: int = 100) -> str:
    """A flow list ``[a, b, ...]`` wrapped to ``width``; continuation lines indented."""
    lines, line = [], "["
    for i, item in enumerate(items):
        piece = item + ("," if i < len(items) - 1 else "]")
        if len(line) > 1 and indent + len(line) + 1 + len(piece) > width:
            lines.append(line)
            line = " " * (indent + 1) + piece
        else:
            line += ("" if line.endswith("[") else " ") + piece
    lines.append(line)
    return "\n".join(lines)


def _text_scalar(text: str) -> str:
    if (
        text
        and yaml.load(text, Loader=_Loader) == text
        and text.strip() == text
        and (not any(c in text for c in ":#{}[],&*!|>'\"%@`"))
    ):
        return text
    return json.dumps(text, ensure_ascii=False)


def dump(track: Track) -> str:
    """A track as a format-1 document (what :meth:`Track.to_yaml` returns)."""
    out = [f"format: {FORMAT_VERSION}", f"name: {_text_scalar(track.name)}"]
    if track.description:
        out.append(f"description: {json.dumps(track.description, ensure_ascii=False)}")
    out.append(f"size: {_pt(track.size)}")
    if track.walls is not None:
        out.append("walls:")
        out.append("  boundary: " + _flow([_pt(p) for p in track.walls.boundary], 12))
        if track.walls.obstacles:
            out.append("  obstacles:")
            for o in track.walls.obstacles:
                out.append("    - " + _flow([_pt(p) for p in o], 6))
    else:
        line = track.centerline
        assert line is not None
        out.append("centerline:")
        out.append("  points: " + _flow([_pt(p) for p in line.points], 10))
        if isinstance(line.width, tuple):
            out.append("  width: " + _flow([_num(w) for w in line.width], 9))
        else:
            out.append(f"  width: {_num(line.width)}")
        out.append(f"  smooth: {'true' if line.smooth else 'false'}")
    if track.checkpoint_count is not None:
        out.append(f"checkpoints: {{count: {track.checkpoint_count}}}")
    else:
        out.append("checkpoints:")
        for cp in track.checkpoints:
            shown = _pt(cp.point) if cp.end is None else f"[{_pt(cp.point)}, {_pt(cp.end)}]"
            out.append(f"  - {shown}")
    out.append(f"checkpoint_radius: {_num(track.checkpoint_radius)}")
    if track.start_slots is not None:
        out.append(f"start: {{slots: {track.start_slots}}}")
    else:
        out.append("start:")
        for s in track.start:
            out.append(f"  - {_pt((s.x, s.y, s.heading))}")
    r = track.randomize
    if r != Randomize():
        out.append("randomize:")
        out += [f"  {k}: {_pt(getattr(r, k))}" for k in RANDOMIZE_KEYS]
    out.append(f"laps: {track.laps}")
    return "\n".join(out) + "\n"
