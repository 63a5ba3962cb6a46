"""Fitness evaluation on the batched core: batching, reference loops, starts, tasks."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import tracks
from agents import make_controller
from agents.base import Controller
from arena import make_world, observe, reset, step
from tournaments.bench import bench_genomes
from tournaments.evaluate import (
    EvalTask,
    SerialEvaluator,
    evaluate,
    run_task,
    sim_params,
    trace,
)
from tracks.seeds import seeded_rng

CLASSIC = tracks.load("classic")
OVAL = tracks.load("oval")


def _population(c: Controller, n: int, seed: int, scale: float = 0.6) -> np.ndarray:
    rng = np.random.default_rng(seed)
    g = c.initial_population(n, rng) + rng.normal(0.0, scale, (n, c.genome_size))
    return c.clip(g)


@pytest.mark.parametrize(("start", "trials"), [("fixed", 1), ("random", 2)])
def test_batch_of_n_equals_n_batches_of_one(start: str, trials: int) -> None:
    c = make_controller("sensor")
    genomes = _population(c, 4, seed=1)
    kwargs = {"trials": trials, "start": start, "steps": 60, "scoring": "paper"}
    batch = evaluate(c, genomes, [CLASSIC], rng=np.random.default_rng(5), **kwargs)
    ones = []
    for i in range(4):
        one = evaluate(c, genomes[i : i + 1], [CLASSIC], rng=np.random.default_rng(5), **kwargs)
        np.testing.assert_array_equal(one.per_trial[0], batch.per_trial[i])
        ones.append(one.car_steps)
    assert batch.fitness.shape == (4,) and batch.per_trial.shape == (4, trials, 1)
    # Cars at rest stop early (tests/agents/test_programs.py counts them against the step
    # loop); a car's count is its own, whatever the batch.
    assert batch.car_steps == sum(ones) <= 4 * trials * 60
    assert np.any(batch.fitness > 0.0)


def test_deterministic_and_seeded() -> None:
    c = make_controller("sensor")
    genomes = _population(c, 3, seed=2)
    kwargs = {"trials": 3, "start": "random", "steps": 50}
    a = evaluate(c, genomes, [CLASSIC], rng=np.random.default_rng(0), **kwargs)
    b = evaluate(c, genomes, [CLASSIC], rng=np.random.default_rng(0), **kwargs)
    other = evaluate(c, genomes, [CLASSIC], rng=np.random.default_rng(1), **kwargs)
    np.testing.assert_array_equal(a.per_trial, b.per_trial)
    assert not np.array_equal(a.per_trial, other.per_trial)
    np.testing.assert_allclose(a.fitness, a.per_trial.mean(axis=(1, 2)))


def _reference_sensor_loop(c: Controller, genome: np.ndarray, steps: int) -> float:
    """One car, driven by a numpy re-implementation of the sensor network (section 3 and 8.1)."""
    h, i = 5, 6
    w1 = genome[: h * i].reshape(h, i)
    w2 = genome[h * i : h * i + 2 * h].reshape(2, h)
    angles = genome[h * i + 2 * h : h * i + 2 * h + 3] * np.pi / 2
    reaches = genome[h * i + 2 * h + 3 :] * 100.0
    world = make_world(CLASSIC.compiled, 1, params=sim_params("paper"))
    state = reset(world, np.random.default_rng(0))
    for _ in range(steps):
        obs = observe(world, state, angles[None], reaches[None])
        x = np.concatenate([[1.0, obs.speed[0]], obs.wall[0], [obs.aim[0]]])
        out = np.tanh(w2 @ np.tanh(w1 @ x))
        drive = 0 if out[0] < -0.3 else (2 if out[0] > 0.3 else 1)
        steer = 0 if out[1] < -0.3 else (2 if out[1] > 0.3 else 1)
        state = step(world, state, np.array([drive * 3 + steer]))
    return float(state.progress[0])


def _hand_made_genome(c: Controller) -> np.ndarray:
    """A sensor driver written by hand: forward, towards the aim point, slower near walls."""
    genome = np.zeros(c.genome_size)
    w1 = np.zeros((5, 6))
    w1[0, 0] = 1.0  # hidden 0 = tanh(1): constant
    w1[1, 5] = 2.0  # hidden 1 follows the aim sensor
    w1[2, 3] = -1.5  # hidden 2 looks at the middle wall sensor
    w2 = np.zeros((2, 5))
    w2[0, 0], w2[0, 2] = 1.0, 0.8  # drive forward, slower near a wall ahead
    w2[1, 1] = 3.0  # steer towards the aim point
    genome[:30], genome[30:40] = w1.ravel(), w2.ravel()
    genome[40:43] = [-0.4, 0.0, 0.4]
    genome[43:] = [0.5, 0.8, 0.5]
    return genome


def test_hand_made_genome_matches_a_manual_loop() -> None:
    c = make_controller("sensor")
    genome = _hand_made_genome(c)
    result = evaluate(
        c, genome[None], [CLASSIC], steps=150, scoring="paper", rng=np.random.default_rng(0)
    )
    expected = _reference_sensor_loop(c, genome, 150)
    assert result.fitness[0] == expected
    assert expected > 1.5  # the hand-made driver really drives


def test_action_sequence_forward_is_a_straight_run() -> None:
    c = make_controller("action-sequence", length=28, max_changes=10)
    genome = np.full((1, 28), 7.0)  # forward, straight, from (50, 150) heading down the screen
    t = trace(c, genome[0], CLASSIC, steps=28, scoring="paper", rng=np.random.default_rng(0))
    assert t.xy.shape == (29, 1, 2)
    np.testing.assert_allclose(t.xy[:, 0, 0], 50.0, atol=1e-9)
    assert np.all(np.diff(t.xy[:, 0, 1]) > 0.0)
    # It reaches the first aim point (50, 250) on the way down; from (50, 265) the second one
    # (200, 250) is farther than from the first, so no fraction of the next leg counts yet.
    assert t.xy[-1, 0, 1] > 250.0 and t.progress[0] == 1.0
    f = evaluate(c, genome, [CLASSIC], steps=28, scoring="paper", rng=np.random.default_rng(0))
    assert f.fitness[0] == t.progress[0]


def test_tracks_do_not_interact_and_laps_normalise() -> None:
    c = make_controller("newtonian")
    genomes = _population(c, 3, seed=4)
    both = evaluate(
        c, genomes, [CLASSIC, OVAL], steps=80, scoring="gates", rng=np.random.default_rng(0)
    )
    for t, track in enumerate((CLASSIC, OVAL)):
        alone = evaluate(
            c, genomes, [track], steps=80, scoring="gates", rng=np.random.default_rng(0)
        )
        np.testing.assert_array_equal(both.per_track[:, t], alone.fitness)
        n_checkpoints = len(track.compiled.aim_points)
        np.testing.assert_allclose(both.per_track_laps[:, t], alone.fitness / n_checkpoints)
    np.testing.assert_allclose(both.fitness, both.per_track.mean(axis=1))
    np.testing.assert_allclose(both.laps, both.per_track_laps.mean(axis=1))


def test_random_starts_lie_in_the_tracks_ranges_and_are_shared() -> None:
    c = make_controller("sensor")
    genome = _hand_made_genome(c)
    t = trace(c, genome, CLASSIC, trials=50, start="random", steps=1, rng=np.random.default_rng(9))
    x0, y0, h0 = t.xy[0, :, 0], t.xy[0, :, 1], np.degrees(t.heading[0])
    assert np.all((x0 >= 40) & (x0 <= 60)) and np.all((y0 >= 120) & (y0 <= 180))
    assert np.all((h0 >= 60) & (h0 <= 120))
    assert np.ptp(x0) > 10 and np.ptp(h0) > 30  # really spread over the ranges
    # Every individual of a batch faces the same starts: identical genomes, identical trials.
    f = evaluate(
        c,
        np.stack([genome, genome]),
        [CLASSIC],
        trials=3,
        start="random",
        steps=40,
        rng=np.random.default_rng(2),
    )
    np.testing.assert_array_equal(f.per_trial[0], f.per_trial[1])
    assert np.unique(f.per_trial[0]).size > 1


def test_tasks_run_as_direct_calls() -> None:
    c = make_controller("sensor", wall_sensors=False)
    genomes = _population(c, 3, seed=6)
    task = EvalTask(
        kind="sensor",
        options={"wall_sensors": False},
        genomes=genomes,
        tracks=("classic",),
        seed=(7, 1, 3),
        trials=2,
        start="random",
        steps=40,
    )
    [via_backend] = SerialEvaluator().evaluate([task])
    direct = evaluate(
        c, genomes, [CLASSIC], trials=2, start="random", steps=40, rng=seeded_rng((7, 1, 3))
    )
    np.testing.assert_array_equal(via_backend.per_trial, direct.per_trial)
    np.testing.assert_array_equal(run_task(task).fitness, direct.fitness)


def test_bad_arguments() -> None:
    c = make_controller("sensor")
    rng = np.random.default_rng(0)
    with pytest.raises(ValueError, match="genomes must have shape"):
        evaluate(c, np.zeros((2, 3)), [CLASSIC], rng=rng)
    with pytest.raises(ValueError, match="trials"):
        evaluate(c, np.zeros((2, c.genome_size)), [CLASSIC], trials=0, rng=rng)
    with pytest.raises(ValueError, match="start"):
        evaluate(c, np.zeros((2, c.genome_size)), [CLASSIC], start="moving", rng=rng)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="track"):
        evaluate(c, np.zeros((2, c.genome_size)), [], rng=rng)
    with pytest.raises(ValueError, match=r"^rng: a numpy Generator .* for random starts, got "
                                         r"NoneType$"):
        evaluate(c, np.zeros((2, c.genome_size)), [CLASSIC], start="random",
                 rng=None)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"^device must be 'cpu' or 'cuda', not 'gpu'$"):
        evaluate(c, np.zeros((2, c.genome_size)), [CLASSIC], device="gpu", rng=rng)  # type: ignore[arg-type]
    nan = np.zeros((3, c.genome_size))
    nan[2, 5] = np.nan
    with pytest.raises(ValueError, match=r"^sensor: genome row 2 holds a NaN or infinite gene$"):
        evaluate(c, nan, [CLASSIC], rng=rng)


@pytest.mark.parametrize(("track", "scoring"), [(CLASSIC, "paper"), (OVAL, "gates")])
def test_scoring_defaults_to_paper_on_classic_alone_and_gates_elsewhere(track, scoring) -> None:
    c = make_controller("sensor")
    genomes = _population(c, 6, seed=3)
    kwargs = dict(steps=120, rng=np.random.default_rng(0))
    chosen = evaluate(c, genomes, [track], scoring=scoring, **kwargs).fitness
    other = evaluate(c, genomes, [track], scoring="gates" if scoring == "paper" else "paper",
                     **kwargs).fitness
    assert not np.array_equal(chosen, other)  # the two scorings tell these drivers apart
    np.testing.assert_array_equal(evaluate(c, genomes, [track], **kwargs).fitness, chosen)
    np.testing.assert_array_equal(evaluate(c, genomes, [CLASSIC, track], **kwargs).fitness,
                                  evaluate(c, genomes, [CLASSIC, track], scoring="gates",
                                           **kwargs).fitness)
    shown = trace(c, genomes[0], track, **kwargs).progress
    np.testing.assert_array_equal(shown, trace(c, genomes[0], track, scoring=scoring,
                                               **kwargs).progress)
    task = EvalTask(kind="sensor", options={}, genomes=genomes, tracks=(track.name,), seed=(0,),
                    steps=120)
    np.testing.assert_array_equal(run_task(task).fitness,
                                  run_task(dataclasses.replace(task, scoring=scoring)).fitness)


def test_tracks_may_be_given_by_name_and_anything_else_is_named() -> None:
    controller = make_controller("sensor")
    genomes = bench_genomes(controller, 4, np.random.default_rng(0))
    by_name = evaluate(controller, genomes, ["classic", "oval"], trials=2, start="random",
                       steps=120, rng=np.random.default_rng(3))
    loaded = evaluate(controller, genomes, [tracks.load("classic"), tracks.load("oval")],
                      trials=2, start="random", steps=120, rng=np.random.default_rng(3))
    assert by_name.per_trial.tolist() == loaded.per_trial.tolist()
    assert by_name.fitness.max() > 0  # drivers that drive: the comparison means something
    with pytest.raises(ValueError, match=r"^tracks: a list of tracks or names, got the single "
                                         r"'classic'; give \['classic'\]$"):
        evaluate(controller, genomes, "classic", rng=np.random.default_rng(0))  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"^tracks\[1\]: a track \(tracks\.load\(name\)\) or "
                                         r"its name, got CompiledTrack$"):
        evaluate(controller, genomes, [tracks.load("classic"), tracks.load("oval").compiled],
                 rng=np.random.default_rng(0))  # type: ignore[list-item]
