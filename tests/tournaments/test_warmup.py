"""The background compile of the races' kernels: started only where it helps, and its tiny
races run from the task a tournament hands it."""

from __future__ import annotations

import subprocess
from pathlib import Path
from typing import Any

import pytest

from tournaments import config as config_lib
from tournaments import pipeline, warmup
from tournaments.stages.common import load_tracks


def _task() -> dict[str, Any]:
    config = config_lib.quick(config_lib.default())
    return pipeline._races_warmup(config, load_tracks(config))


def test_nothing_starts_with_a_warm_cache_or_one_core(monkeypatch: pytest.MonkeyPatch) -> None:
    started: list[object] = []
    monkeypatch.setattr(subprocess, "Popen", lambda *a, **k: started.append(a))
    monkeypatch.setattr(warmup, "races_compiled", lambda: True)
    assert warmup.start(_task()) is None
    monkeypatch.setattr(warmup, "races_compiled", lambda: False)
    monkeypatch.setattr(warmup, "usable_cores", lambda: 1)
    assert warmup.start(_task()) is None
    assert started == []
    warmup.finish(None)
    warmup.stop(None)


def test_the_background_process_runs_the_tiny_races(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(warmup, "races_compiled", lambda: False)
    monkeypatch.setattr(warmup, "usable_cores", lambda: 2)
    process = warmup.start(_task())
    assert process is not None
    warmup.finish(process)
    assert process.returncode == 0
    # Without the scripted baseline, two copies of the driver race.
    warmup.tiny_races({**_task(), "baseline": False, "scoring": "paper", "collisions": False,
                       "record": False})


def test_waiting_for_the_compile_is_said_only_while_it_runs() -> None:
    class Process:
        def __init__(self, running: bool) -> None:
            self.running = running

        def poll(self) -> int | None:
            return None if self.running else 0

        def wait(self, timeout: float | None = None) -> int:
            self.running = False
            return 0

    said: list[str] = []
    warmup.finish(Process(running=False), log=said.append)  # type: ignore[arg-type]
    assert said == []
    running = Process(running=True)
    warmup.finish(running, log=said.append)  # type: ignore[arg-type]
    assert said == ["waiting for the races' simulator to finish compiling (first run on this "
                    "machine)"]
    assert not running.running


def test_a_tournament_stops_the_background_process_when_it_ends(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A stage that fails (or Ctrl-C) ends the background process at once."""
    calls: list[str] = []

    class Process:
        def __init__(self, task: dict[str, Any]) -> None:
            calls.append(f"start {task['track']}")

    monkeypatch.setattr(warmup, "start", Process)
    monkeypatch.setattr(warmup, "finish", lambda p, **k: calls.append("finish"))
    monkeypatch.setattr(warmup, "stop", lambda p: calls.append("stop"))

    def broken(*args: object) -> None:
        calls.append("generalist")
        raise KeyboardInterrupt

    monkeypatch.setattr(pipeline, "generalist_stage", broken)
    config = config_lib.quick(config_lib.default())
    with pytest.raises(KeyboardInterrupt):
        pipeline.run_tournament(config, tmp_path / "t", progress=False)
    first = load_tracks(config).entry(load_tracks(config).raced[0])
    assert calls == [f"start {first}", "generalist", "stop"]


def test_an_empty_cache_is_told_apart(tmp_path: Path) -> None:
    """Against an empty numba cache, the kernels read as not cached (so the cache's layout is
    still the one :func:`tournaments.warmup.cached` reads); an unknown name reads as cached."""
    import os
    import sys

    probe = ("from tournaments import warmup; "
             "print(warmup.cached('trials_kernel'), warmup.races_compiled(), "
             "warmup.first_run_note('step_kernel') == warmup.FIRST_RUN_NOTE)")
    run = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                         env={**os.environ, "NUMBA_CACHE_DIR": str(tmp_path)}, check=True)
    assert run.stdout.split() == ["False", "False", "True"]
    assert warmup.cached("no_such_kernel")


def test_commands_say_when_a_run_compiles_first(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    from tournaments.commands import note_first_run

    monkeypatch.setattr(warmup, "cached", lambda name: name != "step_kernel")
    note_first_run("race", "step_kernel")
    note_first_run("race", "step_kernel", quiet=True)
    note_first_run("evolve", "trials_kernel")
    assert capsys.readouterr().err == f"racearena race: {warmup.FIRST_RUN_NOTE}\n"


def _subreaper(on: bool) -> bool:
    """Make this process the one orphans of its descendants are handed to (Linux), so that it
    can read how they ended; False where that is not possible."""
    import ctypes
    import ctypes.util

    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        return libc.prctl(36, int(on), 0, 0, 0) == 0  # PR_SET_CHILD_SUBREAPER
    except (OSError, AttributeError):
        return False


def test_the_background_process_leaves_when_its_tournament_is_killed() -> None:
    """A tournament killed outright (SIGKILL) runs no clean-up: its background compile sees
    that its parent is gone and leaves at once (status 1), before its tiny races are over
    (which would end it with status 0)."""
    import json
    import os
    import sys

    if not _subreaper(True):
        pytest.skip("needs Linux's PR_SET_CHILD_SUBREAPER to see how the process ended")
    script = (
        "import json, time\n"
        "from tournaments import warmup\n"
        "warmup.races_compiled = lambda: False\n"
        "warmup.usable_cores = lambda: 2\n"
        f"p = warmup.start(json.loads({json.dumps(json.dumps(_task()))}))\n"
        "print(p.pid, flush=True)\n"
        "time.sleep(600)\n"
    )
    main = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
    try:
        assert main.stdout is not None
        child = int(main.stdout.readline())
        main.kill()  # SIGKILL at once: no clean-up runs in the tournament's process
        main.wait()
        _, status = os.waitpid(child, 0)  # handed to this process, the subreaper
        assert os.WIFEXITED(status) and os.WEXITSTATUS(status) == 1
    finally:
        main.kill()
        _subreaper(False)
