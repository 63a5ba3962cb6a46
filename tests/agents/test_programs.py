"""Driver programs: the compiled trial equals the step-by-step loop, and each kind's actions
follow its rule (checked against references written here in numpy and torch)."""

from __future__ import annotations

import dataclasses

import numba
import numpy as np
import pytest
import torch

import tracks
from agents import SensorDriverParams, make_controller
from agents.base import Controller
from agents.mlp import decode_outputs
from arena import CarParams, SimParams, make_world, observe, reset, step
from arena import kernels as k
from arena.programs import (
    drive,
    field_program,
    mlp_program,
    program_actions,
    sequence_program,
)
from arena.state import CarState, World

STATE_FIELDS = [f.name for f in dataclasses.fields(CarState)]

#: (kind, options) of every controller the paper's Table 1 evolves, and the race variant.
KINDS = [
    ("action-sequence", {}),
    ("open-loop", {"biases": True}),
    ("force-field", {}),
    ("newtonian", {}),
    ("sensor", {}),
    ("sensor", {"wall_sensors": False}),
    ("sensor", {"aim_sensor": False}),
    ("sensor", {"n_wall_sensors": 7, "hidden": 8, "n_opponents": 2}),
]


def _population(controller: Controller, n: int, rng: np.random.Generator) -> np.ndarray:
    """n random individuals that drive: several mutations of the initial population, the
    network weights scaled up so that the cars move and meet the walls."""
    g = controller.initial_population(n, rng)
    for _ in range(6):
        g = controller.mutate(g, rng)
    if controller.kind in ("open-loop", "newtonian", "sensor"):
        size = controller.mlp.size  # type: ignore[attr-defined]
        g[:, :size] *= 8.0
    if controller.kind == "force-field":
        g[:, 0::2] += 4.0  # preferred speeds: go
    return g


def _batch(names: list[str], per_track: int, scoring: str, seed: int) -> tuple[World, CarState]:
    """``per_track`` cars on each track, car c on track c % T, random starts."""
    ts = [tracks.load(n).compiled for n in names]
    track_id = np.tile(np.arange(len(ts)), per_track)
    world = make_world(
        ts,
        track_id=track_id,
        params=SimParams(scoring=dataclasses.replace(SimParams().scoring, mode=scoring)),
    )
    return world, reset(world, np.random.default_rng(seed), start="random")


def _stepwise(world, state, program, individual, angles, reaches, steps, n_opponents=0):
    for _ in range(steps):
        obs = observe(world, state, angles, reaches, n_opponents)
        state = step(world, state, program_actions(program, individual, obs))
    return state


def _assert_same_state(a: CarState, b: CarState) -> None:
    for name in STATE_FIELDS:
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)


@pytest.mark.parametrize(("kind", "options"), KINDS)
def test_compiled_trial_equals_the_step_loop_bit_for_bit(kind, options) -> None:
    controller = make_controller(kind, **options)
    rng = np.random.default_rng(3)
    genomes = _population(controller, 5, rng)
    world, state = _batch(["classic", "grand-prix"], 10, "gates", seed=4)
    individual = np.arange(world.n_cars) % 5
    angles, reaches = controller.sensor_spec(genomes)
    a, r = angles[individual], reaches[individual]
    program = controller.program(genomes)
    fast = drive(world, state, program, individual, a, r, 120)
    slow = _stepwise(world, state, program, individual, a, r, 120)
    _assert_same_state(fast, slow)
    assert fast.step == 120
    assert np.any(fast.progress != 0.0)  # the cars drove
    if kind == "sensor" and options.get("wall_sensors", True):
        assert fast.wall_hits.sum() > 0  # and met the walls


