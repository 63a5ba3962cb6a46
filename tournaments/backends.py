"""Where the work of a tournament runs: in this process, a local process pool, or Ray.

Every backend is an :class:`tournaments.evaluate.Evaluator` (``evaluate(tasks)`` -> fitness in
order) and maps any module-level function over plain-data tasks (:meth:`Backend.map`,
:meth:`Backend.imap`), which is how races and qualifying go through the same backends. Tasks
carry their own seeds and results come back in the order of the tasks, so a tournament gives
the same result, bit for bit, on every backend and with any number of workers.

* :class:`SerialBackend`: one task after another in this process.
* :class:`ProcessBackend`: a pool of ``jobs`` worker processes (default: every core), started
  with ``spawn`` (safe with torch and on every platform); each worker runs numba on one thread.
* :class:`RayBackend`: tasks as Ray remote calls, on a local instance or a cluster
  (``address="auto"`` or ``HOST:PORT``); Ray is the optional extra ``racearena[ray]``.
* :class:`CudaBackend`: as the serial backend, with every evaluation's time trials on the
  CUDA device (:mod:`arena.gpu`); its results are the device's (the same rules, rounded by
  the device: deterministic there, not bit for bit the CPU backends'), and races stay on
  the CPU.
"""

from __future__ import annotations

import concurrent.futures.process
import dataclasses
import logging
import multiprocessing
import multiprocessing.connection
import multiprocessing.process
import os
import signal
import socket
import threading
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from concurrent.futures import Future, InvalidStateError, ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from typing import Any, Literal, TypeVar

from agents.base import Controller
from tournaments.errors import UserError, WorkerLost
from tournaments.evaluate import Device, EvalTask, Fitness, run_task
from tournaments.workers import ctrl_c_blocked, single_thread, start_worker

T = TypeVar("T")
R = TypeVar("R")

INTERRUPT_GRACE = 0.5
"""Seconds a process pool that lost a worker waits before reporting it: Ctrl-C reaches every
process of the terminal's group, and the worker it ends may go before the main process hears
it, which should then report the interrupt, not a lost worker."""
WORKER_STOP_SECONDS = 5.0
"""Most seconds to wait for each stopped worker process to end."""

MAX_JOBS = 1024
"""The most workers ``--jobs`` asks for (of a local pool, or CPUs of a local Ray instance)."""

BackendName = Literal["serial", "process", "ray", "cuda"]
#: The backends by command-line name.
BACKENDS: tuple[BackendName, ...] = ("serial", "process", "ray", "cuda")


class Backend:
    """Maps plain-data tasks to results in order; subclasses say where the work runs.

    A backend is a context manager: ``with make_backend("process") as b: ...`` closes its
    workers at the end.
    """

    name: str = ""
    """The backend's command-line name."""
    device: Device = "cpu"
    """Where the evaluations' time trials run (:attr:`EvalTask.device`)."""

    @property
    def workers(self) -> int:
        """How many tasks can run at once."""
        return 1

    def imap(self, fn: Callable[[T], R], tasks: Iterable[T]) -> Iterator[R]:
        """``fn(task)`` for every task, yielded in the order of the tasks as they complete.

        ``fn`` must be a module-level function and the tasks plain data (both are pickled for
        the process and Ray backends).
        """
        raise NotImplementedError

    def map(self, fn: Callable[[T], R], tasks: Iterable[T]) -> list[R]:
        """``[fn(task) for task in tasks]``, computed by the backend."""
        return list(self.imap(fn, tasks))

    def evaluate(self, tasks: Sequence[EvalTask]) -> list[Fitness]:
        """The fitness of each task, in order, on the backend's :attr:`device` (the
        :class:`Evaluator` interface)."""
        return self.map(run_task, [dataclasses.replace(t, device=self.device) for t in tasks])

    def close(self) -> None:
        """Release the workers (a closed backend cannot be used again)."""

    def __enter__(self) -> Backend:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, *exc: object) -> None:
        self.close()


class SerialBackend(Backend):
    """Every task in this process, one after another (the reference for the others); the
    compiled trials use this process's numba threads (results do not depend on them)."""

    name = "serial"

    def imap(self, fn: Callable[[T], R], tasks: Iterable[T]) -> Iterator[R]:
        for task in tasks:
            yield fn(task)


class CudaBackend(SerialBackend):
    """The serial backend with every evaluation on the CUDA device (:mod:`arena.gpu`).

    Raises:
        UserError: there is no CUDA device.
    """

    name = "cuda"
    device: Device = "cuda"

    def __init__(self) -> None:
        from arena import gpu  # numba's CUDA target, loaded only when asked for

        if not gpu.available():
            raise UserError(f"--backend cuda: {gpu.unavailable_reason() or 'no CUDA device'}")


