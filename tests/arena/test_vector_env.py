"""The vector env: E races stepped together give, race by race, what E PettingZoo envs with
``keep_finished_agents=True`` give for the same actions, bit for bit."""

from __future__ import annotations

import pickle
from typing import Any

import numpy as np
import pytest

import arena
from agents.scripted import PurePursuitDriver
from arena.env import INFO_FIELDS


def _same(got: Any, want: Any, what: str) -> None:
    got, want = np.asarray(got), np.asarray(want)
    assert got.shape == want.shape, what
    assert got.tobytes() == want.astype(got.dtype).tobytes(), what  # 0.0 and -0.0 differ
    assert got.dtype.kind == want.dtype.kind, what


def _check_race(vector: arena.VectorRacingEnv, k: int, out: tuple[Any, ...],
                env: arena.RacingEnv, single: tuple[Any, ...]) -> None:
    """Race ``k`` of the vector env's step (or reset) against the PettingZoo env's."""
    names = env.possible_agents
    if len(out) == 2:  # reset: observations and infos
        (obs, infos), (s_obs, s_infos) = out, single
        rest: list[tuple[Any, Any, str]] = []
    else:
        obs, rewards, terms, truncs, infos = out
        s_obs, s_rewards, s_terms, s_truncs, s_infos = single
        rest = [(rewards[k], [s_rewards[a] for a in names], "rewards"),
                (terms[k], [s_terms[a] for a in names], "terminations"),
                (truncs[k], [s_truncs[a] for a in names], "truncations")]
    assert list(s_obs) == names  # every car is kept
    _same(obs[k], np.stack([s_obs[a] for a in names]), f"race {k}: observations")
    _same(vector.state()[k], env.state(), f"race {k}: state")
    for got, want, what in rest:
        _same(got, np.array(want), f"race {k}: {what}")
    assert list(infos) == list(INFO_FIELDS)
    for field in INFO_FIELDS:
        _same(infos[field][k], np.array([s_infos[a][field] for a in names]),
              f"race {k}: infos[{field!r}]")


def _reset_side_by_side(e: int, n: int, options: dict[str, Any], autoreset: bool = False
                        ) -> tuple[arena.VectorRacingEnv, list[arena.RacingEnv]]:
    """A vector env of ``e`` races and ``e`` PettingZoo envs of the same race, all reset with
    one seed, and their first observations and infos checked."""
    vector = arena.vector_env(n_envs=e, n_cars=n, autoreset=autoreset, **options)
    singles = [arena.parallel_env(n_cars=n, keep_finished_agents=True, **options)
               for _ in range(e)]
    out = vector.reset(seed=1)
    for k, env in enumerate(singles):
        _check_race(vector, k, out, env, env.reset(seed=1))
    return vector, singles


@pytest.mark.parametrize("options", [
    {"track": "oval", "laps": 1, "max_steps": 700},  # race 0 finishes, then coasts to the end
    {"track": "classic", "observations": "rangefinder", "actions": "continuous",
     "max_steps": 150},
    {"track": "grand-prix", "observations": "newtonian", "scoring": "paper", "max_steps": 150},
    {"track": "esses", "max_steps": 100, "n_opponents": 1, "sensors": {  # per car of a race
        "car_0": {"angles": [-0.5, 0.5], "reaches": [80, 80]},
        "car_1": {"angles": [-1.0, 0.0], "reaches": [30, 60]},
        "car_2": {"angles": [0.2, 0.3], "reaches": [100, 20]}}},
])
def test_each_race_is_the_pettingzoo_envs_race(options: dict[str, Any]) -> None:
    e, n = 3, 3
    vector, singles = _reset_side_by_side(e, n, options)
    rng = np.random.default_rng(3)
    pursuit = PurePursuitDriver(vector.world)
    steps = 0
    while True:
        if vector.actions == "continuous":
            actions: np.ndarray = rng.uniform(-1, 1, (e, n, 2))
        else:  # race 0 drives round, the others at random
            actions = rng.integers(0, 9, (e, n))
            actions[0] = pursuit.act(vector.car_state)[:n]
        out = vector.step(actions)
        steps += 1
        for k, env in enumerate(singles):
            if not env.agents:  # every car of race k finished: it coasts on here
                assert out[2][k].all() and out[1][k].tolist() == [0.0] * n
                continue
            single = env.step({a: actions[k][i] if vector.actions == "continuous"
                               else int(actions[k][i]) for i, a in enumerate(env.agents)})
            _check_race(vector, k, out, env, single)
        if not any(env.agents for env in singles):
            break
        assert steps < options["max_steps"]
    with pytest.raises(RuntimeError, match=r"^step: the episode has ended"):
        vector.step(actions)
    assert steps == options["max_steps"]
    if "laps" in options:  # race 0's cars all finished, coasting on to the end
        assert vector.car_state.finished[:n].all() and not vector.car_state.finished[n:].all()


