"""Time trials on a CUDA device: the core's per-car rules, compiled for the GPU by numba.

One GPU thread drives one car through a whole time trial: :func:`arena.kernels.trial_car`, the
CPU core's own per-car trial (its sensors and its program's action, its move with the wall
contacts and its scoring, step after step), which numba compiles for the CUDA target from the
same Python source, so every rule has one implementation. The kernel only gives each thread
its car's scratch in local memory (at most :data:`MAX_INPUTS` network inputs,
:data:`MAX_HIDDEN` hidden neurons, :data:`MAX_RAYS` wall sensors and :data:`MAX_OUTLINE`
outline points).

Without a GPU, :func:`run_on_host` runs the kernel's own source on the CPU, one thread after
another, with the CPU-compiled helpers: it equals :func:`arena.programs.drive` bit for bit,
which the tests check, so the kernel is tested where CI runs.

Rounding: the GPU computes sin, cos, atan2 and exp with its own library (libdevice) and fuses
multiply-adds, so its results differ from the CPU core's in the last bits, and a car's
trajectory drifts from its CPU twin where small differences grow (wall contacts).

Races (cars that can touch) stay on the CPU: :func:`drive` refuses a world with pairs.
"""

from __future__ import annotations

import functools
import types
from typing import Any

import numpy as np
from numpy.typing import NDArray

try:  # numba's CUDA target
    from numba import cuda
    from numba import float64 as _f8
    from numba import int64 as _i8
except ImportError:  # a numba built without it
    cuda = None

from arena import kernels
from arena.programs import (
    PolicyProgram,
    check_steps_out,
    output_rows,
    trial_args,
    trial_state,
)
from arena.state import CarState, World
from arena.walls import car_outline

MAX_INPUTS = 32
"""Network inputs a GPU car can read (its local scratch)."""
MAX_HIDDEN = 64
"""Hidden neurons of a GPU car's network."""
MAX_RAYS = 16
"""Wall sensors a GPU car carries."""
MAX_OUTLINE = 64
"""Points of the car's outline tested against the walls (``arena.walls.outline``)."""
THREADS_PER_BLOCK = 128
"""Cars (threads) per block of the launch."""


def _register_device_math() -> None:
    """Give the CUDA target the kernels' :func:`arena.kernels.floor`, ``rint`` and ``sign``
    (it has no ``np.floor``, ``np.rint`` or ``np.sign``): the device's floor and rint (exact
    IEEE operations, as on the CPU) and the same comparisons as numba's ``np.sign``."""
    from numba.cuda import libdevice

    try:  # the NVIDIA-maintained target (numba-cuda)
        from numba.cuda.extending import overload
    except ImportError:  # the target built into older numba
        from numba.core.extending import overload

    def device_sign(x):
        if x > 0.0:
            return 1.0
        if x < 0.0:
            return -1.0
        return x

    overload(kernels.floor, target="cuda")(lambda x: lambda x: libdevice.floor(x))
    overload(kernels.rint, target="cuda")(lambda x: lambda x: libdevice.rint(x))
    overload(kernels.sign, target="cuda")(lambda x: device_sign)


if cuda is not None:
    try:
        _register_device_math()
    except ImportError:  # a CUDA target without libdevice bindings: available() decides
        cuda = None


class GpuUnavailable(RuntimeError):
    """No CUDA device (or no numba CUDA target) on this machine."""


def unavailable_reason() -> str | None:
    """Why time trials cannot run on a CUDA device here, in one line (None: they can).

    A device needs numba's CUDA target, a CUDA driver that numba sees, and libNVVM, with which
    numba compiles the kernel (without it a device is seen but nothing compiles). numba's
    CUDA simulator (``NUMBA_ENABLE_CUDASIM=1``) cannot run the kernel: its helpers are the CPU
    core's compiled functions, which take no simulated arrays.
    """
    if cuda is None:
        return "no CUDA target in this numba"
    from numba import config

    if config.ENABLE_CUDASIM:
        return ("numba's CUDA simulator (NUMBA_ENABLE_CUDASIM) cannot run the kernel, whose "
                "helpers are the CPU core's compiled functions")
    try:
        if not cuda.is_available():
            return "no CUDA device: numba.cuda.is_available() is False"
    except Exception as e:  # a broken driver install reads as no device
        return f"no CUDA device: numba.cuda.is_available() raised {type(e).__name__}"
    try:
        from numba.cuda.cudadrv import nvvm
    except ImportError:  # a CUDA target laid out otherwise: its first compile will say
        return None
    has_nvvm = getattr(nvvm, "is_available", None)
    if has_nvvm is not None and not has_nvvm():
        return ("no libNVVM, which numba compiles CUDA kernels with (a CUDA toolkit, or the "
                "nvidia-cuda-nvcc wheel with CUDA_HOME; docs/performance.md, \"A GPU\")")
    return None


