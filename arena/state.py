"""Struct-of-arrays state of every car in a simulation, and the world the cars live in.

A :class:`World` is built once (:func:`make_world`): the compiled tracks, which track and which
race each car is in, the parameters, and every per-track array stacked and padded so that a
step is pure vectorised gathers (no Python loop over tracks or cars). A :class:`CarState` holds
everything a step needs; :func:`arena.sim.step` returns a new one.

Conventions: screen coordinates (x right, y down), headings in radians with 0 = +x and
pi / 2 = +y, so a growing heading turns the car clockwise on screen and the car's left is
``heading - pi / 2``. Velocities are in units a step, the yaw rate ``omega`` in rad a step.
"""

from __future__ import annotations

import reprlib
import weakref
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field, fields, replace
from typing import Any, TypeVar

import numpy as np
from numpy.typing import NDArray

from arena.kernels import SDF_PAD, state_problem
from arena.params import SimParams
from tracks.compiled import CompiledTrack
from tracks.io import MAX_LAPS

T = TypeVar("T")

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]

#: Padding value for wall corners of tracks with fewer corners than the most: far from any car.
FAR = 1.0e9


@dataclass(frozen=True, eq=False)
class CarState:
    """Every car's state; all arrays are (N,). Built by :func:`arena.sim.reset`."""

    x: FloatArray
    """Centre x, units."""
    y: FloatArray
    """Centre y, units (down the screen)."""
    vx: FloatArray
    """Velocity x, units / step."""
    vy: FloatArray
    """Velocity y, units / step."""
    heading: FloatArray
    """Heading, rad (0 = +x, pi / 2 = +y); not wrapped."""
    omega: FloatArray
    """Yaw rate, rad / step (positive turns clockwise on screen)."""
    next_checkpoint: IntArray
    """Index of the checkpoint due next (0..C-1)."""
    checkpoints_passed: IntArray
    """Checkpoints passed in order since the start (``gates``: floor of progress, >= 0)."""
    arc: FloatArray
    """Unwrapped position along the reference line, units (``gates``; kept in both modes)."""
    progress: FloatArray
    """Checkpoints passed plus the fraction of the way to the next one (the fitness)."""
    laps: IntArray
    """Completed laps, ``checkpoints_passed // C``."""
    finished: BoolArray
    """The car has completed its race's laps (never in a race of 0 laps)."""
    finish_step: IntArray
    """Step on which the car finished, -1 before."""
    wall_hits: IntArray
    """Wall contacts begun since the start."""
    car_hits: IntArray
    """Car-to-car contacts begun since the start."""
    wall_contact: BoolArray
    """The car touched a wall during the last step (a touch continuing is not a new hit)."""
    car_contact: BoolArray
    """The car touched another car during the last step."""
    start_x: FloatArray
    """Start position x, units (the reference of the first leg in ``paper`` scoring)."""
    start_y: FloatArray
    """Start position y, units."""
    start_arc: FloatArray
    """Unwrapped reference-line position of the start (progress 0 in ``gates`` scoring)."""
    step: int = 0
    """Steps since reset."""

    def __post_init__(self) -> None:
        """Every array field holds one value a car, of one count N (a state made by hand,
        :meth:`replace` or :meth:`select`; the core's own steps are built consistent,
        :func:`state_of`): the kernels read N values of each.

        Raises:
            ValueError: a field of another shape, naming it.
        """
        n = np.shape(self.x)
        for name in array_fields():
            shape = np.shape(getattr(self, name))
            if len(shape) != 1 or shape != n:
                raise ValueError(f"state.{name}: expected shape {n} as state.x, got {shape}")

    @property
    def n_cars(self) -> int:
        """Number of cars N."""
        return int(self.x.shape[0])

    def select(self, index: NDArray[np.intp] | slice) -> CarState:
        """The state of a subset of the cars (same step), e.g. ``state.select(np.arange(3))``."""
        parts = {f.name: getattr(self, f.name) for f in fields(self) if f.name != "step"}
        return CarState(**{k: v[index] for k, v in parts.items()}, step=self.step)

    def replace(self, **changes: Any) -> CarState:
        """A copy with some fields replaced (arrays are not copied)."""
        return replace(self, **changes)

    def copy(self) -> CarState:
        """A copy with arrays of its own: editing them leaves this state as it was."""
        return replace(self, **{name: getattr(self, name).copy() for name in array_fields()})


