"""Behaviour of the racing env: observations, rewards, flags, options, saved drivers."""

from __future__ import annotations

import enum
import math
from pathlib import Path

import numpy as np
import pytest

import agents
import arena
import tracks
from agents import Driver, SensorDriver, SensorDriverParams
from agents.scripted import PurePursuitDriver
from arena import CarParams, ScoringParams, SimParams
from arena.env import INFO_FIELDS, RacingEnv


def aim_follower(params: SensorDriverParams | None = None) -> Driver:
    """A sensor driver with hand-set weights: full throttle, steers towards the aim point."""
    c = SensorDriver(params)
    p = c.params
    n_in, h = c.mlp.n_inputs, p.hidden
    aim_col = 2 + p.active_wall_sensors
    w1 = np.zeros((h, n_in))
    w1[0, 0] = 1.0  # bias -> hidden 0
    w1[1, aim_col] = 2.0  # aim -> hidden 1
    w1[2, 1] = 0.3  # speed -> hidden 2
    w2 = np.zeros((2, h))
    w2[0, 0], w2[0, 2], w2[1, 1] = 2.0, -1.0, 3.0
    g = c.initial_population(1, np.random.default_rng(0))[0]
    g[: c.mlp.size] = np.concatenate([w1.ravel(), w2.ravel()])
    return Driver(c, g, {"note": "test driver"})


def sensors_of(d: Driver) -> dict:
    return {"angles": d.sensor_angles, "reaches": d.sensor_reaches}


def test_spaces_and_agents() -> None:
    env = arena.parallel_env(track="classic", n_cars=4)
    assert env.possible_agents == ["car_0", "car_1", "car_2", "car_3"]
    assert env.action_space("car_1").n == 9
    box = env.observation_space("car_0")
    # [1, speed, 3 walls, aim] + 2 opponents x 3
    assert box.shape == (12,) and box.dtype == np.float32
    assert env.observation_space("car_0") is env.observation_space("car_0")
    assert env.observation_space("car_0") is not env.observation_space("car_1")
    obs, infos = env.reset(seed=0)
    assert set(obs) == set(infos) == set(env.agents) == set(env.possible_agents)
    for a, o in obs.items():
        assert o.dtype == np.float32 and box.contains(o)
        assert o[0] == 1.0 and o[1] == 0.0  # bias, at rest
        assert set(INFO_FIELDS) <= set(infos[a])
    assert arena.parallel_env(n_cars=1).observation_space("car_0").shape == (6,)
    cont = arena.parallel_env(actions="continuous")
    assert cont.action_space("car_0").shape == (2,)
    assert arena.parallel_env(observations="newtonian").observation_space("car_0").shape == (13,)
    rf = arena.parallel_env(observations="rangefinder", n_cars=1)
    assert rf.observation_space("car_0").shape == (3 + 19,)


def test_too_many_cars_is_a_clear_error() -> None:
    with pytest.raises(ValueError, match="n_cars: 5 cars, but track 'classic' has only 4"):
        arena.parallel_env(track="classic", n_cars=5)


