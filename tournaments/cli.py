"""The ``racearena`` command: parses arguments and hands over to the library.

Every subcommand lives in a module of :mod:`tournaments.commands` that exposes
``register(subparsers)``; adding a command is adding its module name to :data:`COMMANDS`.
Problems the user can fix (:class:`tournaments.errors.UserError`, :class:`tracks.TrackError`,
:class:`agents.DriverFileError`, and file-system errors on the paths they gave,
:class:`OSError`) are printed as one line on stderr with exit status 2, never as a traceback.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import os
import signal
import sys
import threading
from collections.abc import Iterator, Sequence
from typing import Any, NoReturn

from tournaments.errors import (
    EXIT_HUNG_UP,
    EXIT_INTERRUPTED,
    EXIT_OK,
    EXIT_TERMINATED,
    EXIT_USAGE,
    UserError,
    WorkerLost,
)

COMMANDS = (
    "tracks",
    "evolve",
    "reproduce",
    "race",
    "replay",
    "play",
    "bench",
    "tournament",
)
"""Modules of :mod:`tournaments.commands`, in the order ``--help`` lists them."""


class ArgumentParser(argparse.ArgumentParser):
    """argparse, reporting a usage error as one line (``prog: error: message``), status 2."""

    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message} (see --help)\n")


def package_version(package: str = "racearena") -> str:
    """The installed version of ``package`` (``"not installed"`` where it is not)."""
    import importlib.metadata

    try:
        return importlib.metadata.version(package)
    except importlib.metadata.PackageNotFoundError:
        return "not installed"


def build_parser() -> ArgumentParser:
    """The parser of ``racearena`` with every command of :data:`COMMANDS` registered."""
    parser = ArgumentParser(
        prog="racearena",
        description="Simulated car racing on many tracks, and the evolution of its drivers.",
    )
    parser.add_argument("--version", action="version",
                        version=f"racearena {package_version()}")
    sub = parser.add_subparsers(
        dest="command", metavar="COMMAND", required=True, parser_class=ArgumentParser
    )
    for name in COMMANDS:
        importlib.import_module(f"tournaments.commands.{name}").register(sub)
    return parser


def _os_error(e: OSError) -> str:
    """One line for a file-system error: the file(s), then the reason."""
    reason = e.strerror or str(e) or type(e).__name__
    files = [str(f) for f in (e.filename, e.filename2) if f is not None]
    line = f"racearena: {' -> '.join(files)}: {reason}" if files else f"racearena: {reason}"
    return _one_line(line)


def _one_line(message: str) -> str:
    """An error message on one line, a control character in it (a NUL or a newline in a file
    name) escaped, so that what the terminal shows is what the file is called."""
    from tracks.schema import printable

    return printable(" ".join(message.splitlines()))


def _user_errors() -> tuple[type[Exception], ...]:
    from agents.files import DriverFileError
    from arena.replay import ReplayError
    from tracks import TrackError

    return (UserError, TrackError, DriverFileError, ReplayError)


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised as Ctrl-C's exception, so that a run stops as cleanly (its pool of
    workers shut down, no half-written file) whichever signal stopped it."""


class HungUp(Terminated):
    """SIGHUP (the terminal closed), stopping a run as SIGTERM does."""


_stop_under_way = False
"""Whether :func:`_stop` has raised its stop: the signals after it are ignored."""


def _stop(signum: int, frame: object) -> None:
    """The command line's handler of SIGINT, SIGTERM and SIGHUP: the first raises its stop
    (KeyboardInterrupt, :class:`Terminated`, :class:`HungUp`), every later one is ignored.

    Deciding here, in the one handler call, leaves no moment for a second signal to raise
    again: when a stop's own work switched the handlers to ``SIG_IGN`` (:func:`stops_held`), a
    burst of signals could land before the switch, one raising inside the handling of
    another, so that the held generations went unwritten and the command ended with a
    traceback (2 of 6 bursts of three Ctrl-C within a millisecond did so).
    """
    global _stop_under_way
    if _stop_under_way:
        return
    _stop_under_way = True
    if signum == signal.SIGINT:
        raise KeyboardInterrupt
    _terminate(signum, frame)


def _terminate(signum: int, frame: object) -> NoReturn:
    raise HungUp if signum == getattr(signal, "SIGHUP", None) else Terminated


def _catch_stops() -> None:
    """Handle SIGINT (where it has Python's own handler), SIGTERM and SIGHUP (only where
    nothing, such as ``nohup``, set its handling already) with :func:`_stop`."""
    global _stop_under_way
    _stop_under_way = False
    if signal.getsignal(signal.SIGINT) is signal.default_int_handler:  # not ignored (cmd &)
        signal.signal(signal.SIGINT, _stop)
    signal.signal(signal.SIGTERM, _stop)
    hang_up = getattr(signal, "SIGHUP", None)  # none on Windows
    if hang_up is not None and signal.getsignal(hang_up) == signal.SIG_DFL:
        signal.signal(hang_up, _stop)


def stop_handlers() -> list[tuple[int, Any]]:
    """The handlers of the signals that stop a run (SIGINT, SIGTERM, SIGHUP), to put back
    where a library sets its own, or when :func:`main` returns; none off the main thread,
    where none can be set."""
    if threading.current_thread() is not threading.main_thread():
        return []
    names = ("SIGINT", "SIGTERM", "SIGHUP")  # SIGHUP: none on Windows
    kept = [(getattr(signal, n), signal.getsignal(getattr(signal, n)))
            for n in names if hasattr(signal, n)]
    return [(signum, handler) for signum, handler in kept if handler is not None]


