"""The env's dicts are the core's arrays: every value of every step, checked against the core.

Each step of a seeded episode is checked, bit for bit, against values computed here from the
batched state and a fresh :func:`arena.observe` call: observations against the documented
vector of each observation set, rewards against the progress gained, flags against
``finished`` and ``max_steps``, infos against the state's columns.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

import arena
from agents.scripted import PurePursuitDriver
from arena import WALL_SAMPLES, CarState
from arena.env import INFO_FIELDS, STATE_FIELDS, RacingEnv
from arena.sensors import wrap_angle


def expected_observation(env: RacingEnv, i: int) -> np.ndarray:
    """Car ``i``'s observation vector (docs/env.md) from a fresh sensing of the env's state."""
    o = arena.observe(
        env.world, env.car_state, env.sensor_angles, env.sensor_reaches, env.n_opponents
    )
    if env.observations == "newtonian":
        parts = [o.newtonian[i]]
    elif env.observations == "paper":
        parts = [[1.0, o.speed[i]], o.wall[i], [o.aim[i]]]
    else:
        wall = o.wall[i]
        free = np.where(wall > 0, 1.0 / np.maximum(wall, 1e-12) - 1.0, 11.0)
        parts = [[1.0, o.speed[i], o.aim[i]], free * (1.0 / WALL_SAMPLES)]
    parts.append(o.opponents[i].reshape(-1))
    return np.concatenate([np.asarray(p, np.float64) for p in parts]).astype(np.float32)


def expected_info(st: CarState, i: int) -> dict[str, Any]:
    heading = np.degrees(wrap_angle(st.heading))
    return {
        "pos": (float(st.x[i]), float(st.y[i])),
        "vel": (float(st.vx[i]), float(st.vy[i])),
        "heading": float(heading[i]),
        "speed": float(np.hypot(st.vx, st.vy)[i]),
        "progress": float(st.progress[i]),
        "lap": int(st.laps[i]),
        "checkpoint": int(st.next_checkpoint[i]),
        "checkpoints_passed": int(st.checkpoints_passed[i]),
        "rank": int(arena.ranks(st)[i]),
        "wall_hits": int(st.wall_hits[i]),
        "car_hits": int(st.car_hits[i]),
        "finished": bool(st.finished[i]),
        "finish_step": int(st.finish_step[i]),
        "step": int(st.step),
    }


def check_state(env: RacingEnv) -> None:
    """``env.state()``: every car's fields, in :data:`STATE_FIELDS` order, from the core's
    state, as float32, inside ``state_space``."""
    st, got = env.car_state, env.state()
    assert got.dtype == np.float32 and got.shape == (env.n_cars * len(STATE_FIELDS),)
    assert env.state_space.contains(got)
    heading = wrap_angle(st.heading)
    for i in range(env.n_cars):
        want = [st.x[i], st.y[i], st.vx[i], st.vy[i], heading[i], st.omega[i], st.progress[i],
                1.0 if st.finished[i] else 0.0]
        car = got[len(STATE_FIELDS) * i: len(STATE_FIELDS) * (i + 1)]
        assert car.tolist() == [float(np.float32(v)) for v in want], (i, car, want)


def assert_identical(got: Any, want: Any) -> None:
    """Equal in value and in type (floats bit for bit, so 0.0 and -0.0 differ)."""
    assert type(got) is type(want), (got, want)
    if isinstance(want, tuple):
        assert len(got) == len(want)
        for g, w in zip(got, want, strict=True):
            assert_identical(g, w)
    elif isinstance(want, float):
        assert np.float64(got).tobytes() == np.float64(want).tobytes(), (got, want)
    else:
        assert got == want


def check_episode(env: RacingEnv, seed: int, steps: int, scripted: bool = False) -> int:
    """Run up to ``steps`` steps and check every value of every step; returns the steps run."""
    obs, infos = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    pursuit = PurePursuitDriver(env.world)
    idx = {a: k for k, a in enumerate(env.possible_agents)}
    kept: list[tuple[dict[str, np.ndarray], dict[str, np.ndarray]]] = []
    previous: tuple[dict[str, Any], ...] = ()
    for a in env.agents:
        np.testing.assert_array_equal(obs[a], expected_observation(env, idx[a]), strict=True)
        assert infos[a] == expected_info(env.car_state, idx[a])
    check_state(env)
    done_before = np.zeros(env.n_cars, dtype=bool)
    t = 0
    while env.agents and t < steps:
        live = list(env.agents)
        before = env.car_state
        if env.actions == "continuous":
            actions: dict[str, Any] = {a: rng.uniform(-1, 1, 2) for a in live}
        elif scripted:
            act = pursuit.act(before)
            actions = {a: int(act[idx[a]]) for a in live}
        else:  # some agents left out: they coast
            actions = {a: int(rng.integers(9)) for a in live if rng.random() < 0.9}
        out = env.step(actions)
        obs, rewards, terms, truncs, infos = out
        st = env.car_state
        for d in out:
            assert list(d) == live
            assert all(d is not p for p in previous)  # new dicts every step
        previous = out
        for a in live:
            i = idx[a]
            np.testing.assert_array_equal(obs[a], expected_observation(env, i), strict=True)
            gained = 0.0 if done_before[i] else float(st.progress[i] - before.progress[i])
            assert_identical(rewards[a], gained)
            assert_identical(terms[a], bool(st.finished[i]))
            assert_identical(truncs[a], st.step >= env.max_steps)
            assert list(infos[a]) == list(INFO_FIELDS)
            want = expected_info(st, i)
            for k in INFO_FIELDS:
                assert_identical(infos[a][k], want[k])
        check_state(env)
        done_before |= st.finished
        if t % 40 == 0:
            kept.append((obs, {a: o.copy() for a, o in obs.items()}))
        t += 1
    for handed_out, copies in kept:  # later steps never wrote into earlier observations
        for a, o in handed_out.items():
            np.testing.assert_array_equal(o, copies[a], strict=True)
    return t


@pytest.mark.parametrize(
    "options",
    [
        {"track": "classic", "n_cars": 4},
        {"track": "classic", "n_cars": 4, "start": "random", "collisions": False},
        {"track": "oval", "n_cars": 3, "observations": "newtonian"},
        {"track": "oval", "n_cars": 2, "observations": "rangefinder", "actions": "continuous"},
        {"track": "classic", "n_cars": 1, "scoring": "paper"},
    ],
)
def test_every_step_matches_the_core(options: dict[str, Any]) -> None:
    assert check_episode(arena.parallel_env(max_steps=250, **options), seed=2, steps=250) == 250


@pytest.mark.parametrize("keep", [False, True])
def test_finishing_cars_match_the_core(keep: bool) -> None:
    env = arena.parallel_env(
        track="oval", n_cars=3, laps=1, max_steps=600, keep_finished_agents=keep
    )
    steps = check_episode(env, seed=0, steps=600, scripted=True)
    assert env.car_state.finished.all() and steps < 600  # every car finished in the episode


def test_a_finished_cars_action_is_ignored() -> None:
    env = arena.parallel_env(
        track="oval", n_cars=2, laps=1, max_steps=600, keep_finished_agents=True
    )
    env.reset()
    pursuit = PurePursuitDriver(env.world)
    while not env.car_state.finished[0]:
        act = pursuit.act(env.car_state)
        env.step({a: int(act[k]) for k, a in enumerate(env.agents)})
    twin = arena.parallel_env(
        track="oval", n_cars=2, laps=1, max_steps=600, keep_finished_agents=True
    )
    twin.reset()
    for _ in range(int(env.car_state.step)):  # replay to the same state
        act = pursuit.act(twin.car_state)
        twin.step({a: int(act[k]) for k, a in enumerate(twin.agents)})
    a = env.step({"car_0": 7, "car_1": 7})  # car_0 is finished: its 7 is ignored
    b = twin.step({"car_1": 7})
    np.testing.assert_array_equal(a[0]["car_0"], b[0]["car_0"], strict=True)
    assert a[1:] == b[1:]
    # Whatever it is given: None (as PettingZoo's AEC form gives a done agent), or junk.
    for junk in (None, 99, "x", [1.0, 2.0]):
        a = env.step({"car_0": junk, "car_1": 3})
        b = twin.step({"car_1": 3})
        np.testing.assert_array_equal(a[0]["car_0"], b[0]["car_0"], strict=True)
        assert a[1:] == b[1:]
    with pytest.raises(ValueError, match=r"^actions\['car_1'\]: a discrete action"):
        env.step({"car_1": None})  # a car still racing is held to the space