def test_bad_options_are_one_line_errors() -> None:
    with pytest.raises(ValueError, match="observations"):
        arena.parallel_env(observations="lidar")
    env = arena.parallel_env(n_cars=2)
    with pytest.raises(ValueError, match="unknown agent 'car_7'"):
        env.reset(options={"sensors": {"car_7": {"angles": [0, 0, 0], "reaches": [1, 1, 1]}}})
    with pytest.raises(ValueError, match="3 wall sensors"):
        env.reset(options={"sensors": {"car_0": {"angles": [0.0], "reaches": [10.0]}}})
    with pytest.raises(ValueError, match="poses"):
        env.reset(options={"poses": [[50, 150, 90]]})
    with pytest.raises(ValueError, match=r"^options: must be a dict"):
        env.reset(options=["start"])  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"^sensors: angles and reaches must be lists of num"):
        arena.parallel_env(sensors={"angles": "ab", "reaches": "cd"})
    for nested in ({"angles": [[0.0, 0.5, -0.5]], "reaches": [[50, 50, 50]]},
                   {"angles": 0.0, "reaches": 50.0}):  # never flattened: one flat list each
        with pytest.raises(ValueError, match=r"^sensors: angles and reaches must be lists of"):
            arena.parallel_env(sensors=nested)
    with pytest.raises(ValueError, match=r"^names: expected a list of 2 names, got the string"):
        arena.parallel_env(n_cars=2, names="ab")
    with pytest.raises(ValueError, match=r"^names\[1\]: must be a string, got None$"):
        arena.parallel_env(n_cars=2, names=["", None])
    with pytest.raises(ValueError, match=r"^sensors: 1 angles but 2 reaches; give one reach "
                                         r"per angle$"):
        arena.parallel_env(sensors={"angles": [0], "reaches": [1, 1]})
    with pytest.raises(ValueError, match=r"^options\['sensors'\]\['car_0'\]: this env's "
                                         r"observation has 3 wall sensors; got 1 angles and "
                                         r"reaches$"):
        env.reset(options={"sensors": {"car_0": {"angles": [0.0], "reaches": [10.0]}}})
    with pytest.raises(ValueError, match=r"^max_cycles: must be an integer >= 1"):
        env.max_cycles = -5
    for name, high, bad in (("laps", 1000, 1001), ("laps", 1000, 2**63), ("laps", 1000, -1),
                            ("n_opponents", 32, 33), ("trail_length", 10000, 10**12)):
        with pytest.raises(ValueError, match=rf"^{name}: must be an integer in 0\.\.{high}, "
                                             rf"got {bad}$"):
            arena.parallel_env(**{name: bad})
    with pytest.raises(RuntimeError, match="reset"):
        arena.parallel_env().step({})
    env.reset()
    with pytest.raises(ValueError, match="unknown agent"):
        env.step({"car_9": 7})
    for outside in (9, -1, 2**63, np.uint64(2**64 - 1)):  # too large for int64 too
        with pytest.raises(ValueError, match=r"actions\['car_0'\]: .* 0\.\.8"):
            env.step({"car_0": outside})
    for loose in (7.9, "7", True, np.array([7])):
        with pytest.raises(ValueError, match=r"actions\['car_0'\]: a discrete action is an int"):
            env.step({"car_0": loose})
    assert set(env.step({"car_0": np.int64(7), "car_1": np.array(4)})[0]) == {"car_0", "car_1"}

    class Pedal(enum.IntEnum):  # an int subclass, as gymnasium's Discrete takes it
        FULL = 7

    twin = arena.parallel_env(n_cars=2)
    twin.reset()
    twin.step({"car_0": 7, "car_1": 4})
    a, b = env.step({"car_0": Pedal.FULL}), twin.step({"car_0": 7})
    np.testing.assert_array_equal(a[0]["car_0"], b[0]["car_0"], strict=True)


@pytest.mark.parametrize(("option", "value"), [
    ("n_cars", True), ("n_cars", 0), ("max_steps", 2.7), ("max_steps", "500"),
    ("max_cycles", 0), ("laps", 2.5),
    ("laps", -1), ("n_opponents", -3), ("trail_length", -1), ("collisions", "no"),
    ("keep_finished_agents", 1), ("render_scale", 0.0), ("render_scale", float("nan")),
    ("render_scale", True), ("trail_length", True),
    ("car", "small"), ("scoring", "progress"),
])
def test_bad_constructor_arguments_name_the_argument(option: str, value: object) -> None:
    with pytest.raises(ValueError, match=f"^{option}: must be"):
        arena.parallel_env(**{"n_cars": 2, option: value})


def test_a_render_scale_too_large_for_the_track_is_refused_when_built() -> None:
    # 20 pixels a unit on classic (400 x 300) would be 8000 x 6000 pixels, over the limit
    for make in (lambda **kw: arena.parallel_env(track="classic", n_cars=2, **kw),
                 lambda **kw: arena.vector_env(track="classic", n_envs=2, n_cars=2, **kw)):
        with pytest.raises(ValueError, match=r"^render_scale: 20 gives a picture of 8000 x 6000 "
                           r"pixels .*; at most 18\.2 for this track \(400 x 300 units\)$"):
            make(render_mode="rgb_array", render_scale=20)
        make(render_mode="rgb_array", render_scale=18.2)
        make(render_scale=20)  # without rendering there is no picture to size


