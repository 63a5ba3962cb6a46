"""The PettingZoo environment: a thin adapter from agent names and dicts to the batched core.

``arena.parallel_env(track="classic", n_cars=4)`` returns a :class:`RacingEnv`, a
``pettingzoo.ParallelEnv`` whose agents ``car_0`` .. ``car_{n-1}`` race one another on one
track (``docs/env.md`` has the full reference). Each step maps the action dict to one ``(N,)``
(or ``(N, 2)``) array, advances the core once (:func:`arena.sim.step`), senses once
(:func:`arena.sensors.observe`) and slices the arrays back into dicts; nothing else runs per
agent. ``arena.env(...)`` is the same environment in PettingZoo's AEC form.

Conventions:

* rewards are the progress gained in the step (checkpoints passed plus the fraction of the way
  to the next one, in the env's scoring mode), so an episode's return is the car's progress;
* a car that completes the race's laps is terminated and, by default, leaves ``agents``; from
  then on it coasts (neutral drive, centre steering) and stays on the track as an obstacle;
* every live car is truncated when ``max_steps`` steps have run.
"""

from __future__ import annotations

import math
import sys
import warnings
from bisect import bisect_right
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, Literal

import gymnasium
import numpy as np
import pettingzoo
from gymnasium.utils import seeding
from numpy.typing import NDArray
from pettingzoo.utils.conversions import parallel_to_aec_wrapper
from pettingzoo.utils.wrappers import OrderEnforcingWrapper

import tracks as tracks_lib
from arena.kernels import MAX_SENSOR_ANGLE, NEUTRAL
from arena.layout import OBSERVATION_SETS, ObservationLayout, ObservationSet
from arena.params import CarParams, ScoringParams, SimParams, whole_number
from arena.race_view import MAX_TRAIL, RENDER_FPS, RENDER_MODES, RaceView, push_trail
from arena.render import Frame
from arena.scoring import ranks
from arena.sensors import MAX_OPPONENTS, Observation, observe, wrap_angle
from arena.sim import check_clear
from arena.sim import reset as sim_reset
from arena.sim import step as sim_step
from arena.state import CarState, World, make_world
from tracks.geometry import check_random_starts
from tracks.io import MAX_LAPS
from tracks.schema import CAR_LENGTH, CAR_WIDTH

ActionKind = Literal["discrete", "continuous"]
"""``discrete``: the paper's 9 actions; ``continuous``: (drive, steer) in [-1, 1]."""

ENV_ID = "racearena/Racing-v0"
"""The id of the environment in PettingZoo's registry (``pettingzoo.make``)."""
DEFAULT_MAX_STEPS = 500
"""Steps after which every live car is truncated, unless ``max_steps`` says otherwise."""
DEFAULT_WALL_ANGLES = (-math.pi / 4, 0.0, math.pi / 4)
"""Wall sensors of the ``paper`` set unless given: -45, 0 and 45 degrees, rad."""
DEFAULT_WALL_REACH = 50.0
"""Reach of the default wall sensors, units (the sensor driver's initial reach)."""
RANGEFINDER_RAYS = 19
"""Rays of the ``rangefinder`` fan: every 10 degrees from -90 to 90."""
RANGEFINDER_REACH = 100.0
"""Reach of every rangefinder ray, units."""
DEFAULT_OPPONENTS = 2
"""Nearest opponents sensed when a race has more than one car."""
INFO_FIELDS = (
    "pos", "vel", "heading", "speed", "progress", "lap", "checkpoint", "checkpoints_passed",
    "rank", "wall_hits", "car_hits", "finished", "finish_step", "step",
)
"""Keys of every agent's info dict (``docs/env.md``)."""
STATE_FIELDS = ("x", "y", "vx", "vy", "heading", "omega", "progress", "finished")
"""Each car's values in :meth:`RacingEnv.state`, in order: centre (units), velocity (units a
step), heading (rad in (-pi, pi]), yaw rate (rad a step), progress (checkpoints), finished
(0 or 1)."""


def state_rows(state: CarState) -> NDArray[np.float32]:
    """Every car's :data:`STATE_FIELDS`: ``(N, 8)`` float32, heading wrapped into (-pi, pi]."""
    st = state
    columns = (st.x, st.y, st.vx, st.vy, wrap_angle(st.heading), st.omega, st.progress,
               st.finished)
    return np.stack(columns, axis=1).astype(np.float32)


def neutral_actions(actions: ActionKind, n: int) -> NDArray[Any]:
    """The actions of ``n`` coasting cars (neutral drive, centre steering): ``(n,)`` int64
    discrete or ``(n, 2)`` float64 continuous."""
    if actions == "discrete":
        return np.full(n, NEUTRAL, dtype=np.int64)
    return np.zeros((n, 2), dtype=np.float64)


def started(state: CarState | None, what: str) -> CarState:
    """``state``, or ``RuntimeError("WHAT: call reset() first")`` while it is None."""
    if state is None:
        raise RuntimeError(f"{what}: call reset() first")
    return state


