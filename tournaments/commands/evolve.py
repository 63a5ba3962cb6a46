"""``racearena evolve``: one evolution run into a folder, resumable (``docs/evolution.md``)."""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from pathlib import Path
from typing import Any

from tournaments.commands import (
    check_range,
    check_resume_out,
    note_first_run,
    path_arg,
    quoted,
    resumable,
    shown,
    track_warnings,
)
from tournaments.config import MAX_POPULATION, MAX_SIGMA0, MAX_STEPS
from tournaments.errors import UserError
from tournaments.folders import check_new

CONTROLLERS = ("sensor", "newtonian", "open-loop", "action-sequence", "force-field")
"""Controller kinds the command evolves."""

_RESUMABLE = ("controller", "tracks", "regime", "population", "seed", "algorithm", "scoring")
"""Settings a resumed run keeps from its checkpoint (given again, they must agree)."""


def register(subparsers: Any) -> None:
    """Add ``evolve`` to the ``racearena`` parser."""
    p = subparsers.add_parser(
        "evolve",
        help="evolve a driver (the paper's algorithm or CMA-ES)",
        description="Evolve a population of drivers on one or more tracks and write "
        "summary.json, history.csv, best.json, checkpoint.npz, fitness.png and trace.png "
        "into --out DIR. Defaults follow the paper: population 100, 100 generations, "
        "500 steps, 1 trial with fixed starts or the mean of 3 with random ones.",
    )
    p.add_argument("--controller", choices=CONTROLLERS, help="controller kind")
    p.add_argument(
        "--no-wall-sensors", action="store_true", help="sensor kind without wall sensors"
    )
    p.add_argument("--no-aim-sensor", action="store_true", help="sensor kind without aim sensor")
    p.add_argument(
        "--tracks",
        help="comma-separated bundled names or track files, each once (default classic)",
    )
    p.add_argument("--regime", choices=("fixed", "random"), help="start regime (default fixed)")
    p.add_argument("--generations", type=int, help="generations (default 100)")
    p.add_argument("--population", type=int, help="individuals per generation (default 100)")
    p.add_argument("--seed", type=int, help="random seed (default 0)")
    p.add_argument("--algorithm", choices=("paper", "cmaes"), help="default: paper")
    p.add_argument(
        "--scoring",
        choices=("paper", "gates"),
        help="default: paper when the only track is classic, gates otherwise",
    )
    p.add_argument("--steps", type=int, help="steps of a fitness trial (default 500)")
    p.add_argument(
        "--sigma0",
        type=float,
        help="CMA-ES initial step size in units of the paper's mutation (default 3)",
    )
    p.add_argument(
        "--start",
        type=path_arg,
        metavar="DRIVER.json",
        help="start from a saved driver: its kind, options and genome (the whole first "
        "generation of the paper's algorithm, the first mean of CMA-ES)",
    )
    p.add_argument("--out", type=path_arg, help="the run's folder")
    p.add_argument(
        "--resume",
        type=path_arg,
        metavar="DIR",
        help="continue the interrupted run in DIR (--generations may extend it)",
    )
    p.add_argument("--backend", choices=("serial", "cuda"), default="serial",
                   help="where the fitness trials run: serial (this process, every core) or "
                        "cuda (the CUDA device; its rounding, not bit for bit the CPU's)")
    p.add_argument("--json", action="store_true", help="print summary.json on stdout")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def _track_names(text: str) -> tuple[str, ...]:
    """The names of ``--tracks``, each once (as a tournament file's tracks: a track given twice
    would only weigh double in the fitness); one file spelled two ways is one track."""
    from tracks.library import names_a_file

    names = tuple(part.strip() for part in text.split(","))
    if len(names) > 1 and os.path.isfile(text):
        raise UserError(f"racearena evolve: --tracks: {text!r} is a file, but --tracks is a "
                        f"list split at commas ({', '.join(map(repr, names))}); rename the file "
                        "without commas")
    if not names or any(not n for n in names):
        raise UserError(f"racearena evolve: --tracks: empty track name in {text!r}")
    seen: dict[str, str] = {}
    for name in names:
        key = os.path.normpath(os.path.abspath(name)) if names_a_file(name) else name
        if key in seen:
            what = (f"{name!r} appears twice" if seen[key] == name
                    else f"{seen[key]!r} and {name!r} are one file")
            raise UserError(f"racearena evolve: --tracks: {what}; give each track once")
        seen[key] = name
    return names


