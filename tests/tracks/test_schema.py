"""Track objects: immutable, comparable, hashable; the error's one-line form."""

from __future__ import annotations

import dataclasses
import pickle
from pathlib import Path

import pytest

import tracks
from tracks import TrackError


def test_track_is_frozen_and_hashable():
    t = tracks.load("classic")
    with pytest.raises(dataclasses.FrozenInstanceError):
        t.name = "other"  # type: ignore[misc]
    assert isinstance(t.checkpoints, tuple) and isinstance(t.start, tuple)
    assert isinstance(t.walls.obstacles, tuple) and isinstance(t.walls.obstacles[0], tuple)
    assert {t: 1}[tracks.parse(t.to_yaml())] == 1


def test_equality_ignores_the_source():
    t = tracks.load("classic")
    again = tracks.parse(t.to_yaml(), source="elsewhere.yaml")
    assert again.source == "elsewhere.yaml" and t.source != again.source
    assert again == t
    assert dataclasses.replace(t, laps=5) != t


def test_compiled_is_cached_and_read_only():
    t = tracks.load("twisty")
    assert t.compiled is t.compiled
    assert not t.compiled.sdf.flags.writeable


def test_compiled_is_rebuilt_after_replace():
    t = tracks.load("classic")
    other = dataclasses.replace(t, checkpoint_radius=20.0)
    assert other.compiled is not t.compiled
    assert other.compiled.checkpoint_radius == 20.0
    assert other.lap_length == pytest.approx(t.lap_length)


def test_track_error_message_is_one_line():
    e = TrackError("a.yaml", "walls.obstacles[1][3]", "expected a number,\n got text")
    assert str(e) == "a.yaml: walls.obstacles[1][3]: expected a number, got text"
    assert (e.file, e.field, e.reason) == (
        "a.yaml",
        "walls.obstacles[1][3]",
        "expected a number, got text",
    )
    assert str(TrackError("a.yaml", "", "no such file")) == "a.yaml: no such file"
    assert isinstance(e, ValueError)
    assert str(pickle.loads(pickle.dumps(e))) == str(e)


def test_style_and_kinds_of_checkpoint():
    t = tracks.load("slalom")
    assert t.style == "walls"
    gate = t.checkpoints[0]
    assert gate.is_gate and gate.center == (180.0, 60.0)
    assert gate.as_compile_input() == ((180.0, 0.0), (180.0, 120.0))
    aim = tracks.load("classic").checkpoints[0]
    assert not aim.is_gate and aim.center == aim.point == aim.as_compile_input() == (50.0, 250.0)
    assert tracks.load("oval").style == "centerline"


def test_every_file_error_names_file_field_and_reason_and_pickles() -> None:
    """Track, tournament, driver and replay file errors share one form, and a worker process
    can send one back (pickling rebuilds it from its file, field and reason)."""
    from agents.files import DriverFileError
    from arena.replay import ReplayError
    from tournaments.config import ConfigError

    for cls in (TrackError, ConfigError, DriverFileError, ReplayError):
        err = cls(Path("a\x00b.yaml"), "laps", "must be\n  a whole number")
        assert str(err) == "a\\x00b.yaml: laps: must be a whole number"
        again = pickle.loads(pickle.dumps(err))
        assert type(again) is cls and str(again) == str(err) and again.field == "laps"
        assert str(cls("f.json", "", "not JSON")) == "f.json: not JSON"