def test_observation_for_gives_the_documented_dtypes_and_heading_forms() -> None:
    env = arena.parallel_env(track="classic", n_cars=1)
    _, infos = env.reset(options={"poses": [[50, 150, 450]]})  # a turn and a quarter
    o = env.observation_for("car_0")
    assert o["step"].dtype == np.int64 and o["step"].shape == ()
    assert all(v.dtype == np.float64 for k, v in o.items() if k != "step")
    assert o["heading"] == pytest.approx(2.5 * math.pi)  # rad, not wrapped
    assert infos["car_0"]["heading"] == pytest.approx(90.0)  # degrees in (-180, 180]
    assert env.state()[4] == pytest.approx(math.pi / 2)  # rad in (-pi, pi]


def test_an_all_cars_sensor_spec_names_its_missing_key() -> None:
    """A mapping with "angles" or "reaches" is the all-cars form, not a map of agents."""
    for spec, missing in (({"angles": [0.0]}, "reaches"), ({"reaches": [9.0]}, "angles")):
        with pytest.raises(ValueError, match=f"^sensors: '{missing}' is missing: wall sensors "
                                             r"are \{'angles': \[...\], 'reaches'"):
            arena.parallel_env(n_cars=2, sensors=spec)
    with pytest.raises(ValueError, match=r"^sensors: unknown key 'reach'"):
        arena.parallel_env(n_cars=2, sensors={"angles": [0.0], "reaches": [9.0], "reach": 1})
    env = arena.parallel_env(n_cars=2)
    with pytest.raises(ValueError, match=r"^options\['sensors'\]\['car_1'\]: 'reaches' is miss"):
        env.reset(options={"sensors": {"car_1": {"angles": [0.0, 0.1, 0.2]}}})


def test_zero_dimensional_integer_tensors_are_discrete_actions() -> None:
    import torch

    env, same = arena.parallel_env(n_cars=2), arena.parallel_env(n_cars=2)
    env.reset(seed=0)
    same.reset(seed=0)
    for _ in range(5):
        got = env.step({"car_0": torch.tensor(7), "car_1": torch.tensor(3, dtype=torch.uint8)})
        want = same.step({"car_0": 7, "car_1": 3})
        assert got[1] == want[1] and got[4] == want[4]
    for bad in (torch.tensor(7.0), torch.tensor([7]), torch.tensor(True)):
        with pytest.raises(ValueError, match=r"^actions\['car_0'\]: a discrete action is an int"):
            env.step({"car_0": bad})
    with pytest.raises(ValueError, match=r"0\.\.8, not 9$"):
        env.step({"car_0": torch.tensor(9)})


def test_bad_continuous_actions_are_errors_naming_the_agent() -> None:
    env = arena.parallel_env(n_cars=2, actions="continuous")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="NaN"):
        env.step({"car_0": np.array([1.0, np.nan], np.float32)})
    # Complex numbers, strings and booleans are not in the Box: refused, not cast silently.
    for wrong in (1.0, np.array([1 + 5j, 0j]), np.array(["1", "-1"]), [True, False],
                  (10**400, 0.0)):  # beyond float64
        with pytest.raises(ValueError, match=r"actions\['car_1'\]: a continuous action is"):
            env.step({"car_1": wrong})
    for not_a_dict in ([[1.0, 0.0], [1.0, 0.0]], None):
        with pytest.raises(ValueError, match=r"^actions: expected a dict"):
            env.step(not_a_dict)  # type: ignore[arg-type]
    # A refused step leaves the episode as it was: the next good step is the first.
    _, _, _, _, infos = env.step({"car_0": np.array([1.0, 0.0]), "car_1": [1.0, 0.0]})
    assert infos["car_0"]["step"] == 1 and np.isfinite(infos["car_0"]["pos"]).all()


def test_a_car_model_must_fit_the_start_grid() -> None:
    """A larger car than the tracks are checked for is refused where its grid slots overlap
    (cars given such slots would start interlocked), and accepted where they do not."""
    with pytest.raises(ValueError, match=r"^car: a 50 x 25 car does not fit the start grid of "
                                         r"track 'oval': car \d at .* overlaps car \d"):
        arena.parallel_env(track="oval", n_cars=8, car=CarParams(length=50, width=25))
    one = arena.parallel_env(track="oval", n_cars=1, car=CarParams(length=50, width=25))
    one.reset(seed=0)  # a single car overlaps nothing
    env = arena.parallel_env(track="oval", n_cars=8, car=CarParams(length=22, width=11))
    env.reset(seed=1)
    for _ in range(20):
        _, _, _, _, infos = env.step(dict.fromkeys(env.agents, 7))
    assert all(i["speed"] > 1.0 for i in infos.values())  # every car got away
    # (random starts: test_a_car_model_must_fit_the_random_starts)


