"""``racearena reproduce table1``: the paper's Table 1, ours beside the paper's."""

from __future__ import annotations

import argparse
import math
import os
import sys
from pathlib import Path
from typing import Any

from tournaments.commands import (
    check_range,
    check_resume_out,
    failed_path,
    note_first_run,
    path_arg,
    quoted,
    resumable,
)
from tournaments.errors import UserError


def _names(text: str, known: tuple[str, ...], what: str) -> tuple[str, ...]:
    names = tuple(part.strip() for part in text.split(","))
    bad = [n for n in names if n not in known]
    if bad:
        raise UserError(
            f"racearena reproduce: --{what}: unknown {what[:-1]} {bad[0]!r} "
            f"(known: {', '.join(known)})"
        )
    return names


def register(subparsers: Any) -> None:
    """Add ``reproduce`` and its ``table1`` to the ``racearena`` parser."""
    from tournaments.table1 import ROW_IDS

    parser = subparsers.add_parser(
        "reproduce",
        help="reproduce the paper's results",
        description="Reproduce the results of Togelius & Lucas (2005). See docs/reproduction.md.",
    )
    sub = parser.add_subparsers(
        dest="reproduce_command", metavar="WHAT", required=True, parser_class=type(parser)
    )
    p = sub.add_parser(
        "table1",
        help="Table 1: every controller under fixed and random starts",
        description="Evolve every row of the paper's Table 1 under both start regimes and "
        "write OUT/table1.md, OUT/table1.json, the fitness curves and trace pictures. "
        "Runs are kept in OUT/runs/; --resume skips finished runs and continues the others, "
        "which must have the same settings (more --generations extends them).",
    )
    p.add_argument("--runs", type=int, help="runs per cell (default 10)")
    p.add_argument("--generations", type=int, help="generations (default 100)")
    p.add_argument("--population", type=int, help="population (default 100)")
    p.add_argument(
        "--rows",
        help=f"comma-separated rows (default all: {','.join(ROW_IDS)})",
    )
    p.add_argument("--regimes", help="comma-separated regimes (default fixed,random)")
    p.add_argument(
        "--algorithm",
        choices=("paper", "cmaes"),
        help="paper (default) or cmaes; action sequences always use the paper's algorithm",
    )
    p.add_argument(
        "--sigma0",
        type=float,
        help="CMA-ES initial step size in units of the paper's mutation (default 3; "
        "with --algorithm cmaes only)",
    )
    p.add_argument("--seed", type=int, help="run k has seed SEED + k (default 0)")
    p.add_argument("--steps", type=int, help="steps of a trial (default 500)")
    p.add_argument(
        "--jobs", type=int, default=1, help="runs at a time in worker processes (default 1)"
    )
    p.add_argument("--out", type=path_arg,
                   help="the output folder (required but with --resume DIR)")
    p.add_argument("--resume", nargs="?", type=path_arg, const=True, metavar="DIR",
                   help="continue the reproduction in --out, or in DIR as evolve's and "
                   "tournament's --resume DIR, with the options it was started with (more "
                   "--generations extends its runs; --jobs may change)")
    p.add_argument("--quiet", action="store_true",
                   help="no progress lines on stderr (a line a run; the table is still printed)")
    p.set_defaults(func=table1)


def table1(args: argparse.Namespace) -> int:
    """``racearena reproduce table1 ...``."""
    from tournaments.commands.evolve import COUNTS, check_sigma0
    from tournaments.reproduce import (
        MAX_RUNS,
        ROW_IDS,
        TABLE_MD,
        TableConfig,
        reproduce_table1,
        saved_settings,
        settings_of_runs,
    )

    if isinstance(args.resume, Path):
        check_resume_out("reproduce", args.out, args.resume)
        args.out = args.resume
    if args.out is None:
        raise UserError("racearena reproduce: give --out DIR (or --resume DIR)")
    # An option left out takes the resumed reproduction's setting (or, where it kept none, what
    # its run folders show), else the default.
    saved = None
    if args.resume is not None:
        saved = saved_settings(args.out) or settings_of_runs(args.out)
    defaults = TableConfig() if saved is None else saved
    for name in ("runs", "generations", "population", "algorithm", "seed", "steps"):
        if getattr(args, name) is None:
            setattr(args, name, getattr(defaults, name))
    rows = _names(args.rows, ROW_IDS, "rows") if args.rows is not None else defaults.rows
    regimes = (_names(args.regimes, ("fixed", "random"), "regimes") if args.regimes is not None
               else defaults.regimes)
    for name, (low, high) in {**COUNTS, "runs": (1, MAX_RUNS), "jobs": (1, math.inf)}.items():
        check_range("reproduce", name, getattr(args, name), low, high)  # evolve's bounds
    check_sigma0("reproduce", args.sigma0)
    cpus = os.cpu_count() or 1
    if args.jobs > cpus:
        raise UserError(f"racearena reproduce: --jobs {args.jobs} is more than the {cpus} CPUs")
    try:
        config = TableConfig(
            runs=args.runs,
            generations=args.generations,
            population=args.population,
            rows=rows,
            regimes=regimes,
            algorithm=args.algorithm,
            seed=args.seed,
            steps=args.steps,
            jobs=args.jobs,
            sigma0=defaults.sigma0 if args.sigma0 is None else args.sigma0,
        )
    except ValueError as err:
        raise UserError(f"racearena reproduce: {err}") from None
    if args.sigma0 is not None and config.algorithm != "cmaes":  # as evolve's
        raise UserError("racearena reproduce: --sigma0 applies to --algorithm cmaes only")
    note_first_run("reproduce", "trials_kernel", quiet=args.quiet)
    jobs = f" --jobs {args.jobs}" if args.jobs > 1 else ""  # the one setting not kept
    resumable(f"racearena reproduce table1 --resume {quoted(args.out)}{jobs}", args.out / "runs")
    try:
        reproduce_table1(config, args.out, resume=args.resume is not None,
                         log=(lambda line: None) if args.quiet
                         else (lambda line: print(line, file=sys.stderr)))
    except FileExistsError as err:
        raise UserError(str(err)) from None
    except OSError as err:  # the file it names (a file in a folder's place), else --out
        raise UserError(f"{failed_path(err, args.out)}: cannot write ({err.strerror or err})"
                        ) from None
    except ValueError as err:  # a run's damaged history or checkpoint, naming the file
        raise UserError(" ".join(str(err).splitlines())) from None
    print((args.out / TABLE_MD).read_text(encoding="utf-8"), end="")
    return 0