@pytest.mark.parametrize(
    ("kind", "options"),
    [
        ("sensor", {}),
        ("newtonian", {}),
        ("force-field", {}),
        ("action-sequence", {"length": 40, "max_changes": 40}),
    ],
)
def test_cars_that_come_to_rest_end_as_the_step_loop_ends_them(kind, options) -> None:
    """Individuals at rest (zero networks) stop their trial early in the compiled kernel, and
    fields and sequences that run out may; the states equal the step loop's all the same."""
    controller = make_controller(kind, **options)
    rng = np.random.default_rng(14)
    genomes = _population(controller, 6, rng)
    genomes[::2] = controller.initial_population(3, rng)  # every other one at rest
    world, state = _batch(["classic"], 12, "gates", seed=15)
    individual = np.arange(12) % 6
    angles, reaches = controller.sensor_spec(genomes)
    a, r = angles[individual], reaches[individual]
    program = controller.program(genomes)
    simulated = np.full(12, -1, np.int64)
    fast = drive(world, state, program, individual, a, r, 150, steps_out=simulated)
    states = [state]
    for _ in range(150):
        states.append(_stepwise(world, states[-1], program, individual, a, r, 1))
    _assert_same_state(fast, states[-1])
    assert np.any(fast.progress[1::2] != 0.0)
    if kind in ("sensor", "newtonian"):  # zero networks: neutral and centre, at rest
        np.testing.assert_array_equal(fast.progress[::2], 0.0)
    # The steps simulated: up to the first one that left the car as it was, where its program
    # reads no step number (a sequence: once its table is played), else all of them.
    moving = ("x", "y", "heading", "vx", "vy", "omega", "next_checkpoint",
              "checkpoints_passed", "arc", "progress", "laps", "finished", "finish_step",
              "wall_contact")
    played = options.get("length", 0)
    expected = [next((j for j in range(1, 151) if j - 1 >= played and all(
        getattr(states[j], f)[i] == getattr(states[j - 1], f)[i] for f in moving)), 150)
        for i in range(12)]
    np.testing.assert_array_equal(simulated, expected)
    if kind in ("sensor", "newtonian"):  # at rest after their first step, which moved nothing
        np.testing.assert_array_equal(simulated[::2], 1)


def _sensor_trial(n_cars: int) -> tuple[Controller, np.ndarray, World, CarState, np.ndarray]:
    """Four sensor drivers on ``n_cars`` cars of classic (paper scoring): the controller, the
    genomes, the world, the cars and the driver of each car."""
    controller = make_controller("sensor")
    genomes = _population(controller, 4, np.random.default_rng(5))
    world, state = _batch(["classic"], n_cars, "paper", seed=6)
    return controller, genomes, world, state, np.arange(n_cars) % 4


def test_compiled_trial_with_paper_scoring_and_in_two_calls() -> None:
    controller, genomes, world, state, individual = _sensor_trial(12)
    angles, reaches = controller.sensor_spec(genomes)
    a, r = angles[individual], reaches[individual]
    program = controller.program(genomes)
    whole = drive(world, state, program, individual, a, r, 90)
    halves = drive(
        world,
        drive(world, state, program, individual, a, r, 40),
        program,
        individual,
        a,
        r,
        50,
    )
    _assert_same_state(whole, halves)
    _assert_same_state(whole, _stepwise(world, state, program, individual, a, r, 90))
    _assert_same_state(drive(world, state, program, individual, a, r, 0), state)


def test_read_only_or_writable_genes_and_sensors_compile_the_trial_once() -> None:
    # Genes loaded from a driver file are read-only, a fresh population's are writable: the
    # programs hand the kernels one array type, so a second kind does not compile the trial
    # kernel again (about 25 s on first use).
    controller, genomes, world, state, individual = _sensor_trial(8)
    angles, reaches = controller.sensor_spec(genomes)
    results = []
    for writable in (True, False):
        g, a, r, ind = (x.copy() for x in (genomes, angles[individual], reaches[individual],
                                           individual))
        for x in (g, a, r, ind):
            x.setflags(write=writable)
        results.append(drive(world, state, controller.program(g), ind, a, r, 30))
        if writable:
            compiled = len(k.trials_kernel.signatures)
    assert len(k.trials_kernel.signatures) == compiled
    _assert_same_state(*results)


