"""What the stages share: the tournament folder's file names, the tags of the seed sequences,
atomic JSON files, the stage log, and the tournament's tracks (:class:`TrackSet`)."""

from __future__ import annotations

import json
import sys
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

import tracks as tracks_lib
from tournaments.config import ConfigError, TournamentConfig
from tournaments.errors import UserError
from tournaments.folders import CHECKPOINT, HISTORY
from tournaments.progress import ProgressBar, write
from tournaments.race import SCRIPTED
from tracks.atomic import write_text_atomic
from tracks.files import strict_json

FloatArray = NDArray[np.float64]

#: File names in the tournament's folder.
CONFIG_FILE = "config.json"
EVALUATION_FILE = "evaluation.json"
STANDINGS_FILE = "standings.json"
STANDINGS_MD = "standings.md"
REPORT_FILE = "report.html"
SUMMARY_FILE = "summary.json"
INPUTS_FILE = "inputs.json"
DRIVERS_DIR = "drivers"
RACES_DIR = "races"
REPLAYS_DIR = "replays"
SELECTION = "selection.json"
#: Columns of an evolution's ``history.csv``.
STAGE_HISTORY_COLUMNS = ("generation", "tracks", "best", "mean", "median", "worst", "seconds")
#: The name of the evolved generalist and the baseline in standings.
GENERALIST = "generalist"
BASELINE = SCRIPTED
#: The source of the scripted baseline in an entrants' source map (it has no file).
BUILT_IN = "built-in"
#: Tags of the seed sequences ``[seed, tag, ...]``, one per kind of random draw.
TAG_STRATEGY, TAG_STARTS, TAG_SELECT, TAG_EVAL, TAG_SCHEDULE, TAG_BOOTSTRAP = range(6)


def write_json(path: Path, data: Any) -> None:
    """Write ``data`` to ``path`` as strict JSON (no NaN), atomically
    (:func:`tracks.atomic.write_text_atomic`)."""
    write_text_atomic(path, json.dumps(data, indent=1, allow_nan=False) + "\n")


