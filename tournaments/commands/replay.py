"""``racearena replay``: a recorded race (a replay file, e.g. a tournament's
``replays/<track>.npz`` or ``race --record``) as an animation or a page that plays it."""

from __future__ import annotations

import argparse
from typing import Any

from tournaments.commands import check_picture, check_range, path_arg
from tournaments.commands.race import (
    ANIMATION_SUFFIXES,
    DEFAULT_EVERY,
    DEFAULT_SCALE,
    animation_options,
    check_own_output,
    check_writable,
    drawing_progress,
    write_output,
)
from tournaments.config import MAX_FPS, MIN_FPS
from tournaments.errors import UserError
from tournaments.wording import plural
from tracks.files import ANIMATION_MARK
from tracks.schema import printable


def register(subparsers: Any) -> None:
    """Add the ``replay`` command."""
    p = subparsers.add_parser(
        "replay",
        help="turn a replay file into a GIF, a web page that plays it, or an MP4",
        description="Draw a recorded race (a replay .npz, e.g. a tournament's replays/ or "
        "'race --record') without simulating it again, into --out by its suffix: .gif, "
        ".html (a page with play, pause, a step slider and speeds) or .mp4 (with "
        "imageio-ffmpeg). Without --out, print what the file holds.",
    )
    p.add_argument("replay", type=path_arg, metavar="REPLAY", help="the replay file (.npz)")
    p.add_argument("--out", type=path_arg, metavar="OUT", help="the animation or page to write")
    p.add_argument("--every", type=int, metavar="K",
                   help=f"draw every K-th step (default {DEFAULT_EVERY}; with --out only)")
    p.add_argument("--scale", type=float, metavar="S",
                   help=f"pixels per track unit (default {DEFAULT_SCALE}; with --out only)")
    p.add_argument("--fps", type=float, help="frames a second (default 30; with --out only)")
    p.add_argument("--quiet", action="store_true",
                   help="no progress on stderr while a GIF or MP4 is drawn")
    p.set_defaults(func=replay)


def replay(args: argparse.Namespace) -> int:
    """``replay REPLAY [--out OUT]``: write the animation, or describe the replay."""
    from arena.replay import Replay, ReplayError

    every, scale = animation_options("replay", ("every", args.every), ("scale", args.scale),
                                     None if args.out is not None else "out")
    if args.fps is not None and args.out is None:
        raise UserError("racearena replay: --fps applies only with --out")
    check_range("replay", "fps", args.fps, MIN_FPS, MAX_FPS)
    if args.out is not None and args.out.is_dir():
        raise UserError(f"{args.out}: cannot write (is a folder)")
    if args.out is not None and args.out.suffix.lower() not in ANIMATION_SUFFIXES:
        raise UserError(f"{args.out}: the animation must end in .gif, .html or .mp4")
    try:
        recorded = Replay.load(args.replay)
    except ReplayError as err:
        raise UserError(str(err)) from None
    if args.out is None:  # the names come from files: a terminal escape in one is shown
        laps = int(recorded.header["laps"])  # checked by Replay.load
        print(printable(f"{args.replay}: {recorded.track.name}, {recorded.steps} steps, "
                        f"{plural(laps, 'lap')}, drivers: "
                        f"{', '.join(recorded.drivers)}"))
        return 0
    check_picture("replay", "scale", recorded.track, scale)
    check_writable(args.out)  # before drawing; a missing folder is refused, not made
    check_own_output(args.out, ANIMATION_MARK, "an animation", "--out")
    on_frame = drawing_progress(args.out, args.quiet)
    write_output(lambda: recorded.save_video(args.out, every=every, scale=scale,
                                             fps=30.0 if args.fps is None else args.fps,
                                             on_frame=on_frame),
                 args.out)
    print(f"wrote {printable(str(args.out))}")
    return 0
