"""Backends: in order, one interface, and the same tournament bit for bit on each of them."""

from __future__ import annotations

import importlib.util
import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

import tracks
from agents.registry import make_controller
from tournaments import config as C
from tournaments.backends import ProcessBackend, SerialBackend, make_backend, process_ended
from tournaments.batch import evaluate_groups, merge, run_groups, split
from tournaments.errors import UserError, WorkerLost
from tournaments.evaluate import EvalTask, evaluate
from tournaments.pipeline import run_tournament
from tracks.seeds import seeded_rng

TINY = """
name: tiny
tracks: {training: [classic, oval], heldout: [twisty]}
generalist: {population: 5, generations: 2, trials: 1, steps: 40, finalists: 2,
             selection_trials: 1}
specialists: {population: 4, generations: 2, trials: 1, steps: 40, finalists: 1,
              selection_trials: 1}
evaluation: {trials: 2, steps: 40}
races: {laps: 1, steps_per_lap: 60, qualifying_steps: 60, heat_size: 3, tracks: [oval]}
standings: {bootstrap: 5}
report: {replays: false}
"""
#: Outputs that must agree bit for bit between backends.
COMPARED = ("evaluation.json", "drivers/generalist.json", "drivers/specialist-oval.json",
            "drivers/scratch-classic.json", "races/oval.json")


def _genomes(n: int, seed: int) -> np.ndarray:
    c = make_controller("sensor")
    return np.random.default_rng(seed).normal(0.0, 0.7, (n, c.genome_size))


def _groups(steps: int = 60) -> list[EvalTask]:
    common = {"start": "random", "steps": steps, "scoring": "gates"}
    return [
        EvalTask("sensor", {}, _genomes(5, 1), ("classic", "oval"), (7, 1), trials=2, **common),
        EvalTask("sensor", {"evolve_sensors": False}, _genomes(3, 2), ("twisty",), (7, 2),
                 **common),
        EvalTask("sensor", {}, _genomes(4, 3), ("oval",), (7, 3), trials=3, **common),
    ]


def test_each_group_gets_what_evaluate_gives_it_from_its_own_seed():
    groups = _groups()
    together = run_groups(groups)
    for g, fit in zip(groups, together, strict=True):
        alone = evaluate(make_controller("sensor", **g.options), g.genomes,
                         [tracks.load(t) for t in g.tracks], trials=g.trials, start="random",
                         steps=60, scoring="gates", rng=seeded_rng(g.seed))
        np.testing.assert_array_equal(fit.per_trial, alone.per_trial)
        np.testing.assert_array_equal(fit.per_track_laps, alone.per_track_laps)
        assert fit.car_steps == alone.car_steps


def test_splitting_work_never_changes_the_result():
    groups = _groups(30)
    whole = run_groups(groups)
    for k in (2, 3, 5):
        plan = split(groups, k, min_cars=1)
        assert 1 < len(plan) <= k
        pieces: list[list] = [[] for _ in groups]
        for part in plan:
            batch = [groups[gi].piece(a, b) for gi, a, b in part]
            for (gi, _, _), fit in zip(part, run_groups(batch), strict=True):
                pieces[gi].append(fit)
        for w, p in zip(whole, pieces, strict=True):
            np.testing.assert_array_equal(merge(p).per_trial, w.per_trial)
    cars = sum(g.cars for g in groups)
    assert sum(b - a for part in split(groups, 4, min_cars=cars) for _, a, b in part) == 12
    assert len(split(groups, 4, min_cars=cars)) == 1


def test_backends_keep_the_order_and_speak_evaluator():
    task = EvalTask(kind="sensor", options={}, genomes=_genomes(2, 0), tracks=("oval",),
                    seed=(1,), start="random", steps=20, scoring="gates")
    with SerialBackend() as serial, ProcessBackend(jobs=2) as pool:
        assert pool.workers == 2 and serial.workers == 1
        items = [-5, 3, -1, 0, 7]
        assert pool.map(abs, items) == serial.map(abs, items) == [5, 3, 1, 0, 7]
        a, b = serial.evaluate([task])[0], pool.evaluate([task])[0]
        np.testing.assert_array_equal(a.per_trial, b.per_trial)
        ga = evaluate_groups(serial, _groups(20))
        gb = evaluate_groups(pool, _groups(20))
        for x, y in zip(ga, gb, strict=True):
            np.testing.assert_array_equal(x.per_trial, y.per_trial)


