"""Compiled tracks kept on disk, so that a new process reads a track's arrays instead of
compiling them again.

Compiling a track (its distance grids, race line and track positions) takes 0.1 to 0.6 s and
needs scipy; reading it back takes about 10 ms. An entry is one ``.npz`` file (compressed,
about 0.5 MB for an 800 x 600 track) named by the SHA-256 of:

* the track's document (:func:`tracks.io.dump`, every field the compiler reads), and
* the compiler itself: the source of every module of this package and the versions of the
  libraries and interpreter it computes with (:func:`code_version`),

so an edited track or compiler, or an upgraded numpy, scipy, shapely or numba, finds no entry
and compiles afresh. The entry holds its document too, which must match on reading. Entries
are written atomically (a reader never sees half a file), read by :func:`tracks.npz.read_npz`
(reading one runs no code), and checked field by field against :class:`CompiledTrack`'s
dtypes and shapes; anything unreadable or unexpected is compiled again and written over. The
least recently used entries are removed once the folder holds more than :data:`MAX_BYTES`.

The folder is ``$RACEARENA_CACHE_DIR/tracks`` when that is set (``off`` turns the cache
off), else ``$XDG_CACHE_HOME/racearena/tracks``, else ``~/.cache/racearena/tracks``. A cache
that cannot be written (a read-only home, a full disk) is passed over: the track is compiled
as if there were none.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import importlib.metadata
import os
import platform
import sys
from pathlib import Path
from typing import IO, Any

import numpy as np

from tracks.atomic import write_atomic
from tracks.compiled import CompiledTrack
from tracks.npz import read_npz

#: The environment variable naming the cache's parent folder (``off``: no cache).
ENV = "RACEARENA_CACHE_DIR"
#: The cache's size above which the least recently used entries are removed, bytes.
MAX_BYTES = 64 * 2**20
#: Bumped when the layout of an entry changes.
ENTRY_FORMAT = 1

#: Each array field of a compiled track: its dtype and number of dimensions.
_ARRAYS: dict[str, tuple[np.dtype[Any], int]] = {
    "wall_mask": (np.dtype(np.bool_), 2),
    "sdf": (np.dtype(np.float32), 2),
    "segments": (np.dtype(np.float64), 2),
    "aim_points": (np.dtype(np.float64), 2),
    "gates": (np.dtype(np.float64), 3),
    "reference_line": (np.dtype(np.float64), 2),
    "reference_arc": (np.dtype(np.float64), 1),
    "checkpoint_arc": (np.dtype(np.float64), 1),
    "track_position": (np.dtype(np.float32), 2),
    "track_position_alt": (np.dtype(np.float32), 3),
    "start_poses": (np.dtype(np.float64), 2),
    "start_arc": (np.dtype(np.float64), 1),
    "randomize": (np.dtype(np.float64), 2),
}
#: The grids, each (H, W).
_GRIDS = ("wall_mask", "sdf", "track_position")
_DOCUMENT = "_document"
_FORMAT = "_format"


def _field_kinds() -> dict[str, str]:
    """Each field of :class:`CompiledTrack`: ``"str"``, ``"float"`` or ``"array"``."""
    kinds = {}
    for f in dataclasses.fields(CompiledTrack):
        kind = f.type if isinstance(f.type, str) else getattr(f.type, "__name__", "")
        kinds[f.name] = "array" if f.name in _ARRAYS else kind
    return kinds


_KINDS = _field_kinds()
if set(_KINDS.values()) != {"str", "float", "array"}:
    raise ImportError(f"tracks.cache: unexpected CompiledTrack field types {_KINDS}")


def folder() -> Path | None:
    """The folder of the cache's entries, or None when ``RACEARENA_CACHE_DIR=off`` (or no
    folder is named and the user has no home folder)."""
    value = os.environ.get(ENV)
    if value:
        if value.strip().lower() == "off":
            return None
        return Path(value).expanduser() / "tracks"
    base = os.environ.get("XDG_CACHE_HOME")
    if not base:
        try:
            base = str(Path.home() / ".cache")
        except (RuntimeError, KeyError):  # no home folder to be found: no cache
            return None
    return Path(base) / "racearena" / "tracks"


@functools.cache
def code_version() -> str:
    """A digest of what a compiled track depends on besides its document: the source of every
    module of the ``tracks`` package, and the versions of Python, numpy, scipy, shapely (and
    its GEOS) and numba, and the machine's architecture."""
    import shapely

    digest = hashlib.sha256(f"entry format {ENTRY_FORMAT}\n".encode())
    for module in sorted(Path(__file__).parent.glob("*.py")):
        digest.update(module.name.encode() + b"\n" + module.read_bytes())
    versions = [sys.version, platform.machine(), np.__version__, shapely.__version__,
                shapely.geos_version_string]
    for name in ("scipy", "numba"):
        try:
            versions.append(f"{name} {importlib.metadata.version(name)}")
        except importlib.metadata.PackageNotFoundError:
            versions.append(f"{name} none")
    digest.update("\n".join(versions).encode())
    return digest.hexdigest()


