"""Driver files: JSON that carries a driver's kind, sensors, genes and origin, and runs no code.

A driver file is one UTF-8 JSON object (format ``racearena-driver``, version 1)::

    {
      "format": "racearena-driver",
      "version": 1,
      "kind": "sensor",                         # a name of agents.registry
      "options": {"hidden": 5, ...},            # the kind's parameters (every field)
      "sensors": {"angles": [...], "reaches": [...]},   # radians from the heading, units
      "genome": {"encoding": "float64-le-base64", "size": 46, "data": "..."},
      "meta": {"tracks": ["classic"], "regime": "fixed", "fitness": 14.2, "seed": 0, ...}
    }

The genes are the little-endian float64 bytes of the genome, base64-encoded, so a round trip is
exact. ``sensors`` repeats what the genome says, for people and other programs to read; the
loader checks that the two agree. Loading parses JSON only (no pickle, no YAML tags, no torch
archive), so a file can never run code; anything else is refused with a one-line
:class:`DriverFileError` naming the file, the field and the reason.
"""

from __future__ import annotations

import base64
import binascii
import json
import os
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from agents.base import Driver
from agents.registry import KINDS, controller_from_options, names
from tracks.atomic import write_text_atomic
from tracks.files import UnreadableFileError, read_limited, strict_json
from tracks.schema import FileFieldError, TrackError

#: The ``format`` value of a driver file.
FORMAT = "racearena-driver"
#: The format version this build writes and reads.
VERSION = 1
#: The ``genome.encoding`` value: base64 of the little-endian float64 bytes.
ENCODING = "float64-le-base64"
#: Larger files are refused before parsing, bytes.
MAX_FILE_BYTES = 64 * 1024 * 1024
#: Files of more JSON values (commas and opening brackets, counted before parsing) are
#: refused: parsed, each small value takes tens of bytes, so 64 MiB of ``[],`` would take
#: 1.5 GB. A file holds its genes as one base64 string, and its own values are a few hundred.
MAX_JSON_VALUES = 1_000_000
#: Tolerance when checking ``sensors`` against the genome (radians, units).
SENSOR_TOLERANCE = 1e-9

_KEYS = ("format", "version", "kind", "options", "sensors", "genome", "meta")
#: Top-level keys of a track file (``docs/track-format.md``) that no driver file has.
_TRACK_KEYS = ("walls", "centerline", "checkpoints")
#: The reason given for a track file passed as a driver.
_A_TRACK = "a track file, not a driver file (give it as a track, such as race --track)"
#: The white space ``genome.data`` may hold (ASCII only: any other character is refused).
_BASE64_SPACE = re.compile(r"[ \t\r\n]+")


class DriverFileError(FileFieldError):
    """A driver file that cannot be saved or loaded (see :class:`FileFieldError`)."""


def _document(driver: Driver) -> dict[str, Any]:
    angles, reaches = driver.sensor_angles, driver.sensor_reaches
    data = np.ascontiguousarray(driver.genome, dtype="<f8").tobytes()
    return {
        "format": FORMAT,
        "version": VERSION,
        "kind": driver.kind,
        "options": driver.controller.options(),
        "sensors": {"angles": angles.tolist(), "reaches": reaches.tolist()},
        "genome": {
            "encoding": ENCODING,
            "size": int(driver.genome.size),
            "data": base64.b64encode(data).decode("ascii"),
        },
        "meta": driver.meta,
    }


#: The deepest nesting of lists and dicts in a saved ``meta`` (loading's JSON parser refuses
#: a document nested near Python's recursion limit, about 1,000 deep).
MAX_META_DEPTH = 100


def _not_plain(value: Any, where: str = "meta", depth: int = 0) -> str | None:
    """Where ``value`` is not plain JSON that reads back equal (a key that is not a string, a
    tuple, which JSON writes as a list, nesting deeper than :data:`MAX_META_DEPTH`), or None;
    other values are left to ``json.dumps``."""
    if isinstance(value, dict | list) and depth >= MAX_META_DEPTH:
        return f"meta: nested more than {MAX_META_DEPTH} deep"
    if isinstance(value, dict):
        for key, item in value.items():
            if not isinstance(key, str):
                return f"{where}: the key {key!r} is not a string"
            problem = _not_plain(item, f"{where}.{key}", depth + 1)
            if problem is not None:
                return problem
    elif isinstance(value, tuple):
        return f"{where}: a tuple, which would read back as a list (give a list)"
    elif isinstance(value, list):
        for i, item in enumerate(value):
            problem = _not_plain(item, f"{where}[{i}]", depth + 1)
            if problem is not None:
                return problem
    return None