def test_bad_backend_arguments_are_one_line_errors():
    with pytest.raises(UserError, match="--backend: must be one of"):
        make_backend("gpu")
    for jobs in (0, 10**9):  # a billion workers was taken at its word (and reported)
        with pytest.raises(UserError, match=f"--jobs: must be 1..1024, got {jobs}"):
            make_backend("process", jobs=jobs)
    cpus = os.cpu_count() or 1
    with pytest.raises(UserError, match=rf"^--jobs: {cpus + 1} is more than the {cpus} CPUs"):
        make_backend("process", jobs=cpus + 1)  # taken, and reported as that many workers
    with pytest.raises(UserError, match="--address: only with --backend ray"):
        make_backend("process", address="auto")
    with pytest.raises(UserError, match="--jobs: not with --address"):  # was ignored
        make_backend("ray", jobs=2, address="auto")
    for name in ("serial", "cuda"):  # no workers to count: refused, not ignored
        refused = f"--jobs: only with --backend process or ray \\({name}"
        with pytest.raises(UserError, match=refused):
            make_backend(name, jobs=2)


@pytest.mark.skipif(importlib.util.find_spec("ray") is None, reason="ray is not installed")
def test_an_address_where_nothing_answers_is_refused_at_once():
    import socket

    with socket.socket() as s:  # a port that was free a moment ago: nothing listens there
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    with pytest.raises(UserError, match=f"--address 127.0.0.1:{port}: nothing answers there"):
        make_backend("ray", address=f"127.0.0.1:{port}")
    with pytest.raises(UserError, match="--address head: expected auto or HOST:PORT"):
        make_backend("ray", address="head")


class _FakeRay:
    """A stand-in for the ``ray`` module that records ``ray.init``'s arguments."""

    def __init__(self, fail: bool = False) -> None:
        self.inits: list[dict[str, object]] = []
        self.fail = fail

    def is_initialized(self) -> bool:
        return False

    def init(self, **kwargs: object) -> None:
        self.inits.append(kwargs)
        if self.fail:
            raise RuntimeError("no Ray here")

    def remote(self, **_: object) -> Callable[[Callable[..., object]], Callable[..., object]]:
        return lambda fn: fn


def test_starting_ray_keeps_racearenas_stop_handlers(monkeypatch: pytest.MonkeyPatch):
    """ray.init puts its own SIGTERM handler in (a stack dump, then exit status 15, no line
    saying how to continue): the backend puts the one it found back."""
    def mine(signum: int, frame: object) -> None:  # pragma: no cover - never called
        pass

    class Grabbing(_FakeRay):
        def init(self, **kwargs: object) -> None:
            super().init(**kwargs)
            signal.signal(signal.SIGTERM, signal.SIG_DFL)  # as Ray's own handler would

    previous = signal.signal(signal.SIGTERM, mine)
    try:
        monkeypatch.setitem(sys.modules, "ray", Grabbing())
        make_backend("ray", jobs=2)
        assert signal.getsignal(signal.SIGTERM) is mine
    finally:
        signal.signal(signal.SIGTERM, previous)


