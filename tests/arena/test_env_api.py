"""PettingZoo conformance of the racing env: PettingZoo's own tests, seeding, pickling."""

from __future__ import annotations

import os
import pickle
import warnings

import cloudpickle
import numpy as np
import pettingzoo
import pytest
from pettingzoo.test import (
    api_test,
    max_cycles_test,
    parallel_api_test,
    parallel_seed_test,
    render_test,
    state_test,
)
from pettingzoo.utils.conversions import parallel_to_aec

import arena
import tracks
from agents.scripted import PurePursuitDriver
from arena.env import ENV_ID, STATE_FIELDS, RacingEnv

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")


def _quiet(fn, *args, **kwargs):
    """Run a PettingZoo test, ignoring the warning about the options it passes to reset."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="reset options: ignored unknown keys")
        return fn(*args, **kwargs)


@pytest.mark.parametrize("n_cars", [1, 4])
@pytest.mark.parametrize("track", tracks.names())
def test_parallel_api_on_every_bundled_track(track: str, n_cars: int) -> None:
    env = arena.parallel_env(track=track, n_cars=n_cars)
    _quiet(parallel_api_test, env, num_cycles=120)


@pytest.mark.parametrize(
    "options",
    [
        {"observations": "newtonian"},
        {"observations": "rangefinder", "actions": "continuous"},
        {"scoring": "paper", "collisions": False, "start": "random"},
        {"laps": 1, "max_steps": 400},  # cars finish and leave `agents`
    ],
)
def test_parallel_api_in_every_configuration(options: dict) -> None:
    env = arena.parallel_env(track="oval", n_cars=3, **options)
    _quiet(parallel_api_test, env, num_cycles=options.get("max_steps", 100))


def test_aec_api() -> None:
    _quiet(api_test, arena.env(track="classic", n_cars=4), num_cycles=100)
    # PettingZoo's own wrapper of the parallel form passes too.
    _quiet(api_test, parallel_to_aec(arena.parallel_env(track="oval", n_cars=2)), num_cycles=50)


def test_aec_form_refuses_a_bad_action_in_its_own_turn_and_keeps_nothing() -> None:
    """The plain wrapper would refuse car_0's bad action in car_1's turn, and again ever after."""
    aec = arena.env(track="oval", n_cars=2)
    parallel = arena.parallel_env(track="oval", n_cars=2)
    aec.reset(seed=0)
    parallel.reset(seed=0)
    for bad, shown in ((9, "9"), (-1, "-1"), (1.5, "1.5"), ("7", "'7'"), (None, "None")):
        with pytest.raises(ValueError, match=rf"^actions\['car_0'\]: .*{shown}"):
            aec.step(bad)
        assert aec.agent_selection == "car_0"
    for actions in ({"car_0": 7, "car_1": 6}, {"car_0": 8, "car_1": 7}):
        for agent in ("car_0", "car_1"):
            assert aec.agent_selection == agent
            aec.step(actions[agent])
        observations, rewards, *_ = parallel.step(actions)
        for agent in actions:
            np.testing.assert_array_equal(aec.observe(agent), observations[agent])
            assert aec.rewards[agent] == rewards[agent]
    aec.step(7)  # car_0's turn: accepted
    with pytest.raises(ValueError, match=r"^actions\['car_1'\]: a discrete action is an "
                       r"integer 0\.\.8, not array"):
        aec.step(np.zeros(2))  # car_1's, in a discrete env


def test_a_nan_action_is_refused_naming_its_agent_in_both_forms() -> None:
    parallel = arena.parallel_env(track="oval", n_cars=2, actions="continuous")
    parallel.reset(seed=0)
    with pytest.raises(ValueError, match=r"^actions\['car_1'\]: a continuous action is NaN$"):
        parallel.step({"car_0": np.zeros(2), "car_1": np.array([np.nan, 0.0])})
    aec = arena.env(track="oval", n_cars=2, actions="continuous")
    aec.reset(seed=0)
    with pytest.raises(ValueError, match=r"^actions\['car_0'\]: a continuous action is NaN$"):
        aec.step(np.array([0.0, np.nan]))
    aec.step(np.zeros(2, np.float32))  # car_0's turn again, and taken


def test_aec_form_observe_names_the_agent_it_has_no_observation_of() -> None:
    aec = arena.env(track="oval", n_cars=2, laps=1, max_steps=2000)
    aec.reset(seed=0)
    driver = PurePursuitDriver(aec.unwrapped.world)
    with pytest.raises(ValueError, match=r"^observe: unknown agent 'car_7' \(agents are car_0 "
                       r"\.\. car_1\)$"):
        aec.observe("car_7")
    while len(aec.agents) == 2:
        actions = driver.act(aec.unwrapped.car_state)
        agent = aec.agent_selection
        done = aec.terminations[agent] or aec.truncations[agent]
        aec.step(None if done else int(actions[int(agent[-1])]))
    (gone,) = set(aec.possible_agents) - set(aec.agents)
    (left,) = aec.agents
    aec.step(7)  # the next step of the car left: the finished one's last observation goes
    assert aec.agent_selection == left
    with pytest.raises(ValueError, match=rf"^observe: agent '{gone}' has no observation: it left "
                       r"the race at an earlier step$"):
        aec.observe(gone)


@pytest.mark.parametrize("track", ["classic", "grand-prix"])
def test_pettingzoo_state_test(track: str) -> None:
    """The global state (``state()``, ``state_space``) in both forms, PettingZoo's checks:
    every state of 200 random steps inside its space, the AEC form's the parallel one's."""
    parallel = arena.parallel_env(track=track, n_cars=4)
    aec = arena.env(track=track, n_cars=4)
    assert aec.state_space is aec.unwrapped.state_space
    assert parallel.state_space.shape == (4 * len(STATE_FIELDS),)
    with pytest.raises(RuntimeError, match=r"^state: call reset\(\) first"):
        parallel.state()
    with pytest.raises(AssertionError, match=r"reset\(\) needs to be called before state"):
        aec.state()  # PettingZoo's order-enforcing wrapper asks first (docs/env.md)
    with warnings.catch_warnings():  # speeds, yaw rates and progress are unbounded
        warnings.filterwarnings("ignore", message=".*infinity")
        state_test(aec, parallel, num_cycles=200)
    np.testing.assert_array_equal(aec.state(), aec.unwrapped.state())


def test_aec_form_refuses_to_keep_finished_agents() -> None:
    with pytest.raises(ValueError, match=r"^keep_finished_agents: only the parallel form"):
        arena.env(track="oval", n_cars=2, keep_finished_agents=True)
    assert arena.env(track="oval", n_cars=2, keep_finished_agents=False) is not None
    aec = arena.env("oval", 2)  # parallel_env's arguments, positional too
    aec.reset(seed=0)
    assert aec.possible_agents == ["car_0", "car_1"]
    assert aec.unwrapped.track.name == "oval"


def test_render_headless() -> None:
    def make(render_mode=None):
        return arena.env(n_cars=2, render_mode=render_mode)

    render_test(make)


def test_pettingzoo_seed_test() -> None:
    # (PettingZoo 1.27's version compares only one step; ours below compares hundreds.)
    parallel_seed_test(lambda: arena.parallel_env(n_cars=4, start="random"), num_cycles=50)


def test_max_cycles() -> None:
    max_cycles_test(arena)  # the package has module-level `env` and `parallel_env`


def test_max_cycles_alias() -> None:
    env = arena.parallel_env(max_cycles=7)
    assert env.max_steps == 7
    env.max_cycles = 9
    assert env.max_steps == 9
    assert arena.parallel_env(max_steps=7, max_cycles=7).max_steps == 7  # the same setting
    with pytest.raises(ValueError, match=r"^max_cycles: 20, but max_steps 10: they are one "
                       r"setting \(max_cycles is PettingZoo's name\); give one$"):
        arena.parallel_env(max_steps=10, max_cycles=20)
    with pytest.raises(ValueError, match=r"^max_cycles: 200, but max_steps 500"):
        arena.parallel_env(max_steps=500, max_cycles=200)  # the default's value, given
    assert arena.parallel_env().max_steps == arena.parallel_env(max_steps=None).max_steps == 500


@pytest.mark.parametrize("observations", ["paper", "newtonian", "rangefinder"])
def test_padding_wrappers_zeros_lie_in_the_observation_space(observations: str) -> None:
    """SuperSuit's black_death (a finished car's observation) and frame_stack (the frames
    before the first) write all-zero vectors: the bias column's bounds admit them."""
    supersuit = pytest.importorskip("supersuit")
    env = arena.parallel_env(track="oval", n_cars=2, observations=observations, laps=1)
    space = env.observation_space("car_0")
    assert space.contains(np.zeros(space.shape, np.float32))
    stacked = supersuit.frame_stack_v1(arena.parallel_env(track="oval", n_cars=2,
                                                          observations=observations), 3)
    obs, _ = stacked.reset(seed=0)
    assert all(stacked.observation_space(a).contains(o) for a, o in obs.items())
    obs, _ = env.reset(seed=0)
    assert all(o[0] == 1.0 for o in obs.values())  # the bias itself is still 1