@contextlib.contextmanager
def stops_held() -> Iterator[None]:
    """Ignore stops while a stop's own work is done (the generations a stopped run finished
    written down), the handlers put back after: a second Ctrl-C or SIGTERM then never cuts
    that writing short. Off the main thread, nothing changes."""
    held = stop_handlers()
    _ignore_stops(held)
    try:
        yield
    finally:
        for signum, handling in held:
            signal.signal(signum, handling)


def _ignore_stops(signals: Sequence[tuple[int, Any]]) -> None:
    """Ignore the stop ``signals`` from now on: a stop is under way, and a second signal would
    interrupt its message, or the interpreter's exit, with a traceback."""
    for signum, _ in signals:
        signal.signal(signum, signal.SIG_IGN)


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``racearena`` with ``argv`` (default: the process's arguments); returns the exit
    status (130 after Ctrl-C, at any moment: the commands' imports take seconds; 143 after
    SIGTERM and 129 after SIGHUP, which stop a run the same way). Once a stop has begun to
    end the command, further stops are ignored; the signals' handling is put back as it was
    when ``main`` returns, except after a stop of the process's own command (``argv`` None),
    which exits next."""
    from tournaments.commands import forget_resumable

    _escape_unprintable_output()
    forget_resumable()
    previous = stop_handlers()
    if previous:  # on the main thread
        _catch_stops()
    stopped = False
    try:
        return _run(argv)
    except KeyboardInterrupt as stop:
        stopped = True
        _ignore_stops(previous)
        from tournaments.commands import resume_hint

        hint = resume_hint()
        what = ("hung up" if isinstance(stop, HungUp)
                else "terminated" if isinstance(stop, Terminated) else "interrupted")
        try:
            print(f"racearena: {what}" + (f"; continue with: {hint}" if hint else ""),
                  file=sys.stderr)
        except OSError:  # the terminal is gone
            pass
        if isinstance(stop, HungUp):
            return EXIT_HUNG_UP
        return EXIT_TERMINATED if isinstance(stop, Terminated) else EXIT_INTERRUPTED
    finally:
        if not (stopped and argv is None):
            for signum, handling in previous:
                signal.signal(signum, handling)


def _command_parser(parser: argparse.ArgumentParser,
                    words: Sequence[str]) -> argparse.ArgumentParser:
    """The parser of the (sub)command that ``words`` name (``racearena tracks render``'s for
    ``["tracks", "render", ...]``), ``parser`` itself for none."""
    for word in words:
        commands = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
        if not commands:
            break
        if word in commands[0].choices:
            parser = commands[0].choices[word]
    return parser


def _run(argv: Sequence[str] | None) -> int:
    """:func:`main` without its handling of Ctrl-C."""
    parser = build_parser()
    words = list(sys.argv[1:] if argv is None else argv)
    try:
        args, extra = parser.parse_known_args(words)
        if extra:  # said in one line by the command they were given to
            _command_parser(parser, words).error(f"unrecognized arguments: {' '.join(extra)}")
    except SystemExit as e:  # --help, or a usage error already printed
        return e.code if isinstance(e.code, int) else EXIT_USAGE
    try:
        status: int = args.func(args)
    except Exception as e:  # a stop (KeyboardInterrupt) is no Exception: it reaches main as is
        return _failed(e)
    return status


def _failed(e: Exception) -> int:
    """The exit status of a command that raised ``e``, its line printed; ``e`` raised again
    where it is no error of the user's.

    Raises:
        KeyboardInterrupt: a stop that ``e`` wraps (Python turns a Ctrl-C inside a class's
            ``__set_name__``, as importing matplotlib runs it, into a RuntimeError).
    """
    stop = _stop_within(e)
    if stop is not None:
        raise stop from None
    if isinstance(e, _user_errors()):  # imported only now: never while a stop interrupts
        line = _one_line(str(e)) or type(e).__name__
        if isinstance(e, WorkerLost):
            from tournaments.commands import resume_hint

            hint = resume_hint()
            line += f"; continue with: {hint}" if hint else ""
        print(line, file=sys.stderr)
        return EXIT_USAGE
    if isinstance(e, BrokenPipeError):  # e.g. `racearena tracks list | head`
        _silence_closed_streams()
        return EXIT_OK
    if isinstance(e, OSError):  # a path the user gave: unwritable, not a folder, exists, full
        print(_os_error(e), file=sys.stderr)
        return EXIT_USAGE
    raise e


def _stop_within(e: BaseException) -> KeyboardInterrupt | None:
    """The stop among the causes and contexts of ``e``, or None."""
    seen: set[int] = set()
    cause: BaseException | None = e
    while cause is not None and id(cause) not in seen:
        if isinstance(cause, KeyboardInterrupt):
            return cause
        seen.add(id(cause))
        cause = cause.__cause__ or cause.__context__
    return None


def _escape_unprintable_output() -> None:
    """Print what the terminal's encoding cannot show as backslash escapes (as Python's stderr
    already does) instead of failing: a file name of bytes that are not UTF-8 (``ok
    f/\\udcff.yaml``), a driver's name in a replay made elsewhere."""
    for stream in (sys.stdout, sys.stderr):
        reconfigure = getattr(stream, "reconfigure", None)
        if reconfigure is not None and getattr(stream, "errors", None) == "strict":
            try:
                reconfigure(errors="backslashreplace")
            except (ValueError, OSError):  # pragma: no cover - a stream that cannot change
                pass


def _silence_closed_streams() -> None:
    """Point stdout and stderr at the null device where their reader has gone, so that
    Python's flush at exit does not fail on them (and turn the exit status to 120)."""
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (BrokenPipeError, ValueError):
            try:
                os.dup2(os.open(os.devnull, os.O_WRONLY), stream.fileno())
            except (OSError, ValueError):
                pass


if __name__ == "__main__":
    sys.exit(main())
