"""``racearena tournament``: generalist, specialists, evaluation, races, standings and report
(``docs/tournaments.md``)."""

from __future__ import annotations

import argparse
import json
import shlex
import time
from pathlib import Path
from typing import Any

from tournaments.commands import (
    check_range,
    check_resume_out,
    failed_path,
    path_arg,
    quoted,
    resumable,
)
from tournaments.errors import UserError
from tournaments.stages import STAGES
from tournaments.wording import plural


def register(subparsers: Any) -> None:
    """Add ``tournament`` to the ``racearena`` parser."""
    p = subparsers.add_parser(
        "tournament",
        help="evolve a generalist and specialists, race them, rate them, report",
        description="Run a tournament: a generalist evolved over the training tracks, a "
        "specialist per track evolved from it (and from-scratch controls), every driver "
        "tested on every track, races with collisions against saved drivers and the scripted "
        "baseline, ratings and a self-contained report.html, all in --out DIR. Without "
        "CONFIG, the bundled default tournament.",
    )
    p.add_argument("config", nargs="?", type=path_arg, metavar="CONFIG.yaml",
                   help="the tournament file (default: the bundled default)")
    p.add_argument("--out", type=path_arg, metavar="DIR", help="the tournament's folder")
    p.add_argument("--resume", type=path_arg, metavar="DIR",
                   help="continue the interrupted tournament in DIR")
    p.add_argument("--quick", action="store_true",
                   help="the same tournament on a small budget (seconds)")
    p.add_argument("--backend", choices=("serial", "process", "ray", "cuda"), default="serial",
                   help="where the work runs (default: serial, this process, whose compiled "
                        "trials use every core through threads; cuda: the evaluations' trials "
                        "on the CUDA device)")
    p.add_argument("--address", metavar="HOST:PORT|auto",
                   help="the Ray cluster to join (with --backend ray)")
    p.add_argument("--jobs", type=int, metavar="N",
                   help="worker processes or local Ray CPUs (default: every core)")
    p.add_argument("--seed", type=int, metavar="N", help="seed (default: the file's, or 0)")
    p.add_argument("--stop-after", choices=STAGES, metavar="STAGE",
                   help=f"end after this stage ({', '.join(STAGES)})")
    p.add_argument("--json", action="store_true", help="print summary.json on stdout")
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")
    p.set_defaults(func=run)


def _config(args: argparse.Namespace) -> Any:
    from tournaments import config as config_lib

    cfg = config_lib.load(args.config) if args.config is not None else config_lib.default()
    if args.quick:
        cfg = config_lib.quick(cfg)
    if args.seed is not None:
        cfg = config_lib.with_seed(cfg, args.seed)
    return cfg


def _at(data: Any, path: str) -> str:
    """The value at a field path of :func:`tournaments.config.differences` in a config's
    JSON, as JSON (``null`` where one config lacks it)."""
    for key in path.split("."):
        data = data.get(key) if isinstance(data, dict) else None
    return json.dumps(data)


def _differs_message(args: argparse.Namespace, path: Path, stored: Any, given: Any,
                     differ: list[str]) -> str:
    """Why ``--resume`` refuses a CONFIG, ``--quick`` or ``--seed`` that disagrees with the
    stored configuration ``path``: the first field that differs, with both values; and what
    to give: the seed it was made with where only the seed differs; for ``--quick`` without
    CONFIG, that the comparison was with the bundled default; for CONFIG without the
    ``--quick`` it was made with, to add it (and its seed)."""
    from tournaments import config as config_lib

    have, want = (_at(c.to_json(), differ[0]) for c in (stored, given))
    more = (f" (and {len(differ) - 1} more: {', '.join(differ[1:4])}"
            f"{', ...' if len(differ) > 4 else ''})" if len(differ) > 1 else "")
    seed = f" --seed {stored.seed}" if given.seed != stored.seed else ""
    if differ == ["seed"]:
        how = f"give --seed {stored.seed}, or resume without CONFIG, --quick and --seed"
    elif args.config is None and args.quick:
        how = ("without CONFIG, --quick is the bundled default tournament's small budget: pass "
               "this tournament's CONFIG again with --quick to resume it, or resume without "
               "CONFIG and --quick")
    elif not args.quick and not config_lib.differences(
            config_lib.with_seed(config_lib.quick(given), stored.seed), stored):
        how = (f"the tournament was made from CONFIG with --quick{seed}: add --quick{seed}, or "
               "resume without CONFIG")
    else:
        how = "resume without CONFIG, --quick and --seed, or with the same ones"
    return f"{path}: {differ[0]}: the tournament was made with {have}, not {want}{more}; {how}"