def test_infos_describe_the_cars() -> None:
    track = tracks.load("classic")
    env = arena.parallel_env(track=track, n_cars=2)
    _, infos = env.reset()
    for k, slot in enumerate(track.start[:2]):
        info = infos[f"car_{k}"]
        assert info["pos"] == pytest.approx((slot.x, slot.y))
        assert info["heading"] == pytest.approx(slot.heading)
        assert info["vel"] == (0.0, 0.0) and info["speed"] == 0.0
        assert info["lap"] == 0 and info["checkpoint"] == 0 and info["finished"] is False
    _, _, _, _, infos = env.step({"car_0": 7, "car_1": 4})
    i0 = infos["car_0"]
    assert i0["speed"] == pytest.approx(math.hypot(*i0["vel"]))
    assert i0["speed"] == pytest.approx(0.49)  # motor 4.9 / mass 10 from rest
    for _ in range(10):
        _, _, _, _, infos = env.step({"car_0": 7, "car_1": 4})
    assert infos["car_0"]["progress"] > infos["car_1"]["progress"] == 0.0
    assert infos["car_0"]["rank"] == 1 and infos["car_1"]["rank"] == 2
    assert type(i0["finished"]) is bool and type(i0["rank"]) is int


def test_rewards_are_progress_gained_and_sum_to_progress() -> None:
    env = arena.parallel_env(track="oval", n_cars=3, max_steps=150)
    env.reset(seed=1)
    pursuit = PurePursuitDriver(env.world)
    total = dict.fromkeys(env.possible_agents, 0.0)
    while env.agents:
        act = pursuit.act(env.car_state)
        _, rewards, _, _, infos = env.step({a: int(act[env.possible_agents.index(a)])
                                            for a in env.agents})
        for a, r in rewards.items():
            total[a] += r
    for a in env.possible_agents:
        assert total[a] == pytest.approx(infos[a]["progress"], abs=1e-9)
        assert total[a] > 3.0  # the scripted driver gets round the oval


def test_truncation_at_max_steps() -> None:
    env = arena.parallel_env(n_cars=2, max_steps=5)
    env.reset()
    for t in range(1, 6):
        _, _, terms, truncs, _ = env.step({a: 7 for a in env.agents})
        assert all(type(v) is bool for v in (*terms.values(), *truncs.values()))
        assert truncs == dict.fromkeys(["car_0", "car_1"], t == 5)
        assert not any(terms.values())
    assert env.agents == []
    assert env.step({}) == ({}, {}, {}, {}, {})
    state = env.state()
    # a step of a finished episode changes nothing, whatever it is given (docs/env.md)
    assert env.step({"car_0": 7, "car_1": 7}) == ({}, {}, {}, {}, {})
    np.testing.assert_array_equal(env.state(), state)


def test_observation_for_an_unknown_agent_names_the_agents() -> None:
    env = arena.parallel_env(n_cars=2)
    env.reset()
    with pytest.raises(ValueError, match=r"unknown agent 'car_7' \(agents are car_0 .. car_1\)"):
        env.observation_for("car_7")


def _race_to_finish(env: RacingEnv) -> list:
    env.reset()
    pursuit = PurePursuitDriver(env.world)
    history = []
    while env.agents:
        act = pursuit.act(env.car_state)
        out = env.step({a: int(act[env.possible_agents.index(a)]) for a in env.agents})
        history.append((list(env.agents), out))
    return history


def test_finished_cars_terminate_and_leave() -> None:
    env = arena.parallel_env(track="oval", n_cars=2, laps=1, max_steps=600)
    history = _race_to_finish(env)
    finished_at = {}
    for t, (agents_after, (_, _, terms, _, infos)) in enumerate(history):
        for a, done in terms.items():
            if done:
                finished_at[a] = t
                assert a not in agents_after and infos[a]["finished"] and infos[a]["lap"] == 1
    assert set(finished_at) == {"car_0", "car_1"}
    assert env.car_state.finish_step.tolist() == [finished_at["car_0"] + 1,
                                                  finished_at["car_1"] + 1]