def _check_track_names(names: tuple[str, ...], loaded: list[Any]) -> None:
    """Refuse two ``--tracks`` that load as tracks of one name (a file and its copy, or a
    bundled track and a file of its name), as a tournament file's tracks are refused.

    Raises:
        UserError: ``racearena evolve: --tracks: 'b.yaml' is a second track named 'oval'
            (after 'oval'); give each track once``.
    """
    first: dict[str, str] = {}
    for name, track in zip(names, loaded, strict=True):
        if track.name in first:
            raise UserError(f"racearena evolve: --tracks: {name!r} is a second track named "
                            f"{track.name!r} (after {first[track.name]!r}); give each track "
                            "once")
        first[track.name] = name


def _shown(value: Any) -> str:
    """A setting as the command line gives it (``classic,oval``, ``cmaes``, ``3.0``)."""
    if isinstance(value, tuple | list):
        return ",".join(map(str, value))
    return str(value)


def _check_resumed(args: argparse.Namespace, given: dict[str, Any], stored: Any,
                   checkpoint: Path) -> None:
    """Every setting given again with ``--resume`` must be the stored one.

    Raises:
        UserError: ``CHECKPOINT: --OPTION: the run was made with STORED, not GIVEN``, for the
            first setting that differs (``--sigma0`` with a run of the paper's algorithm:
            that it applies to CMA-ES only, as for a new run).
    """
    options = dict(stored.options)
    pairs: list[tuple[str, Any, Any]] = [
        (name, stored.kind if name == "controller" else getattr(stored, name), given[name])
        for name in _RESUMABLE if name in given]
    if args.steps is not None:
        pairs.append(("steps", stored.steps, args.steps))
    if args.sigma0 is not None:
        if stored.algorithm != "cmaes":
            raise UserError(f"{checkpoint}: --sigma0: the run was made with --algorithm "
                            f"{stored.algorithm}, and --sigma0 applies to cmaes only")
        pairs.append(("sigma0", stored.sigma0, float(args.sigma0)))
    for flag, option, what in (("no-wall-sensors", "wall_sensors", "wall sensors"),
                               ("no-aim-sensor", "aim_sensor", "the aim sensor")):
        if getattr(args, flag.replace("-", "_")) and options.get(option, True) is not False:
            raise UserError(f"{checkpoint}: --{flag}: the run was made with {what}")
    for name, have, want in pairs:
        if have != want:
            raise UserError(f"{checkpoint}: --{name}: the run was made with {_shown(have)}, "
                            f"not {_shown(want)}")


def _given(args: argparse.Namespace) -> dict[str, Any]:
    """The settings given on the command line, in :class:`RunConfig` terms."""
    given: dict[str, Any] = {}
    if args.controller is not None:
        given["controller"] = args.controller
    if args.tracks is not None:
        given["tracks"] = _track_names(args.tracks)
    for name in ("regime", "population", "seed", "algorithm", "scoring"):
        if getattr(args, name) is not None:
            given[name] = getattr(args, name)
    return given


#: The bounds of evolve's counts: a population or a trial beyond them would not fit in memory
#: (a trial's trace keeps every step) or in the kernels' integers.
COUNTS = {"generations": (1, math.inf), "population": (3, MAX_POPULATION), "seed": (0, math.inf),
          "steps": (1, MAX_STEPS)}


def check_sigma0(command: str, sigma0: float | None) -> None:
    """Refuse ``--sigma0`` outside (0, :data:`MAX_SIGMA0`] (NaN too); None passes.

    Raises:
        UserError: ``racearena COMMAND: --sigma0 must be in (0, 1000], got S``.
    """
    if sigma0 is not None and not 0.0 < sigma0 <= MAX_SIGMA0:
        raise UserError(f"racearena {command}: --sigma0 must be in (0, {MAX_SIGMA0:g}], got "
                        f"{shown(sigma0)}")


def _check_counts(args: argparse.Namespace) -> None:
    for name, (low, high) in COUNTS.items():
        check_range("evolve", name, getattr(args, name), low, high)
    check_sigma0("evolve", args.sigma0)