def save_driver(driver: Driver, path: str | os.PathLike[str]) -> Path:
    """Write ``driver`` to ``path`` atomically (a reader never sees half a file).

    Raises:
        DriverFileError: the controller is not the class of a kind of
            :mod:`agents.registry` (loading could not rebuild it), a gene lies outside its
            legal range (which loading would refuse), or ``driver.meta`` is not
            plain JSON (strings, finite numbers, booleans, None, lists and string-keyed
            dicts).
    """
    target = Path(path)
    saved_class = KINDS[driver.kind][0] if driver.kind in KINDS else None
    if type(driver.controller) is not saved_class:  # loading builds the kind's own class
        raise DriverFileError(
            target, "kind", f"a {type(driver.controller).__name__} cannot be saved: a driver "
            f"file holds one of the kinds {', '.join(names())} and loads as that kind's own "
            "class (a subclass would drive as its base)")
    moved = np.flatnonzero(driver.controller.clip(driver.genome[None])[0] != driver.genome)
    if moved.size:  # loading refuses such a file; clip the genome first
        raise DriverFileError(target, "genome", f"gene {int(moved[0])} lies outside its legal "
                              "range (Controller.clip moves genes into it)")
    problem = _not_plain(driver.meta)
    if problem is not None:
        raise DriverFileError(target, "meta", f"not plain JSON ({problem})")
    try:
        text = json.dumps(_document(driver), indent=1, allow_nan=False)
    except (TypeError, ValueError) as err:
        raise DriverFileError(target, "meta", f"not plain JSON ({err})") from None
    if _json_values(text.encode("utf-8")) > MAX_JSON_VALUES:  # loading would refuse it
        raise DriverFileError(target, "meta", f"holds more than {MAX_JSON_VALUES:,} JSON "
                              "values; keep it small")
    if target.is_dir():
        raise DriverFileError(target, "", "is a directory; give a file name")
    try:
        return write_text_atomic(target, text + "\n")
    except OSError as err:
        raise DriverFileError(target, "", f"cannot write: {err.strerror or err}") from None


def _json_values(raw: bytes) -> int:
    """An upper bound of the JSON values in ``raw``: its commas and opening brackets, plus 1
    (those inside strings counted too)."""
    return raw.count(b",") + raw.count(b"[") + raw.count(b"{") + 1


def _folder_hint(path: Path) -> str:
    """Where a folder given as a driver holds one: an evolve run's ``best.json``, a
    tournament's ``drivers/``; else nothing."""
    if not path.is_dir():
        return ""
    if (path / "best.json").is_file():
        return f" (its driver is {path / 'best.json'})"
    if (path / "drivers").is_dir():
        return f" (its drivers are in {path / 'drivers'})"
    return ""


def _parse(path: Path) -> dict[str, Any]:
    """The file's top-level JSON object."""
    try:
        raw = read_limited(path, "driver file", MAX_FILE_BYTES)
    except UnreadableFileError as err:
        raise DriverFileError(path, "", f"{err}{_folder_hint(path)}") from None
    if _json_values(raw) > MAX_JSON_VALUES:
        raise DriverFileError(path, "", f"not a driver file: more than {MAX_JSON_VALUES:,} "
                              "JSON values (a driver file holds its genes as one base64 "
                              "string)")
    try:
        text = raw.decode("utf-8-sig")  # a byte order mark some editors write is read past
    except UnicodeDecodeError:
        raise DriverFileError(
            path, "", "not a driver file: not UTF-8 text (binary data, such as a pickle or "
            "torch file, or text in another encoding)"
        ) from None
    try:
        doc = strict_json(text)
    except ValueError as err:
        # The YAML parser is pure Python (seconds for a megabyte): only text that names a
        # track's key is parsed.
        if any(key in text for key in _TRACK_KEYS) and _is_track(_yaml_or_none(text)):
            raise DriverFileError(path, "", _A_TRACK) from None
        first = str(err).splitlines()[0] if str(err) else "invalid JSON"
        raise DriverFileError(path, "", f"not a driver file: {first}") from None
    if not isinstance(doc, dict):
        raise DriverFileError(path, "", "not a driver file: the top level is not an object")
    if doc.get("format") != FORMAT and _is_track(doc):  # a track written as JSON
        raise DriverFileError(path, "", _A_TRACK)
    if doc.get("format") != FORMAT:
        raise DriverFileError(path, "format", f"must be {FORMAT!r}, got {doc.get('format')!r}")
    return doc


def _yaml_or_none(text: str) -> Any:
    """The YAML document ``text`` as the track loader reads it (safely, at most 1 MB), None
    where it is not one."""
    from tracks.io import load_yaml

    try:
        return load_yaml(text, "")
    except TrackError:
        return None


