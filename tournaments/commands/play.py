"""``racearena play``: a person drives a car with the arrow keys, against saved drivers.

Up drives forward, down backward (neither or both: neutral), left and right steer; Escape or
closing the window ends the game (:class:`arena.render.KeyboardWindow` reads the keys). The
person's car starts on pole, the opponents behind it in the order given. The score shown is the
paper's fitness (aim-point progress, ``paper`` scoring) after the paper's 500 steps, so it
compares with the fitness of evolved drivers.

:func:`play_game` is the game loop; its window reads key presses from pygame's event queue
only (not the keyboard state), so a test can drive it headless (``SDL_VIDEODRIVER=dummy``) by
posting ``KEYDOWN`` / ``KEYUP`` events from ``on_frame`` for a fixed number of ``frames``.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from tournaments.commands import check_picture, check_range
from tournaments.config import MAX_FPS, MAX_RACE_STEPS
from tournaments.errors import UserError

HUMAN = "you"
"""Name of the person's car in the standings."""


def register(subparsers: Any) -> None:
    """Add ``play`` to the ``racearena`` parser."""
    p = subparsers.add_parser(
        "play",
        help="drive a car with the arrow keys",
        description="Drive a car with the arrow keys (up: forward, down: backward, left/right: "
        "steer; Escape quits) against saved drivers. The score shown is the paper's fitness "
        "after --steps steps. Needs pygame and a display.",
    )
    p.add_argument("--track", default="classic", metavar="NAME|FILE",
                   help="a bundled track name or a track file (default classic)")
    p.add_argument("--against", nargs="*", default=[], metavar="DRIVER",
                   help="driver files (or 'scripted') to race against")
    p.add_argument("--steps", type=int, default=500, help="steps of the game (default 500)")
    p.add_argument("--fps", type=float, default=30.0,
                   help="steps a second (default 30; 0: as fast as it goes)")
    p.add_argument("--scale", type=float, default=2.0, help="pixels per track unit (default 2)")
    p.add_argument("--start", choices=("fixed", "random"), default="fixed",
                   help="on the grid slots, or moved within the track's randomize ranges")
    p.add_argument("--seed", type=int, default=0,
                   help="seed of random starts (default 0)")
    p.set_defaults(func=play)


@dataclass(frozen=True)
class PlayResult:
    """How a game ended."""

    fitness: float
    """The person's progress (the paper's fitness)."""
    steps: int
    """Steps driven."""
    frames: int
    """Frames shown."""
    result: Any
    """The race's :class:`tournaments.race.RaceResult`."""


def play_game(
    track: Any,
    against: Sequence[Any] = (),
    names: Sequence[str] | None = None,
    *,
    steps: int = 500,
    frames: int | None = None,
    fps: float = 30.0,
    scale: float = 2.0,
    seed: int = 0,
    start: Literal["fixed", "random"] = "fixed",
    scoring: Literal["paper", "gates"] = "paper",
    on_frame: Callable[[int], None] | None = None,
) -> PlayResult:
    """Run the game in a pygame window.

    Args:
        track: the :class:`tracks.Track`.
        against: opponents (drivers or ``"scripted"``), behind the person on the grid.
        names: the opponents' names; default ``car_1`` ...
        steps: steps of the game.
        frames: stop after this many frames (tests); None: play until the steps are done and
            a key is pressed, or the window is closed.
        fps: frames (= steps) a second; 0 runs as fast as possible.
        scale: pixels per track unit.
        seed: seed of the race's generator (random starts).
        start: ``"fixed"`` (the grid's slots) or ``"random"`` (moved within the track's
            ``randomize`` ranges).
        scoring: ``"paper"`` (the paper's fitness, default) or ``"gates"``.
        on_frame: called with the frame number before each frame's events are read.

    Raises:
        UserError: pygame is missing or no window can be opened.
    """
    from arena.render import KeyboardWindow, NoWindowError, Renderer, standings
    from tournaments.race import EXTERNAL, Race

    opp_names = list(names) if names is not None else [f"car_{i + 1}" for i in
                                                        range(len(against))]
    all_names = [HUMAN, *opp_names]
    race = Race(track, [EXTERNAL, *against], all_names, laps=0, steps=steps,
                rng=np.random.default_rng(seed), start=start, scoring=scoring)
    renderer = Renderer(track, len(all_names), names=all_names, scale=scale)
    try:
        window = KeyboardWindow(renderer.size,
                                f"racearena: {track.name} (arrows drive, Esc quits)", fps)
    except ImportError:
        raise UserError("racearena play needs pygame: pip install 'racearena[play]'") from None
    except NoWindowError as err:
        raise UserError(f"racearena play: cannot open a window: {err}") from None
    trail = np.full((40, len(all_names), 2), np.nan)
    shown = 0
    quit_game = False
    try:
        while not quit_game and (frames is None or shown < frames):
            if on_frame is not None:
                on_frame(shown)
            quit_game = window.poll(any_key_quits=race.done and frames is None)
            if not race.done and not quit_game:
                race.step([window.action()])
            st = race.state
            trail = np.roll(trail, -1, axis=0)
            trail[-1] = np.stack([st.x, st.y], axis=1)
            caption = f"fitness {st.progress[0]:.2f}  step {st.step}/{steps}"
            if race.done:
                caption += "  (done: any key)"
            window.show(renderer.frame(
                st.x, st.y, st.heading,
                standings(race.ranks(), st.laps, st.progress, st.finished, all_names),
                trails=trail, next_checkpoint=st.next_checkpoint, caption=caption,
            ))
            shown += 1
    finally:
        window.close()
    st = race.state
    return PlayResult(float(st.progress[0]), int(st.step), shown, race.result())


def play(args: argparse.Namespace) -> int:
    """``play --track NAME [--against DRIVER...]``: the game; prints the fitness at the end."""
    import tracks
    from tournaments.commands.race import entrant_names
    from tournaments.race import fit_warnings, load_entrant, scoring_warning

    if not 0 < args.scale <= 8:
        raise UserError(f"racearena play: --scale must be in (0, 8], got {args.scale:g}")
    check_range("play", "steps", args.steps, 1, MAX_RACE_STEPS)
    check_range("play", "fps", args.fps, 0, MAX_FPS)  # 0: as fast as it goes
    check_range("play", "seed", args.seed, 0)
    track = tracks.load(args.track)
    check_picture("play", "scale", track, args.scale)  # the window's size
    against = [load_entrant(spec) for spec in args.against]
    if len(against) + 1 > len(track.start):
        raise UserError(f"racearena play: track {track.name!r} has {len(track.start)} start "
                        f"slots, for you and {len(against)} opponents")
    opponents = entrant_names(list(args.against), reserved=(HUMAN,))
    warning = scoring_warning("play", against, opponents, "paper", None)
    if warning is not None:  # play scores the paper's way, its fitness comparing with evolve's
        print(warning, file=sys.stderr)
    for line in fit_warnings("play", against, opponents, args.steps, track):
        print(line, file=sys.stderr)
    outcome = play_game(track, against, opponents, steps=args.steps,
                        fps=args.fps, scale=args.scale, seed=args.seed, start=args.start)
    from tracks.schema import printable

    print(f"your fitness: {outcome.fitness:.2f} after {outcome.steps} steps")
    for row in outcome.result.results:
        print(f"{row.rank:>3}  {printable(row.driver):<24} progress {row.progress:7.2f}")
    return 0
