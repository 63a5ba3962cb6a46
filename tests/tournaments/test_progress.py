"""Progress output: drawn on stderr, and never the reason a run stops."""

from __future__ import annotations

import errno
import io
import sys
import time

import pytest

from tournaments import cli
from tournaments.cli import main
from tournaments.progress import LateProgress, ProgressBar
from tournaments.stages.common import Log


class _ClosedPipe(io.StringIO):
    """A stream whose reader has gone (``| head`` after its lines)."""

    def write(self, text: str) -> int:
        raise BrokenPipeError(32, "Broken pipe")

    def flush(self) -> None:
        raise BrokenPipeError(32, "Broken pipe")


def test_a_bar_draws_lines_then_stops_quietly_when_its_reader_goes() -> None:
    out = io.StringIO()
    bar = ProgressBar(4, label="run", stream=out, log_interval=0.0)
    bar.update(2, best=1.5)
    assert out.getvalue().startswith("run [############------------] 2/4  best 1.50")
    assert "left" not in out.getvalue()  # nothing yet to measure a rate over
    gone = ProgressBar(4, stream=_ClosedPipe(), log_interval=0.0)
    for done in range(1, 5):
        gone.update(done)  # no BrokenPipeError: the work goes on
    gone.close()


class _HungUpTerminal(io.StringIO):
    """A terminal that closed (the ssh session ended): writes fail with EIO."""

    def write(self, text: str) -> int:
        raise OSError(errno.EIO, "Input/output error")


def test_a_bar_on_a_terminal_that_hung_up_stops_quietly() -> None:
    """So that the hang-up stops the run as SIGTERM does, not as an error writing."""
    bar = ProgressBar(4, stream=_HungUpTerminal(), log_interval=0.0)
    bar.update(1)
    bar.close()


@pytest.mark.skipif(not hasattr(__import__("os"), "openpty"), reason="needs a pty")
def test_a_bar_on_a_terminal_stays_within_its_width() -> None:
    """A line as wide as the terminal or wider wraps, and every redraw then leaves a row."""
    import fcntl
    import os
    import struct
    import termios

    master, slave = os.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 40, 0, 0))  # 40 columns
    with os.fdopen(slave, "w") as terminal:
        bar = ProgressBar(600, label="sensor classic fixed seed 0", stream=terminal)
        bar.update(392, best=7.17, mean=5.32)
        drawn = os.read(master, 1000).decode()
        bar.update(393, best=7.2)
        again = os.read(master, 1000).decode()
    os.close(master)
    for text in (drawn, again):
        assert text.startswith("\r") and text.endswith("\x1b[K")
        shown = text[1:-3]
        assert len(shown) == 39 and shown.endswith("~"), repr(text)  # the last column free
    assert drawn[1:-4] == "sensor classic fixed seed 0 [" + "#" * 9  # its start, as it was


def test_sigterm_is_terminated_where_there_is_no_sighup(monkeypatch: pytest.MonkeyPatch) -> None:
    import signal

    monkeypatch.delattr(signal, "SIGHUP", raising=False)
    with pytest.raises(cli.Terminated) as stop:
        cli._terminate(signal.SIGTERM, None)
    assert not isinstance(stop.value, cli.HungUp)


