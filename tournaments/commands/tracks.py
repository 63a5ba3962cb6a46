"""``racearena tracks``: list, validate, render and generate tracks."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from tournaments.commands import check_picture, path_arg
from tournaments.errors import UserError
from tracks.atomic import write_text_atomic
from tracks.schema import printable

DEFAULT_SCALE = 2.0
"""Pixels per track unit of ``tracks render``."""


def register(subparsers: Any) -> None:
    """Add ``tracks`` and its subcommands to the ``racearena`` parser."""
    parser = subparsers.add_parser(
        "tracks",
        help="list, check, draw and generate tracks",
        description="Track tools: the bundled library, checking track files, pictures, "
        "procedural tracks. Track files are described in docs/track-format.md.",
    )
    sub = parser.add_subparsers(dest="tracks_command", metavar="ACTION", required=True)

    p = sub.add_parser("list", help="the bundled tracks as a table")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p.set_defaults(func=list_tracks)

    p = sub.add_parser("validate", help="check track files; prints 'ok FILE' or the problem",
                       description="Check track files: 'ok FILE' on stdout for each good one, "
                       "the problem in one line on stderr for each bad one; exit status 2 "
                       "if any is bad.")
    p.add_argument("files", nargs="+", metavar="FILE", help="track files (or bundled names)")
    p.add_argument("--json", action="store_true",
                   help="print one JSON list instead: per file 'file', 'ok', and either the "
                   "track's 'name', 'style', 'size', 'lap_length', 'checkpoints', "
                   "'start_slots', 'description', or the problem's 'field' and 'error'")
    p.set_defaults(func=validate)

    p = sub.add_parser("render", help="draw a track as a picture (PNG)")
    p.add_argument("track", nargs="?", metavar="NAME|FILE", help="a bundled name or a track file")
    p.add_argument("--out", type=path_arg, help="the picture to write (e.g. track.png)")
    p.add_argument("--all", metavar="DIR", help="draw every bundled track into DIR")
    p.add_argument("--scale", type=float, default=DEFAULT_SCALE,
                   help=f"pixels per track unit, up to 8 (default {DEFAULT_SCALE:g})")
    p.set_defaults(func=render)

    p = sub.add_parser("generate", help="write a procedural track file")
    p.add_argument("--seed", type=int, required=True, help="non-negative integer seed")
    p.add_argument("--out", type=path_arg,
                   help="the track file to write, .yaml or .yml (default: print it)")
    p.add_argument(
        "--size",
        type=float,
        nargs=2,
        metavar=("W", "H"),
        default=(600.0, 450.0),
        help="width and height in units (default 600 450)",
    )
    p.add_argument("--width", type=float, nargs=2, metavar=("LOW", "HIGH"),
                   default=(40.0, 80.0),
                   help="range of the track's width at each control point, in units "
                        "(default 40 80)")
    p.add_argument("--points", type=int, nargs=2, metavar=("LOW", "HIGH"), default=(8, 14),
                   help="range of the number of control points (default 8 14)")
    p.add_argument("--name", help="track name (default generated-SEED)")
    p.add_argument("--force", action="store_true",
                   help="replace an --out file that holds something else")
    p.set_defaults(func=generate)


def _row(track: Any) -> dict[str, Any]:
    return {
        "name": track.name,
        "style": track.style,
        "size": [track.size[0], track.size[1]],
        "lap_length": round(track.lap_length, 1),
        "checkpoints": len(track.checkpoints),
        "start_slots": len(track.start),
        "description": track.description,
    }


def list_tracks(args: argparse.Namespace) -> int:
    """``tracks list``: name, style, size, lap length, checkpoints, description."""
    import tracks

    rows = [_row(tracks.load(name)) for name in tracks.names()]
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0
    header = ["name", "style", "size", "lap", "checkpoints", "description"]
    table = [
        [
            r["name"],
            r["style"],
            f"{r['size'][0]:g} x {r['size'][1]:g}",
            f"{r['lap_length']:.0f}",
            str(r["checkpoints"]),
            r["description"],
        ]
        for r in rows
    ]
    widths = [max(len(h), *(len(t[i]) for t in table)) for i, h in enumerate(header)]
    right = {3, 4}  # numbers line up on the right
    for line in [header, *table]:
        cells = [
            c.rjust(w) if i in right else c.ljust(w)
            for i, (c, w) in enumerate(zip(line, widths, strict=True))
        ]
        print("  ".join(cells).rstrip())
    return 0


def validate(args: argparse.Namespace) -> int:
    """``tracks validate FILE... [--json]``: ``ok FILE`` per good file (and a line per warning
    of :func:`tracks.lint`, on stderr), the error line per bad one (or one JSON list of all)."""
    import tracks

    failed = 0
    report: list[dict[str, Any]] = []
    for name in args.files:
        try:
            track = tracks.load(name)
        except tracks.TrackError as e:
            failed += 1
            if args.json:
                report.append({"file": name, "ok": False, "field": e.field, "error": str(e)})
            else:
                print(e, file=sys.stderr)
        else:
            warnings = tracks.lint(track)
            if args.json:
                report.append({"file": name, "ok": True, **_row(track), "warnings": warnings})
            else:
                print(f"ok {printable(name)}")  # a file name may hold a terminal escape
                for warning in warnings:
                    print(printable(f"{name}: warning: {warning}"), file=sys.stderr)
    if args.json:
        print(json.dumps(report, indent=2))
    return 2 if failed else 0


def render(args: argparse.Namespace) -> int:
    """``tracks render NAME|FILE --out PNG`` or ``tracks render --all DIR``."""
    import tracks

    if not 0 < args.scale <= 8:  # NaN too
        raise UserError(f"racearena tracks render: --scale must be in (0, 8], got {args.scale:g}")
    if args.all is not None:
        if not args.all:  # Path("") would be the current folder
            raise UserError("racearena tracks render: --all: an empty folder name")
        if args.track is not None or args.out is not None:
            raise UserError("racearena tracks render: --all DIR takes no track and no --out")
        folder = Path(args.all)
        library = [(name, tracks.load(name)) for name in tracks.names()]
        for name, track in library:
            check_picture("tracks render", "scale", track, args.scale, name, titled=True)
        _make_folder(folder)
        for name, track in library:
            path = folder / f"{name}.png"
            _save(tracks.render_track(track, scale=args.scale), path)
            print(f"wrote {path}")
        return 0
    if args.track is None or args.out is None:
        raise UserError(
            "racearena tracks render: give NAME|FILE and --out PICTURE.png (or --all DIR)"
        )
    if not args.track:
        raise UserError("racearena tracks render: NAME|FILE is empty; give a bundled track "
                        "name or the path of a track file")
    track = tracks.load(args.track)
    check_picture("tracks render", "scale", track, args.scale, args.track, titled=True)
    _check_picture_path(args.out)
    _save(tracks.render_track(track, scale=args.scale), args.out)
    print(f"wrote {args.out}")
    return 0


def _make_folder(folder: Path) -> None:
    """Make ``--all``'s folder (and its parents), or say in one line why it cannot be."""
    if folder.exists() and not folder.is_dir():
        raise UserError(f"racearena tracks render: --all {folder}: is a file, not a folder; "
                        "give the folder to draw the pictures into")
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise UserError(f"racearena tracks render: --all {folder}: cannot make the folder "
                        f"({e.strerror or e})") from None


