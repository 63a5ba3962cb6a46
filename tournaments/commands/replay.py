"""``racearena replay``: a recorded race (a replay file, e.g. a tournament's
``replays/<track>.npz`` or ``race --record``) as an animation or a page that plays it."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from tournaments.commands import check_range
from tournaments.commands.race import ANIMATION_SUFFIXES, write_output
from tournaments.config import MAX_FPS, MIN_FPS
from tournaments.errors import UserError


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
    p.add_argument("replay", type=Path, metavar="REPLAY", help="the replay file (.npz)")
    p.add_argument("--out", type=Path, metavar="OUT", help="the animation or page to write")
    p.add_argument("--every", type=int, default=2, metavar="K",
                   help="draw every K-th step (default 2)")
    p.add_argument("--scale", type=float, default=1.5, metavar="S",
                   help="pixels per track unit (default 1.5)")
    p.add_argument("--fps", type=float, default=30.0, help="frames a second (default 30)")
    p.set_defaults(func=replay)


def replay(args: argparse.Namespace) -> int:
    """``replay REPLAY [--out OUT]``: write the animation, or describe the replay."""
    from arena.replay import Replay, ReplayError

    if args.every < 1 or not 0 < args.scale <= 8:
        raise UserError("racearena replay: --every must be >= 1 and --scale in (0, 8]")
    check_range("replay", "fps", args.fps, MIN_FPS, MAX_FPS)
    if args.out is not None and args.out.suffix.lower() not in ANIMATION_SUFFIXES:
        raise UserError(f"{args.out}: the animation must end in .gif, .html or .mp4")
    try:
        recorded = Replay.load(args.replay)
    except ReplayError as err:
        raise UserError(str(err)) from None
    if args.out is None:
        print(f"{args.replay}: {recorded.track.name}, {recorded.steps} steps, "
              f"{recorded.header.get('laps')} laps, drivers: {', '.join(recorded.drivers)}")
        return 0
    write_output(lambda: recorded.save_video(args.out, every=args.every, scale=args.scale,
                                             fps=args.fps), args.out)
    print(f"wrote {args.out}")
    return 0