def available() -> bool:
    """Whether time trials can run on a CUDA device here (:func:`unavailable_reason`)."""
    return unavailable_reason() is None


def device_name() -> str | None:
    """The CUDA device's name, or None without one."""
    if not available():
        return None
    name = getattr(cuda.current_context().device, "name", None) or "CUDA device"
    return name.decode() if isinstance(name, bytes) else str(name)


def trials_gpu(
    k, ox, oy, sdf, sdf_h, sdf_w, corners, track_id, car_sdf_base, car_inv_cell,
    tpos, grid_w, planes, plane, car_grid_base, car_grid_max, aim_x, aim_y, cp_arc, c_max,
    car_cp_base, car_radius, car_n_cp, car_lap, car_inv_lap, race_laps, paper,
    mask, mask_h, mask_w, car_mask_base, car_size,
    kind, header, sources, scale, weights, table, individual, angles, reaches, steps,
    x0, y0, vx0, vy0, heading0, omega0, next0, passed0, arc0, progress0, laps0, finished0,
    finish_step0, wall_hits0, car_hits0, wall_contact0, start_x, start_y, start_arc, step0,
    out_f, out_i, out_b,
):
    """The CUDA kernel: thread i runs car i's whole trial (:func:`arena.kernels.trial_car`);
    arguments and outputs as :func:`arena.kernels.trials_kernel` (compiled by
    :func:`_kernel`)."""
    i = cuda.grid(1)
    if i >= x0.shape[0]:
        return
    world = (ox, oy, sdf, sdf_h, sdf_w, corners, track_id, car_sdf_base, car_inv_cell, tpos,
             grid_w, planes, plane, car_grid_base, car_grid_max, aim_x, aim_y, cp_arc, c_max,
             car_cp_base, car_radius, car_n_cp, car_lap, car_inv_lap, race_laps, paper, mask,
             mask_h, mask_w, car_mask_base, car_size)
    drivers = (kind, header, sources, scale, weights, table, individual, angles, reaches, steps)
    cars = (x0, y0, vx0, vy0, heading0, omega0, next0, passed0, arc0, progress0, laps0,
            finished0, finish_step0, wall_hits0, car_hits0, wall_contact0, start_x, start_y,
            start_arc, step0)
    # One opponent slot of zeros reads as no opponent: every opponent input is 0.
    opp = cuda.local.array((1, 1, 3), _f8)
    for f in range(3):
        opp[0, 0, f] = 0.0
    scratch = (cuda.local.array(MAX_INPUTS, _f8), cuda.local.array(MAX_HIDDEN, _f8),
               cuda.local.array((1, 7), _f8), opp, cuda.local.array(MAX_RAYS, _f8),
               cuda.local.array(MAX_RAYS, _f8), cuda.local.array(MAX_OUTLINE, _i8),
               cuda.local.array((2, MAX_OUTLINE), _f8))
    kernels.trial_car(kernels.unpack(k), world, drivers, cars, i, scratch, out_f, out_i, out_b)


@functools.cache
def _kernel() -> Any:
    """:func:`trials_gpu` compiled by ``numba.cuda.jit`` (once per argument types, on first
    launch)."""
    return cuda.jit(trials_gpu)


class _HostThread:
    """The part of ``numba.cuda`` the kernel uses, for one thread run on the host."""

    def __init__(self, index: int) -> None:
        self.index = index
        self.local = self

    def grid(self, ndim: int) -> int:
        return self.index

    def array(self, shape: Any, dtype: Any) -> NDArray[Any]:
        """Uninitialised scratch, as on the device: NaN, or the least int64."""
        if dtype is _f8:
            return np.full(shape, np.nan)
        return np.full(shape, np.iinfo(np.int64).min)


def run_on_host(args: tuple[Any, ...], n_cars: int) -> tuple[Any, Any, Any]:
    """The kernel's own source run on the CPU for each of ``n_cars`` threads in turn, with
    the CPU-compiled helpers, on host arrays (``trial_args``' order): the output blocks as
    :func:`launch` returns them. Slow (interpreted); for tests where there is no GPU."""
    out = output_rows(n_cars)
    for i in range(n_cars):
        thread = types.FunctionType(trials_gpu.__code__,
                                    {**trials_gpu.__globals__, "cuda": _HostThread(i)})
        thread(*args, *out)
    return out


def drive_on_host(
    world: World,
    state: CarState,
    program: PolicyProgram,
    individual: NDArray[Any],
    wall_angles: NDArray[Any],
    wall_reaches: NDArray[Any],
    steps: int,
    *,
    steps_out: NDArray[np.int64] | None = None,
) -> CarState:
    """:func:`drive` with the kernel run on the host (:func:`run_on_host`): the same checks,
    no device; bit for bit :func:`arena.programs.drive`. Slow; for tests."""
    _check_trial(world, program, wall_angles)
    common, drivers, cars, starts = trial_args(world, state, program, individual,
                                               wall_angles, wall_reaches, steps)
    check_steps_out(steps_out, state.n_cars)
    rows = run_on_host((*common, *drivers, *cars, *starts), state.n_cars)
    return trial_state(state, rows, steps, steps_out)