def test_reset_takes_numpy_integer_seeds_and_refuses_others_in_one_line() -> None:
    env, vector = arena.parallel_env(track="oval", n_cars=2), arena.vector_env("oval", n_envs=2)
    for e in (env, vector):
        first = e.reset(seed=3, options={"start": "random"})[0]
        again = e.reset(seed=np.int64(3), options={"start": "random"})[0]
        if isinstance(first, dict):
            assert all(np.array_equal(first[a], again[a]) for a in first)
        else:
            assert np.array_equal(first, again)
        for bad in (-1, 2.5, True, "3"):
            with pytest.raises(ValueError, match=r"^seed: must be an integer >= 0 or None, "):
                e.reset(seed=bad)


def test_registered_with_pettingzoo() -> None:
    assert hasattr(pettingzoo, "make")
    par = pettingzoo.make("parallel", ENV_ID, track="oval", n_cars=2)
    assert isinstance(par, RacingEnv) and par.max_steps == 500
    aec = pettingzoo.make("aec", ENV_ID, max_cycles=11)
    assert aec.unwrapped.max_steps == 11


def _random_episode(env: RacingEnv, seed: int, steps: int) -> list:
    """Every returned value of ``steps`` steps with actions from a seeded generator."""
    rng = np.random.default_rng(seed)
    out = [env.reset(seed=seed, options={"start": "random"})]
    for _ in range(steps):
        if not env.agents:
            break
        actions = {a: int(rng.integers(9)) for a in env.agents}
        out.append(env.step(actions))
    return out


