"""Atomic file writes: a reader (or an interrupted run) never sees half a file."""

from __future__ import annotations

import os
import re
import shutil
import stat
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any

#: The names of the temporary files written here (``.NAME.XXXXXXXX.tmp``, or
#: ``.NAME.XXXXXXXX.tmp.png`` with ``keep_suffix``), left behind only by a process killed while
#: writing.
LEFTOVER = re.compile(r"\.(?P<target>.+)\.[a-z0-9_]{8}\.tmp(\.[^.]+)?")


def target_of(path: str | os.PathLike[str]) -> Path:
    """The file a temporary file of this module's stands for (``out/.config.json.1vouyxy6.tmp``
    -> ``out/config.json``); any other path as it is."""
    p = Path(path)
    found = LEFTOVER.fullmatch(p.name)
    return p.with_name(found["target"]) if found else p


def _new_file_mode() -> int:
    """The mode ``open`` gives a new file: 0o666 less the process's umask (a temporary file
    is created 0o600)."""
    umask = os.umask(0o022)
    os.umask(umask)
    return 0o666 & ~umask


def write_atomic(
    path: str | os.PathLike[str], write: Callable[[IO[Any]], object], *, binary: bool = False
) -> Path:
    """Call ``write(file)`` on a temporary file beside ``path``, then move it onto ``path``.

    The folder is created if needed; the file gets the mode a plain ``open`` would give it;
    on any failure the temporary file is removed and ``path`` is left as it was.
    """

    def fill(tmp: Path) -> None:
        if binary:
            with open(tmp, "wb") as fb:
                write(fb)
        else:
            with open(tmp, "w", encoding="utf-8") as ft:
                write(ft)

    return write_atomic_path(path, fill)


def write_atomic_path(
    path: str | os.PathLike[str], fill: Callable[[Path], object], *, keep_suffix: bool = False
) -> Path:
    """Call ``fill(tmp)`` with the path of an empty temporary file beside ``path`` (for
    writers that open their file by name, such as ffmpeg), then move it onto ``path``.

    Args:
        path: the file to write.
        fill: writes the whole file at the path it is given.
        keep_suffix: end the temporary file's name in the suffix of ``path`` too (``.tmp.png``),
            for writers that pick the format by the name's suffix.

    The folder is created if needed; the file gets the mode a plain ``open`` would give it;
    on any failure the temporary file is removed and ``path`` is left as it was. A device
    (``/dev/null``, a terminal) is written through, not replaced by a file: the temporary file
    is then made in the system's temporary folder and copied to it whole.
    """
    target = Path(path)
    suffix = f".tmp{target.suffix}" if keep_suffix else ".tmp"
    if is_device(target):
        return _write_through(target, fill, suffix)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=suffix, dir=target.parent)
    try:
        try:
            if hasattr(os, "fchmod"):  # as any other file the run writes
                os.fchmod(fd, _new_file_mode())
        finally:
            os.close(fd)
        if not hasattr(os, "fchmod"):  # Windows before Python 3.13
            os.chmod(tmp, _new_file_mode())
        fill(Path(tmp))
        os.replace(tmp, target)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return target


def is_device(path: Path) -> bool:
    """Whether ``path`` names a character or block device (``/dev/null``, a terminal)."""
    try:
        mode = path.stat().st_mode
    except OSError:
        return False
    return stat.S_ISCHR(mode) or stat.S_ISBLK(mode)


def _write_through(target: Path, fill: Callable[[Path], object], suffix: str) -> Path:
    """:func:`write_atomic_path` for a device: filled in full first, then copied to it."""
    fd, tmp = tempfile.mkstemp(suffix=suffix)
    os.close(fd)
    try:
        fill(Path(tmp))
        with open(tmp, "rb") as source, open(target, "wb") as device:
            shutil.copyfileobj(source, device)
    finally:
        Path(tmp).unlink(missing_ok=True)
    return target


def write_text_atomic(path: str | os.PathLike[str], text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    return write_atomic(path, lambda f: f.write(text))
