"""Subcommands of ``racearena``: each module has ``register(subparsers)`` adding its parser and
setting ``func`` (``args -> exit status``) as the parser default; :func:`check_range` is
their one check of a number's bounds, :func:`check_picture` of a picture's scale;
:func:`note_first_run` says when a run will compile the kernels first, :func:`resumable` how
to continue a run that Ctrl-C stops."""

from __future__ import annotations

import argparse
import math
import shlex
import sys
from pathlib import Path
from typing import Any

from tournaments.errors import UserError


def path_arg(text: str) -> Path:
    """A path given on the command line (argparse's ``type``): an empty one is refused, where
    ``Path("")`` would mean the current folder."""
    if not text:
        raise argparse.ArgumentTypeError("an empty path; name a file or folder")
    return Path(text)


def check_range(command: str, option: str, value: float | None, low: float,
                high: float = math.inf) -> None:
    """Refuse ``--option value`` outside ``[low, high]`` (NaN too) in one line; None passes
    (the option was not given).

    Raises:
        UserError: ``racearena COMMAND: --OPTION must be LOW..HIGH, got VALUE``.
    """
    if value is None or low <= value <= high:
        return
    span = f">= {shown(low)}" if high == math.inf else f"{shown(low)}..{shown(high)}"
    raise UserError(f"racearena {command}: --{option} must be {span}, got {shown(value)}")


def check_picture(command: str, option: str, track: Any, scale: float, label: str = "",
                  titled: bool = False) -> None:
    """Refuse, before any racing or drawing, a ``--option scale`` whose pictures of ``track``
    (with ``titled``, :func:`tracks.render.render_track`'s, title band included) would be too
    large or too small (:func:`tracks.render.picture_problem`); ``label`` (the track as the
    user gave it) goes before the option in the message when given.

    Raises:
        UserError: ``racearena COMMAND: [LABEL: ]--OPTION S gives a picture of ...``.
    """
    from tracks.render import picture_problem

    problem = picture_problem(track, scale, titled=titled)
    if problem is not None:
        where = f"{label}: " if label else ""
        raise UserError(f"racearena {command}: {where}--{option} {scale:g} {problem}")


def track_warnings(command: str, entry: str, track: Any, random_start: bool) -> list[str]:
    """``racearena COMMAND: warning: ENTRY: ...`` lines about a track as given (``entry``):
    what ``racearena tracks validate`` warns of it (:func:`tracks.lint`), and, where the run
    asks for random starts (``random_start``), that the track gives no ranges to draw them
    from (a race's cars then start on their grid slots exactly, a time trial's on the
    pole)."""
    from tournaments.stages.common import fixed_starts_note, random_starts
    from tracks.lint import lint

    found = [f"{entry}: {w}" for w in lint(track)]
    if random_start and not random_starts(track):
        note = (f"{track.name} gives no randomize ranges: random starts there are its grid "
                "slots exactly" if command == "race" else fixed_starts_note([track.name]))
        found.append(f"{entry}: {note}")
    return [f"racearena {command}: warning: {w}" for w in found]


def failed_path(err: OSError, default: Path) -> Path:
    """The file an :class:`OSError` of writing names (the target of a rename first: a folder
    in a file's place), a temporary file as the file it stands for; else ``default``."""
    from tracks.atomic import target_of

    named = [f for f in (err.filename2, err.filename) if isinstance(f, str)]
    return target_of(named[0]) if named else default


def shown(value: float) -> str:
    """A number as a message shows it: as short as ``%g`` where that is the value itself, else
    in full (``2000.0001``, which ``%g`` shows as the 2000 it lies beyond:
    :func:`tracks.geometry.exact_number`), or "a very large number" past 30 characters."""
    from tracks.geometry import exact_number

    text = exact_number(value) if isinstance(value, float) else str(value)
    return text if len(text) <= 30 else "a very large number"


def check_resume_out(command: str, out: Path | None, folder: Path) -> None:
    """``--out`` with ``--resume DIR`` may only name DIR (the folder a resumed run writes).

    Raises:
        UserError: ``racearena COMMAND: --out OUT is not the --resume folder DIR; a resumed
            run writes into DIR (give --out DIR or leave it out)``.
    """
    if out is not None and out.resolve() != folder.resolve():
        raise UserError(f"racearena {command}: --out {out} is not the --resume folder "
                        f"{folder}; a resumed run writes into {folder} (give --out {folder} "
                        "or leave it out)")


def note_first_run(command: str, *kernels: str, quiet: bool = False) -> None:
    """Tell, on stderr, that this run compiles the kernels ``kernels`` of
    :mod:`arena.kernels` first (``racearena COMMAND: compiling ...``), where they are not in
    numba's cache; nothing with ``quiet``."""
    from tournaments.warmup import first_run_note

    note = None if quiet else first_run_note(*kernels)
    if note is not None:
        print(f"racearena {command}: {note}", file=sys.stderr, flush=True)


#: ``(how to continue, the file that must exist for it to)`` of the run in progress.
_resume: tuple[str, Path] | None = None


def resumable(how: str, marker: Path) -> None:
    """Record how the long run starting now continues after Ctrl-C (``racearena evolve --resume
    DIR``), which :func:`resume_hint` gives once ``marker`` (its first checkpoint) exists."""
    global _resume
    _resume = (how, marker)


def forget_resumable() -> None:
    """No run in progress (each command line starts so)."""
    global _resume
    _resume = None


def resume_hint() -> str | None:
    """How to continue the interrupted run, or None (none recorded, or stopped before it had
    anything to continue from)."""
    if _resume is None or not _resume[1].exists():
        return None
    return _resume[0]


def quoted(path: Path) -> str:
    """``path`` as a shell, then the command's options, read it back (``./-run`` for a name
    that starts with '-', which would read as an option)."""
    text = str(path)
    return shlex.quote(f"./{text}" if text.startswith("-") else text)