def test_every_program_kind_hands_the_kernels_the_same_array_types() -> None:
    # A network, a sequence and a field fill the fields they do not use with arrays of the
    # types of those they use (read-only, C-contiguous), so numba types every kind's program
    # alike and a second kind compiles nothing more (about a minute a kernel on first use).
    # The types, not the compiled signatures, are compared: earlier tests in this process may
    # have compiled any signature already.
    typed = {}
    for kind in ("sensor", "action-sequence", "force-field", "open-loop"):
        controller = make_controller(kind)
        program = controller.program(_population(controller, 2, np.random.default_rng(1)))
        typed[kind] = [numba.typeof(field) for field in program.fields]
        assert all(not f.flags.writeable for f in program.fields if isinstance(f, np.ndarray))
    assert len({tuple(types) for types in typed.values()}) == 1, typed
    # And the kernels agree: a race and a time trial of each kind, then the same again,
    # compile nothing the first kind did not.
    race_world = make_world(
        tracks.load("grand-prix").compiled, 4, race_id=np.arange(4) // 2,
        params=SimParams(collisions=True),
    )
    worlds = [_batch(["classic"], 4, "gates", seed=2),
              (race_world, reset(race_world, np.random.default_rng(2), slots=np.arange(4) % 2))]
    kernels = (k.trials_kernel, k.races_kernel)
    compiled = None
    for kind in typed:
        controller = make_controller(kind)
        genomes = _population(controller, 2, np.random.default_rng(1))
        angles, reaches = controller.sensor_spec(genomes)
        individual = np.arange(4) % 2
        for world, state in worlds:
            drive(world, state, controller.program(genomes), individual, angles[individual],
                  reaches[individual], 3)
        if compiled is None:
            compiled = [len(kernel.signatures) for kernel in kernels]
        assert [len(kernel.signatures) for kernel in kernels] == compiled, kind


@pytest.mark.parametrize("races", [False, True])
def test_compiled_runs_do_not_depend_on_the_number_of_threads(races) -> None:
    """Time trials (cars over threads) and races (races over threads), batches big enough to
    use every thread: the same states on 1 thread and on all."""
    controller = make_controller("sensor", n_wall_sensors=5, n_opponents=1)
    genomes = _population(controller, 8, np.random.default_rng(7))
    if races:
        n = 60  # 20 races of 3 on grand-prix
        world = make_world(
            tracks.load("grand-prix").compiled,
            n,
            race_id=np.arange(n) // 3,
            params=SimParams(collisions=True),
        )
        state = reset(world, np.random.default_rng(8), slots=np.arange(n) % 3)
    else:
        world, state = _batch(["classic", "narrows"], 40, "gates", seed=8)
    individual = np.arange(world.n_cars) % 8
    angles, reaches = controller.sensor_spec(genomes)
    args = (controller.program(genomes), individual, angles[individual], reaches[individual])
    threads = numba.get_num_threads()
    results = []
    try:
        for count in sorted({1, numba.config.NUMBA_NUM_THREADS}):
            numba.set_num_threads(count)
            results.append(drive(world, state, *args, 100))
            assert numba.get_num_threads() == count  # drive puts the count back
    finally:
        numba.set_num_threads(threads)
    for other in results[1:]:
        _assert_same_state(results[0], other)
    if races:
        assert results[0].car_hits.sum() > 0


def test_network_actions_equal_the_torch_network_on_the_documented_inputs(make_obs) -> None:
    rng = np.random.default_rng(9)
    for kind, options in [
        ("open-loop", {}),
        ("newtonian", {"biases": True}),
        ("sensor", {}),
        ("sensor", {"aim_sensor": False}),
        ("sensor", {"n_wall_sensors": 7, "hidden": 8, "n_opponents": 2}),
    ]:
        controller = make_controller(kind, **options)
        n_opp = controller.params.n_opponents if kind == "sensor" else 0
        n_wall = controller.n_wall_sensors or 3
        obs = make_obs(64, n_wall=n_wall, n_opp=n_opp)
        genomes = rng.normal(0.0, 1.5, (64, controller.genome_size))
        x = torch.from_numpy(controller.inputs(obs))[:, None, :]  # (n, 1, I)
        reference = decode_outputs(controller.mlp.forward(genomes, x))[:, 0]
        got = controller.act(genomes, np.arange(64), obs)
        np.testing.assert_array_equal(got, reference.numpy(), err_msg=kind)
        assert len(set(got.tolist())) > 3


