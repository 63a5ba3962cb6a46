"""States the kernels cannot read are refused by name before any kernel runs: another world's
cars, fields of other lengths, values that are not finite, checkpoints the track lacks; and a
race is on one track."""

from __future__ import annotations

import numpy as np
import pytest

import tracks
from agents.registry import make_controller
from arena import SimParams, make_world, reset, step
from arena.programs import drive
from arena.sensors import observe


@pytest.fixture(scope="module")
def world():
    return make_world(tracks.load("classic").compiled, 6)


def _drive(world, state):
    controller = make_controller("sensor")
    genomes = controller.initial_population(1, np.random.default_rng(0))
    angles, reaches = controller.sensor_spec(genomes)
    rows = np.zeros(state.n_cars, np.int64)
    return drive(world, state, controller.program(genomes), rows, angles[rows], reaches[rows], 3)


def _observe(world, state):
    return observe(world, state, np.zeros((state.n_cars, 0)), np.zeros((state.n_cars, 0)))


def _step(world, state):
    return step(world, state, np.full(state.n_cars, 7))


ENTRIES = [_step, _observe, _drive]


@pytest.mark.parametrize("entry", ENTRIES)
def test_a_state_of_another_world_is_refused(world, entry):
    other = make_world(tracks.load("classic").compiled, 40)
    state = reset(other, np.random.default_rng(0))
    with pytest.raises(ValueError, match=r"^state: 40 cars, but the world has 6"):
        entry(world, state)  # the kernels would read and write past the world's arrays


@pytest.mark.parametrize("entry", ENTRIES)
@pytest.mark.parametrize(("change", "message"), [
    ({"vx": np.array([0.0, np.inf, 0, 0, 0, 0])}, r"^state\.vx\[1\]: inf is not a finite number"),
    ({"heading": np.array([0.0, 0, 0, 0, 0, np.nan])}, r"^state\.heading\[5\]: nan is not"),
    ({"next_checkpoint": np.array([0, 0, 5, 0, 0, 0])},
     r"^state\.next_checkpoint\[2\]: 5 is not a checkpoint of track 'classic' \(0\.\.4\)"),
    ({"next_checkpoint": np.array([0, 0, 0, -1, 0, 0])}, r"^state\.next_checkpoint\[3\]: -1"),
])
def test_values_the_kernels_cannot_read_are_named(world, entry, change, message):
    state = reset(world, np.random.default_rng(0)).replace(**change)
    with pytest.raises(ValueError, match=message):
        entry(world, state)


def test_a_state_whose_fields_differ_in_length_is_refused_where_it_is_made(world):
    state = reset(world, np.random.default_rng(0))
    with pytest.raises(ValueError, match=r"^state\.vx: expected shape \(6,\) as state\.x, "
                                         r"got \(2,\)$"):
        state.replace(vx=np.zeros(2))
    with pytest.raises(ValueError, match=r"^state\.laps: expected shape \(6,\)"):
        state.replace(laps=np.zeros((6, 1), np.int64))
    assert state.select(np.arange(2)).n_cars == 2  # a subset is a state of its own


def test_a_good_state_passes_and_steps_as_before(world):
    state = reset(world, np.random.default_rng(0))
    moved = _step(world, state)
    assert np.all(moved.x != state.x) or np.all(moved.y != state.y)
    assert _step(world, state.replace(vx=state.vx.copy())).x.tolist() == moved.x.tolist()


def test_a_race_is_on_one_track():
    pair = [tracks.load(n).compiled for n in ("classic", "classic-reverse")]
    with pytest.raises(ValueError, match=r"^race_id, track_id: race 0 has cars on track 0 "
                                         r"\('classic'\) and on track 1 \('classic-reverse'\)"):
        make_world(pair, track_id=[0, 1], race_id=[0, 0], params=SimParams(collisions=True))
    w = make_world(pair, track_id=[0, 1, 1], race_id=[0, 1, 1], params=SimParams(collisions=True))
    assert w.pairs.tolist() == [[1, 2]]


def test_a_loaded_track_stands_for_its_compiled_one_and_other_things_are_named():
    classic = tracks.load("classic")
    loaded = make_world([classic, tracks.load("oval")], track_id=[0, 1, 1])
    compiled = make_world([classic.compiled, tracks.load("oval").compiled], track_id=[0, 1, 1])
    assert [t.name for t in loaded.tracks] == ["classic", "oval"]
    a = reset(loaded, np.random.default_rng(1), start="random")
    b = reset(compiled, np.random.default_rng(1), start="random")
    assert _step(loaded, a).x.tolist() == _step(compiled, b).x.tolist()
    with pytest.raises(ValueError, match=r"^tracks: a track \(tracks\.load\(name\), or its "
                                         r"\.compiled\), got str 'classic'$"):
        make_world("classic", 2)
    with pytest.raises(ValueError, match=r"^tracks\[1\]: a track .*got str 'oval'$"):
        make_world([classic, "oval"], track_id=[0, 1])
    from arena.params import CarParams

    with pytest.raises(ValueError, match=r"^params: a SimParams .*got CarParams$"):
        make_world(classic, 2, params=CarParams())  # type: ignore[arg-type]


@pytest.mark.parametrize("rng", [0, None])
def test_random_starts_need_a_generator(world, rng):
    with pytest.raises(ValueError, match=r"^rng: a numpy Generator \(np\.random\.default_rng"):
        reset(world, rng, start="random")
    assert reset(world, rng).n_cars == 6  # fixed starts draw nothing