def test_keep_finished_agents_keeps_every_agent_every_step() -> None:
    env = arena.parallel_env(track="oval", n_cars=2, laps=1, max_steps=600,
                             keep_finished_agents=True)
    history = _race_to_finish(env)
    done_before: set[str] = set()
    for _, (obs, rewards, terms, _, _) in history:
        assert set(obs) == set(rewards) == set(terms) == {"car_0", "car_1"}
        assert all(terms[a] for a in done_before)  # stays terminated
        assert all(rewards[a] == 0.0 for a in done_before)
        done_before |= {a for a, t in terms.items() if t}
    assert done_before == {"car_0", "car_1"}
    assert history[-2][0] == ["car_0", "car_1"]
    assert history[-1][0] == []  # the episode ends when every car is done


def test_a_finished_car_coasts() -> None:
    env = arena.parallel_env(track="oval", n_cars=2, laps=1, max_steps=600)
    env.reset()
    pursuit = PurePursuitDriver(env.world)
    while not env.car_state.finished[0]:
        act = pursuit.act(env.car_state)
        env.step({a: int(act[env.possible_agents.index(a)]) for a in env.agents})
    assert env.agents == ["car_1"]
    speed = float(np.hypot(env.car_state.vx, env.car_state.vy)[0])
    assert speed > 3.0
    # car_0 gets no action now and coasts: neutral drive decays speed by 1 - drag / mass.
    env.step({"car_1": 7})
    after = float(np.hypot(env.car_state.vx, env.car_state.vy)[0])
    assert after == pytest.approx(speed * (1 - 0.7 / 10), rel=0.02)


def test_observations_are_fresh_arrays() -> None:
    env = arena.parallel_env(n_cars=2)
    obs, _ = env.reset()
    kept = {a: o.copy() for a, o in obs.items()}
    env.step({a: 7 for a in env.agents})
    for a in obs:
        assert np.array_equal(obs[a], kept[a])


def test_paper_observation_is_the_sensor_drivers_input_vector() -> None:
    d = aim_follower(agents.RACE_PARAMS)  # 7 wall sensors, 2 opponents
    env = arena.parallel_env(track="oval", n_cars=3, sensors=sensors_of(d))
    obs, _ = env.reset()
    for _ in range(25):
        obs, *_ = env.step({a: 7 for a in env.agents})
    for a in env.agents:
        expected = d.controller.inputs(arena_obs_one(env, a))
        np.testing.assert_allclose(obs[a], expected[0].astype(np.float32), rtol=1e-6)


def arena_obs_one(env: RacingEnv, agent: str):
    from agents.base import _CheckedFields

    return _CheckedFields(env.observation_for(agent), one_car=True)


def test_opponent_sensors_see_the_other_car() -> None:
    env = arena.parallel_env(track="oval", n_cars=2, n_opponents=1)
    obs, infos = env.reset()
    (x0, y0), (x1, y1) = infos["car_0"]["pos"], infos["car_1"]["pos"]
    assert obs["car_0"][-3] == pytest.approx(math.hypot(x1 - x0, y1 - y0), rel=1e-6)
    off = arena.parallel_env(track="oval", n_cars=2, n_opponents=1, collisions=False)
    assert np.all(off.reset()[0]["car_0"][-3:] == 0.0)  # time trials sense no opponents


def test_saved_driver_scores_as_in_the_batched_core(tmp_path: Path) -> None:
    path = agents.save_driver(aim_follower(), tmp_path / "d.json")
    d = agents.load_driver(path)
    track = tracks.load("oval")
    env = arena.parallel_env(track=track, n_cars=1, max_steps=300, laps=0, collisions=False)
    env.reset(options={"sensors": {"car_0": sensors_of(d)}})
    while env.agents:
        _, _, _, _, infos = env.step({"car_0": d.act(env.observation_for("car_0"))})
    env_progress = infos["car_0"]["progress"]

    world = arena.make_world(track.compiled, 1, params=SimParams(scoring=ScoringParams("gates")))
    state = arena.reset(world, np.random.default_rng(0))
    angles, reaches = d.sensor_angles[None], d.sensor_reaches[None]
    for _ in range(300):
        state = arena.step(world, state, d.act_batch(arena.observe(world, state, angles, reaches)))
    assert env_progress == float(state.progress[0])
    assert env_progress > 5.0


