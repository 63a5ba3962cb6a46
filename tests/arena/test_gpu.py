"""The GPU time trial (arena.gpu): its kernel's source, run on the host, equals the CPU core
bit for bit for every controller kind and both scorings; refusals; and, where a CUDA device
is present, the device's run against the core."""

from __future__ import annotations

import numpy as np
import pytest

import tracks
from agents.registry import make_controller
from agents.sensor_driver import SensorDriver
from arena import SimParams, gpu, make_world, reset
from arena.params import CarParams, ScoringParams
from arena.programs import drive
from arena.walls import car_outline
from tournaments.bench import bench_genomes, same_state

STEPS = 70


def _trial(kind: str, scoring: str, n_cars: int = 6, seed: int = 3):
    """A time trial of ``n_cars`` cars of a mutated population of ``kind`` on classic and
    twisty, from random starts."""
    rng = np.random.default_rng(seed)
    controller = make_controller(kind)
    if isinstance(controller, SensorDriver):
        genomes = bench_genomes(controller, 3, rng)  # drivers that drive
    else:
        genomes = controller.initial_population(3, rng)
        for _ in range(30):
            genomes = controller.mutate(genomes, rng)
        if kind == "open-loop":  # weights large enough to leave neutral
            genomes = controller.clip(4.0 * genomes)
    individual = np.arange(n_cars, dtype=np.int64) % 3
    track_id = np.arange(n_cars, dtype=np.int64) % 2
    world = make_world([tracks.load("classic").compiled, tracks.load("twisty").compiled],
                       track_id=track_id,
                       params=SimParams(scoring=ScoringParams(mode=scoring)))
    state = reset(world, rng)
    angles, reaches = controller.sensor_spec(genomes)
    return world, state, controller.program(genomes), individual, angles[individual], \
        reaches[individual]


@pytest.mark.parametrize("kind", ["sensor", "newtonian", "open-loop", "action-sequence",
                                  "force-field"])
@pytest.mark.parametrize("scoring", ["paper", "gates"])
def test_kernel_source_on_host_equals_the_core(kind, scoring):
    world, state, program, individual, angles, reaches = _trial(kind, scoring)
    core_steps = np.zeros(state.n_cars, np.int64)
    host_steps = np.full(state.n_cars, -1, np.int64)
    core = drive(world, state, program, individual, angles, reaches, STEPS, steps_out=core_steps)
    host = gpu.drive_on_host(world, state, program, individual, angles, reaches, STEPS,
                             steps_out=host_steps)
    assert same_state(host, core)
    assert core.step == host.step == STEPS
    np.testing.assert_array_equal(host_steps, core_steps)  # the same cars stop as early
    # The cars went somewhere: the comparison is not of standing cars alone.
    assert np.abs(core.x - state.x).max() > 1.0


def test_kernel_source_continues_a_trial():
    world, state, program, individual, angles, reaches = _trial("sensor", "paper", seed=5)
    half = drive(world, state, program, individual, angles, reaches, 30)
    core = drive(world, half, program, individual, angles, reaches, 40)
    host = gpu.drive_on_host(world, half, program, individual, angles, reaches, 40)
    assert same_state(host, core)


def test_without_a_device_drive_says_so(monkeypatch):
    monkeypatch.setattr(gpu, "available", lambda: False)
    world, state, program, individual, angles, reaches = _trial("sensor", "paper")
    with pytest.raises(gpu.GpuUnavailable, match="no CUDA device"):
        gpu.drive(world, state, program, individual, angles, reaches, 5)
    assert gpu.device_name() is None


@pytest.mark.skipif(gpu.cuda is None, reason="a numba without its CUDA target")
def test_what_keeps_trials_off_a_device_is_said(monkeypatch):
    """No device, numba's simulator, or a device without libNVVM (seen, but nothing compiles):
    each is unavailable, with its reason, and drive says it."""
    import numba
    from numba.cuda.cudadrv import nvvm

    monkeypatch.setattr(gpu.cuda, "is_available", lambda: False)
    assert not gpu.available()
    assert gpu.unavailable_reason() == "no CUDA device: numba.cuda.is_available() is False"
    monkeypatch.setattr(gpu.cuda, "is_available", lambda: True)
    monkeypatch.setattr(nvvm, "is_available", lambda: False)
    assert not gpu.available() and gpu.unavailable_reason().startswith("no libNVVM, which")
    world, state, program, individual, angles, reaches = _trial("sensor", "paper")
    with pytest.raises(gpu.GpuUnavailable, match=r"^no libNVVM"):
        gpu.drive(world, state, program, individual, angles, reaches, 5)
    monkeypatch.setattr(nvvm, "is_available", lambda: True)
    assert gpu.available() and gpu.unavailable_reason() is None
    monkeypatch.setattr(numba.config, "ENABLE_CUDASIM", 1)
    assert not gpu.available()
    assert gpu.unavailable_reason().startswith("numba's CUDA simulator (NUMBA_ENABLE_CUDASIM)")