def test_force_field_actions_follow_section_6(make_obs) -> None:
    controller = make_controller("force-field")
    p = controller.params
    rng = np.random.default_rng(10)
    fields = rng.normal(0.0, 3.0, (6, controller.genome_size))
    obs = make_obs(200)
    individual = rng.integers(0, 6, 200)
    got = controller.act(fields, individual, obs)
    ix = np.clip(np.floor(obs.x / p.cell), 0, p.nx - 1).astype(int)
    iy = np.clip(np.floor(obs.y / p.cell), 0, p.ny - 1).astype(int)
    cell = iy * p.nx + ix
    speed_pref = fields[individual, 2 * cell]
    heading_pref = fields[individual, 2 * cell + 1]
    turn = (heading_pref - obs.heading + np.pi) % (2 * np.pi) - np.pi
    expected = np.where(obs.speed < speed_pref, 2, 0) * 3 + np.where(turn > 0, 2, 0)
    np.testing.assert_array_equal(got, expected)


def test_action_sequence_plays_its_table_then_stays_neutral() -> None:
    table = np.array([[0, 1, 2], [8, 7, 6]])
    program = sequence_program(table)

    class Steps:
        speed = np.zeros(4)
        step = np.array([0, 2, 3, 1])

    got = program_actions(program, np.array([0, 0, 1, 1]), Steps())
    assert got.tolist() == [0, 2, 4, 7]


def test_programs_refuse_bad_input(make_obs) -> None:
    with pytest.raises(ValueError, match="sources"):
        mlp_program(np.zeros((2, 40)), 6, 5, np.zeros((5, 2)))
    with pytest.raises(ValueError, match="unknown input source"):
        mlp_program(np.zeros((2, 40)), 2, 5, np.array([[0, 0], [99, 0]]))
    with pytest.raises(ValueError, match=r"0\.\.8"):
        sequence_program(np.array([[0, 9]]))
    with pytest.raises(ValueError, match="genes"):
        field_program(np.zeros((1, 7)), 2, 2, 20.0)
    controller = make_controller("sensor")
    program = controller.program(np.zeros((2, controller.genome_size)))
    with pytest.raises(ValueError, match="individual"):
        program_actions(program, np.array([0, 2]), make_obs(2))
    with pytest.raises(ValueError, match=r"wall must be \(N, 3 or more: the first are the "
                       r"driver's\)"):
        program_actions(program, np.zeros(2, np.int64), make_obs(2, n_wall=2))
    with pytest.raises(ValueError, match="steps"):
        world, state = _batch(["classic"], 2, "gates", seed=0)
        drive(world, state, program, np.zeros(2, np.int64), np.zeros((2, 3)), np.zeros((2, 3)), -1)
    world, state = _batch(["classic"], 2, "gates", seed=0)
    for wrong, shown in ((np.zeros(3, np.int64), r"int64 \(3,\)"),
                         (np.zeros(2, np.int32), r"int32 \(2,\)"), ([0, 0], "list")):
        with pytest.raises(ValueError, match=r"steps_out: expected an int64 array of shape "
                           rf"\(2,\), got {shown}"):
            drive(world, state, program, np.zeros(2, np.int64), np.zeros((2, 3)),
                  np.zeros((2, 3)), 5, steps_out=wrong)


@pytest.mark.parametrize(
    ("kind", "options", "passes"),
    [("sensor", {"n_wall_sensors": 7, "hidden": 8, "n_opponents": 2}, None),
     ("force-field", {}, None), ("force-field", {}, 1)],
)
def test_compiled_races_equal_the_step_loop_bit_for_bit(kind, options, passes) -> None:
    """Races of 4 on grand-prix from the grid, interleaved car order, collisions on, and cars
    alone in their race too: contacts, opponents and scoring as the step loop gives them
    (with one contact pass a step, the races jam, each as it would alone)."""
    controller = make_controller(kind, **options)
    genomes = _population(controller, 6, np.random.default_rng(12))
    n = 26
    race_id = np.arange(n) % 6  # races interleave in the car order
    race_id[-2:] = [40, 41]  # two cars alone
    slot = np.zeros(n, np.int64)
    for r in np.unique(race_id):
        cars = np.flatnonzero(race_id == r)
        slot[cars] = np.arange(cars.size)
    world = make_world(
        tracks.load("grand-prix").compiled,
        n,
        race_id=race_id,
        params=SimParams(collisions=True) if passes is None else SimParams(
            car=CarParams(car_contact_iterations=passes), collisions=True),
    )
    state = reset(world, np.random.default_rng(13), slots=slot)
    individual = np.arange(n) % 6
    angles, reaches = controller.sensor_spec(genomes)
    a, r = angles[individual], reaches[individual]
    program = controller.program(genomes)
    m = controller.params.n_opponents if kind == "sensor" else 0
    fast = drive(world, state, program, individual, a, r, 150)
    slow = _stepwise(world, state, program, individual, a, r, 150, n_opponents=m)
    _assert_same_state(fast, slow)
    assert fast.car_hits.sum() > 0 and fast.wall_hits.sum() > 0
    _assert_same_state(drive(world, state, program, individual, a, r, 0), state)
    simulated = np.zeros(n, np.int64)
    drive(world, state, program, individual, a, r, 20, steps_out=simulated)
    np.testing.assert_array_equal(simulated, 20)  # races skip no step


