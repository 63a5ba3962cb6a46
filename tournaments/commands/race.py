"""``racearena race``: a race of saved drivers on one track, with a replay and a GIF."""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from tournaments.commands import (
    check_picture,
    check_range,
    note_first_run,
    path_arg,
    shown,
    track_warnings,
)
from tournaments.config import MAX_RACE_STEPS
from tournaments.errors import UserError
from tournaments.wording import plural
from tracks.files import ANIMATION_MARK

if TYPE_CHECKING:
    from tournaments.race import Race

#: Suffixes of the animations :meth:`arena.replay.Replay.save_video` writes.
ANIMATION_SUFFIXES = (".gif", ".html", ".htm", ".mp4")
#: Seconds a race runs before its progress shows on stderr (a short race prints none).
PROGRESS_AFTER = 1.0
#: Seconds between updates of the progress.
PROGRESS_EVERY = 0.25
#: Defaults of the animation options (``--gif-every``/``--gif-scale``, ``replay --every/--scale``).
DEFAULT_EVERY, DEFAULT_SCALE = 2, 1.5


def register(subparsers: Any) -> None:
    """Add ``race`` to the ``racearena`` parser."""
    p = subparsers.add_parser(
        "race",
        help="race saved drivers against each other",
        description="Race saved drivers on one track with collisions on. Cars start on the "
        "grid in the order the drivers are given (the first on pole); the race ends when "
        "every car has finished or after --steps steps. 'scripted' names the built-in "
        "scripted baseline.",
    )
    p.add_argument("--track", required=True, metavar="NAME|FILE",
                   help="a bundled track name or a track file")
    p.add_argument("--drivers", required=True, nargs="+", metavar="FILE",
                   help="driver files (or 'scripted'), in grid order")
    p.add_argument("--laps", type=int,
                   help="race length in laps (default: the track's; 0: no finish line, the "
                        "race runs to the step limit)")
    p.add_argument("--steps", type=int,
                   help="step limit (default: 600 a lap, and 600 with --laps 0)")
    p.add_argument("--start", choices=("fixed", "random"), default="fixed",
                   help="on the grid slots, or moved within the track's randomize ranges")
    p.add_argument("--scoring", choices=("gates", "paper"),
                   help="progress along the track (gates, the default) or the paper's aim "
                        "points; the aim sensor points at the next aim point of the scoring, "
                        "so a driver evolved with paper (evolve's default on classic) races "
                        "as evolved with --scoring paper")
    p.add_argument("--seed", type=int, default=0, help="seed of random starts (default 0)")
    p.add_argument("--json", action="store_true", help="print the results as JSON")
    p.add_argument("--record", type=path_arg, metavar="REPLAY",
                   help="write a replay file (.npz) of the race")
    p.add_argument("--gif", type=path_arg, metavar="OUT",
                   help="write an animation of the race (.gif; .html, a page that plays it; "
                        ".mp4 with imageio-ffmpeg)")
    p.add_argument("--gif-every", type=int, metavar="K",
                   help=f"draw every K-th step in the animation (default {DEFAULT_EVERY}; "
                        "with --gif only)")
    p.add_argument("--gif-scale", type=float, metavar="S",
                   help=f"pixels per track unit of the animation (default {DEFAULT_SCALE}; "
                        "with --gif only)")
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")
    p.set_defaults(func=race)


def animation_options(command: str, every: tuple[str, int | None],
                      scale: tuple[str, float | None], needs: str | None) -> tuple[int, float]:
    """The ``every`` and ``scale`` of an animation, each given as ``(option, value or None)``;
    ``needs`` is the option that writes the animation when it is missing (None when given).

    Raises:
        UserError: an option given without ``needs``, ``every`` below 1 or ``scale`` outside
            (0, 8], naming only that option and its value.
    """
    for option, value in (every, scale):
        if value is not None and needs is not None:
            raise UserError(f"racearena {command}: --{option} applies only with --{needs}")
    (every_option, k), (scale_option, s) = every, scale
    check_range(command, every_option, k, 1)
    if s is not None and not 0 < s <= 8:
        raise UserError(f"racearena {command}: --{scale_option} must be in (0, 8], got "
                        f"{shown(s)}")
    return (DEFAULT_EVERY if k is None else k), (DEFAULT_SCALE if s is None else s)


def entrant_names(specs: list[str], reserved: tuple[str, ...] = ()) -> list[str]:
    """The entrants' names, each unique, by the tournament's rule: the built-in baseline keeps
    ``scripted`` (a second one ``scripted#2``), and a file whose name is taken (by the
    baseline, ``reserved`` such as the person's car in ``play``, or an earlier file) gets
    ``#2``, ``#3``, ... in the order given."""
    from tournaments.race import SCRIPTED, entrant_name

    taken = set(reserved)
    names: dict[int, str] = {}
    built_in = [i for i, spec in enumerate(specs) if spec == SCRIPTED]
    files = [i for i, spec in enumerate(specs) if spec != SCRIPTED]
    for i in built_in + files:
        base = entrant_name(specs[i])
        name, k = base, 2
        while name in taken:
            name, k = f"{base}#{k}", k + 1
        taken.add(name)
        names[i] = name
    return [names[i] for i in range(len(specs))]