def test_races_and_oversized_drivers_are_refused(monkeypatch):
    monkeypatch.setattr(gpu, "available", lambda: True)
    rng = np.random.default_rng(0)
    track = tracks.load("classic").compiled
    race = make_world([track], track_id=np.zeros(2, np.int64),
                      race_id=np.zeros(2, np.int64), params=SimParams(collisions=True))
    controller = make_controller("sensor")
    genomes = controller.initial_population(1, rng)
    angles, reaches = controller.sensor_spec(genomes)
    individual = np.zeros(2, np.int64)
    with pytest.raises(ValueError, match="time trials only"):
        gpu.drive(race, reset(race, rng), controller.program(genomes), individual,
                  angles[individual], reaches[individual], 5)
    wide = make_controller("sensor", hidden=gpu.MAX_HIDDEN + 1)
    genomes = wide.initial_population(1, rng)
    angles, reaches = wide.sensor_spec(genomes)
    trial = make_world([track], track_id=np.zeros(2, np.int64))
    with pytest.raises(ValueError, match="hidden neurons"):
        gpu.drive(trial, reset(trial, rng), wide.program(genomes), individual,
                  angles[individual], reaches[individual], 5)
    fine = make_world([track], track_id=np.zeros(2, np.int64),
                      params=SimParams(car=CarParams(perimeter_spacing=0.5)))
    assert car_outline(fine).shape[0] > gpu.MAX_OUTLINE
    genomes = controller.initial_population(1, rng)
    angles, reaches = controller.sensor_spec(genomes)
    with pytest.raises(ValueError, match=f"at most {gpu.MAX_OUTLINE} outline points"):
        gpu.drive(fine, reset(fine, rng), controller.program(genomes), individual,
                  angles[individual], reaches[individual], 5)


def test_an_empty_trial_launches_nothing(monkeypatch):
    monkeypatch.setattr(gpu, "available", lambda: True)
    monkeypatch.setattr(gpu, "launch", None)  # a launch would fail
    _, _, program, _, angles, reaches = _trial("sensor", "paper")
    world = make_world([tracks.load("classic").compiled], track_id=np.zeros(0, np.int64))
    empty = reset(world, np.random.default_rng(0))
    out = gpu.drive(world, empty, program, np.zeros(0, np.int64), angles[:0], reaches[:0], 9)
    assert out.n_cars == 0 and out.step == 9


@pytest.mark.skipif(not gpu.available(), reason="no CUDA device on this machine")
def test_on_the_device_the_trial_follows_the_core():
    """On a real device the rounding differs (libdevice, fused multiply-adds): after three
    steps nearly every car is where its CPU twin is, to rounding, and after 70 the cars score
    as their twins do, to a checkpoint in the median."""
    world, state, program, individual, angles, reaches = _trial("sensor", "paper", 64)
    short_core = drive(world, state, program, individual, angles, reaches, 3)
    short_gpu = gpu.drive(world, state, program, individual, angles, reaches, 3)
    near = np.hypot(short_gpu.x - short_core.x, short_gpu.y - short_core.y) < 1e-9
    assert near.mean() >= 0.9
    core = drive(world, state, program, individual, angles, reaches, STEPS)
    on_gpu = gpu.drive(world, state, program, individual, angles, reaches, STEPS)
    assert on_gpu.step == STEPS
    assert np.median(np.abs(on_gpu.progress - core.progress)) < 1.0
    assert np.abs(core.x - state.x).max() > 1.0


#: numpy names the CUDA target compiles in the helpers (a cast, a constant).
DEVICE_NUMPY = {"uint64", "inf"}


def _reachable_numpy(fn, seen: set[str]) -> set[str]:
    """The ``np.*`` names used by ``fn`` and every kernel helper it calls, recursively."""
    import ast
    import inspect
    import textwrap

    from arena import kernels

    fn = getattr(fn, "py_func", fn)
    used: set[str] = set()
    tree = ast.parse(textwrap.dedent(inspect.getsource(fn)))
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name):
            if node.value.id == "np":
                used.add(node.attr)
            elif node.value.id == "kernels" and node.attr not in seen:
                seen.add(node.attr)
                helper = getattr(kernels, node.attr)
                if callable(helper) and hasattr(helper, "py_func"):
                    used |= _reachable_numpy(helper, seen)
        elif isinstance(node, ast.Call) and isinstance(node.func, ast.Name):
            name = node.func.id
            helper = getattr(kernels, name, None)
            if name not in seen and hasattr(helper, "py_func"):
                seen.add(name)
                used |= _reachable_numpy(helper, seen)
    return used


def test_the_kernel_reaches_only_numpy_the_device_compiles():
    """numba's CUDA target has no np.floor, np.rint, np.sign or allocation: the helpers the
    kernel reaches call arena.kernels.floor, rint and sign instead (given to the device by
    arena.gpu). The check reads the source, so it runs where no CUDA compiler is."""
    seen: set[str] = set()
    used = _reachable_numpy(gpu.trials_gpu, seen)
    assert {"move_car", "push_out_car", "score_car", "program_action_car", "mlp_action",
            "wall_ray"} <= seen
    assert used <= DEVICE_NUMPY, used - DEVICE_NUMPY