def _quiet_pool_race(args: threading.ExceptHookArgs) -> None:
    """``threading.excepthook`` less one known race of CPython's process pool (gh-107219:
    newer pools ignore the error, 3.11.7's does not): workers gone at once (a Ctrl-C to the
    whole group, each worker leaving quietly) make the pool's manager thread mark every
    pending task failed while this process, stopping, cancels them; a cancelled task refuses
    to be marked, and the thread's InvalidStateError was printed with its traceback under the
    stop's one line (4 of 7 group Ctrl-Cs during races did so). The stop itself ends the
    workers (:meth:`ProcessBackend.stop_workers`); every other thread's error is told as
    before."""
    manager = getattr(concurrent.futures.process, "_ExecutorManagerThread", None)
    if (args.exc_type is not None and issubclass(args.exc_type, InvalidStateError)
            and manager is not None and isinstance(args.thread, manager)):
        return
    _told_before(args)


_told_before = threading.excepthook
"""The hook :func:`_quiet_pool_race` hands every other error to."""


def _install_quiet_pool_race() -> None:
    """Put :func:`_quiet_pool_race` in place, once (a pool is being started)."""
    global _told_before
    if threading.excepthook is not _quiet_pool_race:
        _told_before = threading.excepthook
        threading.excepthook = _quiet_pool_race


class ProcessBackend(Backend):
    """A local pool of worker processes (``spawn`` start method).

    Args:
        jobs: worker processes; default every core of this machine (``os.cpu_count()``).
        option: the command-line option that chose the pool, which a lost worker's error
            names.
    """

    name = "process"

    def __init__(self, jobs: int | None = None, option: str = "--backend process") -> None:
        n = jobs if jobs is not None else (os.cpu_count() or 1)
        if n < 1:
            raise ValueError(f"jobs must be >= 1, got {n}")
        self._jobs = int(n)
        self._option = option
        self._pool: ProcessPoolExecutor | None = None

    @property
    def workers(self) -> int:
        return self._jobs

    def _executor(self) -> ProcessPoolExecutor:
        if self._pool is None:  # started on first use, so an idle backend costs nothing
            _install_quiet_pool_race()
            self._pool = ProcessPoolExecutor(
                max_workers=self._jobs,
                mp_context=multiprocessing.get_context("spawn"),
                initializer=start_worker,
                initargs=(os.getpid(),),
            )
        return self._pool

    def imap(self, fn: Callable[[T], R], tasks: Iterable[T]) -> Iterator[R]:
        for _, result in self._results(fn, tasks, ordered=True):
            yield result

    def imap_unordered(self, fn: Callable[[T], R], tasks: Iterable[T]) -> Iterator[tuple[int, R]]:
        """``(k, fn(task k))`` for every task, yielded as each completes (for progress
        reports on tasks of uneven length)."""
        return self._results(fn, tasks, ordered=False)

    def _results(
        self, fn: Callable[[T], R], tasks: Iterable[T], *, ordered: bool
    ) -> Iterator[tuple[int, R]]:
        pool = self._executor()
        with ctrl_c_blocked():  # the workers a submit spawns start so (start_worker)
            futures: list[Future[R]] = [pool.submit(fn, task) for task in tasks]
        index = {f: k for k, f in enumerate(futures)}
        try:
            for future in futures if ordered else as_completed(futures):
                try:
                    result = future.result()
                except BrokenProcessPool:  # a worker killed: by a signal, or out of memory
                    pool.shutdown(wait=False, cancel_futures=True)
                    self._pool = None  # a broken pool takes no more work; the next starts anew
                    time.sleep(INTERRUPT_GRACE)  # a Ctrl-C on its way is raised here
                    raise WorkerLost(f"{self._option}: a worker process ended before its "
                                     "task did (killed, or out of memory?)") from None
                yield index[future], result
        finally:
            for future in futures:  # a no-op for the finished; frees the pool when left early
                future.cancel()

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None

    def __exit__(self, exc_type: type[BaseException] | None, *exc: object) -> None:
        """Leaving on an exception (Ctrl-C, SIGTERM, an error), stop the workers at once:
        waiting for them would wait for their tasks (a reproduction's whole runs), and a
        SIGTERM or Ctrl-C sent to this process alone does not reach them."""
        if exc_type is not None:
            self.stop_workers()
        self.close()

    def stop_workers(self) -> None:
        """End the pool's worker processes (SIGTERM) with their tasks unfinished, and the
        pool with them (a task's results are its return value and the files it wrote
        atomically, which a stopped worker leaves whole or unwritten)."""
        if self._pool is None:
            return
        processes = list((getattr(self._pool, "_processes", None) or {}).values())
        self._pool.shutdown(wait=False, cancel_futures=True)
        for process in processes:
            if not process_ended(process):
                process.terminate()
        for process in processes:
            if not process_ended(process, WORKER_STOP_SECONDS):  # deaf to SIGTERM: SIGKILL
                process.kill()
                process_ended(process, WORKER_STOP_SECONDS)
        self._pool = None