def test_wider_sensor_programs_read_their_opponent_inputs_as_zero_in_time_trials() -> None:
    params = SensorDriverParams(n_wall_sensors=5, n_opponents=1)
    controller = make_controller("sensor", **dataclasses.asdict(params))
    sources = controller.input_sources()
    assert sources[:, 0].tolist() == (
        [k.SOURCE_ONE, k.SOURCE_SPEED]
        + [k.SOURCE_WALL] * 5
        + [k.SOURCE_AIM]
        + [k.SOURCE_OPPONENT] * 3
    )
    assert sources[2:7, 1].tolist() == [0, 1, 2, 3, 4]


def test_field_read_from_a_known_cell_is_the_bilinear_value_bit_for_bit() -> None:
    """The wall contacts find every outline point's cell and fractions first, then read the
    field there: the same value as reading the point, on and off the grid."""
    world = make_world(
        [tracks.load(n).compiled for n in ("classic", "grand-prix")], track_id=[0, 1]
    )
    h, w = world.sdf_shape
    rng = np.random.default_rng(11)
    for car in range(2):
        base, inv = int(world.car_sdf_base[car]), float(world.car_inv_cell[car])
        size = world.car_size[car]
        for px, py in rng.uniform(-0.1, 1.1, (4000, 2)) * size:
            fx = px * inv + (k.SDF_PAD - 0.5)
            fy = py * inv + (k.SDF_PAD - 0.5)
            ix, iy = k.grid_index(fx, w - 2), k.grid_index(fy, h - 2)
            value = k.bilinear_at(world.sdf, base + iy * w + ix, w, fx - ix, fy - iy)
            assert value == k.sdf_distance_point(world.sdf, base, inv, h, w, px, py)


@pytest.mark.parametrize(("kind", "options"), KINDS)
def test_a_bound_policy_keeps_its_genomes_whatever_the_caller_does_to_them(kind, options):
    """``bind`` builds the policy once: editing the population or the car-to-individual map
    in place afterwards (as an evolution loop reusing its arrays would) changes nothing: the
    program holds copies, not views of the caller's arrays."""
    controller = make_controller(kind, **options)
    rng = np.random.default_rng(2)
    genomes = _population(controller, 3, rng)
    individual = np.array([0, 1, 2, 0, 1, 2])
    world, state = _batch(["classic", "oval"], 3, "gates", seed=5)
    angles, reaches = controller.sensor_spec(genomes)
    obs = observe(world, state, angles[individual], reaches[individual], 2)
    policy = controller.bind(genomes, individual)
    before = policy.act(obs)
    genomes[:] = 0.0
    individual[:] = 1
    np.testing.assert_array_equal(policy.act(obs), before)


def test_an_observation_holds_its_own_pose_arrays() -> None:
    """Editing an observation's x (a policy working in place) leaves the state, and so the
    next step, as they were."""
    world, state = _batch(["classic"], 2, "gates", seed=1)
    obs = observe(world, state, np.zeros((2, 0)), np.zeros((2, 0)))
    x = state.x.copy()
    for name in ("x", "y", "heading", "vx", "vy"):
        getattr(obs, name)[:] += 25.0
    np.testing.assert_array_equal(state.x, x)
    np.testing.assert_array_equal(obs.x, x + 25.0)