def _assert_same(a, b) -> None:
    if isinstance(a, dict):
        assert a.keys() == b.keys()
        for k in a:
            _assert_same(a[k], b[k])
    elif isinstance(a, tuple | list):
        assert len(a) == len(b)
        for x, y in zip(a, b, strict=True):
            _assert_same(x, y)
    elif isinstance(a, np.ndarray):
        assert a.dtype == b.dtype and np.array_equal(a, b)
    else:
        assert a == b and type(a) is type(b)


def test_same_seed_same_episode_over_hundreds_of_steps() -> None:
    a = arena.parallel_env(track="classic", n_cars=4)
    b = arena.parallel_env(track="classic", n_cars=4)
    ep_a, ep_b = _random_episode(a, 3, 300), _random_episode(b, 3, 300)
    assert len(ep_a) == 301
    _assert_same(ep_a, ep_b)
    # The random starts came from the env's generator: another seed starts elsewhere.
    other = arena.parallel_env(track="classic", n_cars=4).reset(seed=4, options={"start": "random"})
    assert not np.array_equal(other[0]["car_0"], ep_a[0][0]["car_0"])
    # Something happened: cars moved and scored.
    assert ep_a[-1][4]["car_0"]["pos"] != ep_a[0][1]["car_0"]["pos"]


def test_seeding_never_touches_global_random_state() -> None:
    # The legacy global generator is used here only to check that the env leaves it alone.
    np.random.seed(123)  # noqa: NPY002
    before = np.random.get_state()[1].copy()  # noqa: NPY002
    _random_episode(arena.parallel_env(n_cars=2), 0, 20)
    assert np.array_equal(np.random.get_state()[1], before)  # noqa: NPY002


@pytest.mark.parametrize("dumps", [pickle.dumps, cloudpickle.dumps])
def test_pickle_round_trip_steps_the_same(dumps) -> None:
    env = arena.parallel_env(track="classic", n_cars=4, render_mode="rgb_array")
    env.reset(seed=5, options={"start": "random"})
    rng = np.random.default_rng(0)
    for _ in range(30):
        env.step({a: int(rng.integers(9)) for a in env.agents})
    env.render()  # the renderer is not part of the pickled state
    copy = pickle.loads(dumps(env))
    actions = [{a: int(rng.integers(9)) for a in env.possible_agents} for _ in range(40)]
    _assert_same([env.step(act) for act in actions], [copy.step(act) for act in actions])
    assert copy.render().shape == env.render().shape


def test_fresh_pickled_env_resets_like_the_original() -> None:
    env = arena.parallel_env(track="oval", n_cars=2)
    copy = cloudpickle.loads(cloudpickle.dumps(env))
    _assert_same(_random_episode(env, 9, 50), _random_episode(copy, 9, 50))