def _integer(a: Any) -> Any:
    """``a`` as a discrete action, where it is an integer as ``Discrete`` spaces take them: a
    numpy integer or 0-d integer array (as it is), a subclass of int such as an ``IntEnum``
    member or a 0-d integer torch tensor (as an int); Python ints pass the caller's faster
    test; bools are refused.

    Raises:
        ValueError: ``a`` is not such an integer.
    """
    if isinstance(a, np.integer):
        return a
    if isinstance(a, int) and not isinstance(a, bool):  # an int subclass: an IntEnum member
        return int(a)
    if isinstance(a, np.ndarray) and a.shape == () and np.issubdtype(a.dtype, np.integer):
        return a
    torch = sys.modules.get("torch")  # a tensor means torch is imported: never import it here
    if torch is not None and isinstance(a, torch.Tensor):
        if a.dim() == 0 and not (a.is_floating_point() or a.is_complex()
                                 or a.dtype == torch.bool):
            return int(a)
        raise ValueError(f"a discrete action is an integer 0..8, not a torch tensor of shape "
                         f"{tuple(a.shape)} and dtype {a.dtype}")
    raise ValueError(f"a discrete action is an integer 0..8, not {a!r}")


def episode_rng(seed: Any) -> tuple[np.random.Generator, int]:
    """gymnasium's ``seeding.np_random(seed)`` for a reset's ``seed``: a Python or numpy
    integer >= 0 (gymnasium itself refuses numpy integers and negatives with its own error).

    Raises:
        ValueError: another seed.
    """
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ValueError(f"seed: must be an integer >= 0 or None, got {seed!r}")
    return seeding.np_random(int(seed))


def _resolve_track(track: str | Path | tracks_lib.Track) -> tracks_lib.Track:
    if isinstance(track, tracks_lib.Track):
        return track
    return tracks_lib.load(track)


_SENSOR_KEYS = ("angles", "reaches")


def _sensor_keys(spec: Mapping[Any, Any], where: str) -> None:
    """Raise ``ValueError`` naming the key that ``spec``, a sensor mapping, lacks or has over
    ``{"angles": [...], "reaches": [...]}``."""
    missing = [k for k in _SENSOR_KEYS if k not in spec]
    if missing:
        raise ValueError(f"{where}: {missing[0]!r} is missing: wall sensors are "
                         f"{{'angles': [...], 'reaches': [...]}}")
    extra = [k for k in spec if k not in _SENSOR_KEYS]
    if extra:
        raise ValueError(f"{where}: unknown key {extra[0]!r}: wall sensors are "
                         f"{{'angles': [...], 'reaches': [...]}}")


def _sensor_arrays(spec: Any, n: int, where: str) -> tuple[NDArray[np.float64], ...]:
    """(angles (S,), reaches (S,)) from ``{"angles": [...], "reaches": [...]}``."""
    if not isinstance(spec, Mapping):
        raise ValueError(f"{where}: must be a mapping with 'angles' and 'reaches'")
    _sensor_keys(spec, where)
    try:
        angles = np.asarray(spec["angles"], dtype=np.float64)
        reaches = np.asarray(spec["reaches"], dtype=np.float64)
        if angles.ndim != 1 or reaches.ndim != 1:  # nested, or one number: not one flat list
            raise ValueError
    except (TypeError, ValueError):
        raise ValueError(f"{where}: angles and reaches must be lists of numbers, got "
                         f"{spec['angles']!r} and {spec['reaches']!r}") from None
    if angles.size != reaches.size:
        raise ValueError(f"{where}: {angles.size} angles but {reaches.size} reaches; give one "
                         "reach per angle")
    if angles.shape != (n,):
        sensors = "1 wall sensor" if n == 1 else f"{n} wall sensors"
        raise ValueError(f"{where}: this env's observation has {sensors}; got "
                         f"{angles.size} angles and reaches")
    if not (np.all(np.isfinite(angles)) and np.all(np.abs(angles) <= MAX_SENSOR_ANGLE)):
        raise ValueError(f"{where}.angles: must be radians in [-pi/2, pi/2]")
    if not (np.all(np.isfinite(reaches)) and np.all(reaches >= 0)):
        raise ValueError(f"{where}.reaches: must be finite and not negative (units)")
    return angles, reaches


