"""The reference driver: the car's calibration on classic, and every bundled track drivable."""

from __future__ import annotations

import numpy as np

import tracks
from agents.scripted import PurePursuitDriver
from arena import ScoringParams, SimParams, make_world, reset, step


def _drive(world, state, steps):
    driver = PurePursuitDriver(world)
    for _ in range(steps):
        state = step(world, state, driver.act(state))
    return state


def test_the_reference_driver_does_about_three_laps_of_classic_in_500_steps():
    # The calibration of rules.md: a good driver does about 3 laps (paper fitness 15 to 16;
    # the paper's best evolved driver scored 16.04, its best human 15.97).
    world = make_world(
        tracks.load("classic").compiled, n_cars=21, params=SimParams(scoring=ScoringParams("paper"))
    )
    rng = np.random.default_rng(0)
    fixed = reset(world, rng)
    random = reset(world, rng, start="random")
    fixed, random = _drive(world, fixed, 500), _drive(world, random, 500)
    assert 15.0 <= fixed.progress[0] <= 17.0
    assert np.all(fixed.laps == 3)
    assert 14.5 <= random.progress.mean() <= 17.0
    assert random.progress.min() >= 13.0


def test_every_bundled_track_can_be_driven_round():
    names = tracks.names()
    compiled = [tracks.load(n).compiled for n in names]
    world = make_world(compiled, track_id=np.arange(len(names)), laps=1)
    limit = np.array([c.lap_length for c in compiled]) / 3.0 + 100.0
    state = _drive(world, reset(world, np.random.default_rng(0)), int(limit.max()))
    late = [
        n
        for n, f, s, m in zip(names, state.finished, state.finish_step, limit, strict=True)
        if not f or s > m
    ]
    assert not late, f"no lap in time on {late}"
