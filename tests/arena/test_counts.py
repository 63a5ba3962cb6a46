"""Counts given to the core's entry points: integers, never silently truncated."""

from __future__ import annotations

import re

import numpy as np
import pytest

import tracks
from agents.registry import make_controller
from arena import make_world, observe, reset
from arena.params import whole_number
from arena.programs import drive, program_actions
from tournaments.evaluate import evaluate


def test_whole_number_takes_integers_and_refuses_the_rest() -> None:
    assert whole_number(3, "n") == 3
    assert type(whole_number(np.int32(3), "n")) is int
    for bad in (2.0, 2.5, True, "3", None, np.float64(1.0)):
        message = "^n: must be an integer >= 0, got " + re.escape(repr(bad)) + "$"
        with pytest.raises(ValueError, match=message):
            whole_number(bad, "n")
    with pytest.raises(ValueError, match=r"^n: must be an integer >= 1, got 0$"):
        whole_number(0, "n", 1)


@pytest.fixture(scope="module")
def trial() -> tuple:
    world = make_world([tracks.load("classic")], n_cars=2)
    state = reset(world, np.random.default_rng(0))
    controller = make_controller("sensor")
    genomes = controller.initial_population(1, np.random.default_rng(1))
    return world, state, controller, genomes


def test_observe_refuses_a_fractional_negative_or_huge_opponent_count(trial) -> None:
    world, state, _, _ = trial
    angles = np.zeros((2, 1))
    reaches = np.full((2, 1), 50.0)
    for bad in (-1, 1.5, 33, 2**63):
        with pytest.raises(ValueError, match=r"^n_opponents: must be an integer in 0\.\.32, got "):
            observe(world, state, angles, reaches, n_opponents=bad)
    assert observe(world, state, angles, reaches, n_opponents=np.int64(2)).opponents.shape \
        == (2, 2, 3)


def test_drive_refuses_fractional_steps(trial) -> None:
    world, state, controller, genomes = trial
    program = controller.program(genomes)
    angles, reaches = controller.sensor_spec(genomes)
    ind = np.zeros(2, np.int64)
    with pytest.raises(ValueError, match=r"^drive: steps: must be an integer >= 0, got 2\.5$"):
        drive(world, state, program, ind, angles[ind], reaches[ind], 2.5)


@pytest.mark.parametrize(("options", "message"), [
    ({"trials": 1.5}, r"^trials: must be an integer >= 1, got 1\.5$"),
    ({"trials": 0}, r"^trials: must be an integer >= 1, got 0$"),
    ({"steps": 10.0}, r"^steps: must be an integer >= 0, got 10\.0$"),
])
def test_evaluate_refuses_fractional_counts(trial, options, message) -> None:
    _, _, controller, genomes = trial
    with pytest.raises(ValueError, match=message):
        evaluate(controller, genomes, ["classic"], rng=np.random.default_rng(0), **options)


def test_program_actions_refuse_a_nan_observation(trial) -> None:
    world, state, controller, genomes = trial
    angles, reaches = controller.sensor_spec(genomes)
    ind = np.zeros(2, np.int64)
    obs = observe(world, state, angles[ind], reaches[ind])
    program = controller.program(genomes)
    assert program_actions(program, ind, obs).shape == (2,)
    wall = obs.wall.copy()
    wall[1, 0] = np.nan
    import dataclasses

    with pytest.raises(ValueError, match=r"^observation: wall holds a NaN or infinite value$"):
        program_actions(program, ind, dataclasses.replace(obs, wall=wall))
    with pytest.raises(ValueError, match=r"^observation: speed holds a NaN or infinite value$"):
        controller.act(genomes, ind, dataclasses.replace(obs, speed=np.array([0.0, np.inf])))