def test_a_bar_says_how_long_is_left_at_the_rate_since_its_first_update(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    import tournaments.progress as progress

    clock = iter([0.0, 100.0, 102.0, 102.0, 106.0, 106.0, 110.0, 110.0])
    monkeypatch.setattr(progress.time, "perf_counter", lambda: next(clock))
    out = io.StringIO()
    bar = ProgressBar(600, stream=out, log_interval=0.0)  # made at 0 s
    bar.update(500)  # resumed at 500 of 600, at 100 s: no rate yet
    bar.update(502)  # 2 more in 6 s: 98 left at 3 s each
    bar.update(600)  # done: nothing left to say
    lines = out.getvalue().splitlines()
    assert lines[0].endswith("500/600  102s")
    assert lines[1].endswith("502/600  106s (about 294s left)")
    assert lines[2].endswith("600/600  110s")


def test_a_long_wait_is_said_in_the_units_a_person_reads() -> None:
    from tournaments.progress import _duration

    assert [_duration(s) for s in (42.4, 599.0, 1020.0, 5.4 * 3600, 12 * 86400, 1e30)] == [
        "42s", "599s", "17 min", "5.4 h", "12 days", "over a year"]  # not 30 digits of seconds


def test_the_log_falls_silent_when_stderr_closes(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(sys, "stderr", _ClosedPipe())
    log = Log(enabled=True)
    log("stage 1/6")
    assert log.enabled is False
    log("stage 2/6")  # nothing raised


def test_a_command_whose_output_closes_ends_with_status_0(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setattr(sys, "stdout", _ClosedPipe())
    assert main(["tracks", "list"]) == 0


@pytest.mark.parametrize("when", ["while the commands load", "while a command runs"])
def test_ctrl_c_at_any_moment_is_one_line_and_status_130(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], when: str
) -> None:
    def interrupt(*args: object, **kwargs: object) -> None:
        raise KeyboardInterrupt

    if when == "while the commands load":  # the imports take seconds
        monkeypatch.setattr(cli, "build_parser", interrupt)
    else:
        monkeypatch.setattr("tracks.names", interrupt)
    assert main(["tracks", "list"]) == 130
    assert capsys.readouterr().err == "racearena: interrupted\n"


def test_a_ctrl_c_that_python_wraps_in_another_error_is_still_the_interrupt(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """A Ctrl-C inside a class's __set_name__ (importing matplotlib runs many) reaches the
    command as a RuntimeError whose cause is the KeyboardInterrupt: a stop, not a crash."""
    def wrapped(*args: object, **kwargs: object) -> None:
        class Owner:
            class Attribute:
                def __set_name__(self, owner: type, name: str) -> None:
                    raise KeyboardInterrupt

            made = type("Made", (), {"x": Attribute()})

    monkeypatch.setattr("tracks.names", wrapped)
    with pytest.raises(RuntimeError) as raised:  # as Python gives it
        wrapped()
    assert isinstance(raised.value.__cause__ or raised.value.__context__, KeyboardInterrupt)
    assert main(["tracks", "list"]) == 130
    assert capsys.readouterr().err == "racearena: interrupted\n"


def test_a_ctrl_c_while_a_command_loads_its_error_types_is_the_interrupt(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """The user-error types are imported only for an error: a Ctrl-C that left an import half
    done never makes main import again (an AttributeError and a traceback before)."""
    def interrupt(*args: object, **kwargs: object) -> None:
        raise KeyboardInterrupt

    def broken() -> tuple[type[Exception], ...]:
        raise AttributeError("partially initialized module 'gymnasium' has no attribute")

    monkeypatch.setattr("tracks.names", interrupt)
    monkeypatch.setattr(cli, "_user_errors", broken)
    assert main(["tracks", "list"]) == 130
    assert capsys.readouterr().err == "racearena: interrupted\n"


def test_sigterm_stops_a_command_as_ctrl_c_does_with_status_143(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """SIGTERM (kill, a scheduler's time limit) raises Ctrl-C's exception, so the command's
    clean-up runs; the handler is the process's own again afterwards."""
    import os
    import signal

    cleaned = []

    def terminated(*args: object, **kwargs: object) -> None:
        try:
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(5)  # the handler raises at the next bytecode
        finally:
            cleaned.append(True)

    before = signal.getsignal(signal.SIGTERM)
    monkeypatch.setattr("tracks.names", terminated)
    assert main(["tracks", "list"]) == 143
    assert capsys.readouterr().err == "racearena: terminated\n"
    assert cleaned == [True]
    assert signal.getsignal(signal.SIGTERM) is before


@pytest.mark.parametrize("second", ["SIGTERM", "SIGINT"])
def test_a_second_stop_while_the_first_ends_the_command_is_ignored(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], second: str
) -> None:
    """A second signal while the stop's message is made (a double Ctrl-C, a scheduler's
    repeated SIGTERM) changes nothing: one line, status 143; the handlers are put back."""
    import os
    import signal

    import tournaments.commands

    def terminated(*args: object, **kwargs: object) -> None:
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(5)

    def hint_under_fire() -> None:
        os.kill(os.getpid(), getattr(signal, second))
        time.sleep(0.2)  # a handler would raise here
        return None

    before = {name: signal.getsignal(getattr(signal, name)) for name in ("SIGINT", "SIGTERM")}
    monkeypatch.setattr("tracks.names", terminated)
    monkeypatch.setattr(tournaments.commands, "resume_hint", hint_under_fire)
    assert main(["tracks", "list"]) == 143
    assert capsys.readouterr().err == "racearena: terminated\n"
    assert {n: signal.getsignal(getattr(signal, n)) for n in before} == before


def test_a_burst_of_stops_raises_once_and_the_stop_s_work_runs_whole(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """The signals right behind a stop's first (three Ctrl-C within a millisecond, Ctrl-C then
    SIGTERM) land before any clean-up can switch the handlers off: the handler itself ignores
    them, so the clean-up (a run writing the generations it finished) is not cut short."""
    import signal
    import threading

    cleaned = []

    def send(signum: int) -> None:
        # To this thread, not the process: a process's second pending signal may go to another
        # thread, whose handler then runs whenever that thread next runs (after this test).
        signal.pthread_kill(threading.get_ident(), signum)

    def burst(*args: object, **kwargs: object) -> None:
        try:
            send(signal.SIGINT)
            time.sleep(5)  # the handler raises at the next bytecode
        finally:  # the clean-up's first lines, under the rest of the burst
            send(signal.SIGINT)
            send(signal.SIGTERM)
            time.sleep(0.2)  # a handler would raise here
            cleaned.append(True)

    inherited = signal.signal(signal.SIGINT, signal.default_int_handler)  # as in a terminal
    try:
        before = {n: signal.getsignal(getattr(signal, n)) for n in ("SIGINT", "SIGTERM")}
        monkeypatch.setattr("tracks.names", burst)
        assert main(["tracks", "list"]) == 130
        assert capsys.readouterr().err == "racearena: interrupted\n"
        assert cleaned == [True]
        assert {n: signal.getsignal(getattr(signal, n)) for n in before} == before
        # The next command is stopped by its first signal again, and ignores the rest.
        assert main(["tracks", "list"]) == 130
        assert cleaned == [True, True]
    finally:
        signal.signal(signal.SIGINT, inherited)


def test_after_a_stop_the_process_command_leaves_further_stops_ignored(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """``racearena`` itself (no argv given) exits right after a stop: a signal during the
    interpreter's exit would print a traceback, or kill it with another status."""
    import signal

    def interrupt(*args: object, **kwargs: object) -> None:
        raise KeyboardInterrupt

    kept = cli.stop_handlers()
    monkeypatch.setattr(sys, "argv", ["racearena", "tracks", "list"])
    monkeypatch.setattr("tracks.names", interrupt)
    try:
        assert main() == 130
        assert all(signal.getsignal(signum) == signal.SIG_IGN for signum, _ in kept)
    finally:
        for signum, handler in kept:
            signal.signal(signum, handler)
    assert capsys.readouterr().err == "racearena: interrupted\n"


def test_late_progress_stays_silent_for_short_work_and_ends_its_line_otherwise() -> None:
    labels: list[int] = []

    def label() -> str:
        labels.append(1)
        return "work"

    quiet = io.StringIO()
    short = LateProgress(10, after=60.0, stream=quiet)
    for done in range(1, 11):
        short.update(done, label=label)
    short.close(total=10, label=label)
    assert quiet.getvalue() == "" and not labels  # the label is made only for a line drawn

    out = io.StringIO()
    late = LateProgress(10, after=0.0, every=0.0, stream=out)
    late.update(3, label=label)
    late.close(7, total=7, label=label)  # the work ended early, at 7
    lines = out.getvalue().splitlines()
    assert lines[0].startswith("work [") and " 3/10 " in lines[0]
    assert lines[-1].startswith(f"work [{'#' * 24}] 7/7") and len(labels) == 2
