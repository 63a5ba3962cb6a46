"""``racearena race``: a race of saved drivers on one track, with a replay and a GIF."""

from __future__ import annotations

import argparse
import json
import os
import tempfile
from pathlib import Path
from typing import Any

from tournaments.commands import check_range
from tournaments.config import MAX_RACE_STEPS
from tournaments.errors import UserError

#: Suffixes of the animations :meth:`arena.replay.Replay.save_video` writes.
ANIMATION_SUFFIXES = (".gif", ".html", ".htm", ".mp4")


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
                   help="step limit (default: 600 a lap)")
    p.add_argument("--start", choices=("fixed", "random"), default="fixed",
                   help="on the grid slots, or moved within the track's randomize ranges")
    p.add_argument("--scoring", choices=("gates", "paper"), default="gates",
                   help="progress along the track (gates) or the paper's aim points")
    p.add_argument("--seed", type=int, default=0, help="seed of random starts (default 0)")
    p.add_argument("--json", action="store_true", help="print the results as JSON")
    p.add_argument("--record", type=Path, metavar="REPLAY",
                   help="write a replay file (.npz) of the race")
    p.add_argument("--gif", type=Path, metavar="OUT",
                   help="write an animation of the race (.gif; .html, a page that plays it; "
                        ".mp4 with imageio-ffmpeg)")
    p.add_argument("--gif-every", type=int, default=2, metavar="K",
                   help="draw every K-th step in the animation (default 2)")
    p.add_argument("--gif-scale", type=float, default=1.5, metavar="S",
                   help="pixels per track unit of the animation (default 1.5)")
    p.set_defaults(func=race)


def _names(specs: list[str]) -> list[str]:
    from tournaments.race import entrant_name

    names: list[str] = []
    for spec in specs:
        base = entrant_name(spec)
        name, k = base, 2
        while name in names:
            name, k = f"{base}#{k}", k + 1
        names.append(name)
    return names


def race(args: argparse.Namespace) -> int:
    """``race --track T --drivers FILE...``: run the race, print the standings."""
    import numpy as np

    import tracks
    from arena.replay import ReplayRecorder
    from tournaments.race import Race, load_entrant, run_race
    from tracks.io import MAX_LAPS

    check_range("race", "laps", args.laps, 0, MAX_LAPS)
    check_range("race", "steps", args.steps, 1, MAX_RACE_STEPS)
    check_range("race", "seed", args.seed, 0)
    if args.gif_every < 1 or not 0 < args.gif_scale <= 8:
        raise UserError("racearena race: --gif-every must be >= 1 and --gif-scale in (0, 8]")
    if args.gif is not None and args.gif.suffix.lower() not in ANIMATION_SUFFIXES:
        raise UserError(f"{args.gif}: the animation must end in .gif, .html or .mp4")
    if args.record is not None and args.record.suffix.lower() != ".npz":
        raise UserError(f"{args.record}: a replay file ends in .npz (so it never takes the "
                        "place of a driver, a track or the animation)")
    track = tracks.load(args.track)
    entrants = [load_entrant(spec) for spec in args.drivers]
    names = _names(list(args.drivers))
    r = Race(track, entrants, names, laps=args.laps, steps=args.steps,
             rng=np.random.default_rng(args.seed), start=args.start, scoring=args.scoring)
    for path in (args.record, args.gif):
        if path is not None:
            check_writable(path)
    recorder = None
    if args.record is not None or args.gif is not None:
        recorder = ReplayRecorder(track, names, r.laps,
                                  meta={"scoring": args.scoring, "start": args.start,
                                        "seed": args.seed})

    def record(current: Race) -> None:
        if recorder is not None:
            recorder.add(current.state, current.ranks())

    result = run_race(r, record)
    if recorder is not None:
        replay = recorder.replay()
        if args.record is not None:
            write_output(lambda: replay.save(args.record), args.record)
        if args.gif is not None:
            write_output(lambda: replay.save_video(args.gif, every=args.gif_every,
                                             scale=args.gif_scale), args.gif)
    if args.json:
        print(json.dumps(result.to_json(), indent=2))
        return 0
    print(f"{result.track}: {result.steps} steps, {r.laps} laps")
    for row in result.results:
        finish = f"finished at step {row.finish_step}" if row.finish_step is not None else ""
        print(f"{row.rank:>3}  {row.driver:<24} laps {row.laps}  progress {row.progress:7.2f}  "
              f"walls {row.wall_hits:>3}  cars {row.car_hits:>3}  {finish}".rstrip())
    for path in (args.record, args.gif):
        if path is not None:
            print(f"wrote {path}")
    return 0


def check_writable(path: Path) -> None:
    """Refuse, before any work, an output ``path`` that cannot be written: a folder, a named
    pipe, or in a folder that is missing or not writable."""
    folder = path.parent
    if path.is_dir():
        raise UserError(f"{path}: cannot write (is a folder)")
    if path.is_fifo():  # writing one waits for a reader, for ever
        raise UserError(f"{path}: cannot write (is a named pipe, not a file)")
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
