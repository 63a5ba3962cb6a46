"""Warnings about valid tracks that are probably not what their authors meant."""

from __future__ import annotations

import json

import pytest

import tracks

RING = """name: ring
size: [300, 300]
walls:
  boundary: [[0, 0], [300, 0], [300, 300], [0, 300]]
  obstacles:
    - [[80, 80], [220, 80], [220, 220], [80, 220]]
{more}checkpoints: {checkpoints}
checkpoint_radius: {radius}
start:
  - [40, 200, 270]
"""
AROUND = "[[40, 40], [260, 40], [260, 260], [40, 260]]"  # the start faces checkpoint 0
BLOCK = "    - [[0, 150], [80, 150], [80, 155], [0, 155]]\n"  # across the left corridor


def ring(checkpoints: str = AROUND, more: str = "", radius: float = 30) -> tracks.Track:
    return tracks.parse(RING.format(more=more, checkpoints=checkpoints, radius=radius),
                        source="ring.yaml")


@pytest.mark.parametrize("name", tracks.names())
def test_the_bundled_tracks_warn_of_nothing(name):
    assert tracks.lint(tracks.load(name)) == []


def test_a_ring_warns_of_nothing():
    assert tracks.lint(ring()) == []


def test_a_wall_across_the_way_ahead():
    """The race line then reaches checkpoint 0 the other way round, and back."""
    (warning,) = tracks.lint(ring(more=BLOCK))
    assert warning.startswith("checkpoints: the race line from checkpoint 3 to checkpoint 0 "
                              "runs back along itself for ")
    assert warning.endswith("is the way ahead blocked by a wall or a gap too narrow for the "
                            "race line (under 13.5 units), or are the checkpoints out of order?")
    doubled = float(warning.split(" for ")[1].split(" units")[0])
    assert 400 < doubled < 700  # most of the ring's three open sides, there and back


def test_a_gap_too_narrow_for_the_race_line_is_named():
    """A wall across the left corridor that leaves a 12-unit gap (the line needs 13.5): the
    line goes the long way round, and the warning says where the short way is too narrow."""
    narrow = "    - [[12, 150], [80, 150], [80, 155], [12, 155]]\n"
    (warning,) = tracks.lint(ring(more=narrow))
    at = warning.split("shorter through a gap near (")[1].split(")")[0]
    x, y = (float(v) for v in at.split(", "))
    assert 0 <= x <= 14 and 145 <= y <= 160  # the gap: x 0 to 12, y 150 to 155
    assert warning.endswith("too narrow for the race line (under 13.5 units), so the line "
                            "goes the other way round: widen the gap, or are the checkpoints "
                            "out of order?")
    assert ", for the way from checkpoint 3 to checkpoint 0 would be shorter" in warning


def test_checkpoints_out_of_order():
    (warning,) = tracks.lint(ring("[[40, 40], [260, 260], [260, 40], [40, 260]]"))
    assert warning.startswith("checkpoints: the race line from checkpoint ")


def test_a_gate_short_of_the_walls():
    across = "[[40, 40], [[220, 150], [300, 150]], [260, 260], [40, 260]]"
    assert tracks.lint(ring(across)) == []
    stub = "[[40, 40], [[250, 150], [270, 150]], [260, 260], [40, 260]]"
    assert tracks.lint(ring(stub)) == [
        "checkpoints[1][0]: the gate's end (250, 150) stops 30 units short of a wall; a gate "
        "reaches across the track (progress is measured along the race line, so it counts "
        "across the whole width all the same)"
    ]
    slanted = "[[40, 40], [[230, 130], [290, 170]], [260, 260], [40, 260]]"
    assert tracks.lint(ring(slanted)) == []  # 34 degrees off across, from wall to wall


def test_generated_gates_are_named_by_their_number():
    """A centre line's gates are not in its file: a warning names them as its errors do."""
    square = tracks.parse(
        "name: sq\nsize: [400, 400]\ncenterline:\n  points: [[100, 100], [300, 100], "
        "[300, 300], [100, 300]]\n  width: 60\n  smooth: false\ncheckpoints: {count: 12}\n",
        source="sq.yaml")
    warnings = tracks.lint(square)
    assert warnings and all(w.startswith("checkpoints: gate ") for w in warnings)
    assert warnings[-1] == (
        "checkpoints: gate 11 of the generated gates: the gate's end (100, 130) stops 30 units "
        "short of a wall; a gate reaches across the track (progress is measured along the race "
        "line, so it counts across the whole width all the same); the finish is at the line's "
        "first point: list the points from one off the bend")
    assert all(w.endswith("(checkpoints: {count: N}), or list them") for w in warnings[:-1])


def test_a_gate_along_the_way_instead_of_across_it():
    """Named as such, not as a gate whose ends stop short of the walls beside it."""
    along = "[[40, 40], [[250, 100], [250, 200]], [260, 260], [40, 260]]"  # down the corridor
    assert tracks.lint(ring(along)) == [
        "checkpoints[1]: the gate runs along the way, not across it: from wall to wall its "
        "line is 300 units long here, the line across it 80; a gate reaches across the track"
    ]
    finish_along = "[[40, 40], [260, 40], [260, 260], [[40, 120], [40, 150]]]"
    (warning,) = tracks.lint(ring(finish_along))
    assert warning.startswith("checkpoints[3]: the gate runs along the way")


def test_an_aim_point_radius_too_small_to_pass_within():
    (warning,) = tracks.lint(ring(radius=1e-3))
    assert warning.startswith("checkpoint_radius: 0.001 is so small that a car rarely passes")
    assert tracks.lint(ring(radius=5)) == []
    gates = ("[[[150, 0], [150, 80]], [[220, 150], [300, 150]], [[150, 220], [150, 300]], "
             "[[0, 215], [80, 215]]]")
    assert tracks.lint(ring(gates, radius=1e-3)) == []  # no aim points to reach


def test_validate_prints_warnings_and_passes(tmp_path, capsys):
    from tournaments.cli import main

    path = tmp_path / "blocked.yaml"
    path.write_text(RING.format(more=BLOCK, checkpoints=AROUND, radius=30), encoding="utf-8")
    assert main(["tracks", "validate", str(path), "classic"]) == 0
    out, err = capsys.readouterr()
    assert out == f"ok {path}\nok classic\n"
    assert err.startswith(f"{path}: warning: checkpoints: the race line from checkpoint 3")
    assert err.count("\n") == 1
    assert main(["tracks", "validate", "--json", str(path), "classic"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert [len(r["warnings"]) for r in report] == [1, 0]