def _to_device(value: Any) -> Any:
    """An array copied to the device; anything else as it is."""
    return cuda.to_device(np.ascontiguousarray(value)) if isinstance(value, np.ndarray) \
        else value


def _check(world: World, program: PolicyProgram, wall_angles: NDArray[Any]) -> None:
    if not available():
        raise GpuUnavailable(unavailable_reason() or "no CUDA device")
    _check_trial(world, program, wall_angles)


def _check_trial(world: World, program: PolicyProgram, wall_angles: NDArray[Any]) -> None:
    """A time trial whose drivers fit the kernel's scratch, or ValueError."""
    if world.pairs.shape[0]:
        raise ValueError("arena.gpu runs time trials only: this world has cars that can "
                         "touch (races run on the CPU, arena.drive)")
    header = np.asarray(program.header)
    n_inputs = int(np.asarray(program.sources).shape[0])
    if program.kind == kernels.KIND_MLP and (n_inputs > MAX_INPUTS or int(header[1]) > MAX_HIDDEN):
        raise ValueError(f"arena.gpu: networks of at most {MAX_INPUTS} inputs and "
                         f"{MAX_HIDDEN} hidden neurons, got {n_inputs} and {int(header[1])}")
    rays = np.asarray(wall_angles).shape[-1]
    if rays > MAX_RAYS:
        raise ValueError(f"arena.gpu: at most {MAX_RAYS} wall sensors a car, got {rays}")
    points = car_outline(world).shape[0]
    if points > MAX_OUTLINE:
        raise ValueError(f"arena.gpu: at most {MAX_OUTLINE} outline points a car, got {points} "
                         "(a larger car or a smaller perimeter_spacing)")


def device_args(
    world: World,
    state: CarState,
    program: PolicyProgram,
    individual: NDArray[Any],
    wall_angles: NDArray[Any],
    wall_reaches: NDArray[Any],
    steps: int,
) -> tuple[Any, ...]:
    """The kernel's inputs on the device (the world's arrays copied once per world).

    Raises:
        GpuUnavailable: no CUDA device.
        ValueError: bad shapes, rows or steps; a race; a driver beyond the scratch sizes.
    """
    _check(world, program, wall_angles)
    common, drivers, cars, starts = trial_args(world, state, program, individual,
                                               wall_angles, wall_reaches, steps)
    on_device = world.derived("gpu_common", lambda: tuple(_to_device(a) for a in common))
    return (*on_device, *(_to_device(a) for a in (*drivers, *cars, *starts)))


def launch(args: tuple[Any, ...], n_cars: int) -> tuple[Any, Any, Any]:
    """Run the kernel on :func:`device_args` for ``n_cars`` cars; returns the device output
    blocks float (8, n), int (7, n), bool (3, n) (the launch is asynchronous)."""
    out = tuple(cuda.device_array(a.shape, a.dtype) for a in output_rows(n_cars))
    blocks = max(1, -(-n_cars // THREADS_PER_BLOCK))
    _kernel()[blocks, THREADS_PER_BLOCK](*args, *out)
    return out[0], out[1], out[2]


def drive(
    world: World,
    state: CarState,
    program: PolicyProgram,
    individual: NDArray[Any],
    wall_angles: NDArray[Any],
    wall_reaches: NDArray[Any],
    steps: int,
    *,
    steps_out: NDArray[np.int64] | None = None,
) -> CarState:
    """:func:`arena.programs.drive` of a time trial on the CUDA device.

    Args and returns as :func:`arena.programs.drive`; the result equals it to the GPU's
    rounding (module docstring).

    Raises:
        GpuUnavailable: no CUDA device.
        ValueError: bad shapes, rows or steps; a race; a driver beyond the scratch sizes.
    """
    if state.n_cars == 0:  # nothing to launch: the same checks, no thread to run
        _check(world, program, wall_angles)
        return drive_on_host(world, state, program, individual, wall_angles, wall_reaches,
                             steps, steps_out=steps_out)
    args = device_args(world, state, program, individual, wall_angles, wall_reaches, steps)
    check_steps_out(steps_out, state.n_cars)
    out_f, out_i, out_b = (a.copy_to_host() for a in launch(args, state.n_cars))
    return trial_state(state, (out_f, out_i, out_b), steps, steps_out)


__all__ = [
    "GpuUnavailable",
    "available",
    "device_args",
    "device_name",
    "drive",
    "drive_on_host",
    "launch",
    "run_on_host",
    "unavailable_reason",
]
