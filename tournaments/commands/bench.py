"""``racearena bench``: throughput figures beside the paper, a hand-written baseline and the
machine's limit (``docs/performance.md``)."""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path
from typing import Any

from tournaments.commands import note_first_run, path_arg
from tournaments.commands.race import check_writable
from tournaments.errors import UserError
from tracks.atomic import write_text_atomic


def register(subparsers: Any) -> None:
    """Add ``bench`` to the ``racearena`` parser."""
    p = subparsers.add_parser(
        "bench",
        help="measure the simulator's throughput",
        description="Measure time trials (by batch size and by tracks in one batch), races, "
        "the PettingZoo environment, the paper's 100 x 100 protocol, a hand-written "
        "one-car-at-a-time baseline, memory per car and this machine's limit, and print a "
        "table (a minute or two; --quick: seconds, tiny sizes whose figures mean little).",
    )
    p.add_argument("--json", action="store_true", help="print the figures as one JSON object")
    p.add_argument("--quick", action="store_true", help="tiny sizes (checks the code paths)")
    p.add_argument("--out", type=path_arg, metavar="FILE",
                   help="also write the JSON object to FILE")
    p.add_argument("--profile", action="store_true",
                   help="add cProfile tables of the time trials at 300 and 10,000 cars and of "
                   "the environment")
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    p.set_defaults(func=bench)


def check_out(path: Path) -> None:
    """Refuse, before the minutes of measuring, a ``--out`` that cannot be written:
    :func:`check_writable`'s checks of the path and its folder, and for a path that exists
    (a file, a device such as ``/dev/full``) an empty write to it, which fails as a real one
    would (a full disk, a read-only file or device) and leaves it as it is.

    Raises:
        UserError: ``PATH: cannot write (reason)``.
    """
    check_writable(path)
    if not path.exists():
        return  # the folder takes a new file (check_writable made one there)
    if path.is_file() and path.stat().st_size > 0 and not _holds_bench_result(path):
        raise UserError(f"{path}: holds something other than a bench result, which --out "
                        "would replace; give another --out, or remove the file first")
    try:
        fd = os.open(path, os.O_WRONLY | os.O_NONBLOCK)  # neither created nor truncated
        try:
            os.write(fd, b"")
        finally:
            os.close(fd)
    except OSError as err:
        raise UserError(f"{path}: cannot write ({err.strerror or err})") from None


def _holds_bench_result(path: Path) -> bool:
    """Whether the file at ``path`` is an earlier ``racearena bench --out`` (a JSON object
    with the headline key), which ``--out`` may replace."""
    try:
        with open(path, "rb") as f:
            data = json.loads(f.read(BENCH_FILE_BYTES + 1))
    except (OSError, ValueError):  # unreadable, not JSON or not UTF-8, or cut at the limit
        return False
    return isinstance(data, dict) and "time_trial_car_steps_per_second" in data


#: The largest file ``--out`` takes for an earlier bench result (bytes; one is about 30 kB,
#: 200 kB with ``--profile``).
BENCH_FILE_BYTES = 10_000_000


def bench(args: argparse.Namespace) -> int:
    """``racearena bench [--json] [--quick] [--out FILE]``."""
    from tournaments.bench import BenchConfig, run_bench
    from tournaments.bench_table import format_table

    if args.out is not None:
        check_out(args.out)  # before the minutes of measuring
    config = BenchConfig.quick() if args.quick else BenchConfig()

    def progress(stage: str) -> None:
        if not args.quiet:
            print(f"bench: {stage}", file=sys.stderr, flush=True)

    note_first_run("bench", "trials_kernel", "races_kernel", "step_kernel", quiet=args.quiet)
    result = run_bench(config, progress=progress, profile=args.profile)
    text = json.dumps(result, indent=2)
    if args.out is not None:
        try:
            write_text_atomic(args.out, text + "\n")
        except OSError as err:
            raise UserError(f"{args.out}: cannot write ({err.strerror or err})") from None
    print(text if args.json else format_table(result))
    return 0
