"""Fixtures of the arena tests: classic and an empty box, compiled once per session, and a
recorded race."""

from __future__ import annotations

import numpy as np
import pytest
from arena_support import classic_area, classic_track, open_area, open_track

import tracks
from arena.replay import ReplayRecorder


@pytest.fixture(scope="session")
def classic():
    return classic_track()


@pytest.fixture(scope="session")
def classic_drivable():
    return classic_area()


@pytest.fixture(scope="session")
def open_box():
    return open_track()


@pytest.fixture(scope="session")
def open_drivable():
    return open_area()


@pytest.fixture(scope="session")
def recorded() -> tuple[ReplayRecorder, list]:
    """A 60-step race of two scripted drivers on classic: its recorder and every state."""
    from tournaments.race import Race, run_race

    track = tracks.load("classic")
    race = Race(track, ["scripted", "scripted"], ["a", "b"], steps=60,
                rng=np.random.default_rng(0))
    rec = ReplayRecorder(track, race.names, race.laps, meta={"seed": 0})
    states: list = []

    def on_step(r: Race) -> None:
        rec.add(r.state, r.ranks())
        states.append(r.state)

    run_race(race, on_step)
    return rec, states
