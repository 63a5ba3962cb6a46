"""The hand-written baseline follows the batched core: same trajectory, sensors and actions."""

from __future__ import annotations

import math

import numpy as np
import pytest

import tracks
from agents.registry import make_controller
from arena import ScoringParams, SimParams, make_world, observe, reset, step
from tournaments.bench import bench_genomes
from tournaments.naive import Car, NaiveSim, NaiveTrack, drivers_from_genomes, outline

FIELDS = ("x", "y", "heading", "vx", "vy", "omega", "progress", "arc")
#: Float tolerance of the comparison: sums in another order and libm's last bits only.
TOL = 1e-9


def _pair(name: str, mode: str, n: int, seed: int):
    track = tracks.load(name)
    world = make_world(track.compiled, n, params=SimParams(scoring=ScoringParams(mode=mode)))
    state = reset(world, np.random.default_rng(seed), start="random")
    naive_track = NaiveTrack(track.compiled)
    sim = NaiveSim(naive_track, scoring=mode)  # type: ignore[arg-type]
    cars = [Car(naive_track, float(state.x[i]), float(state.y[i]), float(state.heading[i]))
            for i in range(n)]
    return world, state, sim, cars


@pytest.mark.parametrize(
    ("name", "mode"), [("classic", "paper"), ("classic", "gates"), ("twisty", "gates")]
)
def test_same_trajectory_as_the_core_for_the_same_actions(name: str, mode: str) -> None:
    n = 12
    world, state, sim, cars = _pair(name, mode, n, seed=3)
    rng = np.random.default_rng(4)
    np.testing.assert_allclose([c.arc for c in cars], state.arc)
    for k in range(200):
        # Mostly forward, with every steering and some reversing: cars crash into walls.
        actions = rng.choice([6, 7, 8, 7, 8, 6, 3, 5, 0, 4], size=n)
        state = step(world, state, actions)
        for car, a in zip(cars, actions, strict=True):
            sim.step(car, int(a))
        for field in FIELDS:
            got = np.array([getattr(c, field) for c in cars])
            np.testing.assert_allclose(got, getattr(state, field), rtol=0, atol=TOL,
                                       err_msg=f"{field} at step {k + 1}")
        for field in ("checkpoints_passed", "next_checkpoint", "laps", "wall_hits"):
            got = np.array([getattr(c, field) for c in cars])
            np.testing.assert_array_equal(got, getattr(state, field),
                                          err_msg=f"{field} at step {k + 1}")
    assert state.wall_hits.sum() > 3 * n  # the walls' sub-stepped path was exercised
    assert state.progress.max() > 1.0  # and checkpoints were passed


def test_sensors_and_actions_match_the_core() -> None:
    track = tracks.load("classic")
    controller = make_controller("sensor")
    rng = np.random.default_rng(0)
    n = 20
    genomes = bench_genomes(controller, n, rng)  # type: ignore[arg-type]
    angles, reaches = controller.sensor_spec(genomes)
    world = make_world(track.compiled, n, params=SimParams(scoring=ScoringParams(mode="paper")))
    state = reset(world, rng, start="random")
    policy = controller.bind(genomes, np.arange(n))
    naive_track = NaiveTrack(track.compiled)
    sim = NaiveSim(naive_track, scoring="paper")
    drivers = drivers_from_genomes(genomes, 6, 5, angles, reaches)
    walls_seen = mismatched = 0
    for _ in range(150):
        obs = observe(world, state, angles, reaches)
        actions = policy.act(obs)
        for i, driver in enumerate(drivers):
            car = Car(naive_track, float(state.x[i]), float(state.y[i]), float(state.heading[i]))
            car.vx, car.vy = float(state.vx[i]), float(state.vy[i])
            car.next_checkpoint = int(state.next_checkpoint[i])
            x = sim.inputs(car, driver)
            assert x[0] == 1.0 and math.isclose(x[1], obs.speed[i], abs_tol=1e-12)
            assert math.isclose(x[5], obs.aim[i], abs_tol=1e-12)
            # float64 rays against the core's float32 ones: a sample on a cell border may
            # differ; such samples are rare.
            mismatched += int(np.sum(np.array(x[2:5]) != obs.wall[i]))
            walls_seen += int(np.sum(obs.wall[i] > 0))
            if np.array_equal(x[2:5], obs.wall[i]):
                assert sim.act(car, driver) == actions[i]
        state = step(world, state, actions)
    assert walls_seen > 500
    assert mismatched <= 0.002 * 150 * n * 3


def test_wall_sensor_reads_one_over_k() -> None:
    track = tracks.load("classic")
    sim = NaiveSim(NaiveTrack(track.compiled))
    x, y, heading = (float(v) for v in track.compiled.start_poses[0])
    car = Car(sim.track, x, y, heading)
    # Straight ahead with no reach: every point is the car's own cell, drivable.
    assert sim.wall_sensor(car, 0.0, 0.0) == 0.0
    # The first wall along the ray decides: a longer ray through the same wall reads less.
    values = [sim.wall_sensor(car, -math.pi / 2, r) for r in (20.0, 40.0, 80.0, 100.0)]
    assert all(v in {0.0} | {1.0 / k for k in range(1, 12)} for v in values)
    hits = [v for v in values if v > 0]
    assert hits == sorted(hits)


def test_outline_matches_the_cores() -> None:
    from arena.params import CarParams
    from arena.walls import outline as core_outline

    car = CarParams()
    np.testing.assert_allclose(np.array(outline(car)), core_outline(car), atol=1e-12)


def test_a_car_in_a_wall_is_refused() -> None:
    track = tracks.load("classic")
    naive_track = NaiveTrack(track.compiled)
    iy, ix = np.argwhere(track.compiled.wall_mask)[0]
    cell = track.compiled.cell
    with pytest.raises(ValueError, match="inside a wall"):
        Car(naive_track, (ix + 0.5) * cell, (iy + 0.5) * cell, 0.0)
