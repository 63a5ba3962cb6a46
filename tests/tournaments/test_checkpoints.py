"""When runs write their checkpoints and history files (tournaments.checkpoints): paced, the
history appended, and whatever stops a run, the generations it finished kept."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

import tournaments.checkpoints as checkpoints
import tournaments.evolution as strategies
from tournaments.checkpoints import HistoryFile, Pacer, history_line
from tournaments.evaluate import SerialEvaluator
from tournaments.evolution import load_state
from tournaments.run import HISTORY_COLUMNS, RunConfig, evolve, read_history

ROWS = [[0.0, 1.5, 0.25, 0.0, -1.0, 0.125], [1.0, 2.0, 1.0 / 3.0, 0.5, 0.0, 0.0625],
        [2.0, 2.5, 1.0, 1.0, 0.1, 0.03125]]


def test_history_line_keeps_every_float_and_the_integer_columns() -> None:
    line = history_line([3.0, 2.0, 1.0 / 3.0, -0.0, 1e-300], 2)
    assert line == "3,2,0.3333333333333333,-0.0,1e-300"
    assert [float(v) for v in line.split(",")[2:]] == [1.0 / 3.0, -0.0, 1e-300]


def test_an_extended_history_is_the_file_written_whole(tmp_path: Path) -> None:
    grown = HistoryFile(tmp_path / "grown.csv", HISTORY_COLUMNS, 1)
    assert not grown.path.exists()  # nothing is written before the first rows
    for k in range(1, len(ROWS) + 1):
        grown.extend(ROWS[:k])
        assert grown.rows == k
    grown.extend(ROWS)  # nothing new: nothing appended
    whole = HistoryFile(tmp_path / "whole.csv", HISTORY_COLUMNS, 1)
    whole.rewrite(ROWS)
    assert grown.path.read_text() == whole.path.read_text()
    assert grown.path.read_text().splitlines()[0] == ",".join(HISTORY_COLUMNS)
    np.testing.assert_array_equal(read_history(grown.path), ROWS)


def test_a_history_file_removed_meanwhile_is_written_whole_again(tmp_path: Path) -> None:
    history = HistoryFile(tmp_path / "h.csv", HISTORY_COLUMNS, 1)
    history.extend(ROWS[:2])
    history.path.unlink()
    history.extend(ROWS)
    np.testing.assert_array_equal(read_history(history.path), ROWS)


def test_a_pacer_is_due_at_once_then_after_its_interval() -> None:
    slow = Pacer(3600.0)
    assert slow.due()
    slow.wrote()
    assert not slow.due()
    eager = Pacer(0.0)
    eager.wrote()
    assert eager.due()
    assert Pacer().seconds == checkpoints.CHECKPOINT_SECONDS


def _tiny(generations: int = 6) -> RunConfig:
    return RunConfig(kind="sensor", generations=generations, population=6, steps=40, seed=5)


class _Stop(Exception):
    pass


def _count_writes(monkeypatch: pytest.MonkeyPatch) -> list[int]:
    """The generation of every checkpoint :func:`tournaments.evolution.save_state` writes."""
    written: list[int] = []
    save = strategies.save_state

    def counting(state: dict[str, Any], path: Path) -> Path:
        written.append(int(state["generation"]))
        return save(state, path)

    monkeypatch.setattr("tournaments.checkpoints.save_state", counting)
    return written


@pytest.mark.parametrize("seconds, expected", [(3600.0, [1, 6]), (0.0, [1, 2, 3, 4, 5, 6])])
def test_evolve_writes_its_first_and_last_generation_and_when_due(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, seconds: float, expected: list[int]
) -> None:
    monkeypatch.setattr(checkpoints, "CHECKPOINT_SECONDS", seconds)
    written = _count_writes(monkeypatch)
    evolve(_tiny(), tmp_path / "run", progress=False)
    assert written == expected
    state = load_state(tmp_path / "run" / "checkpoint.npz")
    np.testing.assert_array_equal(read_history(tmp_path / "run" / "history.csv"),
                                  state["run_history"])


@pytest.mark.parametrize("where", ["on_generation", "evaluation"])
def test_a_stopped_run_keeps_every_generation_it_finished(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, where: str
) -> None:
    monkeypatch.setattr(checkpoints, "CHECKPOINT_SECONDS", 3600.0)
    written = _count_writes(monkeypatch)
    out = tmp_path / "cut"
    seen: list[int] = []

    def hook(done: int) -> None:
        seen.append(int(load_state(out / "checkpoint.npz")["generation"]))
        if where == "on_generation" and done == 4:
            raise _Stop

    class Failing(SerialEvaluator):
        def evaluate(self, tasks: Any) -> Any:
            if len(seen) == 4:  # the fifth generation's trials fail
                raise _Stop
            return super().evaluate(tasks)

    evaluator = Failing() if where == "evaluation" else None
    with pytest.raises(_Stop):
        evolve(_tiny(), out, progress=False, on_generation=hook, evaluator=evaluator)
    assert seen == [1, 1, 1, 1]  # on disk while it ran: the first generation only
    assert written == [1, 4]  # and the fourth when it stopped
    state = load_state(out / "checkpoint.npz")
    assert int(state["generation"]) == 4
    np.testing.assert_array_equal(read_history(out / "history.csv"), state["run_history"])
    # Resumed, it ends as an uninterrupted run does.
    resumed = evolve(_tiny(), out, resume=True, progress=False)
    whole = evolve(_tiny(), tmp_path / "whole", progress=False)
    assert resumed["best_fitness"] == whole["best_fitness"]
    np.testing.assert_array_equal(read_history(out / "history.csv")[:, :5],
                                  read_history(tmp_path / "whole" / "history.csv")[:, :5])


def test_a_second_ctrl_c_while_a_stopped_run_writes_down_its_generations_is_ignored(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The generations a stopped run finished are written whole even when another Ctrl-C
    arrives meanwhile (it cut the write short before, and the work of the last second was
    lost); Ctrl-C works again after."""
    import os
    import signal
    import time

    monkeypatch.setattr(checkpoints, "CHECKPOINT_SECONDS", 3600.0)
    save = strategies.save_state
    before = signal.getsignal(signal.SIGINT)

    def interrupted_while_saving(state: dict[str, Any], path: Path) -> Path:
        if int(state["generation"]) > 1:  # the stop's own checkpoint
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.05)  # where the second stop would be raised
        return save(state, path)

    monkeypatch.setattr("tournaments.checkpoints.save_state", interrupted_while_saving)

    def hook(done: int) -> None:
        if done == 4:
            raise KeyboardInterrupt

    out = tmp_path / "cut"
    signal.signal(signal.SIGINT, signal.default_int_handler)  # as in a terminal
    try:
        with pytest.raises(KeyboardInterrupt):
            evolve(_tiny(), out, progress=False, on_generation=hook)
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    finally:
        signal.signal(signal.SIGINT, before)
    state = load_state(out / "checkpoint.npz")
    assert int(state["generation"]) == 4
    np.testing.assert_array_equal(read_history(out / "history.csv"), state["run_history"])


def test_a_stop_between_the_checkpoint_and_its_history_rows_leaves_them_agreeing(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # Ctrl-C after the third checkpoint is written, before its row is appended.
    monkeypatch.setattr(checkpoints, "CHECKPOINT_SECONDS", 0.0)
    extend = HistoryFile.extend
    calls = []

    def interrupted(self: HistoryFile, rows: Any) -> None:
        calls.append(len(rows))
        if len(calls) == 3:
            raise KeyboardInterrupt
        extend(self, rows)

    monkeypatch.setattr(HistoryFile, "extend", interrupted)
    out = tmp_path / "cut"
    with pytest.raises(KeyboardInterrupt):
        evolve(_tiny(), out, progress=False)
    state = load_state(out / "checkpoint.npz")
    assert int(state["generation"]) == 3
    np.testing.assert_array_equal(read_history(out / "history.csv"), state["run_history"])