def _check_genes(config: Any, loaded: list[Any]) -> None:
    """Refuse, before anything is allocated, a run whose generation would hold more genes
    than :data:`tournaments.config.MAX_GENERATION_GENES`, naming the options that set them.

    Raises:
        UserError: ``racearena evolve: --population P with --controller K (G genes: why):
            P x G genes = N genes a generation, more than M; ...``.
    """
    from tournaments.config import generation_genes_problem
    from tournaments.run import make_controller, resolve_options

    resolved = resolve_options(config, loaded)
    genes = make_controller(resolved).genome_size
    problem = generation_genes_problem(config.population, genes, config.algorithm)
    if problem is None:
        return
    options = dict(resolved.options)
    lower = "--population"
    if config.kind == "action-sequence" and config.start is not None:  # the file's length
        why = f"{genes:,} genes, one a step of its {options['length']:,} steps"
    elif config.kind == "action-sequence":
        why = f"{genes:,} genes, one a step of --steps {config.steps}"
        lower = "--population or --steps"
    elif config.kind == "force-field":
        why = (f"{genes:,} genes, 2 a cell of {options.get('cell', 20.0):g} units over "
               f"{loaded[0].name}'s {options['width']:g} x {options['height']:g}")
    else:
        why = f"{genes:,} genes"
    if config.algorithm == "cmaes":
        lower += " (or use --algorithm paper)"
    raise UserError(f"racearena evolve: --population {config.population} with --controller "
                    f"{config.kind} ({why}): {problem}; lower {lower}")


def _check_cuda(config: Any) -> None:
    """Refuse, before the run starts, a controller whose time trials the CUDA device cannot
    run (:func:`tournaments.backends.cuda_problem`).

    Raises:
        UserError: ``racearena evolve: --backend cuda: --controller KIND: OPTION: reason``.
    """
    from tournaments.backends import cuda_problem
    from tournaments.run import make_controller

    problem = cuda_problem(make_controller(config))
    if problem is not None:
        option, reason = problem
        raise UserError(f"racearena evolve: --backend cuda: --controller {config.kind}: "
                        f"{option}: {reason}")


def _start_driver(args: argparse.Namespace) -> Any:
    """The driver of ``--start`` (None without it), checked against the other settings.

    Raises:
        UserError: the file cannot be read as a driver (its one line), ``--controller`` names
            another kind, or a lesion flag is given (the file sets the controller's options).
    """
    if args.start is None:
        return None
    from agents.files import load_driver

    try:
        driver = load_driver(args.start)
    except ValueError as err:
        raise UserError(f"racearena evolve: --start: {err}") from None
    if args.controller is not None and args.controller != driver.kind:
        raise UserError(f"racearena evolve: --controller {args.controller}, but --start "
                        f"{args.start} is a driver of kind {driver.kind}; leave out --controller")
    for flag in ("no-wall-sensors", "no-aim-sensor"):
        if getattr(args, flag.replace("-", "_")):
            raise UserError(f"racearena evolve: --{flag} with --start: the driver file sets "
                            "the controller's options")
    return driver


def _start_warnings(args: argparse.Namespace, driver: Any, config: Any,
                    loaded: list[Any]) -> list[str]:
    """What a new run from ``--start`` keeps of the file that the other settings would have
    set otherwise: its scoring (when ``--scoring`` is not given; as ``racearena race`` says
    it), an action sequence's length and an open-loop network's horizon against ``--steps``,
    a force field's extent against the first track's."""
    from tournaments.race import fit_problem, scoring_warning
    from tracks.schema import printable

    warnings = []
    if args.scoring is None:
        warning = scoring_warning("evolve", [driver], [args.start.name], config.scoring_mode,
                                  f"--scoring {driver.meta.get('scoring')}", where="run")
        if warning is not None:
            warnings.append(warning)
    name = printable(args.start.name)
    said = fit_problem(driver, config.steps, f"the trials run {config.steps} (--steps)",
                       loaded[0])
    if said is not None:
        warnings.append(f"racearena evolve: warning: {name} {said}: the file's options stand")
    return warnings


def _check_start(driver: Any, stored: Any, checkpoint: Path, start: Path) -> None:
    """``--start`` given again with ``--resume`` must be the driver the run started from.

    Raises:
        UserError: ``CHECKPOINT: --start: the run was not started from START`` (another kind,
            other options or another genome, or no start at all).
    """
    if driver is None:
        return
    import numpy as np

    same = (stored.start is not None and driver.kind == stored.kind
            and driver.controller.options() == dict(stored.options)
            and np.array_equal(driver.genome, stored.start))
    if not same:
        raise UserError(f"{checkpoint}: --start: the run was not started from {start}")