class RacingEnv(pettingzoo.ParallelEnv):
    """Cars racing on one track, as a PettingZoo ``ParallelEnv``.

    Observation sets (float32 vectors, ``M`` opponents of 3 values each appended to every set;
    ``M = n_opponents``, by default 2 when there are several cars and 0 for one):

    * ``"paper"``: ``[1, speed, wall_0 .. wall_{S-1}, aim, opp_0 .. opp_{M-1}]``, exactly the
      input vector of the paper's sensor driver (:class:`agents.SensorDriver`); wall values
      are 0 or 1 / k (k = 1..11, the first of 11 points inside a wall), aim in rad, speed in
      units a step, an opponent is (distance units, bearing rad, closing speed units a step).
      S = 3 by default (-45, 0, 45 degrees, reach 50).
    * ``"newtonian"``: the 7 Newtonian inputs (bias, x, y, vx, vy, speed, heading), each in
      [-10, 10], then the opponents.
    * ``"rangefinder"``: ``[1, speed, aim, ray_0 .. ray_18]`` then the opponents; ray j looks
      at ``-90 + 10 j`` degrees and reads the free fraction of its 100-unit reach (0 = a wall
      within 1/11 of it, 1 = nothing in reach).

    Args:
        track: a bundled track name, the path of a track file, or a :class:`tracks.Track`.
        n_cars: number of cars; at most the track's start slots.
        max_steps: steps after which every live car is truncated (None: 500).
        render_mode: None, ``"rgb_array"`` or ``"human"`` (a pygame window).
        laps: race length, 0 to 1000 laps (``tracks.io.MAX_LAPS``); a car that completes it
            terminates. Default: the track's laps; 0: no finish.
        observations: the observation set.
        actions: ``"discrete"`` (``Discrete(9)``, ``drive * 3 + steer``) or ``"continuous"``
            (``Box(-1, 1, (2,))``: drive, steer; steer < 0 turns left).
        scoring: ``"gates"`` (progress along the track, the default) or ``"paper"``.
        collisions: cars are solid to each other (on by default, as in races).
        start: default start of :meth:`reset`: ``"fixed"`` (the grid slots) or ``"random"``
            (each slot moved within the track's randomize ranges).
        sensors: wall sensors of every car ``{"angles": [...], "reaches": [...]}`` (radians
            from the heading, negative = left; units), or ``{agent: {...}}`` per car; the
            number of sensors fixes the observation's size.
        n_opponents: M, opponents in the observation, at most 32 (default as above).
        keep_finished_agents: keep finished cars in ``agents`` (with ``terminations`` True and
            reward 0) until the episode ends, for SuperSuit and Stable-Baselines3, which
            need every agent every step.
        car: the car model; default :class:`arena.CarParams()`.
        max_cycles: PettingZoo's name for ``max_steps`` (give one of the two; both, unless
            equal, are a ``ValueError``).
        render_scale: pixels per track unit of rendered frames.
        trail_length: steps of trail drawn behind each car, at most 10,000.
        names: who drives each car, for the standings panel; default the agent names.
    """

    metadata: dict[str, Any] = {  # noqa: RUF012 - PettingZoo reads it as a class attribute
        "render_modes": list(RENDER_MODES),
        "name": "racing_v0",
        "render_fps": RENDER_FPS,
        "is_parallelizable": True,
    }

    def __init__(
        self,
        track: str | Path | tracks_lib.Track = "classic",
        n_cars: int = 4,
        max_steps: int | None = None,
        render_mode: str | None = None,
        *,
        laps: int | None = None,
        observations: ObservationSet = "paper",
        actions: ActionKind = "discrete",
        scoring: Literal["paper", "gates"] = "gates",
        collisions: bool = True,
        start: Literal["fixed", "random"] = "fixed",
        sensors: Mapping[str, Any] | None = None,
        n_opponents: int | None = None,
        keep_finished_agents: bool = False,
        car: CarParams | None = None,
        max_cycles: int | None = None,
        render_scale: float = 2.0,
        trail_length: int = 40,
        names: Sequence[str] | None = None,
    ) -> None:
        self.track = _resolve_track(track)
        n_slots = len(self.track.start)
        whole_number(n_cars, "n_cars", 1)
        if n_cars > n_slots:
            raise ValueError(f"n_cars: {n_cars} cars, but track {self.track.name!r} has only "
                             f"{n_slots} start slots")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode: must be None, 'human' or 'rgb_array', not "
                             f"{render_mode!r}")
        if observations not in OBSERVATION_SETS:
            raise ValueError(f"observations: must be 'paper', 'newtonian' or 'rangefinder', "
                             f"not {observations!r}")
        if actions not in ("discrete", "continuous"):
            raise ValueError(f"actions: must be 'discrete' or 'continuous', not {actions!r}")
        if start not in ("fixed", "random"):
            raise ValueError(f"start: must be 'fixed' or 'random', not {start!r}")
        if scoring not in ("gates", "paper"):
            raise ValueError(f"scoring: must be 'gates' or 'paper', not {scoring!r}")
        if max_steps is not None:
            whole_number(max_steps, "max_steps", 1)
        if max_cycles is not None:
            whole_number(max_cycles, "max_cycles", 1)
            if max_steps is not None and max_steps != max_cycles:
                raise ValueError(f"max_cycles: {int(max_cycles)}, but max_steps "
                                 f"{int(max_steps)}: they are one setting (max_cycles is "
                                 "PettingZoo's name); give one")
        if max_steps is None:
            max_steps = DEFAULT_MAX_STEPS
        for value, name, high in ((laps, "laps", MAX_LAPS), (n_opponents, "n_opponents",
                                                            MAX_OPPONENTS)):
            if value is not None:
                whole_number(value, name, 0, high)
        whole_number(trail_length, "trail_length", 0, MAX_TRAIL)
        if car is not None and not isinstance(car, CarParams):
            raise ValueError(f"car: must be an arena.CarParams, got {car!r}")
        if isinstance(names, str):
            raise ValueError(f"names: expected a list of {n_cars} names, got the string "
                             f"{names!r}")
        for flag, name in ((collisions, "collisions"),
                           (keep_finished_agents, "keep_finished_agents")):
            if not isinstance(flag, bool | np.bool_):
                raise ValueError(f"{name}: must be True or False, got {flag!r}")
        if not (isinstance(render_scale, int | float | np.number)
                and not isinstance(render_scale, bool | np.bool_)
                and math.isfinite(render_scale) and render_scale > 0):
            raise ValueError(f"render_scale: must be a positive number of pixels a unit, got "
                             f"{render_scale!r}")
        if render_mode is not None:  # refused now, not at the first frame hours later
            from tracks.render import picture_problem

            problem = picture_problem(self.track, float(render_scale), minimum=False)
            if problem is not None:
                raise ValueError(f"render_scale: {float(render_scale):g} {problem}")
        self.n_cars = int(n_cars)
        self.max_steps = int(max_cycles if max_cycles is not None else max_steps)
        self.render_mode = render_mode
        self.laps = self.track.laps if laps is None else int(laps)
        self.observations: ObservationSet = observations
        self.actions: ActionKind = actions
        self.start: Literal["fixed", "random"] = start
        self.keep_finished_agents = bool(keep_finished_agents)
        self.n_opponents = (
            (DEFAULT_OPPONENTS if self.n_cars > 1 else 0) if n_opponents is None
            else int(n_opponents)
        )
        params = SimParams(
            car=car if car is not None else CarParams(),
            scoring=ScoringParams(mode=scoring),
            collisions=bool(collisions),
        )
        self.world: World = make_world(
            self.track.compiled, self.n_cars, race_id=np.zeros(self.n_cars, np.int64),
            laps=self.laps, params=params,
        )
        self._random_starts_fit = False
        if car is not None and car != CarParams():
            self._check_grid_fits(car)
        if self.start == "random":
            self._check_random_starts_fit()
        self.possible_agents: list[str] = [f"car_{i}" for i in range(self.n_cars)]
        self.agents: list[str] = []
        self._index = {a: i for i, a in enumerate(self.possible_agents)}
        self.names = list(names) if names is not None else list(self.possible_agents)
        if len(self.names) != self.n_cars:
            raise ValueError(f"names: expected {self.n_cars} names, got {len(self.names)}")
        for i, name in enumerate(self.names):  # here, not at the first frame that shows them
            if not isinstance(name, str):
                raise ValueError(f"names[{i}]: must be a string, got {name!r}")

        if observations == "rangefinder":
            fan = np.radians(np.linspace(-90.0, 90.0, RANGEFINDER_RAYS))
            base = (fan, np.full(RANGEFINDER_RAYS, RANGEFINDER_REACH))
        elif observations == "paper":
            base = (np.array(DEFAULT_WALL_ANGLES), np.full(3, DEFAULT_WALL_REACH))
        else:
            base = (np.zeros(0), np.zeros(0))
        self._angles, self._reaches = self._sensor_table(
            sensors, np.tile(base[0], (self.n_cars, 1)), np.tile(base[1], (self.n_cars, 1)),
            "sensors", fixed_count=False,
        )
        self.n_wall_sensors = int(self._angles.shape[1])
        self._layout = ObservationLayout(observations, self.n_wall_sensors, self.n_opponents,
                                         self.n_cars)
        self.observation_spaces = {a: self._layout.space() for a in self.possible_agents}
        self.action_spaces = {a: self._make_action_space() for a in self.possible_agents}
        self.state_space = self._make_state_space()
        self.np_random, self._np_random_seed = seeding.np_random(None)
        self.render_scale = float(render_scale)
        self.trail_length = int(trail_length)
        self._view: RaceView | None = None
        self._state: CarState | None = None
        self._obs: Observation | None = None
        self._trail: NDArray[np.float64] | None = None
        self._done = np.zeros(self.n_cars, dtype=bool)
        self._any_done = False
        self._car_angles = self._angles
        self._car_reaches = self._reaches
        # Per-step constants: every car's index in order, and the action array of a step in
        # which no car acts (copied, then filled, every step).
        self._all_cars = list(range(self.n_cars))
        self._neutral = neutral_actions(actions, self.n_cars)

    # --- construction helpers ---------------------------------------------------------------

    def _sensor_table(
        self,
        spec: Any,
        angles: NDArray[np.float64],
        reaches: NDArray[np.float64],
        where: str,
        fixed_count: bool,
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(N, S) angles and reaches: ``spec`` (all cars, or per agent) over the given tables.

        With ``fixed_count`` the number of sensors S must stay that of the tables; otherwise
        the spec sets it (and a per-agent spec that changes it must name every agent).
        """
        angles, reaches = angles.copy(), reaches.copy()
        if spec is None:
            return angles, reaches
        if not isinstance(spec, Mapping) or not spec:
            raise ValueError(f"{where}: must be a non-empty mapping")
        if self.observations == "newtonian":
            raise ValueError(f"{where}: the 'newtonian' observation set has no wall sensors")
        s = angles.shape[1]
        if "angles" in spec or "reaches" in spec:  # the all-cars form
            _sensor_keys(spec, where)
            count = s if fixed_count else np.asarray(spec["angles"]).size
            a, r = _sensor_arrays(spec, count, where)
            return np.tile(a, (self.n_cars, 1)), np.tile(r, (self.n_cars, 1))
        unknown = [a for a in spec if a not in self._index]
        if unknown:
            raise ValueError(self._unknown_agent(where, unknown[0]))
        if not fixed_count:
            first = next(iter(spec.values()))
            count = np.asarray(first["angles"]).size if isinstance(first, Mapping) else s
            if count != s:
                if len(spec) != self.n_cars:
                    raise ValueError(f"{where}: sensors of {count} rays differ from the "
                                     f"default {s}: give every agent's sensors")
                s = count
                angles = np.zeros((self.n_cars, s))
                reaches = np.zeros((self.n_cars, s))
        for agent, one in spec.items():
            a, r = _sensor_arrays(one, s, f"{where}[{agent!r}]")
            angles[self._index[agent]] = a
            reaches[self._index[agent]] = r
        return angles, reaches

    def _check_grid_fits(self, car: CarParams) -> None:
        """Refuse a car model whose body, on the grid slots the env's cars start from, touches
        a wall or another car (the track's grid is checked for the default car only)."""
        grid = self.world.start_poses[0, : self.n_cars]
        try:
            check_clear(self.world, grid, "grid")
        except ValueError as e:
            raise ValueError(f"car: a {car.length:g} x {car.width:g} car does not fit the start "
                             f"grid of track {self.track.name!r}: "
                             f"{str(e).removeprefix('grid: ')}") from None

    def _check_random_starts_fit(self) -> None:
        """Refuse random starts that can put a car of this env's model against a wall (the
        track's ``randomize`` ranges are checked for the default car's body only); checked
        once, when random starts are first asked for."""
        car = self.world.params.car
        if self._random_starts_fit or (car.length, car.width) == (CAR_LENGTH, CAR_WIDTH):
            return
        try:
            check_random_starts(self.track.drivable_area(), self.track.start[: self.n_cars],
                                self.track.randomize, length=car.length, width=car.width)
        except tracks_lib.TrackError as e:
            where = e.reason.removesuffix("; narrow the ranges")
            raise ValueError(f"car: a {car.length:g} x {car.width:g} car started at random on "
                             f"track {self.track.name!r} can touch a wall ({where}); the "
                             f"track's randomize ranges are for the {CAR_LENGTH:g} x "
                             f"{CAR_WIDTH:g} default car: use start='fixed' or a smaller car"
                             ) from None
        self._random_starts_fit = True

    def _make_state_space(self) -> gymnasium.spaces.Box:
        """(N * 8,) float32: every car's :data:`STATE_FIELDS`; the centre lies on the track,
        inside [0, width] x [0, height] (the format keeps all geometry there)."""
        inf, pi = np.inf, math.pi
        low = [0.0, 0.0, -inf, -inf, -pi, -inf, -inf, 0.0]
        high = [self.track.compiled.width, self.track.compiled.height, inf, inf, pi, inf, inf,
                1.0]
        return gymnasium.spaces.Box(
            np.tile(np.array(low, np.float32), self.n_cars),
            np.tile(np.array(high, np.float32), self.n_cars), dtype=np.float32,
        )

    def _make_action_space(self) -> gymnasium.spaces.Space[Any]:
        if self.actions == "discrete":
            return gymnasium.spaces.Discrete(9)
        return gymnasium.spaces.Box(-1.0, 1.0, (2,), dtype=np.float32)

    # --- PettingZoo API ---------------------------------------------------------------------

    @property
    def max_cycles(self) -> int:
        """PettingZoo's name for :attr:`max_steps`."""
        return self.max_steps

    @max_cycles.setter
    def max_cycles(self, value: int) -> None:
        whole_number(value, "max_cycles", 1)
        self.max_steps = int(value)

    def observation_space(self, agent: str) -> gymnasium.spaces.Box:
        """The observation space of ``agent`` (the same object every call).

        Raises:
            ValueError: ``agent`` is not one of :attr:`possible_agents`.
        """
        space: gymnasium.spaces.Box = self._space(self.observation_spaces, agent,
                                                   "observation_space")
        return space

    def action_space(self, agent: str) -> gymnasium.spaces.Space[Any]:
        """The action space of ``agent`` (the same object every call).

        Raises:
            ValueError: ``agent`` is not one of :attr:`possible_agents`.
        """
        return self._space(self.action_spaces, agent, "action_space")

    def _space(self, spaces: Mapping[str, Any], agent: str, where: str) -> Any:
        """``spaces[agent]``; a one-line error naming ``where`` for an unknown agent."""
        space = spaces.get(agent)
        if space is None:
            raise ValueError(self._unknown_agent(where, agent))
        return space

    def _unknown_agent(self, where: str, agent: Any) -> str:
        """The message for an agent name that is not one of :attr:`possible_agents`."""
        return f"{where}: unknown agent {agent!r} (agents are car_0 .. car_{self.n_cars - 1})"

    def reset(
        self, seed: int | None = None, options: Mapping[str, Any] | None = None
    ) -> tuple[dict[str, NDArray[np.float32]], dict[str, dict[str, Any]]]:
        """Start an episode: every car on its start slot (or given pose), nothing scored.

        Args:
            seed: seeds the env's own generator (``self.np_random``), used by random starts;
                None keeps the generator's state.
            options: for this episode only: ``"start"``: ``"fixed"`` or ``"random"``;
                ``"poses"``: ``[[x, y, heading_degrees], ...]``, one per car, instead of the
                grid, each car clear of the walls and (with collisions) of the other cars;
                ``"sensors"``: ``{agent: {"angles": [...], "reaches": [...]}}`` (radians,
                units), keeping the number of sensors. Other keys are ignored with a warning.

        Returns:
            observations and infos of every agent.
        """
        if seed is not None:
            self.np_random, self._np_random_seed = episode_rng(seed)
        if options is not None and not isinstance(options, Mapping):
            raise ValueError(f"options: must be a dict such as {{'start': 'random'}}, got "
                             f"{options!r}")
        opts = dict(options or {})
        unknown = sorted(set(opts) - {"start", "poses", "sensors"})
        if unknown:
            warnings.warn(f"reset options: ignored unknown keys {unknown}", stacklevel=2)
        start = opts.get("start", self.start)
        if start not in ("fixed", "random"):
            raise ValueError(f"options['start']: must be 'fixed' or 'random', not {start!r}")
        poses = None
        if opts.get("poses") is not None:
            if opts.get("start") == "random":
                raise ValueError("options: 'poses' place the cars exactly where given, so "
                                 "'start': 'random' cannot move them; give one or the other")
            start = "fixed"  # the poses as given, whatever the env's default start
            try:
                poses = np.array(opts["poses"], dtype=np.float64)
            except (TypeError, ValueError) as e:
                raise ValueError(f"options['poses']: poses are [[x, y, heading_degrees], ...] "
                                 f"numbers ({e})") from None
            if poses.shape != (self.n_cars, 3):
                raise ValueError(f"options['poses']: expected {self.n_cars} poses "
                                 f"[x, y, heading_degrees], got shape {poses.shape}")
            poses[:, 2] = np.radians(poses[:, 2])
            check_clear(self.world, poses, "options['poses']")
        elif start == "random":
            self._check_random_starts_fit()
        if opts.get("sensors") is not None:
            self._car_angles, self._car_reaches = self._sensor_table(
                opts["sensors"], self._angles, self._reaches, "options['sensors']",
                fixed_count=True,
            )
        else:
            self._car_angles, self._car_reaches = self._angles, self._reaches
        self._state = sim_reset(
            self.world, self.np_random, start=start,
            slots=np.arange(self.n_cars) if poses is None else None, poses=poses,
        )
        self.agents = self.possible_agents[:]
        self._done = np.zeros(self.n_cars, dtype=bool)
        self._any_done = False
        obs = self._observations(self.agents, self._all_cars)
        infos = self._infos(self.agents, self._all_cars)
        self._trail = None
        if self.render_mode is not None:
            self._trail = np.full((self.trail_length, self.n_cars, 2), np.nan)
            self._record_trail()
            if self.render_mode == "human":
                self.render()
        return obs, infos

    def step(self, actions: Mapping[str, Any]) -> tuple[
        dict[str, NDArray[np.float32]],
        dict[str, float],
        dict[str, bool],
        dict[str, bool],
        dict[str, dict[str, Any]],
    ]:
        """Advance every car one step.

        Args:
            actions: an action for each live agent; cars without one (finished cars, or a
                live agent left out) coast with neutral drive and centre steering.

        Returns:
            observations, rewards (progress gained this step), terminations (the car completed
            its laps), truncations (``max_steps`` reached) and infos, keyed by the agents live
            before the step. Once every agent is done (``agents`` is empty) a step changes
            nothing and returns five empty dicts, without an error (PettingZoo's wrappers may
            step a finished env); :class:`arena.VectorRacingEnv` raises instead.

        Raises:
            RuntimeError: :meth:`reset` has not been called.
            ValueError: an unknown agent or an action outside the action space.
        """
        if self._state is None:
            raise RuntimeError("step: call reset() before step()")
        names = self.agents
        if not names:
            return {}, {}, {}, {}, {}
        before = self._state
        act = self._action_array(actions)
        state = sim_step(self.world, before, act)
        self._state = state
        index = self._index
        live = [index[a] for a in names]
        obs = self._observations(names, live)
        infos = self._infos(names, live)
        after, prior = state.progress.tolist(), before.progress.tolist()
        finished = state.finished.tolist()
        truncated = bool(state.step >= self.max_steps)
        if not self._any_done and True not in finished:
            # No car has finished (the usual step): every live car scores its gain.
            rewards = {a: after[i] - prior[i] for a, i in zip(names, live, strict=True)}
            terms = dict.fromkeys(names, False)
            if truncated:
                self.agents = []
        else:
            was = self._done.tolist()
            done = [d or f for d, f in zip(was, finished, strict=True)]
            rewards = {a: 0.0 if was[i] else after[i] - prior[i]
                       for a, i in zip(names, live, strict=True)}
            terms = {a: done[i] for a, i in zip(names, live, strict=True)}
            newly = done != was
            self._done = np.array(done, dtype=bool)
            self._any_done = True
            if truncated or all(done):
                self.agents = []
            elif newly and not self.keep_finished_agents:
                self.agents = [a for a, i in zip(names, live, strict=True) if not done[i]]
        truncs = dict.fromkeys(names, truncated)
        if self.render_mode is not None:
            self._record_trail()
            if self.render_mode == "human":
                self.render()
        return obs, rewards, terms, truncs, infos

    def _action_array(self, actions: Mapping[str, Any]) -> NDArray[Any]:
        """(N,) int64 discrete or (N, 2) float64 continuous actions of every car.

        Cars without an action, and finished cars whatever they are given (``None``, as
        PettingZoo's AEC form gives a done agent, included), coast (neutral drive, centre
        steering).

        Raises:
            ValueError: an unknown agent, an action of a car still racing that does not fit one
                car's entry, or a discrete action outside 0..8.
        """
        if not isinstance(actions, Mapping):
            raise ValueError(f"actions: expected a dict {{agent: action}}, got "
                             f"{type(actions).__name__}")
        index = self._index
        act = self._neutral.copy()
        discrete = act.ndim == 1
        done = self._done if self._any_done else None
        agent: Any = None
        try:
            for agent, a in actions.items():
                i = index[agent]
                if done is not None and done[i]:
                    continue  # a finished car coasts whatever it is given (None included)
                if discrete:
                    if type(a) is not int:  # the rare path: numpy and torch integers
                        a = _integer(a)
                    if not 0 <= a <= 8:
                        raise ValueError(f"a discrete action is an integer 0..8, not {a!r}")
                elif np.shape(a) != (2,) or np.asarray(a).dtype.kind not in "iuf":
                    raise ValueError(f"a continuous action is two numbers (drive, steer), "
                                     f"not {a!r}")
                act[i] = a
        except KeyError:
            raise ValueError(self._unknown_agent("actions", agent)) from None
        except (TypeError, ValueError, OverflowError, RuntimeError) as err:
            # RuntimeError: a torch tensor that needs grad (give it .detach())
            raise ValueError(f"actions[{agent!r}]: {err}") from None
        if not discrete and np.isnan(act).any():
            car = int(np.flatnonzero(np.isnan(act).any(axis=1))[0])
            raise ValueError(f"actions[{self.possible_agents[car]!r}]: a continuous action is "
                             "NaN")
        return act

    def _observations(
        self, names: Sequence[str], live: Sequence[int]
    ) -> dict[str, NDArray[np.float32]]:
        """Sense every car once; observations of the agents ``names`` (car indices ``live``).

        Every call fills a new (N, D) float32 array (:meth:`arena.layout.ObservationLayout.fill`)
        and hands out its rows as views: the rows of one step are never written again, and no
        two steps share memory.

        Returns:
            ``{agent: (D,) float32}`` in the env's observation set.
        """
        assert self._state is not None
        o = observe(self.world, self._state, self._car_angles, self._car_reaches,
                    self.n_opponents)
        self._obs = o
        buf = self._layout.fill(o)
        if live == self._all_cars:
            return dict(zip(names, buf, strict=True))
        rows = list(buf)
        return {a: rows[i] for a, i in zip(names, live, strict=True)}

    def _infos(self, names: Sequence[str], live: Sequence[int]) -> dict[str, dict[str, Any]]:
        """Info dicts (the keys of :data:`INFO_FIELDS`) of the agents ``names`` (cars ``live``).

        Each state column becomes a Python list once (``tolist``: floats, ints and bools);
        the dicts pick from them. ``heading`` is wrapped into (-pi, pi] and turned into
        degrees with Python floats, the same IEEE operations, bit for bit, as
        ``np.degrees(arena.sensors.wrap_angle(heading))``; ``rank`` is
        :func:`arena.ranks` (counted in Python while no car has finished).
        """
        st = self._state
        assert st is not None
        x, y, vx, vy = st.x.tolist(), st.y.tolist(), st.vx.tolist(), st.vy.tolist()
        heading, speed = st.heading.tolist(), np.hypot(st.vx, st.vy).tolist()
        progress, lap = st.progress.tolist(), st.laps.tolist()
        checkpoint, passed = st.next_checkpoint.tolist(), st.checkpoints_passed.tolist()
        wall_hits, car_hits = st.wall_hits.tolist(), st.car_hits.tolist()
        finished, finish_step = st.finished.tolist(), st.finish_step.tolist()
        if True in finished:
            rank = ranks(st).tolist()
        else:
            # No finishers: arena.ranks's rule reduces to 1 + the cars with more progress
            # (ties share a rank), counted here on the list without a kernel call.
            ordered = sorted(progress)
            top = len(ordered) + 1
            rank = [top - bisect_right(ordered, p) for p in progress]
        step = int(st.step)
        pi, tau, degrees = math.pi, 2.0 * math.pi, math.degrees
        turns = [(pi - h) % tau for h in heading]  # a modulo rounded up to tau counts as 0
        wrapped = [degrees(pi - (0.0 if t == tau else t)) for t in turns]
        infos: dict[str, dict[str, Any]] = {}
        for a, i in zip(names, live, strict=True):
            infos[a] = {
                "pos": (x[i], y[i]),
                "vel": (vx[i], vy[i]),
                "heading": wrapped[i],
                "speed": speed[i],
                "progress": progress[i],
                "lap": lap[i],
                "checkpoint": checkpoint[i],
                "checkpoints_passed": passed[i],
                "rank": rank[i],
                "wall_hits": wall_hits[i],
                "car_hits": car_hits[i],
                "finished": finished[i],
                "finish_step": finish_step[i],
                "step": step,
            }
        return infos

    # --- beyond the PettingZoo API ----------------------------------------------------------

    @property
    def car_state(self) -> CarState:
        """The batched state of every car (:class:`arena.CarState`) after the last step, a
        copy (editing it leaves the race as it was).

        Raises:
            RuntimeError: before the first :meth:`reset`.
        """
        return started(self._state, "car_state").copy()

    @property
    def sensor_angles(self) -> NDArray[np.float64]:
        """(N, S) wall sensor angles of the episode, rad from the heading (negative = left)."""
        return self._car_angles.copy()

    @property
    def sensor_reaches(self) -> NDArray[np.float64]:
        """(N, S) wall sensor reaches of the episode, units."""
        return self._car_reaches.copy()

    def state(self) -> NDArray[np.float32]:
        """The global state, for a centralised critic: every car, finished or not, after the
        last step (PettingZoo's optional ``state()``, inside :attr:`state_space`).

        Returns:
            ``(N * 8,)`` float32: car i's :data:`STATE_FIELDS` at ``[8 i, 8 i + 8)``.

        Raises:
            RuntimeError: before the first :meth:`reset`.
        """
        return state_rows(started(self._state, "state")).reshape(-1)

    def observation_for(self, agent: str) -> dict[str, NDArray[np.float64]]:
        """``agent``'s sensor readings after the last step, with names, for saved drivers.

        ``agents.load_driver(path).act(env.observation_for(agent))`` drives the car when the
        episode was reset with the driver's sensors
        (``options={"sensors": {agent: {"angles": d.sensor_angles, "reaches":
        d.sensor_reaches}}}``).

        Returns:
            ``agent``'s row of each :class:`arena.Observation` field, as numpy arrays:

            * ``speed`` () float64, units a step; ``forward_speed`` () float64, units a step
              along the heading (negative when reversing);
            * ``wall`` (S,) float64: 1 / k for the first of 11 points inside a wall, 0 for
              none;
            * ``aim`` () float64: rad in (-pi, pi] from the heading to the due checkpoint,
              negative on the left;
            * ``newtonian`` (7,) float64: bias 1, x, y, vx, vy, speed, heading, each scaled
              into [-10, 10];
            * ``opponents`` (M, 3) float64: distance (units), bearing (rad, negative on the
              left), closing speed (units a step) of the M nearest cars of the race;
            * ``step`` () int64: steps since reset;
            * ``x``, ``y`` () float64: the car's centre, units; ``vx``, ``vy`` () float64,
              units a step;
            * ``heading`` () float64: rad, not wrapped (it counts whole turns; 0 = +x, pi / 2
              = down the screen). The infos give it in degrees in (-180, 180] and
              :meth:`state` in rad in (-pi, pi].

        Raises:
            RuntimeError: before the first :meth:`reset`.
            ValueError: ``agent`` is not one of :attr:`possible_agents`.
        """
        if self._obs is None:
            raise RuntimeError("observation_for: call reset() first")
        i = self._index.get(agent)
        if i is None:
            raise ValueError(self._unknown_agent("observation_for", agent))
        o = self._obs
        return {
            name: np.asarray(getattr(o, name)[i])
            for name in ("speed", "forward_speed", "wall", "aim", "newtonian", "opponents",
                         "step", "x", "y", "heading", "vx", "vy")
        }

    def _record_trail(self) -> None:
        if self._trail is None or self._state is None or self.trail_length < 1:
            return
        self._trail = push_trail(self._trail, self._state.x, self._state.y)

    def render(self, *args: Any, **kwargs: Any) -> Frame | None:
        """A frame of the race (``rgb_array``), or show it in the window (``human``).

        Extra arguments (RLlib passes the render mode) are accepted and ignored.

        Returns:
            ``(H, W, 3)`` uint8 in ``rgb_array`` mode, else None.
        """
        del args, kwargs
        if self.render_mode is None:
            gymnasium.logger.warn("render() called without a render_mode; pass "
                                  "render_mode='rgb_array' or 'human' to the env")
            return None
        if self._state is None:
            raise RuntimeError("render: call reset() first")
        if self._view is None:
            self._view = RaceView(self.track, self.names, self.render_mode, self.render_scale,
                                  self.world.params.car)
        return self._view.render(self._state, self._trail,
                                 f"step {self._state.step}/{self.max_steps}")

    def close(self) -> None:
        """Close the window, if one is open."""
        if self._view is not None:
            self._view.close()


def parallel_env(
    track: str | Path | tracks_lib.Track = "classic",
    n_cars: int = 4,
    max_steps: int | None = None,
    render_mode: str | None = None,
    **options: Any,
) -> RacingEnv:
    """A :class:`RacingEnv` (PettingZoo ``ParallelEnv``); keyword options as its arguments."""
    return RacingEnv(track, n_cars, max_steps, render_mode, **options)


def env(*args: Any, **kwargs: Any) -> Any:
    """The same environment in PettingZoo's AEC form (``parallel_to_aec(parallel_env(...))``),
    taking :func:`parallel_env`'s arguments.

    Raises:
        ValueError: ``keep_finished_agents=True``: the AEC form removes a finished agent at
            its next turn, which that option forbids (it is for vector wrappers of the
            parallel form).
    """
    if kwargs.get("keep_finished_agents"):
        raise ValueError("keep_finished_agents: only the parallel form keeps finished cars "
                         "(the AEC form removes an agent when it finishes); use parallel_env")
    return OrderEnforcingWrapper(RacingAEC(parallel_env(*args, **kwargs)))


class RacingAEC(parallel_to_aec_wrapper):
    """PettingZoo's AEC form of a :class:`RacingEnv` (what ``parallel_to_aec`` wraps it in),
    checking each action at its own agent's turn.

    The plain wrapper keeps the actions of a cycle and hands them to the parallel step at the
    cycle's last agent, so a bad action would be refused there, in another agent's turn, and
    then at every later turn, as it stays kept. Here :meth:`step` refuses it at once (as
    :meth:`RacingEnv.step` would, in one line naming the agent), and keeps nothing.
    """

    env: RacingEnv

    def step(self, action: Any) -> None:
        """Take ``action`` for :attr:`agent_selection` (None for an agent that is done).

        Raises:
            ValueError: an action outside the agent's action space (nothing changes).
        """
        agent = self.agent_selection
        if not (self.terminations[agent] or self.truncations[agent]):
            self.env._action_array({agent: action})  # its checks alone
        super().step(action)

    def observe(self, agent: str) -> Any:
        """``agent``'s observation after the last step.

        Raises:
            ValueError: an agent with no observation (not one of :attr:`possible_agents`,
                or removed at an earlier step).
        """
        try:
            return super().observe(agent)
        except KeyError:
            if agent in self.env.possible_agents:
                raise ValueError(f"observe: agent {agent!r} has no observation: it left the "
                                 f"race at an earlier step") from None
            raise ValueError(self.env._unknown_agent("observe", agent)) from None


def _register() -> None:
    """Register :data:`ENV_ID` with PettingZoo's registry, where the installed version has one."""
    register = getattr(pettingzoo, "register", None)
    if register is None:
        return
    for kind, entry in (("parallel", "arena.env:parallel_env"), ("aec", "arena.env:env")):
        registry = getattr(pettingzoo, f"{kind}_registry", {})
        if ENV_ID not in registry:
            register(kind, ENV_ID, entry)


_register()

__all__ = [
    "ENV_ID",
    "INFO_FIELDS",
    "STATE_FIELDS",
    "RacingEnv",
    "env",
    "neutral_actions",
    "parallel_env",
    "started",
    "state_rows",
]
