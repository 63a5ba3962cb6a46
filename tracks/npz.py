"""Reading ``.npz`` archives without trusting them (replays and checkpoints that others made,
the compiled-track cache): no pickle, every member's declared size checked against what the
archive holds before any memory is taken, and every way a damaged archive fails turned into
one :class:`ValueError`."""

from __future__ import annotations

import math
import os
import zipfile
import zlib
from typing import Any

import numpy as np
from numpy.lib import format as npy
from numpy.typing import NDArray

from tracks.files import check_regular

_MAX_RATIO = 1100
"""More than deflate's largest ratio (about 1032): a member that declares more bytes than its
compressed data can give is damaged (or a zip bomb)."""
_SLACK = 1 << 16
"""Bytes allowed beyond the ratio (headers of tiny members)."""


def _header(f: Any, name: str) -> tuple[tuple[int, ...], np.dtype[Any]]:
    """The shape and dtype a member's ``.npy`` header declares."""
    version = npy.read_magic(f)
    if version == (1, 0):
        shape, _, dtype = npy.read_array_header_1_0(f)
    elif version == (2, 0):
        shape, _, dtype = npy.read_array_header_2_0(f)
    else:
        raise ValueError(f"member {name}: .npy version {version[0]}.{version[1]} is not read")
    return shape, dtype


def read_npz(
    path: str | os.PathLike[str], *, max_bytes: int | None = None
) -> dict[str, NDArray[Any]]:
    """Every array of the archive ``path``, by name (``"states"`` for ``states.npy``).

    Args:
        path: the archive.
        max_bytes: the most bytes all arrays together may hold (None: no limit beyond the
            archive's own sizes).

    Raises:
        tracks.files.UnreadableFileError: no such file, or not a regular file (a pipe would
            be waited on for ever).
        OSError: the file cannot be opened.
        ValueError: not an ``.npz`` archive, a damaged one, a member that is not an array
            or holds Python objects, or arrays larger than ``max_bytes`` (one line).
    """
    check_regular(path, "npz archive")
    arrays: dict[str, NDArray[Any]] = {}
    try:
        with zipfile.ZipFile(path) as archive:
            members = archive.infolist()
            total = 0
            for info in members:
                name = info.filename
                if not name.endswith(".npy"):
                    raise ValueError(f"member {name!r} is not an array")
                if info.file_size > _MAX_RATIO * info.compress_size + _SLACK:
                    raise ValueError(f"member {name} is damaged: {info.file_size} bytes cannot "
                                     f"come from {info.compress_size} compressed ones")
                with archive.open(info) as f:
                    shape, dtype = _header(f, name)
                if dtype.hasobject:
                    raise ValueError(f"member {name} holds Python objects (pickles)")
                size = math.prod(shape) * dtype.itemsize
                if size > info.file_size:
                    raise ValueError(f"member {name} is damaged: it declares {size} bytes of "
                                     f"data but holds {info.file_size}")
                total += size
                if max_bytes is not None and total > max_bytes:
                    raise ValueError(f"its arrays hold more than {max_bytes} bytes")
            for info in members:
                with archive.open(info) as f:
                    arrays[info.filename[:-4]] = npy.read_array(f, allow_pickle=False)
    except (zipfile.BadZipFile, EOFError, zlib.error, NotImplementedError, RuntimeError,
            OverflowError, MemoryError):
        # RuntimeError: an encrypted member; NotImplementedError: an unknown compression;
        # OverflowError: a dimension beyond int64 (of an empty array, which passes the sizes)
        raise ValueError("not an .npz archive, or a damaged one") from None
    except ValueError as err:  # a bad .npy header or short data, as numpy words it
        raise ValueError(" ".join(str(err).split())) from None
    return arrays