def process_ended(process: multiprocessing.process.BaseProcess, timeout: float = 0.0) -> bool:
    """Whether a worker process has ended, waiting up to ``timeout`` seconds: its sentinel
    (the pipe it holds open while it lives) is closed. Not ``is_alive()``: the pool's own
    thread may reap the process first, and ``is_alive()`` then reads ``waitpid``'s "no such
    child" as alive (a worker stopped under load read so in 1 of 10 tries)."""
    try:
        sentinel = process.sentinel
    except ValueError:  # closed: the pool joined and closed it
        return True
    return bool(multiprocessing.connection.wait([sentinel], timeout))


def _ray_call(fn: Callable[[T], R], task: T) -> R:
    """Run one task on a Ray worker (numba on one thread there, as in the process pool)."""
    single_thread()
    return fn(task)


#: Seconds to wait for a cluster head to accept a connection before giving up.
RAY_CONNECT_TIMEOUT = 5.0


def _check_reachable(address: str) -> None:
    """Refuse a ``HOST:PORT`` (or ``ray://HOST:PORT``) where nothing accepts a connection,
    at once, instead of Ray's minutes of retries; ``auto`` is left to Ray.

    Raises:
        UserError: the address is not HOST:PORT, or nothing answers there.
    """
    if address == "auto":
        return
    where = address.removeprefix("ray://")
    host, _, port = where.rpartition(":")
    if not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise UserError(f"--address {address}: expected auto or HOST:PORT")
    try:
        socket.create_connection((host.strip("[]"), int(port)), RAY_CONNECT_TIMEOUT).close()
    except OSError as err:
        if isinstance(err, TimeoutError):
            reason = f"no answer in {RAY_CONNECT_TIMEOUT:g} s"
        else:
            reason = err.strerror or type(err).__name__
        raise UserError(f"--address {address}: nothing answers there ({reason}); is the Ray "
                        "cluster's head running?") from None


class RayBackend(Backend):
    """Tasks as Ray remote calls, one CPU each.

    Args:
        address: ``None`` starts a local Ray instance of its own with ``jobs`` CPUs (or every
            core), even where a cluster runs on this machine;
            ``"auto"`` joins the cluster this machine belongs to; ``"HOST:PORT"`` joins that
            cluster's head. Already connected (``ray.init`` called before): that connection.
        jobs: CPUs of a local instance (ignored when joining a cluster).
        quiet: Ray logs warnings and errors only, not its INFO lines of starting or joining
            an instance (``ray.init(logging_level=logging.WARNING)``).

    Raises:
        UserError: Ray is not installed, or the cluster cannot be reached.
    """

    name = "ray"

    def __init__(self, address: str | None = None, jobs: int | None = None,
                 quiet: bool = False) -> None:
        try:
            import ray
        except ImportError:
            raise UserError(
                "--backend ray: Ray is not installed (pip install 'racearena[ray]')"
            ) from None
        self._ray = ray
        self._owned = False
        if not ray.is_initialized():
            if address is not None:
                _check_reachable(address)
            # Ray's own default level is INFO ("Started a local Ray instance.").
            level = logging.WARNING if quiet else logging.INFO
            from tournaments.cli import stop_handlers

            kept = stop_handlers()
            try:
                if address is None:  # an instance of its own, though a cluster runs here
                    ray.init(address="local", num_cpus=jobs, include_dashboard=False,
                             log_to_driver=False, logging_level=level)
                else:
                    ray.init(address=address, log_to_driver=False, logging_level=level)
            except (ConnectionError, RuntimeError, ValueError) as err:
                where = address or "a local instance"
                first = str(err).splitlines()[0] if str(err) else type(err).__name__
                raise UserError(f"--address {where}: cannot start or join Ray ({first})") from None
            finally:
                # ray.init sets its own SIGTERM handler (sys.exit with the signal's number,
                # after a stack dump): racearena's stops the run as Ctrl-C does, saying how
                # to continue it.
                for signum, handler in kept:
                    signal.signal(signum, handler)
            self._owned = True
        self._remote: Any = ray.remote(num_cpus=1)(_ray_call)

    @property
    def workers(self) -> int:
        return max(1, int(self._ray.cluster_resources().get("CPU", 1)))

    def imap(self, fn: Callable[[T], R], tasks: Iterable[T]) -> Iterator[R]:
        fn_ref = self._ray.put(fn)
        refs = [self._remote.remote(fn_ref, task) for task in tasks]
        lost = _lost_work_errors(self._ray)
        done = 0
        try:
            for ref in refs:
                try:
                    result = self._ray.get(ref)
                except lost as err:  # beyond Ray's retries: a task's own error passes as it is
                    raise WorkerLost(f"--backend ray: a worker ended before its task did "
                                     f"({type(err).__name__}: killed, out of memory, or its "
                                     "node lost?)") from None
                yield result
                done += 1
        finally:
            for ref in refs[done + 1 :]:  # left early (an error or an interrupt)
                self._ray.cancel(ref)

    def close(self) -> None:
        if self._owned and self._ray.is_initialized():
            self._ray.shutdown()
        self._owned = False