def check_state(world: World, state: CarState) -> None:
    """Refuse a state the world's kernels cannot read: another number of cars, a dynamics
    value that is not a finite number (the kernels would spread it), or a next checkpoint
    its car's track does not have (the kernels would read outside its aim points). Cheap:
    one compiled pass over the cars (:func:`arena.kernels.state_problem`), about a
    microsecond for a few cars.

    Raises:
        ValueError: naming the field and the car.
    """
    if len(state.x) != len(world.track_id):
        raise ValueError(f"state: {state.n_cars} cars, but the world has {world.n_cars} "
                         "(a state of another world?)")
    car, problem = state_problem(world.car_n_checkpoints, state.next_checkpoint, state.x,
                                 state.y, state.vx, state.vy, state.heading, state.omega)
    if problem == 1:
        fields = ("x", "y", "vx", "vy", "heading", "omega")
        bad = next(f for f in fields if not np.isfinite(getattr(state, f)[car]))
        raise ValueError(f"state.{bad}[{car}]: {getattr(state, bad)[car]} is not a finite "
                         "number")
    if problem == 2:
        track = world.tracks[int(world.track_id[car])]
        raise ValueError(f"state.next_checkpoint[{car}]: {int(state.next_checkpoint[car])} is "
                         f"not a checkpoint of track {track.name!r} (0.."
                         f"{int(world.car_n_checkpoints[car]) - 1})")


def array_fields() -> tuple[str, ...]:
    """Names of the (N,) array fields of :class:`CarState`, in declaration order."""
    return tuple(f.name for f in fields(CarState) if f.name != "step")


def assemble(cls: type[T], names: Sequence[str], values: Iterable[Any]) -> T:
    """An instance of the frozen dataclass ``cls`` whose fields ``names`` (every field) hold
    ``values``: what ``cls(**dict(zip(names, values)))`` builds, in a third of the time.

    A frozen dataclass's ``__init__`` sets its fields one ``object.__setattr__`` at a time:
    for a :class:`CarState` about 6 us, a twentieth of an environment step of 4 cars, which
    makes one every step. This fills the instance's dictionary at once, without the class's
    ``__post_init__`` (its checks), for values the caller built consistent; not for classes
    with slots. Unchecked: the caller passes every field.
    """
    instance = object.__new__(cls)
    instance.__dict__.update(zip(names, values, strict=True))
    return instance


_STATE_FIELDS = (*array_fields(), "step")


def state_of(arrays: Sequence[Any], step: int) -> CarState:
    """The :class:`CarState` of ``arrays``, its 20 (N,) array fields in declaration order
    (:func:`array_fields`), at ``step``: ``CarState(*arrays, step=step)``, built with
    :func:`assemble`."""
    return assemble(CarState, _STATE_FIELDS, (*arrays, step))