def test_a_ray_worker_lost_beyond_its_retries_is_one_line(monkeypatch: pytest.MonkeyPatch):
    """Ray's errors of lost work become WorkerLost (one line, with how to continue); a task's
    own error passes as it is."""
    import types

    class Crashed(Exception):
        pass

    class Lost(_FakeRay):
        exceptions = types.SimpleNamespace(WorkerCrashedError=Crashed)

        def put(self, value: object) -> object:
            return value

        def remote(self, **_: object):  # type: ignore[override]
            return lambda fn: types.SimpleNamespace(remote=lambda f, task: (f, task))

        def get(self, ref: tuple[Callable[[int], int], int]) -> int:
            fn, task = ref
            if task == 2:
                raise Crashed("The worker died unexpectedly")
            return fn(task)

        def cancel(self, ref: object) -> None:
            pass

    monkeypatch.setitem(sys.modules, "ray", Lost())
    backend = make_backend("ray", jobs=2)
    results = backend.imap(lambda k: 10 * k, [0, 1, 2, 3])
    assert [next(results), next(results)] == [0, 10]
    with pytest.raises(WorkerLost, match=r"^--backend ray: a worker ended before its task did "
                                         r"\(Crashed: killed, out of memory, or its node "
                                         r"lost\?\)$"):
        next(results)
    with pytest.raises(ZeroDivisionError):
        list(backend.imap(lambda k: 1 // k, [0]))


def test_quiet_starts_ray_without_its_info_lines(monkeypatch: pytest.MonkeyPatch):
    """``ray.init`` logs "Started a local Ray instance." at INFO; quiet asks it for WARNING."""
    import logging

    fake = _FakeRay()
    monkeypatch.setitem(sys.modules, "ray", fake)
    make_backend("ray", jobs=2, quiet=True)
    make_backend("ray", address="auto", quiet=True)
    make_backend("ray", jobs=2)
    assert fake.inits == [
        {"address": "local", "num_cpus": 2, "include_dashboard": False, "log_to_driver": False,
         "logging_level": logging.WARNING},
        {"address": "auto", "log_to_driver": False, "logging_level": logging.WARNING},
        {"address": "local", "num_cpus": 2, "include_dashboard": False, "log_to_driver": False,
         "logging_level": logging.INFO},
    ]


def test_tournament_quiet_reaches_ray(monkeypatch: pytest.MonkeyPatch, tmp_path: Path,
                                      capsys: pytest.CaptureFixture[str]):
    import logging

    from tournaments.cli import main

    fake = _FakeRay(fail=True)
    monkeypatch.setitem(sys.modules, "ray", fake)
    argv = ["tournament", "--quick", "--backend", "ray", "--jobs", "2", "--out"]
    assert main([*argv, str(tmp_path / "t"), "--quiet"]) == 2
    assert main([*argv, str(tmp_path / "u")]) == 2
    assert [i["logging_level"] for i in fake.inits] == [logging.WARNING, logging.INFO]
    err = capsys.readouterr().err.splitlines()
    assert err == ["racearena tournament: --address a local instance: cannot start or join Ray "
                   "(no Ray here)"] * 2


def _tournament(tmp: Path, backend) -> Path:
    out = tmp / backend.name
    with backend:
        run_tournament(C.parse(TINY, "tiny.yaml"), out, backend=backend, progress=False,
                       stop_after="races")
    return out


@pytest.fixture(scope="module")
def serial_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return _tournament(tmp_path_factory.mktemp("serial"), SerialBackend())


def _same(a: Path, b: Path) -> None:
    for name in COMPARED:
        assert (a / name).read_bytes() == (b / name).read_bytes(), name


def test_process_pool_gives_the_serial_tournament(serial_run: Path, tmp_path: Path):
    _same(serial_run, _tournament(tmp_path, ProcessBackend(jobs=2)))


@pytest.mark.slow
@pytest.mark.skipif(importlib.util.find_spec("ray") is None, reason="ray is not installed")
def test_ray_gives_the_serial_tournament(serial_run: Path, tmp_path: Path):
    import ray

    from tournaments.backends import RayBackend

    ray.init(address="local", num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        backend = RayBackend()
        assert backend.workers == 2
        _same(serial_run, _tournament(tmp_path, backend))
        assert ray.is_initialized()  # a connection made before is left to its owner
    finally:
        ray.shutdown()


_ORPHANS = """
import multiprocessing, time
from tournaments.backends import ProcessBackend
backend = ProcessBackend(jobs=2)
pool = backend._executor()
futures = [pool.submit(time.sleep, 120) for _ in range(2)]
while len(multiprocessing.active_children()) < 2:
    time.sleep(0.05)
print(" ".join(str(p.pid) for p in multiprocessing.active_children()), flush=True)
time.sleep(120)
"""


_CTRL_C = """
import multiprocessing, signal, sys, time
signal.signal(signal.SIGINT, signal.default_int_handler)  # as in a terminal, not as inherited
from concurrent.futures.process import BrokenProcessPool
from tournaments.backends import INTERRUPT_GRACE, ProcessBackend
backend = ProcessBackend(jobs=2)
pool = backend._executor()
try:
    try:
        busy = pool.submit(time.sleep, 120)
        pool.submit(time.sleep, 0).result()  # the other worker, idle after its task
        while len(multiprocessing.active_children()) < 2:
            time.sleep(0.05)
        print(" ".join(str(p.pid) for p in multiprocessing.active_children()), flush=True)
        busy.result()
    except BrokenProcessPool:  # the busy worker heard the Ctrl-C first: as the backend does
        time.sleep(INTERRUPT_GRACE)
except KeyboardInterrupt:  # from the moment the test may send it
    backend.close()
    sys.exit(130)
"""


def test_leaving_on_an_exception_stops_the_workers_in_their_tasks():
    """A SIGTERM or Ctrl-C sent to the main process alone (``kill PID``) does not reach the
    workers: leaving the backend on it stops them, instead of waiting for their tasks (a
    reproduction's whole runs; here 120 s sleeps)."""
    backend = ProcessBackend(jobs=2)
    with pytest.raises(KeyboardInterrupt), backend:
        pool = backend._executor()
        futures = [pool.submit(time.sleep, 120) for _ in range(3)]
        while not any(f.running() for f in futures):
            time.sleep(0.05)
        workers = list(pool._processes.values())  # type: ignore[attr-defined]
        assert workers
        raise KeyboardInterrupt
    # 60 s: a liveness bound, not a speed claim, shorter than the tasks
    assert all(process_ended(p, 60) for p in workers)
    assert not any(f.done() and not f.cancelled() and f.exception(timeout=0) is None
                   for f in futures)  # no task ran to its end
    assert backend.map(abs, [-2]) == [2]  # a new pool, should the backend be used again


def _interrupt_myself(_: object) -> None:
    os.kill(os.getpid(), signal.SIGINT)  # as a Ctrl-C that reaches this worker alone
    time.sleep(60)


@pytest.fixture
def ctrl_c_heard():
    """SIGINT handled as in a terminal (pytest-xdist's workers ignore it, and so would the
    pools they start, as a process started with SIGINT ignored does)."""
    before = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, before)


def test_a_worker_that_ends_alone_is_one_line_and_the_backend_recovers(ctrl_c_heard):
    with ProcessBackend(jobs=1) as backend:
        with pytest.raises(UserError, match="a worker process ended before its task did"):
            backend.map(_interrupt_myself, [0])
        assert backend.map(abs, [-3, 4]) == [3, 4]  # a new pool
        with pytest.raises(UserError, match="a worker process ended before its task did"):
            list(backend.imap_unordered(_interrupt_myself, [0]))
        assert backend.map(abs, [-5]) == [5]


def test_unordered_results_come_with_the_index_of_their_task():
    tasks = [-3, 4, -1, 0, 7, -2]
    with ProcessBackend(jobs=2) as backend:
        got = list(backend.imap_unordered(abs, tasks))
    assert sorted(k for k, _ in got) == list(range(len(tasks)))
    assert all(result == abs(tasks[k]) for k, result in got)


_CTRL_C_AFTER_THE_WORKER = """
import os, signal, subprocess, sys
from tournaments.backends import ProcessBackend
from tournaments.errors import UserError, WorkerLost

def task(_):  # the Ctrl-C ends this worker first and reaches the main process 0.1 s later
    subprocess.Popen(["sh", "-c", f"sleep 0.1; kill -INT {os.getppid()}"])
    os.kill(os.getpid(), signal.SIGINT)

if __name__ == "__main__":
    signal.signal(signal.SIGINT, signal.default_int_handler)  # as in a terminal, not inherited
    try:
        with ProcessBackend(jobs=1) as backend:
            backend.map(task, [0])
    except KeyboardInterrupt:
        sys.exit(130)
    except UserError:
        sys.exit(2)
"""


def test_a_ctrl_c_that_ends_a_worker_first_is_reported_as_the_interrupt(tmp_path: Path):
    script = tmp_path / "ctrl_c.py"  # a file: spawned workers import the task from it
    script.write_text(_CTRL_C_AFTER_THE_WORKER)
    run = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                         timeout=120, cwd=tmp_path)
    assert run.returncode == 130, run.stderr


@pytest.mark.skipif(not Path("/proc/self/status").exists(), reason="reads /proc")
def test_ctrl_c_ends_busy_and_idle_workers_without_a_traceback():
    main = subprocess.Popen([sys.executable, "-c", _CTRL_C], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        assert main.stdout is not None
        workers = [int(p) for p in main.stdout.readline().split()]
        assert len(workers) == 2
        os.killpg(main.pid, signal.SIGINT)  # as Ctrl-C: every process of the group
        _, err = main.communicate(timeout=60)  # a liveness bound, not a speed claim
        assert main.returncode == 130, err
        assert "Traceback" not in err and "KeyboardInterrupt" not in err, err
        assert not any(_alive(p) for p in workers)
    finally:
        main.kill()


_IGNORED_CTRL_C = """
import multiprocessing, signal, sys, time
assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN  # inherited, as under trap '' INT
from tournaments.backends import ProcessBackend
with ProcessBackend(jobs=1) as backend:
    pool = backend._executor()
    pool.submit(time.sleep, 0).result()  # the worker is set up
    print(multiprocessing.active_children()[0].pid, flush=True)
    assert pool.submit(time.sleep, 1.0).result() is None  # through the Ctrl-C
print("done", flush=True)
"""


def test_a_ctrl_c_ignored_by_the_main_process_is_ignored_by_its_workers():
    """Started with SIGINT ignored (``cmd &`` from a script, ``trap '' INT``), the main process
    carries on through a Ctrl-C to its group: so do its workers, whose own quiet exit would
    otherwise end the run as a lost worker."""
    main = subprocess.Popen([sys.executable, "-c", _IGNORED_CTRL_C], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN))
    try:
        assert main.stdout is not None
        worker = int(main.stdout.readline())
        os.killpg(main.pid, signal.SIGINT)  # as Ctrl-C: every process of the group
        out, err = main.communicate(timeout=60)  # a liveness bound, not a speed claim
        assert main.returncode == 0 and out == "done\n", err
        assert not _alive(worker)  # closed with the pool, not by the signal
    finally:
        main.kill()


_CTRL_C_AT_A_WORKERS_START = """
import multiprocessing, os, signal, threading, time
signal.signal(signal.SIGINT, signal.default_int_handler)  # as in a terminal
from tournaments.backends import ProcessBackend
with ProcessBackend(jobs=1) as backend:
    got = []
    work = threading.Thread(target=lambda: got.extend(backend.map(abs, [-2])))
    work.start()  # the backend's own submit spawns the worker
    while not multiprocessing.active_children():
        time.sleep(0.001)
    os.kill(multiprocessing.active_children()[0].pid, signal.SIGINT)  # while it starts
    work.join()
    print(got[0], flush=True)
"""


def test_a_ctrl_c_while_a_worker_starts_is_no_traceback(tmp_path: Path):
    """Spawned with SIGINT blocked, a worker never hears a Ctrl-C of its start-up inside
    multiprocessing's bootstrap (a traceback each before): it is held until the set-up,
    which ignores it (the main process, interrupted too, stops the pool)."""
    run = subprocess.run([sys.executable, "-c", _CTRL_C_AT_A_WORKERS_START],
                         capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert "Traceback" not in run.stderr and "KeyboardInterrupt" not in run.stderr, run.stderr
    assert run.returncode == 0 and run.stdout == "2\n", run.stderr


def _alive(pid: int) -> bool:
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return False
    return "\nState:\tZ" not in status  # a zombie has exited


@pytest.mark.skipif(not Path("/proc/self/status").exists(), reason="reads /proc")
def test_workers_leave_when_the_main_process_is_killed_outright():
    main = subprocess.Popen([sys.executable, "-c", _ORPHANS], stdout=subprocess.PIPE,
                            text=True)
    try:
        assert main.stdout is not None
        workers = [int(p) for p in main.stdout.readline().split()]
        assert len(workers) == 2 and all(_alive(p) for p in workers)
        main.kill()  # SIGKILL: no clean-up runs in the main process
        main.wait()
        deadline = time.monotonic() + 60.0  # a liveness bound, not a speed claim
        while any(_alive(p) for p in workers) and time.monotonic() < deadline:
            time.sleep(0.2)
        assert not any(_alive(p) for p in workers)
    finally:
        main.kill()


def test_cuda_backend_without_a_device_is_one_line(monkeypatch: pytest.MonkeyPatch):
    from arena import gpu

    monkeypatch.setattr(gpu, "available", lambda: False)
    with pytest.raises(UserError, match="--backend cuda: no CUDA device"):
        make_backend("cuda")


def test_cuda_backend_sends_every_evaluation_to_the_gpu_path(
    serial_run: Path, tmp_path: Path, gpu_on_host: list[int]
):
    """With the kernel run on the host in place of the device (bit for bit the CPU core), the
    cuda backend's tournament is the serial one, and every evaluation went through
    arena.gpu.drive."""
    calls = gpu_on_host
    backend = make_backend("cuda")
    assert backend.name == "cuda"
    _same(serial_run, _tournament(tmp_path, backend))
    # Generations of the generalist (2) and the specialists (2 on each of 2 tracks), the
    # finalists' selection and the evaluation, at the least.
    assert len(calls) >= 2 + 2 * 2 + 2


def test_a_tournament_resumes_only_on_the_device_it_started_on(
    tmp_path: Path, gpu_on_host: list[int]
) -> None:
    """Begun on the CPU, a tournament goes on on any CPU backend (the same results) but not
    on the CUDA device, and begun there only there; a folder from before the record resumes
    anywhere."""
    config = C.parse(TINY, "tiny.yaml")
    out = tmp_path / "t"
    run_tournament(config, out, backend=SerialBackend(), progress=False, stop_after="generalist")
    assert json.loads((out / "inputs.json").read_text())["device"] == "cpu"
    with pytest.raises(UserError, match=(
            "the tournament started on the CPU and would go on on the CUDA, which rounds "
            r"otherwise: resume it with a CPU backend \(SerialBackend, ProcessBackend or ")):
        run_tournament(config, out, resume=True, backend=make_backend("cuda"), progress=False,
                       stop_after="specialists")
    with ProcessBackend(jobs=1) as pool:
        run_tournament(config, out, resume=True, backend=pool, progress=False,
                       stop_after="specialists")
    record = json.loads((out / "inputs.json").read_text())
    del record["device"]  # as an older version wrote it
    (out / "inputs.json").write_text(json.dumps(record))
    run_tournament(config, out, resume=True, backend=make_backend("cuda"), progress=False,
                   stop_after="evaluation")


@pytest.mark.parametrize(
    ("driver", "match"),
    [
        ("{hidden: 100}", "driver.hidden: at most 64 hidden neurons on the CUDA device "
                          "(--backend cuda), got 100"),
        ("{n_wall_sensors: 17}", "driver.n_wall_sensors: at most 16 wall sensors a car"),
        ("{n_wall_sensors: 16, n_opponents: 5}",
         "driver.n_opponents: the network reads 34 inputs with these options, at most 32"),
    ],
)
def test_cuda_backend_refuses_driver_options_beyond_the_device_before_any_stage(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str],
    driver: str, match: str
) -> None:
    """Options a tournament file may give (1000 hidden neurons, 100 wall sensors) beyond the
    scratch of arena.gpu's kernel are one line naming the file and the field, exit 2."""
    from arena import gpu
    from tournaments.cli import main

    monkeypatch.setattr(gpu, "available", lambda: True)
    config = tmp_path / "t.yaml"
    config.write_text(f"driver: {driver}\ntracks: {{training: [oval], heldout: []}}\n")
    out = tmp_path / "out"
    assert main(["tournament", str(config), "--quick", "--backend", "cuda", "--quiet",
                 "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"{config}: {match}"), err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert not (out / "generalist").exists()


def test_cuda_limits_are_read_from_arena_gpu(monkeypatch: pytest.MonkeyPatch) -> None:
    from arena import gpu
    from tournaments.backends import cuda_problem

    sensor = make_controller("sensor")  # 6 inputs, 5 hidden neurons, 3 wall sensors
    assert cuda_problem(sensor) is None
    assert cuda_problem(make_controller("force-field")) is None
    monkeypatch.setattr(gpu, "MAX_HIDDEN", 4)
    assert cuda_problem(sensor) == ("hidden", "at most 4 hidden neurons on the CUDA device "
                                              "(--backend cuda), got 5")


def test_the_pools_cancelled_task_race_is_not_told_and_other_thread_errors_are(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The process pool's manager thread, marking tasks failed as the workers vanish while
    this process cancels them (gh-107219), raises InvalidStateError: that one is dropped;
    the same error in another thread, or another error in that thread, reaches the hook the
    process had."""
    import concurrent.futures.process as pool_module
    import threading
    from concurrent.futures import InvalidStateError

    from tournaments import backends

    told: list[type[BaseException] | None] = []
    monkeypatch.setattr(backends, "_told_before", backends._told_before)  # put back after
    monkeypatch.setattr(threading, "excepthook", lambda args: told.append(args.exc_type))
    backends._install_quiet_pool_race()
    assert threading.excepthook is backends._quiet_pool_race
    backends._install_quiet_pool_race()  # once: not wrapped round itself
    manager = object.__new__(pool_module._ExecutorManagerThread)
    other = threading.Thread(target=print)

    def raised(error: BaseException, thread: threading.Thread) -> None:
        threading.excepthook(threading.ExceptHookArgs([type(error), error, None, thread]))

    raised(InvalidStateError("CANCELLED: <Future state=cancelled>"), manager)
    assert told == []
    raised(InvalidStateError("CANCELLED"), other)
    raised(OSError("a pipe broke"), manager)
    assert told == [InvalidStateError, OSError]