def race(args: argparse.Namespace) -> int:
    """``race --track T --drivers FILE...``: run the race, print the standings."""
    import numpy as np

    import tracks
    from arena.replay import ReplayRecorder
    from tournaments.race import (
        DEFAULT_STEPS_PER_LAP,
        SCRIPTED,
        Race,
        fit_warnings,
        load_entrant,
        run_race,
        scoring_warning,
    )
    from tracks.io import MAX_LAPS

    check_range("race", "laps", args.laps, 0, MAX_LAPS)
    check_range("race", "steps", args.steps, 1, MAX_RACE_STEPS)
    check_range("race", "seed", args.seed, 0)
    every, scale = animation_options("race", ("gif-every", args.gif_every),
                                     ("gif-scale", args.gif_scale),
                                     None if args.gif is not None else "gif")
    if args.gif is not None and args.gif.is_dir():
        raise UserError(f"{args.gif}: cannot write (is a folder)")
    if args.gif is not None and args.gif.suffix.lower() not in ANIMATION_SUFFIXES:
        raise UserError(f"{args.gif}: the animation must end in .gif, .html or .mp4")
    if args.record is not None and args.record.suffix.lower() != ".npz":
        raise UserError(f"{args.record}: a replay file ends in .npz (so it never takes the "
                        "place of a driver, a track or the animation)")
    track = tracks.load(args.track)
    for line in track_warnings("race", args.track, track, args.start == "random"):
        print(line, file=sys.stderr)
    if args.gif is not None:
        check_picture("race", "gif-scale", track, scale)
    entrants = [load_entrant(spec) for spec in args.drivers]
    names = entrant_names(list(args.drivers))
    if args.scoring is None:  # the default, gates: said when the drivers were evolved otherwise
        args.scoring = "gates"
        # Paper is the one other scoring, so a driver warned of was evolved with it.
        warning = scoring_warning("race", entrants, names, "gates", "--scoring paper")
        if warning is not None:
            print(warning, file=sys.stderr)
    try:
        r = Race(track, entrants, names, laps=args.laps, steps=args.steps,
                 rng=np.random.default_rng(args.seed), start=args.start, scoring=args.scoring)
    except UserError as err:  # "race: 5 drivers, but ...", said as the command says the rest
        text = str(err)
        raise UserError(f"racearena {text}" if text.startswith("race: ") else text) from None
    for line in fit_warnings("race", entrants, names, r.max_steps, track):
        print(line, file=sys.stderr)
    for path in (args.record, args.gif):
        if path is not None:
            check_writable(path)
    if args.record is not None:
        check_replaceable(args.record)
    if args.gif is not None:
        check_own_output(args.gif, ANIMATION_MARK, "an animation", "--gif")
    recorder = None
    if args.record is not None or args.gif is not None:
        recorder = ReplayRecorder(track, names, r.laps,
                                  meta={"scoring": args.scoring, "start": args.start,
                                        "seed": args.seed})

    note_first_run("race", "step_kernel", quiet=args.quiet)
    progress = None if args.quiet else RaceProgress(r)

    def record(current: Race) -> None:
        if recorder is not None:
            recorder.add(current.state, current.ranks())
        if progress is not None:
            progress.update()

    result = run_race(r, record)
    if progress is not None:
        progress.close()
    if r.laps > 0 and not r.state.finished.any() and args.steps is None:
        print(f"racearena race: warning: no car finished its {r.laps} lap"
              f"{'s' if r.laps != 1 else ''} in the {r.max_steps} steps of the default limit "
              f"({DEFAULT_STEPS_PER_LAP} a lap); give --steps for a longer race",
              file=sys.stderr)
    if recorder is not None:
        replay = recorder.replay()
        if args.record is not None:
            write_output(lambda: replay.save(args.record), args.record)
        if args.gif is not None:
            on_frame = drawing_progress(args.gif, args.quiet)
            write_output(lambda: replay.save_video(args.gif, every=every, scale=scale,
                                                   on_frame=on_frame), args.gif)
    if args.json:  # drivers: each result's name -> the driver file it was given as
        sources = {n: ("built-in" if spec == SCRIPTED else spec)
                   for n, spec in zip(names, args.drivers, strict=True)}
        print(json.dumps({**result.to_json(), "drivers": sources}, indent=2))
        return 0
    from tracks.schema import printable  # names from file names: a terminal escape, shown

    length = (plural(r.laps, 'lap') if r.laps else
              "no finish line (laps 0)")
    print(f"{result.track}: {result.steps} steps, {length}")
    digits = len(str(max((row.laps for row in result.results), default=0)))
    for row in result.results:
        finish = f"finished at step {row.finish_step}" if row.finish_step is not None else ""
        print(f"{row.rank:>3}  {printable(row.driver):<24} laps {row.laps:>{digits}}  progress "
              f"{row.progress:7.2f}  walls {row.wall_hits:>3}  cars {row.car_hits:>3}  "
              f"{finish}".rstrip())
    for path in (args.record, args.gif):
        if path is not None:
            print(f"wrote {printable(str(path))}")
    return 0