@dataclass(frozen=True, eq=False)
class World:
    """The tracks, the cars' tracks and races, the parameters, and stacked per-track arrays.

    Build it with :func:`make_world`. Shapes: N cars, T tracks, grids padded to (Hmax, Wmax),
    checkpoints to Cmax, wall corners to Vmax, K colliding pairs, P track position planes.
    """

    tracks: tuple[CompiledTrack, ...]
    """The compiled tracks, indexed by ``track_id``."""
    track_id: IntArray
    """(N,) track of each car."""
    race_id: IntArray
    """(N,) race of each car; cars only ever touch or sense cars of their own race."""
    laps: IntArray
    """(N,) laps of each car's race; 0 = no finish (time trials)."""
    params: SimParams
    """Car, scoring and collision parameters."""
    grid_shape: tuple[int, int]
    """(Hmax, Wmax) of the padded grids."""
    sdf_shape: tuple[int, int]
    """(Hmax + 2 SDF_PAD, Wmax + 2 SDF_PAD) of the padded signed distance fields."""
    sdf: FloatArray
    """(T * sdf_shape[0] * sdf_shape[1],) every track's signed distance field, float64, with
    ``SDF_PAD`` cells around it (cell (ix, iy) of the track is at (ix + SDF_PAD, iy + SDF_PAD))
    extended beyond the grid by ``d(nearest cell) - distance to it``, a lower bound of the true
    distance that is exact along a straight border wall; flattened."""
    track_planes: int
    """P = 1 + the most ``track_position_alt`` grids of a track (1 when no race line passes
    by one place twice)."""
    track_position: NDArray[np.float32]
    """(T * P * Hmax * Wmax,) every track's ``track_position`` (NaN in walls) followed by P - 1
    grids of its ``track_position_alt``: for a track whose line passes by itself, its other
    passes' positions, -1 in a drivable cell without one (and in every grid beyond its own);
    NaN everywhere for a track without; float32 as compiled, flattened."""
    wall_mask: NDArray[np.bool_]
    """(T * (Hmax + 2) * (Wmax + 2),) wall masks with a ring of wall around each grid and wall
    wherever a track is smaller than the padded size, flattened."""
    corners: FloatArray
    """(T, Vmax, 2) convex wall corners (pointing into the drivable area), padded with FAR."""
    aim_x: FloatArray
    """(T * Cmax,) x of the aim points of every track, flattened (padding far away)."""
    aim_y: FloatArray
    """(T * Cmax,) y of the aim points of every track, flattened."""
    checkpoint_arc: FloatArray
    """(T * Cmax,) every track's ``checkpoint_arc``, flattened (padding: past the lap)."""
    start_poses: FloatArray
    """(T, Kmax, 3) start slots of every track (x, y, heading rad), padded with NaN."""
    randomize: FloatArray
    """(T, 3, 2) low, high offsets of x, y (units) and heading (rad) for random starts."""
    car_grid_base: IntArray
    """(N,) offset of the car's track (its first grid) in ``track_position``."""
    car_sdf_base: IntArray
    """(N,) offset of the car's track in ``sdf``."""
    car_mask_base: IntArray
    """(N,) offset of the car's track in ``wall_mask``."""
    car_cp_base: IntArray
    """(N,) offset of the car's track in ``aim_points`` / ``checkpoint_arc``."""
    car_knots: FloatArray
    """(Cmax + 1, N) 0 (the finish line) and the ``checkpoint_arc`` of the car's track,
    padded with values past its lap: the knots of ``gates`` progress (one row per knot)."""
    car_n_checkpoints: IntArray
    """(N,) checkpoints C of the car's track."""
    car_radius: FloatArray
    """(N,) checkpoint radius of the car's track, units."""
    car_lap_length: FloatArray
    """(N,) lap length of the car's track, units."""
    car_inv_lap: FloatArray
    """(N,) 1 / lap length, per unit."""
    car_inv_cell: FloatArray
    """(N,) 1 / grid cell of the car's track, per unit."""
    car_grid_max: IntArray
    """(N, 2) largest cell index (W - 1, H - 1) of the car's grid."""
    car_size: FloatArray
    """(N, 2) width, height of the car's track, units."""
    pairs: NDArray[np.intp]
    """(K, 2) every pair of cars that can touch (same race, collisions on), i < j."""
    race_groups: NDArray[np.intp]
    """(R, G) the cars of each race with more than one car, padded with -1 (collisions on)."""
    car_group: NDArray[np.intp]
    """(N,) row of the car's race in ``race_groups``; -1 for cars alone or collisions off."""
    _cache: dict[str, Any] = field(default_factory=dict, repr=False)
    """Derived constant arrays (the car's outline points), built on first use."""

    @property
    def n_cars(self) -> int:
        """Number of cars N."""
        return int(self.track_id.shape[0])

    def derived(self, key: str, build: Callable[[], T]) -> T:
        """The value stored under ``key`` in the world's cache, built by ``build()`` on first
        use (the arguments the kernels take, the outline, ...)."""
        if key not in self._cache:
            self._cache[key] = build()
        value: T = self._cache[key]
        return value

    def __getstate__(self) -> dict[str, Any]:
        """Pickled without ``_cache``: its derived arrays are rebuilt on first use (read-only,
        as the compiled kernels are specialised for; unpickled arrays would be writable)."""
        state = dict(self.__dict__)
        state["_cache"] = {}
        return state


