"""Many races on one track stepped together, arrays in and arrays out, for learners that batch.

``arena.vector_env(track="oval", n_envs=64, n_cars=4)`` returns a :class:`VectorRacingEnv`:
``n_envs`` races of ``n_cars`` cars, each the race a :class:`arena.RacingEnv` with
``keep_finished_agents=True`` runs, advanced by one call of the core a step for all of them.
Where the PettingZoo env hands out a dict entry per agent, this one takes and gives arrays
indexed ``[race, car]``: observations ``(E, N, D)``, rewards and flags ``(E, N)``.
``docs/env.md`` ("Many races at once") has the reference.

By default the races run in lockstep: an episode is ``max_steps`` steps of every race (or until
every car of every race has finished), then :meth:`VectorRacingEnv.reset` starts the next one.
With ``autoreset=True`` each race begins its next episode by itself, on the step after its own
ended (gymnasium's "next step" autoreset). A car that finishes coasts on as an obstacle, with
reward 0 and its termination flag kept, as in the PettingZoo env with
``keep_finished_agents=True``.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import gymnasium
import numpy as np
from gymnasium.utils import seeding
from numpy.typing import NDArray

import tracks as tracks_lib
from arena.env import RacingEnv, episode_rng, neutral_actions, started, state_rows
from arena.layout import ObservationLayout
from arena.params import whole_number
from arena.race_view import RENDER_FPS, RENDER_MODES, RaceView, push_trail
from arena.render import Frame
from arena.scoring import ranks
from arena.sensors import observe, wrap_angle
from arena.sim import reset as sim_reset
from arena.sim import step as sim_step
from arena.state import CarState, array_fields, make_world, state_of

VectorResult = tuple[
    NDArray[np.float32], NDArray[np.float64], NDArray[np.bool_], NDArray[np.bool_],
    dict[str, NDArray[Any]],
]
"""What :meth:`VectorRacingEnv.step` returns: observations, rewards, terminations,
truncations, infos."""


class VectorRacingEnv:
    """``n_envs`` races of ``n_cars`` cars on one track, stepped together.

    Args:
        track: a bundled track name, the path of a track file, or a :class:`tracks.Track`.
        n_envs: E, the number of races.
        n_cars: N, cars in each race; at most the track's start slots.
        max_steps: steps of an episode.
        autoreset: each race starts its next episode by itself, on the step after its
            episode ends (its cars all finished, or its ``max_steps`` steps run); without it
            the races run in lockstep until :meth:`reset`.
        render_mode: None, ``"rgb_array"`` or ``"human"`` (a pygame window): what
            :meth:`render` does with a race's frame.
        render_scale: pixels per track unit of rendered frames.
        trail_length: steps of trail drawn behind each car (every race's trails are kept
            while a render mode is set).
        **options: :class:`arena.RacingEnv`'s keyword arguments ``laps``, ``observations``,
            ``actions``, ``scoring``, ``collisions``, ``start``, ``sensors`` (every car's, or
            per agent name ``car_i``, the i-th car of every race), ``n_opponents`` and ``car``,
            with their meanings and defaults (opponents are cars of the same race).

    Raises:
        ValueError: an argument :class:`arena.RacingEnv` refuses (with its message), or
            ``n_envs`` not a positive integer.
        TypeError: a keyword argument the vector env does not take.
    """

    metadata: dict[str, Any] = {  # noqa: RUF012
        "render_modes": list(RENDER_MODES), "render_fps": RENDER_FPS, "name": "racing_vector_v0",
    }

    def __init__(
        self,
        track: str | Path | tracks_lib.Track = "classic",
        n_envs: int = 16,
        n_cars: int = 4,
        max_steps: int = 500,
        *,
        autoreset: bool = False,
        render_mode: str | None = None,
        render_scale: float = 2.0,
        trail_length: int = 40,
        **options: Any,
    ) -> None:
        if not isinstance(autoreset, bool | np.bool_):
            raise ValueError(f"autoreset: must be True or False, got {autoreset!r}")
        unknown = sorted(set(options) - {"laps", "observations", "actions", "scoring",
                                         "collisions", "start", "sensors", "n_opponents",
                                         "car"})
        if unknown:
            raise TypeError(f"vector_env: unexpected keyword argument {unknown[0]!r}")
        whole_number(n_envs, "n_envs", 1)
        # One race of the PettingZoo env checks every argument and fixes the spaces, the
        # sensors and the rules; the vector env runs E copies of it.
        race = RacingEnv(track, n_cars, max_steps, render_mode, keep_finished_agents=True,
                         render_scale=render_scale, trail_length=trail_length, **options)
        self._race = race  # checks random starts asked for in reset, as it does its own
        self.render_mode, self.render_scale = race.render_mode, race.render_scale
        self.trail_length = race.trail_length
        self._view: RaceView | None = None
        self._trail: NDArray[np.float64] | None = None
        self.track = race.track
        self.n_envs, self.n_cars, self.max_steps = int(n_envs), race.n_cars, race.max_steps
        self.laps, self.start = race.laps, race.start
        self.observations, self.actions = race.observations, race.actions
        self.n_opponents, self.n_wall_sensors = race.n_opponents, race.n_wall_sensors
        e, n = self.n_envs, self.n_cars
        self.world = make_world(
            self.track.compiled, e * n, race_id=np.arange(e * n, dtype=np.int64) // n,
            laps=self.laps, params=race.world.params,
        )
        self._race_id = self.world.race_id
        self._angles = np.tile(race.sensor_angles, (e, 1))
        self._reaches = np.tile(race.sensor_reaches, (e, 1))
        self._layout = ObservationLayout(self.observations, self.n_wall_sensors,
                                         self.n_opponents, e * n)
        self.single_observation_space: gymnasium.spaces.Box = race.observation_space("car_0")
        self.single_action_space: gymnasium.spaces.Space[Any] = race.action_space("car_0")
        self.single_state_space: gymnasium.spaces.Box = race.state_space
        self._neutral = neutral_actions(self.actions, e * n)
        self.np_random, self._np_random_seed = seeding.np_random(None)
        self.autoreset = bool(autoreset)
        self._state: CarState | None = None
        self._ended = True
        self._episode_start = self.start
        # Per race: steps of its episode, the core's step count when it began (the state's
        # ``step`` and ``finish_step`` count from the last reset()), and whether it starts a
        # new episode on the next step (autoreset).
        self._race_steps = np.zeros(e, np.int64)
        self._began = np.zeros(e, np.int64)
        self._pending = np.zeros(e, np.bool_)

    @property
    def num_envs(self) -> int:
        """E, the number of races (gymnasium's name)."""
        return self.n_envs

    @property
    def car_state(self) -> CarState:
        """The batched state of all E x N cars (race ``k``'s cars are rows ``k N .. k N + N - 1``),
        a copy (editing it leaves the races as they were).

        Raises:
            RuntimeError: before the first :meth:`reset`.
        """
        return started(self._state, "car_state").copy()

    def state(self) -> NDArray[np.float32]:
        """Each race's global state (the PettingZoo env's ``state()``): ``(E, N * 8)``
        float32, race k's row inside :attr:`single_state_space`.

        Raises:
            RuntimeError: before the first :meth:`reset`.
        """
        return state_rows(self.car_state).reshape(self.n_envs, -1)

    def reset(self, seed: int | None = None, options: Mapping[str, Any] | None = None
              ) -> tuple[NDArray[np.float32], dict[str, NDArray[Any]]]:
        """Start an episode of every race: every car on its start slot.

        Args:
            seed: seeds the env's own generator (``self.np_random``), used by random starts;
                None keeps its state.
            options: ``{"start": "fixed" | "random"}`` for this episode (default: the env's).

        Returns:
            observations ``(E, N, D)`` float32 and infos (as :meth:`step`'s).
        """
        if seed is not None:
            self.np_random, self._np_random_seed = episode_rng(seed)
        if options is not None and (not isinstance(options, Mapping)
                                    or set(options) - {"start"}):
            raise ValueError(f"options: the vector env takes only {{'start': 'fixed' | "
                             f"'random'}}, got {options!r}")
        start = (options or {}).get("start", self.start)
        if start not in ("fixed", "random"):
            raise ValueError(f"options['start']: must be 'fixed' or 'random', not {start!r}")
        if start == "random":
            self._race._check_random_starts_fit()
        self._episode_start = start
        self._state = self._fresh()
        self._ended = False
        self._race_steps[:], self._began[:], self._pending[:] = 0, 0, False
        if self.render_mode is not None:
            self._trail = np.full((self.trail_length, self.n_envs * self.n_cars, 2), np.nan)
            self._record_trail()
        return self._observations(), self._infos()

    def _fresh(self) -> CarState:
        """Every car at rest on its slot (random starts drawn for all), nothing scored."""
        e, n = self.n_envs, self.n_cars
        return sim_reset(self.world, self.np_random, start=self._episode_start,
                         slots=np.arange(e * n) % n)

    def step(self, actions: Any) -> VectorResult:
        """Advance every race one step.

        Args:
            actions: ``(E, N)`` integers 0..8 (``discrete``) or ``(E, N, 2)`` numbers in
                [-1, 1] (``continuous``: drive, steer); finished cars coast, whatever action
                of the space they are given.

        Returns:
            observations ``(E, N, D)`` float32; rewards ``(E, N)`` float64 (progress gained
            this step, 0 once a car has finished); terminations ``(E, N)`` (the car has
            completed its laps); truncations ``(E, N)`` (the race's ``max_steps`` reached:
            every car, finished or not, as the PettingZoo env flags its kept agents); infos,
            each ``(E, N)`` (``pos`` and ``vel`` ``(E, N, 2)``; ``step`` and ``finish_step``
            count the race's episode). With ``autoreset``, a race whose episode ended on the
            last step gives its new episode's first observations and infos instead, rewards 0
            and both flags False (its actions are ignored).

        Raises:
            RuntimeError: before :meth:`reset`, or (without ``autoreset``) after the episode
                ended.
            ValueError: actions of the wrong shape or outside the action space.
        """
        if self._state is None or self._ended:
            raise RuntimeError("step: the episode has ended (or not begun); call reset()")
        e, n = self.n_envs, self.n_cars
        before = self._state
        state = sim_step(self.world, before, self._action_array(actions))
        unscored = before.finished
        self._race_steps += 1
        if self._pending.any():  # these races begin again: the step's move of theirs is dropped
            rows = np.repeat(self._pending, n)
            fresh = self._fresh()
            state = state_of([np.where(rows, getattr(fresh, name), getattr(state, name))
                              for name in array_fields()], state.step)
            unscored = unscored | rows
            self._race_steps[self._pending] = 0
            self._began[self._pending] = state.step
            if self._trail is not None:  # a new episode's trail starts afresh
                self._trail[:, rows] = np.nan
        self._state = state
        self._record_trail()
        gained = np.where(unscored, 0.0, state.progress - before.progress)
        truncated = self._race_steps >= self.max_steps
        done = truncated | state.finished.reshape(e, n).all(axis=1)
        if self.autoreset:
            self._pending = done
        else:
            self._ended = bool(done.all())
        terminations = state.finished.reshape(e, n).copy()
        truncations = np.repeat(truncated, n).reshape(e, n)
        return (self._observations(), gained.reshape(e, n), terminations, truncations,
                self._infos())

    def _action_array(self, actions: Any) -> NDArray[Any]:
        """(E N,) int64 or (E N, 2) float64 actions, finished cars' replaced by coasting."""
        e, n = self.n_envs, self.n_cars
        try:  # a ragged list, a torch tensor that needs grad or of a dtype numpy lacks
            a = np.asarray(actions)
        except (TypeError, ValueError, RuntimeError) as err:
            raise ValueError(f"actions: not an array of numbers "
                             f"({str(err).splitlines()[0] if str(err) else type(err).__name__})"
                             ) from None
        act: NDArray[Any]
        if self.actions == "discrete":
            if a.shape != (e, n) or a.dtype.kind not in "iu":
                raise ValueError(f"actions: expected ({e}, {n}) integers 0..8, got "
                                 f"{a.dtype} of shape {a.shape}")
            act = a.reshape(-1).astype(np.int64)
            # Every car's, a finished car's too though it coasts (a uint64 beyond int64 comes
            # out negative, so it is caught too).
            outside = (act < 0) | (act > 8)
            if outside.any():
                race, car = divmod(int(np.argmax(outside)), n)
                raise ValueError(f"actions[{race}, {car}]: discrete actions must be in 0..8, "
                                 f"got {a[race, car]}")
        else:
            if a.shape != (e, n, 2) or a.dtype.kind not in "iuf":
                raise ValueError(f"actions: expected ({e}, {n}, 2) numbers (drive, steer), "
                                 f"got {a.dtype} of shape {a.shape}")
            act = a.reshape(-1, 2).astype(np.float64)
            if np.isnan(act).any():
                raise ValueError("actions: a continuous action is NaN")
        assert self._state is not None
        done = self._state.finished
        if done.any():
            act[done] = self._neutral[done]
        return act

    def _observations(self) -> NDArray[np.float32]:
        assert self._state is not None
        o = observe(self.world, self._state, self._angles, self._reaches, self.n_opponents)
        return self._layout.fill(o).reshape(self.n_envs, self.n_cars, -1)

    def _infos(self) -> dict[str, NDArray[Any]]:
        """The PettingZoo env's info fields as ``(E, N)`` arrays (``pos``, ``vel``:
        ``(E, N, 2)``; ``heading`` in degrees, (-180, 180])."""
        st = self._state
        assert st is not None
        shape = (self.n_envs, self.n_cars)
        began = np.repeat(self._began, self.n_cars)
        columns = {
            "pos": np.stack([st.x, st.y], axis=1),
            "vel": np.stack([st.vx, st.vy], axis=1),
            "heading": np.degrees(wrap_angle(st.heading)),
            "speed": np.hypot(st.vx, st.vy),
            "progress": st.progress,
            "lap": st.laps,
            "checkpoint": st.next_checkpoint,
            "checkpoints_passed": st.checkpoints_passed,
            "rank": ranks(st, self._race_id),
            "wall_hits": st.wall_hits,
            "car_hits": st.car_hits,
            "finished": st.finished,
            "finish_step": np.where(st.finish_step >= 0, st.finish_step - began, -1),
            "step": np.repeat(self._race_steps, self.n_cars),
        }
        return {k: v.reshape(*shape, *v.shape[1:]).copy() for k, v in columns.items()}

    def _record_trail(self) -> None:
        if self._trail is not None and self._state is not None and self.trail_length > 0:
            self._trail = push_trail(self._trail, self._state.x, self._state.y)

    def render(self, race: int = 0) -> Frame | None:
        """A frame of race ``race`` (``rgb_array``), or show it in the window (``human``):
        its cars, their trails, the checkpoints they are due at and the race's standings,
        as the PettingZoo env draws its race.

        Returns:
            ``(H, W, 3)`` uint8 in ``rgb_array`` mode, else None.

        Raises:
            RuntimeError: before :meth:`reset`.
            ValueError: ``race`` not one of 0 .. E - 1.
        """
        if self.render_mode is None:
            gymnasium.logger.warn("render() called without a render_mode; pass "
                                  "render_mode='rgb_array' or 'human' to vector_env")
            return None
        state = started(self._state, "render")
        e, n = self.n_envs, self.n_cars
        if type(race) is bool or not isinstance(race, int | np.integer) or not 0 <= race < e:
            raise ValueError(f"race: must be an integer 0..{e - 1}, got {race!r}")
        rows = slice(int(race) * n, (int(race) + 1) * n)
        if self._view is None:
            self._view = RaceView(self.track, [f"car_{i}" for i in range(n)], self.render_mode,
                                  self.render_scale, self.world.params.car)
        trails = None if self._trail is None else self._trail[:, rows]
        return self._view.render(state.select(rows), trails,
                                 f"race {race}, step {self._race_steps[race]}/{self.max_steps}")

    def close(self) -> None:
        """Close the window, if one is open."""
        if self._view is not None:
            self._view.close()


def vector_env(
    track: str | Path | tracks_lib.Track = "classic",
    n_envs: int = 16,
    n_cars: int = 4,
    max_steps: int = 500,
    **options: Any,
) -> VectorRacingEnv:
    """A :class:`VectorRacingEnv`: ``n_envs`` races of ``n_cars`` cars stepped together."""
    return VectorRacingEnv(track, n_envs, n_cars, max_steps, **options)


__all__ = ["VectorRacingEnv", "VectorResult", "vector_env"]