def test_with_autoreset_each_race_begins_again_as_a_reset_pettingzoo_env_does() -> None:
    """Race 0 finishes its lap early and races 1 and 2 run out of steps later: each begins
    its next episode on the step after its own ended, as its PettingZoo env reset then."""
    e, n = 3, 3
    vector, singles = _reset_side_by_side(e, n, {"track": "oval", "laps": 1, "max_steps": 340},
                                          autoreset=True)
    rng = np.random.default_rng(3)
    pursuit = PurePursuitDriver(vector.world)
    began = [[0] for _ in range(e)]  # the vector steps at which each race's episodes began
    for t in range(1, 760):
        actions = rng.integers(0, 9, (e, n))
        actions[0] = pursuit.act(vector.car_state)[:n]
        out = vector.step(actions)
        for k, env in enumerate(singles):
            if env.agents:
                single = env.step({a: int(actions[k][i]) for i, a in enumerate(env.agents)})
                _check_race(vector, k, out, env, single)
            else:  # its episode ended on the last step: both begin again
                obs, infos = env.reset()
                zeros = (np.zeros(n), np.zeros(n, bool), np.zeros(n, bool))
                for got, want in zip(out[1:4], zeros, strict=True):
                    _same(got[k], want, f"race {k} at its new episode")
                _check_race(vector, k, (out[0], out[4]), env, (obs, infos))
                began[k].append(t)
    assert began[1] == began[2] == [0, 341, 682]  # 340 steps, then the new episode's first
    assert len(began[0]) >= 3 and began[0][1] < 341  # race 0 finished sooner, twice at least
    assert (out[4]["step"] == np.array([t - b[-1] for b in began])[:, None]).all()


def test_autoreset_draws_new_random_starts() -> None:
    vector = arena.vector_env("esses", n_envs=4, n_cars=2, max_steps=30, start="random",
                              autoreset=True)
    first, _ = vector.reset(seed=2)
    rng = np.random.default_rng(0)
    for t in range(1, 32):
        obs, rewards, terms, truncs, infos = vector.step(rng.integers(0, 9, (4, 2)))
        assert (infos["step"] == t % 31).all()
        assert truncs.all() if t == 30 else not truncs.any()  # the 30th step ends them
        assert all(vector.single_observation_space.contains(o) for o in obs.reshape(8, -1))
    assert not rewards.any() and not terms.any()  # step 31: the new episodes' first
    assert all(obs[k].tobytes() != first[k].tobytes() for k in range(4))  # new draws


def test_observations_stay_in_their_space_and_races_differ_from_random_starts() -> None:
    vector = arena.vector_env("esses", n_envs=8, n_cars=4, max_steps=60, start="random")
    obs, _ = vector.reset(seed=5)
    again, _ = arena.vector_env("esses", n_envs=8, n_cars=4, start="random").reset(seed=5)
    assert obs.shape == (8, 4, vector.single_observation_space.shape[0])
    assert all(vector.single_state_space.contains(row) for row in vector.state())
    assert obs.tobytes() == again.tobytes()  # the same seed, the same starts
    assert len({obs[k].tobytes() for k in range(8)}) == 8  # each race its own starts
    rng = np.random.default_rng(0)
    for _ in range(60):
        obs, rewards, terms, truncs, _ = vector.step(rng.integers(0, 9, (8, 4)))
        assert all(vector.single_observation_space.contains(o) for o in obs.reshape(32, -1))
        assert rewards.dtype == np.float64 and terms.dtype == truncs.dtype == np.bool_
    assert truncs.all()
    fixed, _ = vector.reset(options={"start": "fixed"})
    assert all(fixed[k].tobytes() == fixed[0].tobytes() for k in range(8))  # the same grid


def test_bad_inputs_are_one_line_errors() -> None:
    vector = arena.vector_env("oval", n_envs=2, n_cars=2)
    with pytest.raises(RuntimeError, match=r"call reset\(\)"):
        vector.step(np.zeros((2, 2), np.int64))
    vector.reset(seed=0)
    for bad, message in (
        (np.zeros((2, 3), np.int64), r"^actions: expected \(2, 2\) integers 0..8, got int64 "
                                     r"of shape \(2, 3\)"),
        (np.zeros((2, 2)), r"^actions: expected \(2, 2\) integers"),
        (np.full((2, 2), 9), r"^actions\[0, 0\]: discrete actions must be in 0..8, got 9$"),
        (np.array([[7, 7], [7, -1]]), r"^actions\[1, 1\]: .* got -1$"),  # race 1, car 1
        (np.array([[7, 7], [2**63 + 5, 7]], np.uint64), rf"^actions\[1, 0\]: .* got {2**63 + 5}$"),
    ):
        with pytest.raises(ValueError, match=message):
            vector.step(bad)
    with pytest.raises(ValueError, match=r"^actions: not an array of numbers \(setting an "):
        vector.step([[7, 7], [7]])  # ragged
    continuous = arena.vector_env("oval", n_envs=2, n_cars=2, actions="continuous")
    continuous.reset()
    with pytest.raises(ValueError, match=r"^actions: a continuous action is NaN"):
        continuous.step(np.full((2, 2, 2), np.nan))
    import torch

    with pytest.raises(ValueError, match=r"^actions: not an array of numbers \(Can't call "
                       r"numpy\(\) on Tensor that requires grad"):
        continuous.step(torch.zeros((2, 2, 2), requires_grad=True))
    with pytest.raises(ValueError, match=r"^options: the vector env takes only"):
        vector.reset(options={"poses": []})
    with pytest.raises(ValueError, match=r"^n_envs: must be an integer >= 1, got 0"):
        arena.vector_env("oval", n_envs=0)
    with pytest.raises(ValueError, match=r"^laps: must be an integer in 0\.\.1000, got "
                                         r"9223372036854775808$"):
        arena.vector_env("oval", n_envs=2, laps=2**63)
    with pytest.raises(ValueError, match=r"^n_cars: 9 cars, but track 'oval' has only"):
        arena.vector_env("oval", n_envs=2, n_cars=9)  # the PettingZoo env's own checks
    with pytest.raises(TypeError, match=r"unexpected keyword argument 'keep_finished_agents'"):
        arena.vector_env("oval", keep_finished_agents=False)