def id_array(value: Sequence[int] | NDArray[Any], name: str, n: int) -> IntArray:
    """(N,) int64 ids (a car's track or race) from ``value``, refused by ``name`` unless it
    holds ``n`` whole numbers (a float array is refused, not truncated: race 1.5 is no race).
    An int64 array of that shape is returned as it is (a step's cost: ``ranks`` checks its
    ids every step of an env).

    Raises:
        ValueError: ``"<name>: must be (n,) whole numbers, got ..."``.
    """
    ids = np.asarray(value)
    if ids.shape != (n,) or ids.dtype == np.bool_ or (ids.dtype.kind not in "iu" and n):
        raise ValueError(f"{name}: must be ({n},) whole numbers, got {reprlib.repr(value)}")
    return ids.astype(np.int64, copy=False)


def make_world(
    tracks: CompiledTrack | Sequence[CompiledTrack],
    n_cars: int | None = None,
    *,
    track_id: Sequence[int] | NDArray[Any] | None = None,
    race_id: Sequence[int] | NDArray[Any] | None = None,
    laps: int | Sequence[int] | NDArray[Any] = 0,
    params: SimParams | None = None,
) -> World:
    """Build a world: stack the tracks' arrays and precompute every car's offsets and pairs.

    Args:
        tracks: one compiled track or a sequence of them (indexed by ``track_id``); a loaded
            :class:`tracks.Track` stands for its ``compiled``.
        n_cars: N; may be left out when ``track_id`` or ``race_id`` is given.
        track_id: (N,) track of each car; default all 0.
        race_id: (N,) race of each car; default: every car in a race of its own (time trial).
        laps: race length in laps (whole numbers, at most ``tracks.io.MAX_LAPS`` = 1000), one
            for all or (N,) per car; 0 = no finish.
        params: simulation parameters; default :class:`SimParams()`.

    Raises:
        ValueError: inconsistent shapes or ids (the message names the argument).
    """
    from arena.walls import wall_corners

    track_tuple = _compiled_tracks(tracks)
    if not track_tuple:
        raise ValueError("tracks: at least one track is needed")
    params = params if params is not None else SimParams()
    if not isinstance(params, SimParams):
        raise ValueError(f"params: a SimParams (SimParams(car=CarParams(...)) for a car's "
                         f"parameters), got {type(params).__name__}")
    n = _count(n_cars, track_id, race_id)
    tid = np.zeros(n, np.int64) if track_id is None else id_array(track_id, "track_id", n)
    rid = np.arange(n, dtype=np.int64) if race_id is None else id_array(race_id, "race_id", n)
    if n and (tid.min() < 0 or tid.max() >= len(track_tuple)):
        raise ValueError(f"track_id: must be in 0..{len(track_tuple) - 1}")
    if n:  # the cars of a race share its track: two tracks share no space
        order = np.lexsort((tid, rid))
        split = (rid[order][1:] == rid[order][:-1]) & (tid[order][1:] != tid[order][:-1])
        if split.any():
            k = int(np.flatnonzero(split)[0])
            race, a, b = rid[order][k], tid[order][k], tid[order][k + 1]
            raise ValueError(f"race_id, track_id: race {race} has cars on track {a} "
                             f"({track_tuple[a].name!r}) and on track {b} "
                             f"({track_tuple[b].name!r}); a race is on one track")
    lap_in = np.asarray(laps)  # ints beyond int64 come as unsigned or objects, floats as floats
    if lap_in.dtype.kind not in "iu" or (lap_in.size and not 0 <= lap_in.min() <= lap_in.max()
                                          <= MAX_LAPS):
        raise ValueError(f"laps: must be whole numbers in 0..{MAX_LAPS}, got "
                         f"{reprlib.repr(laps)}")
    lap_arr = np.broadcast_to(lap_in.astype(np.int64), (n,)).copy()

    t_count = len(track_tuple)
    h_max = max(t.sdf.shape[0] for t in track_tuple)
    w_max = max(t.sdf.shape[1] for t in track_tuple)
    sdf = np.empty((t_count, h_max + 2 * SDF_PAD, w_max + 2 * SDF_PAD))
    planes = 1 + max(t.track_position_alt.shape[0] for t in track_tuple)
    tpos = np.full((t_count, planes, h_max, w_max), np.nan, dtype=np.float32)
    mask = np.ones((t_count, h_max + 2, w_max + 2), dtype=bool)
    c_max = max(len(t.aim_points) for t in track_tuple)
    aims = np.full((t_count, c_max, 2), FAR)
    cp_arc = np.empty((t_count, c_max))
    k_max = max(len(t.start_poses) for t in track_tuple)
    starts = np.full((t_count, k_max, 3), np.nan)
    rand = np.zeros((t_count, 3, 2))
    corner_list = [wall_corners(t) for t in track_tuple]
    v_max = max(1, max(len(c) for c in corner_list))
    corners = np.full((t_count, v_max, 2), FAR)
    for k, t in enumerate(track_tuple):
        h, w = t.sdf.shape
        if h < 2 or w < 2:
            raise ValueError(f"tracks[{k}]: grid must be at least 2 x 2 cells")
        sdf[k] = _padded_sdf(t, sdf.shape[1:])
        tpos[k, 0, :h, :w] = t.track_position
        if t.track_position_alt.shape[0]:  # -1: a drivable cell with no other pass
            none = np.where(np.isfinite(t.track_position), -1.0, np.nan)
            tpos[k, 1:, :h, :w] = none
            alt = t.track_position_alt
            tpos[k, 1 : 1 + alt.shape[0], :h, :w] = np.where(np.isfinite(alt), alt, none)
        mask[k, 1 : h + 1, 1 : w + 1] = t.wall_mask
        c = len(t.aim_points)
        aims[k, :c] = t.aim_points
        cp_arc[k, :c] = t.checkpoint_arc
        # Padding sorts after the track's last checkpoint and before the next track.
        cp_arc[k, c:] = t.lap_length + 0.5 + np.arange(c_max - c) * 1e-3
        starts[k, : len(t.start_poses)] = t.start_poses
        rand[k] = t.randomize
        corners[k, : len(corner_list[k])] = corner_list[k]

    per_track = {
        "n_cp": np.array([len(t.aim_points) for t in track_tuple], np.int64),
        "radius": np.array([t.checkpoint_radius for t in track_tuple], float),
        "lap": np.array([t.lap_length for t in track_tuple], float),
        "inv_cell": np.array([1.0 / t.cell for t in track_tuple], float),
        "grid_max": np.array([[t.sdf.shape[1] - 1, t.sdf.shape[0] - 1] for t in track_tuple]),
        "size": np.array([[t.width, t.height] for t in track_tuple], float),
    }
    pairs, groups, car_group = _race_structure(rid, params.collisions)
    for a in (sdf, tpos, mask, aims, cp_arc, corners, starts, rand):
        a.setflags(write=False)
    return World(
        tracks=track_tuple,
        track_id=tid,
        race_id=rid,
        laps=lap_arr,
        params=params,
        grid_shape=(h_max, w_max),
        track_planes=planes,
        sdf_shape=(int(sdf.shape[1]), int(sdf.shape[2])),
        sdf=sdf.reshape(-1),
        track_position=tpos.reshape(-1),
        wall_mask=mask.reshape(-1),
        corners=corners,
        aim_x=np.ascontiguousarray(aims[:, :, 0].reshape(-1)),
        aim_y=np.ascontiguousarray(aims[:, :, 1].reshape(-1)),
        checkpoint_arc=cp_arc.reshape(-1),
        start_poses=starts,
        randomize=rand,
        car_grid_base=tid * (planes * h_max * w_max),
        car_sdf_base=tid * (sdf.shape[1] * sdf.shape[2]),
        car_mask_base=tid * ((h_max + 2) * (w_max + 2)),
        car_cp_base=tid * c_max,
        car_knots=np.ascontiguousarray(np.concatenate([np.zeros((n, 1)), cp_arc[tid]], 1).T),
        car_n_checkpoints=per_track["n_cp"][tid],
        car_radius=per_track["radius"][tid],
        car_lap_length=per_track["lap"][tid],
        car_inv_lap=1.0 / per_track["lap"][tid],
        car_inv_cell=per_track["inv_cell"][tid],
        car_grid_max=per_track["grid_max"][tid].astype(np.int64),
        car_size=per_track["size"][tid],
        pairs=pairs,
        race_groups=groups,
        car_group=car_group,
    )