def test_a_car_model_must_fit_the_random_starts() -> None:
    """The tracks' random-start ranges keep the default car clear of walls; a larger car that
    fits the grid but that a random start can put against a wall is refused when random starts
    are asked for (by the constructor or a reset), before any car is placed."""
    big = CarParams(length=30, width=14)
    message = (r"^car: a 30 x 14 car started at random on track 'twisty' can touch a wall "
               r"\(a car on start\[\d\] moved within x .* heading .* degrees \(of its range "
               r"-5\.\.\+5\) touches a wall\); "
               r"the track's randomize ranges are for the 20 x 10 default car: use "
               r"start='fixed' or a smaller car$")
    with pytest.raises(ValueError, match=message):
        arena.parallel_env(track="twisty", n_cars=2, car=big, start="random")
    env = arena.parallel_env(track="twisty", n_cars=2, car=big)  # fixed starts fit
    env.reset(seed=0)
    with pytest.raises(ValueError, match=message):
        env.reset(seed=0, options={"start": "random"})
    env.reset(seed=0, options={"poses": [[s.x, s.y, s.heading] for s in env.track.start[:2]]})
    # the vector env alike, in its constructor and in a reset that asks for random starts
    with pytest.raises(ValueError, match=message):
        arena.vector_env(track="twisty", n_envs=3, n_cars=2, car=big, start="random")
    vec = arena.vector_env(track="twisty", n_envs=3, n_cars=2, car=big)
    vec.reset(seed=0)
    with pytest.raises(ValueError, match=message):
        vec.reset(seed=0, options={"start": "random"})
    # a car that random starts cannot push into a wall, on every seed tried
    fits = arena.parallel_env(track="oval", n_cars=4, car=CarParams(length=22, width=11),
                              start="random")
    for seed in range(20):
        fits.reset(seed=seed)
        _, _, _, _, infos = fits.step(dict.fromkeys(fits.agents, 4))
        assert all(i["wall_hits"] == 0 for i in infos.values())


def test_given_poses_are_used_exactly_with_random_starts() -> None:
    """Poses place the cars where given, also in an env whose default start is random; asking
    for both in one reset is refused."""
    grid = [[50, 150, 90], [75, 125, 90]]
    env = arena.parallel_env(track="classic", n_cars=2, start="random")
    for seed in range(5):
        _, infos = env.reset(seed=seed, options={"poses": grid})
        assert [[*i["pos"], i["heading"]] for i in infos.values()] == grid
    _, infos = env.reset(seed=0)
    assert infos["car_0"]["pos"] != (50.0, 150.0)  # without poses, random starts move the cars
    with pytest.raises(ValueError, match=r"^options: 'poses' place the cars exactly where "
                                         r"given, so 'start': 'random' cannot move them"):
        env.reset(seed=0, options={"poses": grid, "start": "random"})
    _, infos = env.reset(seed=0, options={"poses": grid, "start": "fixed"})
    assert infos["car_1"]["pos"] == (75.0, 125.0)


def test_reset_options_poses_start_and_sensors() -> None:
    env = arena.parallel_env(track="oval", n_cars=2)
    fixed, _ = env.reset(seed=0)
    _, infos = env.reset(options={"poses": [[300, 50, 0], [330, 50, 180]]})
    assert infos["car_0"]["pos"] == pytest.approx((300, 50))
    assert infos["car_1"]["heading"] == pytest.approx(180.0)
    # Just past 180 degrees the modulo rounds up to a whole turn: still 180, never -180.
    _, infos = env.reset(options={"poses": [[300, 50, 0], [330, 50, 180.00000000000003]]})
    assert infos["car_1"]["heading"] == 180.0
    rand, rinfo = env.reset(seed=0, options={"start": "random"})
    assert not np.array_equal(rand["car_0"], fixed["car_0"]) or rinfo["car_0"]["heading"] != 0
    # Per-agent sensors for one episode; the next reset goes back to the constructor's.
    blind = {"car_1": {"angles": [0.0, 0.0, 0.0], "reaches": [0.0, 0.0, 0.0]}}
    env.reset(options={"sensors": blind})
    assert np.all(env.sensor_reaches[1] == 0) and np.all(env.sensor_reaches[0] == 50)
    env.reset()
    assert np.all(env.sensor_reaches == 50)


