"""Reading a file that a user names (a track, a driver, a tournament config): one regular
file, capped in size, or one line that says why not; and JSON read strictly."""

from __future__ import annotations

import json
import math
import os
import stat
from typing import Any

from tracks.schema import short_repr


class UnreadableFileError(ValueError):
    """The file cannot be read; the message is the reason, one line, without the path."""


def check_regular(path: str | os.PathLike[str], what: str) -> None:
    """Refuse anything but an existing regular file (reading a pipe or a device may never end).

    Args:
        path: the file.
        what: what the file should be, for the messages (``"track file"``).

    Raises:
        UnreadableFileError: no such file, a directory, a pipe, a device, or an OS error.
    """
    try:
        mode = os.stat(path).st_mode
    except UnicodeEncodeError:  # a lone surrogate that no file name can hold
        raise UnreadableFileError("not a file name: it holds a character that no file name "
                                  "can (a lone surrogate)") from None
    except ValueError:  # else the only one os.stat raises: a NUL character in the name
        raise UnreadableFileError("not a file name: it holds a NUL character") from None
    except FileNotFoundError:
        raise UnreadableFileError("no such file") from None
    except OSError as err:
        raise UnreadableFileError(f"cannot read the file ({err.strerror or err})") from None
    if stat.S_ISDIR(mode):
        raise UnreadableFileError(f"is a directory, not a {what}")
    if stat.S_ISFIFO(mode):  # opening one waits for a writer, for ever
        raise UnreadableFileError(f"is a named pipe, not a regular file (a {what})")
    if not stat.S_ISREG(mode):
        raise UnreadableFileError(f"is a device or a socket, not a regular file (a {what})")


def read_limited(path: str | os.PathLike[str], what: str, max_bytes: int) -> bytes:
    """The bytes of the regular file ``path``, at most ``max_bytes`` of them.

    Args:
        path: the file.
        what: what the file should be, for the messages (``"track file"``).
        max_bytes: the largest size read, bytes.

    Raises:
        UnreadableFileError: no such file, a directory, a pipe or a device (reading one may
            never end), an OS error, or a file larger than ``max_bytes``.
    """
    check_regular(path, what)
    try:
        with open(path, "rb") as f:
            raw = f.read(max_bytes + 1)
    except OSError as err:
        raise UnreadableFileError(f"cannot read the file ({err.strerror or err})") from None
    if len(raw) > max_bytes:
        raise UnreadableFileError(f"the file is larger than {max_bytes} bytes")
    return raw


def _no_constant(name: str) -> Any:
    raise ValueError(f"{name} is not a number JSON allows")


def _finite(text: str) -> float:
    value = float(text)
    if not math.isfinite(value):
        raise ValueError(f"{text} is beyond float64's range")
    return value


#: The most digits of an integer in a JSON file (Python's own limit on converting text).
MAX_INT_DIGITS = 4300


def _integer(text: str) -> int:
    digits = len(text.lstrip("-"))
    if digits > MAX_INT_DIGITS:
        raise ValueError(f"an integer of {digits} digits (at most {MAX_INT_DIGITS})")
    return int(text)


def _unique_keys(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in pairs:
        if key in out:
            raise ValueError(f"duplicate key {short_repr(key)}")
        out[key] = value
    return out


def strict_json(text: str) -> Any:
    """The JSON document ``text``, strictly: no ``NaN`` or ``Infinity``, no number beyond
    float64 (``1e400``), no integer of more than :data:`MAX_INT_DIGITS` digits, no key twice
    in an object.

    Raises:
        ValueError: the text is not such JSON (:class:`json.JSONDecodeError` for bad syntax,
            with its position), or is nested too deeply; one line.
    """
    try:
        return json.loads(text, parse_constant=_no_constant, parse_float=_finite,
                          parse_int=_integer, object_pairs_hook=_unique_keys)
    except RecursionError:
        raise ValueError("nested too deeply") from None


#: Written into every animation racearena makes (a GIF comment, an HTML page's generator, an
#: MP4's comment), so that a later one replaces it and nothing else.
ANIMATION_MARK = b"racearena animation"
#: Written into every PNG picture racearena draws (its Software text), for the same reason.
PICTURE_MARK = b"racearena picture"
#: Bytes read from each end of a file to find a mark (an MP4 keeps its metadata at its end).
_MARK_WINDOW = 1 << 16


def holds_mark(path: str | os.PathLike[str], mark: bytes) -> bool:
    """Whether the regular file ``path`` holds ``mark`` in its first or last 64 KiB (a file
    racearena wrote, and may write again)."""
    try:
        if not stat.S_ISREG(os.stat(path).st_mode):  # opening a named pipe would wait
            return False
        with open(path, "rb") as f:
            head = f.read(_MARK_WINDOW)
            size = os.fstat(f.fileno()).st_size
            f.seek(max(size - _MARK_WINDOW, 0))
            tail = f.read(_MARK_WINDOW)
    except OSError:
        return False
    return mark in head or mark in tail