#: :func:`_padded_sdf` of each track in use at its own size plus the padding (a world is
#: built per race; the largest track of a world, and every track of a one-track world, is
#: padded to its own size).
_PADDED: weakref.WeakKeyDictionary[CompiledTrack, FloatArray] = weakref.WeakKeyDictionary()


def _padded_sdf(track: CompiledTrack, shape: tuple[int, ...]) -> FloatArray:
    """A track's signed distance field on a larger grid offset by ``SDF_PAD`` cells
    (read-only).

    Outside the track's own grid a cell holds the value of the nearest grid cell minus the
    distance to it: the field is 1-Lipschitz, so this never overstates the distance to walls.
    """
    own = tuple(n + 2 * SDF_PAD for n in track.sdf.shape)
    if tuple(shape) == own:
        padded = _PADDED.get(track)
        if padded is None:
            padded = _pad_sdf(track, shape)
            padded.setflags(write=False)
            _PADDED[track] = padded
        return padded
    return _pad_sdf(track, shape)


def _pad_sdf(track: CompiledTrack, shape: tuple[int, ...]) -> FloatArray:
    """:func:`_padded_sdf`, computed."""
    h, w = track.sdf.shape
    j = np.arange(shape[1]) - SDF_PAD
    i = np.arange(shape[0]) - SDF_PAD
    jc, ic = np.clip(j, 0, w - 1), np.clip(i, 0, h - 1)
    dist = np.hypot((i - ic)[:, None], (j - jc)[None, :]) * track.cell
    return track.sdf.astype(np.float64)[np.ix_(ic, jc)] - dist