def test_given_poses_must_stand_clear() -> None:
    grid = [[50, 150, 90], [75, 125, 90], [50, 100, 90], [75, 75, 90]]  # classic's slots
    env = arena.parallel_env(track="classic", n_cars=4)
    _, infos = env.reset(options={"poses": grid})
    assert infos["car_3"]["pos"] == (75.0, 75.0)

    def moved(k: int, pose: list[object]) -> list[list[object]]:
        return [pose if j == k else p for j, p in enumerate(grid)]

    refused = {
        "not finite": moved(0, [50, math.nan, 90]),
        "is off track 'classic', which spans": moved(0, [-500, 3000, 90]),
        r"car 0 at \(5, 150\) heading 90 degrees touches a wall": moved(0, [5, 150, 90]),
        # the centre clear of the wall, a corner of the body (11.2 from it) across it
        "car 2 at .* touches a wall": moved(2, [50, 10, 45]),
        "car 0 at .* touches a wall": moved(0, [200, 102, 0]),  # centre in the box's top wall
        r"car 1 at \(55, 150\) heading 90 degrees overlaps car 0": moved(1, [55, 150, 90]),
        "numbers": moved(0, ["fast", 150, 90]),
    }
    for message, poses in refused.items():
        with pytest.raises(ValueError, match=r"^options\['poses'\]: .*" + message):
            env.reset(options={"poses": poses})
    # Without collisions cars may share a pose: a time trial's cars drive through each other.
    ghosts = arena.parallel_env(track="classic", n_cars=4, collisions=False)
    _, infos = ghosts.reset(options={"poses": [grid[0]] * 4})
    assert {i["pos"] for i in infos.values()} == {(50.0, 150.0)}


def test_rangefinder_reads_free_distance() -> None:
    env = arena.parallel_env(track="oval", n_cars=1, observations="rangefinder")
    obs, _ = env.reset()
    rays = obs["car_0"][3:]
    assert rays.shape == (19,) and np.all((rays >= 0) & (rays <= 1))
    o = env.observation_for("car_0")
    expected = np.where(o["wall"] > 0, (1 / np.maximum(o["wall"], 1e-12) - 1) / 11, 1.0)
    np.testing.assert_allclose(rays, expected.astype(np.float32))
    assert rays.min() < 1.0 < rays.max() + 1e-6  # walls on some sides, open road ahead


def test_continuous_full_throttle_equals_discrete_forward() -> None:
    a = arena.parallel_env(n_cars=2, actions="continuous")
    b = arena.parallel_env(n_cars=2)
    a.reset(seed=0)
    b.reset(seed=0)
    for _ in range(20):
        oa, *_ = a.step({"car_0": np.array([1.0, 1.0], np.float32), "car_1": [0.0, 0.0]})
        ob, *_ = b.step({"car_0": 8, "car_1": 4})
    for k in oa:
        np.testing.assert_array_equal(oa[k], ob[k])


def test_collisions_are_on_by_default() -> None:
    head_on = {"poses": [[300, 50, 0], [340, 50, 180]]}
    for collisions, expect_hit in ((True, True), (False, False)):
        env = arena.parallel_env(track="oval", n_cars=2, collisions=collisions)
        env.reset(options=head_on)
        for _ in range(15):
            _, _, _, _, infos = env.step({"car_0": 7, "car_1": 7})
        assert (infos["car_0"]["car_hits"] > 0) is expect_hit


def test_paper_scoring_mode() -> None:
    env = arena.parallel_env(n_cars=1, scoring="paper")
    assert env.world.params.scoring.mode == "paper"


def test_constructor_sensors_per_agent_set_the_observation_size() -> None:
    fan = {"angles": [-0.5, 0.0, 0.5, 1.0, -1.0], "reaches": [30.0] * 5}
    env = arena.parallel_env(n_cars=2, n_opponents=0, sensors={"car_0": fan, "car_1": fan})
    assert env.observation_space("car_1").shape == (3 + 5,)
    assert env.reset()[0]["car_0"].shape == (8,)
    with pytest.raises(ValueError, match="give every agent's sensors"):
        arena.parallel_env(n_cars=2, sensors={"car_0": fan})
    with pytest.raises(ValueError, match=r"radians in \[-pi/2, pi/2\]"):
        arena.parallel_env(sensors={"angles": [3.0], "reaches": [10.0]})
    with pytest.raises(ValueError, match="no wall sensors"):
        arena.parallel_env(observations="newtonian", sensors=fan)
