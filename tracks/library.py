"""The bundled tracks (``tracks/data/*.yaml``), by name, and loading by name or path."""

from __future__ import annotations

import functools
from importlib import resources
from pathlib import Path

from tracks import io
from tracks.schema import Track, TrackError, closest

_SUFFIX = ".yaml"


def _data() -> resources.abc.Traversable:
    return resources.files("tracks") / "data"


@functools.cache
def names() -> tuple[str, ...]:
    """Names of the bundled tracks, sorted."""
    return tuple(
        sorted(
            f.name[: -len(_SUFFIX)]
            for f in _data().iterdir()
            if f.is_file() and f.name.endswith(_SUFFIX)
        )
    )


@functools.cache
def bundled(name: str) -> Track:
    """A bundled track by name (parsed once per process, compiled once per machine: see
    :mod:`tracks.cache`; tracks are immutable).

    Raises:
        TrackError: no bundled track has that name.
    """
    if name not in names():
        close = closest(name, names(), cutoff=0.5)
        hint = f"did you mean {close!r}?" if close else "see `racearena tracks list`"
        raise TrackError(name, "", f"no bundled track or track file of that name; {hint}")
    text = (_data() / f"{name}{_SUFFIX}").read_text(encoding="utf-8")
    return io.parse(text, source=f"{name}{_SUFFIX}")


def load(name_or_path: str | Path) -> Track:
    """A bundled track by name, or a track file by path.

    A string that contains a path separator, ends in ``.yaml`` / ``.yml``, or names an existing
    path and no bundled track is read as a path; anything else is a bundled name. A bundled
    name wins over a file of the same name in the working folder, so ``"classic"`` means the
    same track wherever it is run; write ``"./classic"`` for the file.

    Raises:
        TrackError: the track cannot be found or is not valid.
    """
    if isinstance(name_or_path, Path):
        return io.read_file(name_or_path)
    if not isinstance(name_or_path, str):
        raise TrackError(
            repr(name_or_path), "", "expected a bundled track name or the path of a track file"
        )
    if names_a_file(name_or_path):
        return io.read_file(name_or_path)
    return bundled(name_or_path)


def names_a_file(text: str) -> bool:
    """Whether :func:`load` reads ``text`` as the path of a track file (not a bundled name):
    it contains a path separator, ends in ``.yaml`` / ``.yml``, or names something that exists
    (a file, or a folder that the reader then names as such) and no bundled track."""
    if any(sep in text for sep in ("/", "\\")) or text.endswith((".yaml", ".yml")):
        return True
    if text in names():
        return False
    try:
        return Path(text).exists()
    except (OSError, ValueError):  # too long a name, or a NUL in it: the reader says so
        return True