def _compiled_tracks(tracks: Any) -> tuple[CompiledTrack, ...]:
    """``make_world``'s tracks as compiled tracks: a loaded ``tracks.Track`` stands for its
    ``compiled``; anything else is refused by name."""
    one = isinstance(tracks, CompiledTrack) or hasattr(tracks, "compiled")
    given = (tracks,) if one or isinstance(tracks, str) else tuple(tracks)
    out = []
    for k, t in enumerate(given):
        t = getattr(t, "compiled", t)
        if not isinstance(t, CompiledTrack):
            where = "tracks" if len(given) == 1 else f"tracks[{k}]"
            raise ValueError(f"{where}: a track (tracks.load(name), or its .compiled), got "
                             f"{type(t).__name__} {t!r:.40}")
        out.append(t)
    return tuple(out)


def _count(n_cars: int | None, *ids: Any) -> int:
    for a in ids:
        if a is not None:
            n = int(np.asarray(a).shape[0])
            if n_cars is not None and n_cars != n:
                raise ValueError(f"n_cars: {n_cars} does not match the ids' length {n}")
            return n
    if n_cars is None:
        raise ValueError("n_cars: give n_cars, track_id or race_id")
    if n_cars < 0:
        raise ValueError("n_cars: must not be negative")
    return int(n_cars)


def _race_structure(
    race_id: IntArray, collisions: bool
) -> tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.intp]]:
    """Pairs of cars that can touch and padded per-race groups, from race ids (once per world).

    Cars are grouped by race in order of their index; pairs list i < j within each race, in
    the order of (i, j), so a race's pairs come out the same whatever other races share the
    world.
    """
    n = race_id.shape[0]
    car_group = np.full(n, -1, dtype=np.intp)
    empty_pairs = np.zeros((0, 2), dtype=np.intp)
    if not collisions or n == 0:
        return empty_pairs, np.zeros((0, 1), dtype=np.intp), car_group
    order = np.argsort(race_id, kind="stable")
    _, start, counts = np.unique(race_id[order], return_index=True, return_counts=True)
    multi = counts > 1
    if not multi.any():
        return empty_pairs, np.zeros((0, 1), dtype=np.intp), car_group
    g_max = int(counts.max())
    groups = np.full((int(multi.sum()), g_max), -1, dtype=np.intp)
    rows = np.flatnonzero(multi)
    pair_parts = []
    for size in np.unique(counts[multi]):
        # Loop over distinct race sizes (a handful), never over cars or races.
        sel = rows[counts[rows] == size]
        members = order[start[sel][:, None] + np.arange(size)[None, :]]  # (R_s, size)
        groups[np.searchsorted(rows, sel), :size] = members
        i, j = np.triu_indices(int(size), k=1)
        pair_parts.append(np.stack([members[:, i].ravel(), members[:, j].ravel()], axis=1))
    group_row = np.arange(len(rows))
    car_group[groups[groups >= 0]] = np.repeat(group_row, (groups >= 0).sum(axis=1))
    pairs = np.concatenate(pair_parts)
    pairs = pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))]
    return pairs.astype(np.intp), groups, car_group