def test_a_finished_cars_action_is_checked_though_it_coasts() -> None:
    """An array of actions has no None for a finished car: every entry is held to the space
    (the PettingZoo env's dict may leave a finished car out, or give it anything)."""
    vector = arena.vector_env("oval", n_envs=1, n_cars=2, laps=1, max_steps=2000)
    vector.reset(seed=0)
    driver = PurePursuitDriver(vector.world)
    while not vector.car_state.finished.any():
        vector.step(driver.act(vector.car_state).reshape(1, 2))
    actions = np.full((1, 2), 99)
    actions[0, ~vector.car_state.finished] = 7
    done = int(np.flatnonzero(vector.car_state.finished)[0])
    with pytest.raises(ValueError, match=rf"^actions\[0, {done}\]: discrete actions must be in "
                       r"0\.\.8, got 99$"):
        vector.step(actions)


def test_a_rendered_race_is_the_pettingzoo_envs_picture() -> None:
    # Race 1 of three against a PettingZoo env driven the same: the track part of the
    # frames (cars, trails, due checkpoints) equal pixel for pixel; the panels differ in
    # their caption only ("race 1, step 30/60" against "step 30/60").
    e, n = 3, 3
    options = {"track": "oval", "max_steps": 60, "trail_length": 12,
               "render_mode": "rgb_array"}
    vector, singles = _reset_side_by_side(e, n, options)
    single = singles[1]
    rng = np.random.default_rng(4)
    for _ in range(30):
        actions = rng.integers(0, 9, (e, n))
        vector.step(actions)
        for k, env in enumerate(singles):
            env.step({a: int(actions[k][i]) for i, a in enumerate(env.agents)})
    got, want = vector.render(1), single.render()
    assert got is not None and want is not None
    assert got.shape == want.shape and got.dtype == np.uint8
    track_width = got.shape[1] - max(90, round(120 * single.render_scale))
    np.testing.assert_array_equal(got[:, :track_width], want[:, :track_width])
    assert not np.array_equal(got[:, track_width:], want[:, track_width:])  # the captions
    assert not np.array_equal(vector.render(0), got)  # another race: another picture


def test_vector_render_modes_and_refusals(monkeypatch: pytest.MonkeyPatch) -> None:
    plain = arena.vector_env(n_envs=2, n_cars=2)
    plain.reset(seed=0)
    with pytest.warns(UserWarning, match="without a render_mode"):
        assert plain.render() is None
    vector = arena.vector_env(n_envs=2, n_cars=2, render_mode="rgb_array")
    with pytest.raises(RuntimeError, match=r"^render: call reset\(\) first"):
        vector.render()
    vector.reset(seed=0)
    for bad in (2, -1, 1.0, True):
        with pytest.raises(ValueError, match=r"^race: must be an integer 0\.\.1"):
            vector.render(bad)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"^render_mode: must be None, 'human' or"):
        arena.vector_env(n_envs=2, render_mode="ascii")
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    human = arena.vector_env(n_envs=2, n_cars=2, render_mode="human")
    human.reset(seed=0)
    human.step(np.full((2, 2), 7))
    assert human.render(1) is None
    human.close()
    assert arena.vector_env(n_envs=2).metadata["render_modes"] == ["human", "rgb_array"]


def test_a_race_that_begins_again_begins_a_new_trail() -> None:
    vector = arena.vector_env(track="oval", n_envs=2, n_cars=2, max_steps=3, autoreset=True,
                              render_mode="rgb_array", trail_length=5)
    vector.reset(seed=0)
    drive = np.full((2, 2), 7)
    for _ in range(4):  # three steps, then the step that begins each race again
        vector.step(drive)
    trail = vector._trail
    assert trail is not None and trail.shape == (5, 4, 2)
    assert np.isnan(trail[:-1]).all() and not np.isnan(trail[-1]).any()
    np.testing.assert_array_equal(trail[-1, :, 0], vector.car_state.x)
    vector.step(drive)
    assert not np.isnan(vector._trail[-2:]).any()
    again = pickle.loads(pickle.dumps(vector))
    np.testing.assert_array_equal(again.render(0), vector.render(0))