def _path(document: str) -> Path | None:
    where = folder()
    if where is None:
        return None
    key = hashlib.sha256((code_version() + "\n" + document).encode()).hexdigest()
    return where / f"{key}.npz"


def load(document: str) -> CompiledTrack | None:
    """The compiled track stored for this document (:func:`tracks.io.dump`), or None when there
    is none, or it cannot be read, or it is not what :func:`store` writes."""
    path = _path(document)
    if path is None or not path.is_file():
        return None
    try:
        stored = read_npz(path)
    except (OSError, ValueError):  # UnreadableFileError too: removed meanwhile
        return None
    compiled = _rebuild(stored, document)
    if compiled is not None:
        try:
            os.utime(path)  # most recently used
        except OSError:
            pass
    return compiled


def _rebuild(stored: dict[str, np.ndarray], document: str) -> CompiledTrack | None:
    """The compiled track from an entry's arrays, or None if any of them is not as written."""
    if set(stored) != set(_KINDS) | {_DOCUMENT, _FORMAT}:
        return None
    if stored[_FORMAT].shape != () or int(stored[_FORMAT]) != ENTRY_FORMAT:
        return None
    if stored[_DOCUMENT].dtype.kind != "U" or str(stored[_DOCUMENT][()]) != document:
        return None
    fields: dict[str, Any] = {}
    for name, kind in _KINDS.items():
        value = stored[name]
        if kind == "array":
            dtype, ndim = _ARRAYS[name]
            if value.dtype != dtype or value.ndim != ndim:
                return None
            value.setflags(write=False)
            fields[name] = value
        elif value.shape != ():
            return None
        elif kind == "str" and value.dtype.kind == "U":
            fields[name] = str(value[()])
        elif kind == "float" and value.dtype == np.float64:
            fields[name] = float(value[()])
        else:
            return None
    if len({fields[g].shape for g in _GRIDS}) != 1:
        return None
    if fields["track_position_alt"].shape[1:] != fields["track_position"].shape:
        return None
    return CompiledTrack(**fields)


def store(document: str, compiled: CompiledTrack) -> None:
    """Keep a compiled track for its document, then trim the cache to :data:`MAX_BYTES`; a
    cache that cannot be written is passed over."""
    path = _path(document)
    if path is None:
        return
    arrays: dict[str, Any] = {
        f.name: np.asarray(getattr(compiled, f.name)) for f in dataclasses.fields(compiled)
    }
    arrays[_DOCUMENT] = np.asarray(document)
    arrays[_FORMAT] = np.asarray(ENTRY_FORMAT)

    def write(file: IO[Any]) -> None:
        np.savez_compressed(file, **arrays)

    try:
        write_atomic(path, write, binary=True)
        _trim(path.parent, keep=path)
    except OSError:
        pass


def _trim(where: Path, keep: Path) -> None:
    """Remove the least recently used entries until the folder holds at most MAX_BYTES (the
    entry just written stays, whatever its size)."""
    entries = []
    for entry in where.glob("*.npz"):
        try:
            stat = entry.stat()
        except OSError:  # removed meanwhile by another process
            continue
        entries.append((stat.st_mtime, stat.st_size, entry))
    total = sum(size for _, size, _ in entries)
    for _, size, entry in sorted(entries):
        if total <= MAX_BYTES:
            break
        if entry == keep:
            continue
        try:
            entry.unlink()
        except OSError:
            continue
        total -= size