def _is_track(doc: Any) -> bool:
    """Whether ``doc`` is a mapping with a track's keys (a track file given as a driver)."""
    return isinstance(doc, dict) and any(key in doc for key in _TRACK_KEYS)


def _numbers(path: Path, field: str, value: Any, length: int) -> np.ndarray:
    ok = isinstance(value, list) and all(
        isinstance(v, int | float) and not isinstance(v, bool) for v in value
    )
    if not ok or len(value) != length:
        raise DriverFileError(path, field, f"must be a list of {length} numbers")
    try:
        return np.asarray(value, dtype=np.float64)
    except OverflowError:  # an integer of hundreds of digits, beyond any float
        raise DriverFileError(path, field, "holds a number beyond float64's range") from None


def _genome(path: Path, value: Any, expected: int) -> np.ndarray:
    if not isinstance(value, dict) or set(value) != {"encoding", "size", "data"}:
        raise DriverFileError(path, "genome", "must be an object with encoding, size and data")
    if value["encoding"] != ENCODING:
        raise DriverFileError(
            path, "genome.encoding", f"must be {ENCODING!r}, got {value['encoding']!r}"
        )
    size = value["size"]
    if not isinstance(size, int) or isinstance(size, bool) or size != expected:
        raise DriverFileError(
            path, "genome.size", f"must be {expected} for this kind and options, got {size!r}"
        )
    data = value["data"]
    if not isinstance(data, str):
        raise DriverFileError(path, "genome.data", "must be a base64 string")
    try:  # line breaks and spaces (base64's output wraps at 76 columns) are read past
        raw = base64.b64decode(_BASE64_SPACE.sub("", data).encode("ascii"), validate=True)
    except (binascii.Error, UnicodeEncodeError):
        raise DriverFileError(path, "genome.data", "is not valid base64") from None
    if len(raw) != 8 * expected:
        raise DriverFileError(
            path, "genome.data", f"holds {len(raw)} bytes, expected {8 * expected}"
        )
    genome = np.frombuffer(raw, dtype="<f8").astype(np.float64)
    if not np.all(np.isfinite(genome)):
        raise DriverFileError(path, "genome.data", "holds a NaN or infinite gene")
    return genome


def load_driver(path: str | os.PathLike[str]) -> Driver:
    """Read a driver file written by :func:`save_driver`; never runs code from the file.

    Raises:
        DriverFileError: the file is missing, not a driver file, of another version, of an
            unknown kind, or inconsistent; the message names the file and the field.
    """
    source = Path(path)
    doc = _parse(source)
    unknown = sorted(set(doc) - set(_KEYS))
    if unknown:
        raise DriverFileError(source, unknown[0], "unknown key")
    missing = [k for k in _KEYS if k not in doc]
    if missing:
        raise DriverFileError(source, missing[0], "missing")
    version = doc["version"]
    if not isinstance(version, int) or isinstance(version, bool) or version != VERSION:
        raise DriverFileError(
            source, "version", f"unsupported version {version!r} (this build reads {VERSION})"
        )
    kind = doc["kind"]
    if not isinstance(kind, str) or kind not in names():
        raise DriverFileError(
            source, "kind", f"unknown kind {kind!r} (known: {', '.join(names())})"
        )
    options = doc["options"]
    if not isinstance(options, Mapping):
        raise DriverFileError(source, "options", "must be an object")
    try:
        controller = controller_from_options(kind, options)
    except (ValueError, TypeError) as err:
        raise DriverFileError(source, "options", str(err)) from None
    genome = _genome(source, doc["genome"], controller.genome_size)
    if not np.array_equal(controller.clip(genome[None])[0], genome):
        raise DriverFileError(source, "genome.data", "a gene lies outside its legal range")
    meta = doc["meta"]
    if not isinstance(meta, dict):
        raise DriverFileError(source, "meta", "must be an object")
    driver = Driver(controller, genome, meta)
    sensors = doc["sensors"]
    if not isinstance(sensors, dict) or set(sensors) != {"angles", "reaches"}:
        raise DriverFileError(source, "sensors", "must be an object with angles and reaches")
    s = controller.n_wall_sensors
    for field, actual in (("angles", driver.sensor_angles), ("reaches", driver.sensor_reaches)):
        given = _numbers(source, f"sensors.{field}", sensors[field], s)
        off = np.flatnonzero(~(np.abs(np.asarray(given) - actual) <= SENSOR_TOLERANCE))
        if off.size:
            j = int(off[0])
            raise DriverFileError(
                source, f"sensors.{field}",
                f"does not match the genome: [{j}] is {float(given[j])!r}, the genome gives "
                f"{float(actual[j])!r} (they must agree within {SENSOR_TOLERANCE:g})")
    return driver