def _check_picture_path(path: Path) -> None:
    """Refuse, before drawing, a ``--out`` that is a folder, has no suffix, or cannot be
    written (:func:`tournaments.commands.race.check_writable`: a missing folder is refused,
    not made)."""
    from tournaments.commands.race import check_own_output, check_writable
    from tracks.files import PICTURE_MARK
    from tracks.render import PICTURE_SUFFIXES, picture_format

    if path.is_dir():
        raise UserError(f"{path}: is a folder; give the picture's file name, such as "
                        f"{path / 'track.png'}")
    if not path.suffix:
        raise UserError(f"{path}: a picture's name ends in its kind, such as .png")
    if picture_format(path) is None:
        raise UserError(f"{path}: cannot write this kind of picture; use .png (or "
                        f"{', '.join(PICTURE_SUFFIXES[1:])})")
    check_writable(path)
    check_own_output(path, PICTURE_MARK, "a picture", "--out")


def _save(image: Any, path: Path) -> None:
    from tracks.render import save_picture

    try:
        save_picture(image, path)
    except ValueError as e:  # not a picture format (refused before drawing: tests call it)
        raise UserError(f"{path}: cannot write this kind of picture ({e})") from None
    except OSError as e:
        raise UserError(f"{path}: cannot write the picture ({e.strerror or e})") from None


def _read_or_none(path: Path) -> str | None:
    """The text of ``path``, None where it cannot be read as UTF-8 text."""
    try:
        return path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError):
        return None


#: The option of ``tracks generate`` behind each argument of :func:`tracks.generate`.
_GENERATE_OPTIONS = {"size": "--size", "size[0]": "--size", "size[1]": "--size",
                     "width": "--width", "n_points": "--points", "name": "--name",
                     "seed": "--seed"}


def generate(args: argparse.Namespace) -> int:
    """``tracks generate --seed N [--out FILE [--force]] [--size W H] [--width LOW HIGH]
    [--points LOW HIGH] [--name NAME]``; an ``--out`` file that holds anything but this track
    is replaced only with ``--force``."""
    import tracks

    if args.seed < 0:
        raise UserError(f"racearena tracks generate: --seed must be >= 0, got {args.seed}")
    if args.force and args.out is None:
        raise UserError("racearena tracks generate: --force replaces an --out file; without "
                        "--out the track goes to standard output")
    if args.out is not None and args.out.suffix.lower() not in (".yaml", ".yml"):
        raise UserError(f"racearena tracks generate: --out {args.out}: a track file's name "
                        "ends in .yaml or .yml (such as track.yaml)")
    if args.out is not None:
        from tournaments.commands.race import check_writable

        check_writable(args.out)  # a missing folder is refused, not made
    try:
        track = tracks.generate(seed=args.seed, size=tuple(args.size), width=tuple(args.width),
                                n_points=tuple(args.points), name=args.name)
    except tracks.TrackError as e:
        if e.file != "generate":
            raise
        option = _GENERATE_OPTIONS.get(e.field)
        where = f"{option}: " if option is not None else (f"{e.field}: " if e.field else "")
        raise UserError(f"racearena tracks generate: {where}{e.reason}") from None
    text = track.to_yaml()
    if args.out is None:
        sys.stdout.write(text)
        return 0
    if args.out.is_file() and not args.force and _read_or_none(args.out) != text:
        raise UserError(f"{args.out}: exists and is not this track (a track file may be "
                        "someone's work, or a tournament's input); add --force to replace it")
    try:
        write_text_atomic(args.out, text)
    except OSError as e:
        raise UserError(f"{args.out}: cannot write the track ({e.strerror or e})") from None
    print(
        f"wrote {args.out}: {track.name}, lap {track.lap_length:.0f}, "
        f"{len(track.checkpoints)} checkpoints, {len(track.start)} start slots"
    )
    return 0