def read_json(path: Path, **fields: type | tuple[type, ...]) -> Any:
    """The JSON document of one of the tournament's files; with ``fields``, an object that
    holds them, each of its type (``car_steps=int``; a bool is not an int).

    Raises:
        UserError: the file cannot be read, is not JSON (NaN, Infinity and 1e400 included), is
            nested too deeply, or lacks a field or has it of another type (damaged), naming it.
    """
    damaged = "a damaged tournament file"
    try:
        doc = strict_json(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as err:
        raise UserError(f"{path}: not readable JSON ({err.msg}, line {err.lineno}); "
                        f"{damaged}") from None
    except (OSError, UnicodeDecodeError) as err:
        reason = err.strerror if isinstance(err, OSError) and err.strerror else str(err)
        raise UserError(f"{path}: cannot be read ({reason})") from None
    except ValueError as err:  # NaN, Infinity, 1e400, a key twice, or nested too deeply
        raise UserError(f"{path}: not readable JSON ({err}); {damaged}") from None
    for key, kind in fields.items():
        if not isinstance(doc, dict) or key not in doc:
            raise UserError(f"{path}: {key}: missing; {damaged}")
        value = doc[key]
        if not isinstance(value, kind) or (isinstance(value, bool) and kind is not bool):
            raise UserError(f"{path}: {key}: {type(value).__name__} is not the type it holds; "
                            f"{damaged}")
    return doc


class Log:
    """Stage messages on stderr (or nowhere)."""

    def __init__(self, enabled: bool) -> None:
        self.enabled = enabled

    def __call__(self, text: str) -> None:
        if self.enabled:
            self.enabled = write(sys.stderr, f"tournament: {text}\n")

    def warning(self, text: str) -> None:
        """A line that is its own message (``racearena tournament: warning: ...``), written
        with or without progress: ``--quiet`` silences progress, not warnings."""
        write(sys.stderr, f"{text}\n")

    def bar(self, total: int, label: str) -> ProgressBar | None:
        return ProgressBar(total, label=label) if self.enabled else None


def drivers_alike(evaluation: Mapping[str, Any] | None) -> list[str]:
    """The generalist and the specialists whose final selection kept it (they drive alike),
    from an ``evaluation.json``'s ``unchanged_specialists``; the generalist alone without
    one."""
    kept = (evaluation or {}).get("unchanged_specialists", [])
    return [GENERALIST, *(f"specialist-{t}" for t in kept)]


def saved_drivers_note(sources: Mapping[str, str],
                       code: Callable[[str], str] = lambda name: f"`{name}`") -> str | None:
    """What the saved drivers of ``races.drivers`` race as, from an entrants' source map
    (``standings.json``'s ``drivers``: name -> file), or None when none raced:
    ``"Saved drivers: `best`: /runs/e1/best.json; `best#2`: /runs/e2/best.json"`` (their
    names are their files' names, renamed when taken); ``code`` writes a name (Markdown code
    by default)."""
    saved = [(n, f) for n, f in sources.items()
             if f != BUILT_IN and not f.startswith(f"{DRIVERS_DIR}/")]
    if not saved:
        return None
    return "Saved drivers: " + "; ".join(f"{code(n)}: {f}" for n, f in saved)


def fixed_starts_note(names: Sequence[str]) -> str:
    """What the evaluation says of tracks without ``randomize`` ranges (non-empty ``names``)."""
    one = len(names) == 1
    return (f"{', '.join(names)} {'gives' if one else 'give'} no randomize ranges: every start "
            f"there is the pole, so {'its' if one else 'their'} trials repeat one start")


def random_starts(track: Any) -> bool:
    """Whether a :class:`tracks.Track`'s ``randomize`` ranges move a random start at all."""
    r = track.randomize
    return not (r.x[0] == r.x[1] and r.y[0] == r.y[1] and r.heading[0] == r.heading[1])


def scoring_mode(name: str) -> Any:
    """The simulation's scoring mode of a config's ``scoring``."""
    return "paper" if name == "paper" else "gates"


@dataclass(frozen=True)
class TrackSet:
    """The tournament's tracks, loaded once: config entry -> track, by name."""

    entries: tuple[str, ...]
    """Config entries (bundled names or files) of training then held-out tracks."""
    names: tuple[str, ...]
    """The tracks' own names, the keys of every output."""
    training: tuple[str, ...]
    """Names of the training tracks."""
    heldout: tuple[str, ...]
    """Names of the held-out tracks."""
    raced: tuple[str, ...]
    """Names of the tracks raced on."""
    checkpoints: Mapping[str, int]
    """Checkpoints per lap of each track."""
    start_slots: Mapping[str, int]
    """Start slots of each track."""
    fixed_starts: tuple[str, ...] = ()
    """Names of the tracks without ``randomize`` ranges, whose random starts are all the pole."""
    warnings: tuple[str, ...] = ()
    """What :func:`tracks.lint` says of the tracks, ``ENTRY: ...`` lines."""

    def entry(self, name: str) -> str:
        """The config entry (name or file) of a track."""
        return self.entries[self.names.index(name)]


def load_tracks(config: TournamentConfig, source: str = "") -> TrackSet:
    """Load and check every track of ``config``.

    Raises:
        ConfigError: a track cannot be loaded, two entries are the same track, or races name a
            track that is neither training nor held-out and cannot be loaded.
    """
    entries: list[str] = []
    names: list[str] = []
    checkpoints: dict[str, int] = {}
    slots: dict[str, int] = {}
    fixed: list[str] = []
    found: list[str] = []

    def add(entry: str, where: str) -> str:
        try:
            t = tracks_lib.load(entry)
        except tracks_lib.TrackError as err:
            raise ConfigError(source, where, str(err)) from None
        if t.name in names:
            if entries[names.index(t.name)] != entry:
                raise ConfigError(source, where, f"a second track named {t.name!r}")
            return t.name
        entries.append(entry)
        names.append(t.name)
        checkpoints[t.name] = len(t.compiled.aim_points)
        slots[t.name] = len(t.start)
        if not random_starts(t):
            fixed.append(t.name)
        found.extend(f"{entry}: {w}" for w in tracks_lib.lint(t))
        return t.name

    training = [add(e, f"tracks.training[{i}]") for i, e in enumerate(config.tracks.training)]
    heldout = [add(e, f"tracks.heldout[{i}]") for i, e in enumerate(config.tracks.heldout)]
    raced = [add(e, f"races.tracks[{i}]") for i, e in enumerate(config.race_tracks)]
    return TrackSet(tuple(entries), tuple(names), tuple(training), tuple(heldout),
                    tuple(raced), checkpoints, slots, tuple(fixed), tuple(found))


__all__ = [
    "BASELINE",
    "BUILT_IN",
    "CHECKPOINT",
    "CONFIG_FILE",
    "DRIVERS_DIR",
    "EVALUATION_FILE",
    "GENERALIST",
    "HISTORY",
    "RACES_DIR",
    "REPLAYS_DIR",
    "REPORT_FILE",
    "SELECTION",
    "STAGE_HISTORY_COLUMNS",
    "STANDINGS_FILE",
    "STANDINGS_MD",
    "SUMMARY_FILE",
    "TAG_BOOTSTRAP",
    "TAG_EVAL",
    "TAG_SCHEDULE",
    "TAG_SELECT",
    "TAG_STARTS",
    "TAG_STRATEGY",
    "FloatArray",
    "Log",
    "TrackSet",
    "drivers_alike",
    "fixed_starts_note",
    "load_tracks",
    "random_starts",
    "read_json",
    "saved_drivers_note",
    "scoring_mode",
    "write_json",
]