def run(args: argparse.Namespace) -> int:
    """``racearena evolve ...``: parse, validate, run, report."""
    import tracks
    from agents.registry import cli_controller
    from tournaments.backends import make_backend
    from tournaments.evaluate import default_scoring
    from tournaments.run import CHECKPOINT, RunConfig, evolve, load_checkpoint

    _check_counts(args)
    given = _given(args)
    start = _start_driver(args)
    if args.resume is not None:
        folder = args.resume
        check_resume_out("evolve", args.out, folder)
        try:
            stored, _ = load_checkpoint(folder)
        except FileNotFoundError:
            raise UserError(
                f"{folder}: no run to resume ({CHECKPOINT} missing; is the folder right? A "
                "run stopped before its first generation starts again with --out)"
            ) from None
        except ValueError as err:
            raise UserError(str(err)) from None
        _check_resumed(args, given, stored, folder / CHECKPOINT)
        _check_start(start, stored, folder / CHECKPOINT, args.start)
        generations = args.generations or stored.generations
        if generations < stored.generations:
            raise UserError(
                f"racearena evolve: --generations {generations} is fewer than the run's "
                f"{stored.generations}"
            )
        config = RunConfig(kind=stored.kind, tracks=stored.tracks, generations=generations)
    else:
        if (args.controller is None and start is None) or args.out is None:
            raise UserError("racearena evolve: give --controller (or --start DRIVER.json) and "
                            "--out (or --resume DIR)")
        folder = args.out
        check_new(folder, CHECKPOINT, "run")  # before the tracks are read: at once
        names = given.get("tracks", ("classic",))
        loaded = [tracks.load(name) for name in names]  # a bad track file: one TrackError line
        _check_track_names(names, loaded)
        try:
            if start is not None:
                controller = start.controller
                kind, options = start.kind, controller.options()
            else:
                controller = cli_controller(
                    args.controller,
                    no_wall_sensors=args.no_wall_sensors,
                    no_aim_sensor=args.no_aim_sensor,
                )
                kind, options = args.controller, {
                    k: v
                    for k, v in (
                        ("wall_sensors", False if args.no_wall_sensors else None),
                        ("aim_sensor", False if args.no_aim_sensor else None),
                    )
                    if v is not None
                }
            config = RunConfig(
                kind=kind,
                options=options,
                tracks=names,
                regime=given.get("regime", "fixed"),
                generations=args.generations or 100,
                population=given.get("population", 100),
                seed=given.get("seed", 0),
                algorithm=given.get("algorithm", "paper"),
                scoring=given.get("scoring") or default_scoring([t.name for t in loaded]),
                steps=args.steps or 500,
                sigma0=3.0 if args.sigma0 is None else args.sigma0,
                start=None if start is None else start.genome,  # a tuple of floats in it
            )
        except ValueError as err:
            raise UserError(f"racearena evolve: {err}") from None
        if args.sigma0 is not None and config.algorithm != "cmaes":
            raise UserError("racearena evolve: --sigma0 applies to --algorithm cmaes only")
        if config.algorithm == "cmaes" and controller.integer_genome:
            raise UserError(
                f"racearena evolve: --algorithm cmaes needs real-valued genes; "
                f"{kind} genes are integers (use --algorithm paper)"
            )
        _check_genes(config, loaded)
        if start is not None:
            from tournaments.run import make_controller, resolve_options, start_genome

            try:
                start_genome(config, make_controller(resolve_options(config, loaded)))
            except ValueError as err:
                raise UserError(f"racearena evolve: --start {args.start}: {err}") from None
    try:
        backend = make_backend(args.backend)
    except UserError as err:  # its options, named as the other commands' are
        raise UserError(f"racearena evolve: {err}") from None
    if backend.device == "cuda":
        _check_cuda(config if args.resume is None else stored)
    if start is not None and args.resume is None:
        for warning in _start_warnings(args, start, config, loaded):
            print(warning, file=sys.stderr)
    if args.resume is None:
        for name, track in zip(names, loaded, strict=True):
            for warning in track_warnings("evolve", name, track, config.regime == "random"):
                print(warning, file=sys.stderr)
    note_first_run("evolve", "trials_kernel", quiet=args.quiet)
    # A resume that extends the run says so again: without it, the run would end where it was.
    more = (f" --generations {args.generations}"
            if args.resume is not None and args.generations is not None else "")
    resumable(f"racearena evolve --resume {quoted(folder)}{more}", folder / CHECKPOINT)
    try:
        summary = evolve(config, folder, resume=args.resume is not None, evaluator=backend,
                         progress=not args.quiet)
    except OSError as err:
        raise UserError(f"{folder}: cannot write the run ({err.strerror or err})") from None
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        best = folder / summary["best_driver"]
        trials = summary["test_trials"]
        fresh = (f", {summary['test_fitness']:.2f} on {trials} fresh starts" if trials > 1
                 else "")
        print(
            f"{folder}: best fitness {summary['best_fitness']:.2f}{fresh} after "
            f"{summary['generations']} generations ({summary['wall_seconds']:.1f} s, "
            f"{summary['car_steps_per_second']:.0f} car-steps/s); driver {best}"
        )
    return 0