def _check_cuda(cfg: Any, source: str) -> None:
    """Refuse, before any stage runs, driver options whose evolutions' time trials the CUDA
    device cannot run (:func:`tournaments.backends.cuda_problem`).

    Raises:
        UserError: ``SOURCE: driver.OPTION: reason``.
    """
    from agents.registry import controller_from_options
    from tournaments.backends import cuda_problem

    problem = cuda_problem(controller_from_options("sensor", dict(cfg.driver)))
    if problem is not None:
        option, reason = problem
        raise UserError(f"{source}: driver.{option}: {reason}")


def run(args: argparse.Namespace) -> int:
    """``racearena tournament ...``: parse, validate, run, report."""
    from tournaments import config as config_lib
    from tournaments.backends import make_backend
    from tournaments.pipeline import CONFIG_FILE, prepare, run_tournament

    check_range("tournament", "seed", args.seed, 0)
    if args.resume is not None:
        folder = args.resume
        check_resume_out("tournament", args.out, folder)
        stored = prepare(config_lib.TournamentConfig(), folder, resume=True)
        differ: list[str] = []
        given = stored
        if args.config is not None or args.quick:
            given = _config(args)
            differ = config_lib.differences(given, stored)
        elif args.seed is not None and args.seed != stored.seed:
            given = config_lib.with_seed(stored, args.seed)
            differ = ["seed"]
        if differ:
            raise UserError(_differs_message(args, folder / CONFIG_FILE, stored, given, differ))
        cfg = stored
    else:
        if args.out is None:
            raise UserError("racearena tournament: give --out DIR (or --resume DIR)")
        folder = args.out
        cfg = _config(args)
    source = str(args.config) if args.config is not None and args.resume is None else None
    try:
        backend = make_backend(args.backend, jobs=args.jobs, address=args.address,
                               quiet=args.quiet)
    except UserError as err:  # its options, named as the other commands' are
        raise UserError(f"racearena tournament: {err}") from None
    if backend.device == "cuda":
        named = (folder / CONFIG_FILE if args.resume is not None else
                 source if source is not None else "default.yaml")
        _check_cuda(cfg, str(named))
    # Where the work ran is not kept with the tournament: the hint gives it again.
    runs_on = "".join(f" {option} {shlex.quote(str(value))}" for option, value in (
        ("--backend", None if args.backend == "serial" else args.backend),
        ("--address", args.address), ("--jobs", args.jobs)) if value is not None)
    again = f"racearena tournament --resume {quoted(folder)}{runs_on}"
    resumable(again, folder / CONFIG_FILE)
    begun = time.perf_counter()
    try:
        with backend:
            summary = run_tournament(cfg, folder, resume=args.resume is not None,
                                     backend=backend, progress=not args.quiet,
                                     stop_after=args.stop_after, source=source,
                                     command_line=True)
    except OSError as err:  # the file it names, else the folder
        raise UserError(f"{failed_path(err, folder)}: cannot write the tournament "
                        f"({err.strerror or err})") from None
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        workers = summary["workers"]
        where = (plural(workers, 'worker') if summary["backend"] != "serial"
                 else "this process")
        now = time.perf_counter() - begun
        print(f"{folder}: tournament done: {summary['wall_seconds']:.0f} s of computing in "
              f"all, {now:.0f} s this run ({summary['backend']}, {where}); see "
              f"{folder / 'report.html'}" if args.stop_after is None or summary["complete"]
              else f"{folder}: stopped after {args.stop_after}; continue with: {again}")
    return 0
