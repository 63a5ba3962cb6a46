"""Output folders of long runs (evolve, tournament, reproduce): a new run starts only in a
new or empty folder, and one process at a time writes to a folder.

The lock is an advisory ``flock`` on the folder itself (no lock file is left behind); the
system drops it when the process ends, however it ends. Where ``fcntl`` is missing (Windows)
runs are not locked.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from tournaments.errors import UserError
from tracks.atomic import LEFTOVER

CHECKPOINT = "checkpoint.npz"
"""An evolution's checkpoint in its folder (evolve's run folder, a tournament stage's)."""
HISTORY = "history.csv"
"""An evolution's per-generation figures in its folder."""

try:
    import fcntl
except ImportError:  # pragma: no cover - not on POSIX
    fcntl = None  # type: ignore[assignment]


def leftovers(folder: Path) -> list[Path]:
    """The temporary files of interrupted atomic writes in ``folder`` and below."""
    if not folder.is_dir():
        return []
    return sorted(p for p in folder.rglob(".*.tmp*") if LEFTOVER.fullmatch(p.name))


def _out(python: bool) -> str:
    """What the messages call the run's folder: the command line's ``--out``, or the folder
    argument of a Python call."""
    return "output folder" if python else "--out"


def _refuse_a_file(folder: Path, python: bool = False) -> None:
    if folder.exists() and not folder.is_dir():
        raise UserError(f"{folder}: not a folder; choose another {_out(python)}")


def _busy(folder: Path, python: bool) -> UserError:
    return UserError(f"{folder}: another racearena process is writing to this folder; wait for "
                     f"it to end or choose another {_out(python)}")


def _locked_elsewhere(folder: Path) -> bool:
    """Another process holds ``folder``'s lock (never true where runs are not locked)."""
    if fcntl is None or not folder.is_dir():  # pragma: no cover - not on POSIX
        return False
    fd = os.open(folder, os.O_RDONLY)
    try:  # a shared lock, so that two processes probing at once do not see each other
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
    except BlockingIOError:
        return True
    finally:
        os.close(fd)
    return False


def check_new(folder: Path, marker: str, what: str, *, python: bool = False,
              held_lock: bool = False) -> None:
    """Refuse to start a new run in ``folder`` unless it is missing or empty (leftovers of
    interrupted writes aside).

    Args:
        folder: the run's folder.
        marker: the file that shows the folder holds a run of this kind (``checkpoint.npz``).
        what: the run's kind, for the messages (``"run"``, ``"tournament"``).
        python: word the messages for a Python call (``resume=True``, the output folder)
            instead of the command line (``--resume DIR``, ``--out``).
        held_lock: the caller holds the folder's lock (:func:`exclusive`); without it, a run
            that another process is writing is refused as busy, not as one to continue.

    Raises:
        UserError: ``folder`` is a file, or it holds such a run (continue it with
            ``--resume``, or another process is writing it), or other files, which a new run
            would overwrite or mix with its own.
    """
    _refuse_a_file(folder, python)
    out = _out(python)
    if (folder / marker).exists() and not held_lock and _locked_elsewhere(folder):
        raise _busy(folder, python)  # its run is not one to continue yet
    if (folder / marker).exists():
        resume = "resume=True" if python else f"--resume {folder}"
        raise UserError(f"{folder}: already holds a {what}; continue it with {resume} or "
                        f"choose another {out}")
    if folder.is_dir() and any(not LEFTOVER.fullmatch(p.name) for p in folder.iterdir()):
        raise UserError(f"{folder}: not empty, and holds no {what}; a new {what} needs a new "
                        f"or empty {out}")


@contextmanager
def exclusive(
    folder: Path, new: tuple[str, str] | None = None, *, python: bool = False
) -> Iterator[None]:
    """Hold the lock of ``folder`` (created if missing) while the block runs; once the folder
    is locked (and, for a new run, checked again) the leftovers of interrupted writes there
    are removed.

    Args:
        folder: the run's folder.
        new: for a new run, the ``(marker, what)`` of :func:`check_new`: checked before the
            folder is created and again under the lock (another process may have started a
            run there in between).
        python: word the messages for a Python call (:func:`check_new`).

    Raises:
        UserError: ``folder`` is a file, another process holds it (a run is writing there),
            or :func:`check_new`'s.
    """
    if new is not None:
        check_new(folder, *new, python=python)
    else:
        _refuse_a_file(folder, python)
    folder.mkdir(parents=True, exist_ok=True)
    if fcntl is None:  # pragma: no cover - not on POSIX
        yield
        return
    fd = os.open(folder, os.O_RDONLY)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise _busy(folder, python) from None
        if new is not None:
            check_new(folder, *new, python=python, held_lock=True)
        for path in leftovers(folder):
            path.unlink(missing_ok=True)
        yield
    finally:
        os.close(fd)  # closing the last descriptor drops the lock