class RaceProgress:
    """Steps done of the step limit and the leader's laps, on stderr
    (:class:`tournaments.progress.LateProgress`): shown once the race has run
    :data:`PROGRESS_AFTER` seconds, so a short race prints nothing, and updated every
    :data:`PROGRESS_EVERY` seconds, so the race runs at the same speed."""

    def __init__(self, race: Race) -> None:
        from tournaments.progress import LateProgress

        self.race = race
        self.progress = LateProgress(race.max_steps, after=PROGRESS_AFTER, every=PROGRESS_EVERY)

    def update(self) -> None:
        """Call after every step; draws now and then."""
        self.progress.update(int(self.race.state.step), label=self._label)

    def _label(self) -> str:
        race = self.race
        laps = int(race.state.laps.max())
        if race.laps > 0:  # a finished car coasting over the line makes no more laps
            laps = min(laps, race.laps)
        of = f"/{race.laps}" if race.laps > 0 else ""
        return f"race {race.track.name}: leader {laps}{of} laps, steps"

    def close(self) -> None:
        """The last line (the steps run of the steps run, when the cars finished early)."""
        self.progress.close(total=int(self.race.state.step), label=self._label)


def drawing_progress(path: Path, quiet: bool) -> Callable[[int, int], None] | None:
    """The ``on_frame`` of :meth:`arena.replay.Replay.save_video` that shows, on stderr, the
    frames drawn into ``path`` (as :class:`RaceProgress`: after :data:`PROGRESS_AFTER`
    seconds), and ends its line with the last frame; None when ``quiet``."""
    if quiet:
        return None
    from tournaments.progress import LateProgress

    progress = LateProgress(1, label=f"drawing {path.name}: frames", after=PROGRESS_AFTER,
                            every=PROGRESS_EVERY)

    def on_frame(done: int, total: int) -> None:
        if done < total:
            progress.update(done, total)
        else:
            progress.close(done, total=total)

    return on_frame


def check_replaceable(path: Path) -> None:
    """Refuse a replay ``path`` that exists and is not a racearena replay (a checkpoint, say):
    ``race --record`` replaces only an older replay."""
    from arena.replay import is_replay

    if path.exists() and not is_replay(path):
        raise UserError(f"{path}: exists and is not a racearena replay; will not replace it "
                        "(remove it or choose another --record)")


def check_own_output(path: Path, mark: bytes, what: str, option: str) -> None:
    """Refuse an output ``path`` that exists and is not ``what`` racearena made (its ``mark``,
    :func:`tracks.files.holds_mark`, missing): a tournament's report, a page or picture of the
    user's own, is never replaced by an animation or a picture."""
    from tracks.atomic import is_device
    from tracks.files import holds_mark

    if path.exists() and not is_device(path) and not holds_mark(path, mark):
        raise UserError(f"{path}: exists and is not {what} racearena made; will not replace "
                        f"it (remove it or choose another {option})")


def check_writable(path: Path) -> None:
    """Refuse, before any work, an output ``path`` that cannot be written: a folder, a named
    pipe, or in a folder that is missing or not writable (a device, ``/dev/null``, is written
    through, whatever its folder)."""
    from tracks.atomic import is_device

    folder = path.parent
    if path.is_dir():
        raise UserError(f"{path}: cannot write (is a folder)")
    if path.is_fifo():  # writing one waits for a reader, for ever
        raise UserError(f"{path}: cannot write (is a named pipe, not a file)")
    if is_device(path):
        return
    if not folder.is_dir():
        raise UserError(f"{path}: cannot write (no folder {folder})")
    if not os.access(folder, os.W_OK):
        raise UserError(f"{path}: cannot write (the folder {folder} is not writable)")
    try:  # what the permission bits do not tell (root, /proc, a read-only mount)
        with tempfile.TemporaryFile(dir=folder):
            pass
    except OSError as err:
        raise UserError(f"{path}: cannot write ({err.strerror or err})") from None


def write_output(save: Any, path: Path) -> None:
    """Run ``save()``, which writes ``path``; a failure is a one-line :class:`UserError`."""
    try:
        save()
    except (OSError, RuntimeError) as e:
        reason = getattr(e, "strerror", None) or str(e)
        raise UserError(f"{path}: cannot write ({reason})") from None