def _lost_work_errors(ray: Any) -> tuple[type[BaseException], ...]:
    """Ray's exceptions for a task whose worker, node or result was lost (Ray retries such a
    task a few times first); not :class:`ray.exceptions.RayTaskError`, the task's own error."""
    found = (getattr(getattr(ray, "exceptions", None), name, None) for name in
             ("WorkerCrashedError", "NodeDiedError", "LocalRayletDiedError", "ObjectLostError"))
    return tuple(c for c in found if isinstance(c, type) and issubclass(c, BaseException))


def cuda_problem(controller: Controller) -> tuple[str, str] | None:
    """The option of ``controller`` whose drivers the CUDA device's time trials cannot run,
    and why, or None when they fit: the scratch of :mod:`arena.gpu`'s kernel holds at most
    ``arena.gpu.MAX_INPUTS`` network inputs, ``MAX_HIDDEN`` hidden neurons and ``MAX_RAYS``
    wall sensors a car (limits read from there). Checked before a run on ``--backend cuda``
    starts, so that it is refused by name instead of failing at its first evaluation.

    Returns:
        ``(option, reason)``, such as ``("hidden", "at most 64 hidden neurons ...")``.
    """
    from agents.mlp import NeuralController
    from arena import gpu

    device = "on the CUDA device (--backend cuda)"
    rays = controller.n_wall_sensors
    if rays > gpu.MAX_RAYS:
        return "n_wall_sensors", f"at most {gpu.MAX_RAYS} wall sensors a car {device}, got {rays}"
    if not isinstance(controller, NeuralController):
        return None
    hidden = controller.mlp.n_hidden
    if hidden > gpu.MAX_HIDDEN:
        return "hidden", f"at most {gpu.MAX_HIDDEN} hidden neurons {device}, got {hidden}"
    inputs = controller.mlp.n_inputs
    if inputs > gpu.MAX_INPUTS:
        option = "n_opponents" if controller.options().get("n_opponents") else "n_wall_sensors"
        return option, (f"the network reads {inputs} inputs with these options, at most "
                        f"{gpu.MAX_INPUTS} {device}")
    return None


def make_backend(name: str, *, jobs: int | None = None, address: str | None = None,
                 quiet: bool = False) -> Backend:
    """The backend called ``name`` (``serial``, ``process``, ``ray`` or ``cuda``).

    Args:
        name: which backend.
        jobs: workers of the process pool, or CPUs of a local Ray instance (default: every
            core).
        address: the Ray cluster to join (``auto`` or ``HOST:PORT``); only with ``ray``.
        quiet: no INFO lines from Ray on stderr (``--quiet``); only with ``ray`` does it
            matter (the other backends print nothing themselves).

    Raises:
        UserError: an unknown name, ``jobs`` below 1, beyond the CPUs for the process pool, or
            with a backend that has no workers (``serial``, ``cuda``) or with ``address``, an
            address without Ray, Ray missing, or ``cuda`` without a CUDA device.
    """
    if name not in BACKENDS:
        raise UserError(f"--backend: must be one of {', '.join(BACKENDS)}, got {name!r}")
    if jobs is not None and not 1 <= jobs <= MAX_JOBS:
        raise UserError(f"--jobs: must be 1..{MAX_JOBS}, got {jobs}")
    if jobs is not None and name in ("serial", "cuda"):
        raise UserError(f"--jobs: only with --backend process or ray ({name} has no workers)")
    if address is not None and name != "ray":
        raise UserError("--address: only with --backend ray")
    if address is not None and jobs is not None:
        raise UserError("--jobs: not with --address (a cluster has the CPUs its nodes were "
                        "started with, ray start --num-cpus)")
    if name == "serial":
        return SerialBackend()
    if name == "process":
        cpus = os.cpu_count() or 1
        if jobs is not None and jobs > cpus:  # more would share cores, and be counted as many
            raise UserError(f"--jobs: {jobs} is more than the {cpus} CPUs (a worker a core)")
        return ProcessBackend(jobs)
    if name == "cuda":
        return CudaBackend()
    return RayBackend(address, jobs, quiet=quiet)


__all__ = [
    "BACKENDS",
    "Backend",
    "CudaBackend",
    "ProcessBackend",
    "RayBackend",
    "SerialBackend",
    "cuda_problem",
    "make_backend",
]
