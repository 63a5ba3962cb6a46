"""Every check of the loader: a failing example each, naming the file, the field and the reason
in one line."""

from __future__ import annotations

import copy
import json
import math
import os
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from track_docs import LINE_DOC, WAIST, WALLS_DOC, doc, text

import tracks
from tracks import TrackError


def error_of(document: Any, source: str = "t.yaml") -> TrackError:
    raw = document if isinstance(document, str) else text(document)
    with pytest.raises(TrackError) as info:
        tracks.parse(raw, source=source)
    e = info.value
    message = str(e)
    assert "\n" not in message
    assert message.startswith(f"{source}: ")
    assert message == ": ".join(p for p in (e.file, e.field, e.reason) if p)
    return e


def walls(**changes: Any) -> dict[str, Any]:
    d = copy.deepcopy(WALLS_DOC)
    d["walls"].update(changes)
    return d


def line(**changes: Any) -> dict[str, Any]:
    d = copy.deepcopy(LINE_DOC)
    d["centerline"].update(changes)
    return d


def test_valid_examples_parse():
    assert tracks.parse(text(WALLS_DOC)).style == "walls"
    t = tracks.parse(text(LINE_DOC))
    assert t.style == "centerline"
    assert len(t.checkpoints) == 12 and len(t.start) == 8


# (document, field path that must be named, words the reason must contain)
CASES: list[tuple[str, Any, str, str]] = [
    ("yaml syntax", "name: box\nsize: [400, 300\n", "line 3", "expected ','"),
    ("yaml bad indent", "name: box\n size: 3\n", "line 2", "mapping values"),
    ("yaml key indented too far", "name: box\nwalls:\n  boundary: []\n   obstacles: []\n",
     "line 4", "expected <block end>, but found '<block mapping start>' (check the indentation "
     "of lines 3 and 4)"),
    ("yaml item indented too little, after a comment",
     "checkpoints:\n  - [1, 2]\n  # the next one\n\n - [3, 4]\n", "line 5",
     "(check the indentation of lines 2 and 5)"),
    ("duplicate key", "name: a\nname: b\n", "line 2", "appears twice"),
    ("two documents", "name: a\n---\nname: b\n", "line 2", "a second YAML document starts"),
    ("null key", "name: a\n~: 2\n", "null", "unknown key"),
    ("empty file", "", "", "empty"),
    ("not a mapping", "- 1\n- 2\n", "", "a track file is a mapping (key: value lines), got a list"),
    ("missing name", doc(WALLS_DOC, name=...), "name", "missing"),
    ("bare number as name", doc(WALLS_DOC, name=2024), "name",
     'got the number 2024; put text that YAML reads as a value in quotes, such as "2024"'),
    ("missing size", doc(WALLS_DOC, size=...), "size", "missing"),
    ("missing geometry", doc(WALLS_DOC, walls=...), "", "exactly one of 'walls' or 'centerline'"),
    ("both geometries", doc(WALLS_DOC, centerline=LINE_DOC["centerline"]), "walls", "not both"),
    ("walls need checkpoints", doc(WALLS_DOC, checkpoints=...), "checkpoints", "missing"),
    ("walls need start", doc(WALLS_DOC, start=...), "start", "missing"),
    ("unknown key", doc(WALLS_DOC, sise=[1, 2]), "sise", "did you mean 'size'"),
    ("unknown far key", doc(WALLS_DOC, colour="red"), "colour", "unknown key"),
    ("unknown nested key", walls(obstacels=[]), "walls.obstacels", "did you mean 'obstacles'"),
    ("unknown line key", line(widht=3), "centerline.widht", "did you mean 'width'"),
    ("key in capitals", doc(WALLS_DOC, NAME="box"), "NAME", "did you mean 'name'"),
    ("nested key in capitals", doc(WALLS_DOC, randomize={"X": [0, 1]}), "randomize.X",
     "did you mean 'x'"),
    ("unknown randomize key", doc(WALLS_DOC, randomize={"z": [0, 1]}), "randomize.z", "unknown"),
    ("format 2", doc(WALLS_DOC, format=2), "format", "format 2"),
    ("format text", doc(WALLS_DOC, format="1"), "format", "expected the whole number 1"),
    ("bad name", doc(WALLS_DOC, name="My Track"), "name", "not a track name"),
    ("name not text", doc(WALLS_DOC, name=12), "name", "expected text"),
    ("two-line description", doc(WALLS_DOC, description="a\nb"), "description", "one line"),
    ("size text", doc(WALLS_DOC, size="big"), "size", "expected [width, height]"),
    (
        "size length",
        doc(WALLS_DOC, size=[400]),
        "size",
        "expected [width, height] (2 numbers), got 1",
    ),
    ("size bool", doc(WALLS_DOC, size=[True, 300]), "size[0]", "expected a number, got true"),
    ("size null", doc(WALLS_DOC, size=[400, None]), "size[1]", "got nothing"),
    ("size zero", doc(WALLS_DOC, size=[0, 300]), "size[0]", "greater than 0"),
    ("size huge", doc(WALLS_DOC, size=[5000, 300]), "size[0]", "larger than the limit"),
    ("size nan", "name: a\nsize: [.nan, 300]\n", "size[0]", "finite"),
    ("size inf", "name: a\nsize: [400, -.inf]\n", "size[1]", "finite"),
    ("number as text", doc(WALLS_DOC, size=["400", 300]), "size[0]", 'got the text "400"'),
    (
        "point length",
        walls(
            obstacles=[
                WALLS_DOC["walls"]["obstacles"][0],
                [[195, 0], [205, 0], [205, 40], [195, 40, 7]],
            ]
        ),
        "walls.obstacles[1][3]",
        "expected 2 numbers, got 3",
    ),
    (
        "point not a list",
        walls(boundary=[[0, 0], 5, [400, 300]]),
        "walls.boundary[1]",
        "expected a point [x, y]",
    ),
    (
        "point coordinate",
        walls(boundary=[[0, 0], [400, "x"], [400, 300]]),
        "walls.boundary[1][1]",
        "expected a number",
    ),
    (
        "polygon too short",
        walls(boundary=[[0, 0], [400, 0]]),
        "walls.boundary",
        "at least 3 points, got 2",
    ),
    ("obstacles not a list", walls(obstacles={"a": 1}), "walls.obstacles", "expected a list"),
    (
        "polygon crosses itself",
        walls(obstacles=[[[100, 100], [300, 200], [300, 100], [100, 200]]]),
        "walls.obstacles[0]",
        "crosses itself near (200, 150)",
    ),
    (
        "polygon repeats a point",
        walls(obstacles=[[[100, 100], [100, 100], [300, 100], [300, 200]]]),
        "walls.obstacles[0]",
        "the same point",
    ),
    (
        "polygon repeats its first point at the end",
        walls(obstacles=[[[100, 100], [300, 100], [300, 200], [100, 200], [100, 100]]]),
        "walls.obstacles[0]",
        "points 4 and 0 are the same point (100, 100); a polygon closes itself, so leave the "
        "last point out",
    ),
    (
        "polygon flat",
        walls(obstacles=[[[100, 100], [200, 100], [300, 100]]]),
        "walls.obstacles[0]",
        "no area",
    ),
    (
        "boundary outside size",
        walls(boundary=[[0, 0], [400, 0], [450, 300], [0, 300]]),
        "walls.boundary[2]",
        "outside the size area [0, 400] x [0, 300]",
    ),
    (
        "obstacle outside boundary",
        walls(
            boundary=[[0, 0], [400, 0], [400, 300], [0, 300]],
            obstacles=[[[390, 100], [420, 100], [400, 120]]],
        ),
        "walls.obstacles[0]",
        "outside the size area",
    ),
    (
        "obstacle crossing the boundary",
        walls(
            boundary=[[0, 0], [400, 0], [400, 200], [0, 300]],
            obstacles=[[[300, 200], [350, 200], [350, 260], [300, 260]]],
        ),
        "walls.obstacles[0][2]",
        "not inside walls.boundary",
    ),
    (
        "obstacles fill the area",
        walls(obstacles=[[[0, 0], [400, 0], [400, 300], [0, 300]]]),
        "walls.obstacles",
        "nothing to drive on",
    ),
    (
        "line too short",
        line(points=[[100, 100], [200, 100], [200, 200]]),
        "centerline.points",
        "at least 4 points, got 3",
    ),
    (
        "width missing",
        {
            "name": "a",
            "size": [400, 300],
            "centerline": {"points": LINE_DOC["centerline"]["points"]},
        },
        "centerline.width",
        "missing",
    ),
    ("width negative", line(width=-5), "centerline.width", "greater than 0, got -5"),
    ("width text", line(width="wide"), "centerline.width", "a number or a list"),
    ("widths count", line(width=[50, 50]), "centerline.width", "one width per point (8), got 2"),
    (
        "width zero",
        line(width=[50, 50, 0, 50, 50, 50, 50, 50]),
        "centerline.width[2]",
        "greater than 0",
    ),
    ("smooth not bool", line(smooth="yes please"), "centerline.smooth", "true or false"),
    (
        "line repeats a point",
        line(points=[[200, 250], [200, 250], [340, 150], [200, 50], [60, 150]]),
        "centerline.points[1]",
        "same point as point 0",
    ),
    (
        "line point outside",
        line(points=[[200, 250], [420, 150], [200, 50], [60, 150]]),
        "centerline.points[1]",
        "outside the size area",
    ),
    (
        "track leaves the area",
        line(points=[[200, 280], *LINE_DOC["centerline"]["points"][1:]]),
        "centerline.points[0]",
        "edge near (200, 305) lies outside the size area",
    ),
    (
        "track too wide for a corner",
        line(width=130),
        "centerline.points[1]",
        "overlaps itself here: a corner tighter than half the track width (65), so its inner edge "
        "folds back",
    ),
    (
        "track closer than its width",
        line(points=WAIST, width=40),
        "centerline.points[0]",
        "overlaps itself here: a corner tighter than half the track width, or two parts of the "
        "track closer than their widths",
    ),
    (
        "line turns back",
        line(
            points=[[100, 100], [300, 100], [150, 105], [200, 250], [50, 200]],
            smooth=False,
            width=[40, 40, 40, 40, 40],
        ),
        "centerline.points[1]",
        "turns back",
    ),
    (
        "too few checkpoints",
        doc(WALLS_DOC, checkpoints=[[50, 250]]),
        "checkpoints",
        "2 to 1000 checkpoints, got 1",
    ),
    (
        "checkpoints not a list",
        doc(WALLS_DOC, checkpoints="all"),
        "checkpoints",
        "a list of checkpoints",
    ),
    (
        "checkpoint in a wall",
        doc(WALLS_DOC, checkpoints=[[50, 250], [200, 150], [50, 50]]),
        "checkpoints[1]",
        "(200, 150) is not in the drivable area",
    ),
    (
        "checkpoint outside",
        doc(WALLS_DOC, checkpoints=[[50, 250], [500, 150], [50, 50]]),
        "checkpoints[1]",
        "not in the drivable area",
    ),
    (
        "checkpoint shape",
        doc(WALLS_DOC, checkpoints=[[50, 250], [1, 2, 3], [50, 50]]),
        "checkpoints[1]",
        "expected 2 numbers, got 3",
    ),
    (
        "gate shape",
        doc(WALLS_DOC, checkpoints=[[50, 250], [[300, 150], 400], [50, 50]]),
        "checkpoints[1]",
        "a gate is two points",
    ),
    (
        "gate point shape",
        doc(WALLS_DOC, checkpoints=[[50, 250], [[300, 150], [400]], [50, 50]]),
        "checkpoints[1][1]",
        "expected 2 numbers, got 1",
    ),
    (
        "gate of one point",
        doc(WALLS_DOC, checkpoints=[[50, 250], [[350, 150], [350, 150]], [50, 50]]),
        "checkpoints[1]",
        "two ends are the same point",
    ),
    (
        "gate middle in a wall",
        doc(WALLS_DOC, checkpoints=[[50, 250], [[150, 150], [250, 150]], [50, 50]]),
        "checkpoints[1]",
        "middle of the gate (200, 150) is not in the drivable area",
    ),
    (
        "gate end outside",
        doc(WALLS_DOC, checkpoints=[[50, 250], [[350, 150], [450, 150]], [50, 50]]),
        "checkpoints[1][1]",
        "outside the size area",
    ),
    (
        "checkpoint repeated",
        doc(WALLS_DOC, checkpoints=[[50, 250], [52, 251], [350, 250], [50, 50]]),
        "checkpoints[1]",
        "is within 5 units of checkpoints[0]",
    ),
    (
        "checkpoint at the finish",
        doc(WALLS_DOC, checkpoints=[[50, 250], [350, 250], [50, 252]]),
        "checkpoints[0]",
        "within 5 units of the last checkpoint",
    ),
    (
        "count on walls",
        doc(WALLS_DOC, checkpoints={"count": 5}),
        "checkpoints",
        "for centerline tracks",
    ),
    (
        "count too small",
        doc(LINE_DOC, checkpoints={"count": 1}),
        "checkpoints.count",
        "from 2 to 1000",
    ),
    ("count key", doc(LINE_DOC, checkpoints={"n": 4}), "checkpoints.n", "unknown key"),
    (
        "checkpoint unreachable",
        walls(obstacles=[[[195, 0], [205, 0], [205, 300], [195, 300]]])
        | {"checkpoints": [[50, 250], [300, 150], [50, 50]]},
        "checkpoints[1]",
        "cannot be reached from checkpoint 0",
    ),
    (
        "the last checkpoint unreachable",  # named itself, not checkpoint 0 from it
        walls(obstacles=[[[0, 145], [400, 145], [400, 155], [0, 155]]])
        | {"checkpoints": [[150, 50], [250, 100], [150, 250]], "start": [[100, 50, 0]]},
        "checkpoints[2]",
        "cannot be reached from checkpoint 0",
    ),
    (
        "checkpoint beyond a gap narrower than a car",  # a 6-unit slit in the dividing wall
        walls(obstacles=[[[195, 0], [205, 0], [205, 147], [195, 147]],
                         [[195, 153], [205, 153], [205, 300], [195, 300]]])
        | {"checkpoints": [[50, 250], [300, 150], [50, 50]]},
        "checkpoints[1]",
        "only gaps a car can drive through count: a car is 10 wide and keeps off the walls, so "
        "a gap under 11 units never does, one of 13.5 always does",
    ),
    (
        "checkpoint beyond a gap as wide as a car",  # 10 units: the car keeps 0.3 off each side
        walls(obstacles=[[[195, 0], [205, 0], [205, 145], [195, 145]],
                         [[195, 155], [205, 155], [205, 300], [195, 300]]])
        | {"checkpoints": [[50, 250], [300, 150], [50, 50]]},
        "checkpoints[1]",
        "cannot be reached from checkpoint 0",
    ),
    (
        "checkpoints out of order on a line",
        doc(
            LINE_DOC,
            checkpoints=[[200, 250], [60, 150], [340, 150], [200, 50]],
            start=[[200, 50, 180]],
        ),
        "checkpoints",
        "race direction",
    ),
    ("start not a list", doc(WALLS_DOC, start=[50, 150, 90]), "start[0]", "a start slot"),
    ("start empty", doc(WALLS_DOC, start=[]), "start", "1 to 256 start slots, got 0"),
    (
        "start slot length",
        doc(WALLS_DOC, start=[[50, 150]]),
        "start[0]",
        "expected 3 numbers, got 2",
    ),
    (
        "start heading text",
        doc(WALLS_DOC, start=[[50, 150, "down"]]),
        "start[0][2]",
        "expected a number",
    ),
    (
        "start in a wall",
        doc(WALLS_DOC, start=[[50, 150, 90], [200, 150, 90]]),
        "start[1]",
        "(200, 150) is not in the drivable area",
    ),
    (
        "start car touches a wall",
        doc(WALLS_DOC, start=[[50, 150, 90], [96, 150, 90]]),
        "start[1]",
        "touches a wall",
    ),
    (
        "start car touches the border",
        doc(WALLS_DOC, start=[[5, 150, 90]]),
        "start[0]",
        "touches a wall",
    ),
    (
        "start cars overlap",
        doc(WALLS_DOC, start=[[50, 150, 90], [55, 135, 90]]),
        "start[1]",
        "touches the car on start[0]",
    ),
    (
        "start past checkpoint 0",
        doc(WALLS_DOC, start=[[50, 150, 90], [150, 250, 0]]),
        "start[1]",
        "checkpoint 0 must be the first checkpoint ahead of every start slot, but the race "
        "line reaches (150, 250) between checkpoints 0 and 1",
    ),
    (
        "start facing against the race",
        doc(WALLS_DOC, start=[[50, 150, 90], [75, 125, 270]]),
        "start[1]",
        "heading 270 faces against the race, which runs towards heading 90 here",
    ),
    (
        "start facing against the race, heading written beyond a turn",
        doc(WALLS_DOC, start=[[50, 150, 90], [75, 125, -450]]),
        "start[1]",
        "heading -450 (270) faces against the race, which runs towards heading 90 here",
    ),
    ("slots on walls", doc(WALLS_DOC, start={"slots": 4}), "start", "for centerline tracks"),
    ("slots zero", doc(LINE_DOC, start={"slots": 0}), "start.slots", "from 1 to 256"),
    (
        "slots not whole",
        doc(LINE_DOC, start={"slots": 4.5}),
        "start.slots",
        "a whole number, got the number 4.5",
    ),
    ("generated grid does not fit", line(width=20), "start", "of the generated grid"),
    (
        "generated grid longer than half the lap",
        doc(LINE_DOC, start={"slots": 40}),
        "start.slots",
        "40 slots make a grid 636 units long, more than half the lap",
    ),
    ("huge whole number", doc(WALLS_DOC, laps=10**400), "laps",
     "must be from 1 to 1000, got a very large number"),
    ("radius zero", doc(WALLS_DOC, checkpoint_radius=0), "checkpoint_radius", "greater than 0"),
    (
        "radius holds every checkpoint",  # a car standing still would score laps
        doc(WALLS_DOC, checkpoint_radius=1e9),
        "checkpoint_radius",
        "1e+09 is more than half the distance between consecutive checkpoints (checkpoints 1 "
        "and 2 are 100 units apart), so a car standing still would reach them one after "
        "another; at most 50 here",
    ),
    (
        "aim points closer than twice the radius",
        doc(WALLS_DOC, checkpoint_radius=60),
        "checkpoints[2]",
        "is 100 units from checkpoint 1, less than twice checkpoint_radius (60): a car "
        "standing between them would reach both without moving; move them at least 120 apart",
    ),
    (
        "finish closer than twice the radius to checkpoint 0",
        doc(WALLS_DOC, checkpoint_radius=40,
            checkpoints=[[50, 175], [350, 250], [[300, 150], [400, 150]], [200, 60], [50, 100]]),
        "checkpoints[0]",
        "is 75 units from checkpoint 4 (the finish line), less than twice checkpoint_radius (40)",
    ),
    (
        "generated gates closer than twice a given radius",  # said "move them at least 60 apart"
        doc(LINE_DOC, checkpoint_radius=30),
        "checkpoints",
        "gate 8 of the generated gates: is 58.79 units from gate 7, less than twice "
        "checkpoint_radius (30): a car standing between them would reach both without moving; "
        "give fewer gates (at most 11 at this radius) or lower checkpoint_radius to at most "
        "29.396",
    ),
    (
        "generated gates no count spaces for the radius",  # across a thin loop from the finish
        {"name": "thin", "size": [600, 200], "centerline": {
            "points": [[300, 50], [550, 50], [550, 150], [50, 150], [50, 50]], "width": 40,
            "smooth": False}, "start": [[260, 150, 180]], "checkpoints": {"count": 3},
         "checkpoint_radius": 60},
        "checkpoints",
        "gate 2 of the generated gates (the finish line): is 102 units from gate 1, less than "
        "twice checkpoint_radius (60): a car standing between them would reach both without "
        "moving; lower checkpoint_radius to at most 50.99",
    ),
    (
        "more generated gates than the lap holds",  # said "gate 1 ...: is within 5 units of ..."
        doc(LINE_DOC, checkpoints={"count": 200}),
        "checkpoints.count",
        "200 gates do not fit this lap of 808 units: gates 36 and 37 would stand 3.34 units "
        "apart, and consecutive checkpoints must be at least 5 apart; at most 133 fit",
    ),
    ("radius bool", doc(WALLS_DOC, checkpoint_radius=False), "checkpoint_radius", "got false"),
    (
        "randomize order",
        doc(WALLS_DOC, randomize={"x": [10, -10]}),
        "randomize.x",
        "low 10 is greater than high -10",
    ),
    (
        "randomize length",
        doc(WALLS_DOC, randomize={"y": [1, 2, 3]}),
        "randomize.y",
        "expected 2 numbers, got 3",
    ),
    ("randomize not a mapping", doc(WALLS_DOC, randomize=[1, 2]), "randomize", "a mapping"),
    (
        "randomize more than a turn",  # its check would take one step per 2 degrees
        doc(WALLS_DOC, randomize={"heading": [-200, 200]}),
        "randomize.heading",
        "-200..+200 degrees is more than a full turn; at most 360 degrees wide",  # as documented
    ),
    (
        "randomize turns by more than turns",
        doc(WALLS_DOC, randomize={"heading": [1e9, 1e9]}),
        "randomize.heading",
        "+1e+09..+1e+09 degrees: the offsets turn the car from its slot's heading, within "
        "-360..+360 degrees",
    ),
    (
        "randomize moves a car into a wall",
        doc(WALLS_DOC, randomize={"x": [-30, 30]}),
        "randomize",
        "a car on start[1] moved within x -30..+30, y +0..+0, heading +0..+0 degrees touches "
        "a wall; narrow the ranges",
    ),
    (
        "randomize turns a car into a wall",
        doc(WALLS_DOC, start=[[50, 150, 90], [92, 150, 90]], randomize={"heading": [-60, 60]}),
        "randomize",
        # the first 2-degree step found touching, said within the whole range
        "a car on start[1] moved within x +0..+0, y +0..+0, heading -60..-58 degrees (of its "
        "range -60..+60) touches a wall; narrow the ranges",
    ),
    ("laps zero", doc(WALLS_DOC, laps=0), "laps", "from 1 to 1000, got 0"),
    ("laps float", doc(WALLS_DOC, laps=2.5), "laps", "a whole number, got the number 2.5"),
    ("laps bool", doc(WALLS_DOC, laps=True), "laps", "got true"),
]


@pytest.mark.parametrize(
    ("document", "field", "words"), [c[1:] for c in CASES], ids=[c[0] for c in CASES]
)
def test_each_check_names_field_and_reason(document, field, words):
    e = error_of(document)
    assert e.file == "t.yaml"
    if field:
        assert e.field == field or e.field.startswith(field), (str(e), field)
    assert words in e.reason, str(e)


def _slit(low: float, gap: float) -> dict[str, Any]:
    """WALLS_DOC's ring cut in two by a wall at x 195..205 with a slit from y ``low`` to
    ``low + gap``: the way from checkpoint 0 to 1 is through the slit or nowhere."""
    return walls(obstacles=[[[195, 0], [205, 0], [205, low], [195, low]],
                            [[195, low + gap], [205, low + gap], [205, 300], [195, 300]]]) | {
        "checkpoints": [[50, 250], [300, 150], [50, 50]], "laps": 1,
        "start": [[50, 150, 90]], "randomize": {"x": [0, 0], "y": [0, 0], "heading": [0, 0]}}


def _line_passes_slit(low: float, gap: float) -> bool:
    """Whether a row of race-line cells (PASS_CLEARANCE) runs through the slit."""
    from tracks.compiled import PASS_CLEARANCE, _CoarseGraph, _distance_grids
    from tracks.io import from_data

    track = from_data(_slit(low, gap), source="slit.yaml", compile=False)
    _, sdf = _distance_grids(track.drivable_area(), 400.0, 300.0, 1.0)
    graph = _CoarseGraph(sdf, 1.0)
    return bool((graph.clearance[:, 97:103] >= PASS_CLEARANCE).all(axis=1).any())


def test_the_documented_gaps_block_or_pass_the_line_wherever_they_lie_on_the_grid():
    """Under DRIVE_GAP_NEVER (more than the 10.6 a car needs) no slit lets the race line
    through, at any of 32 alignments to the grid; at DRIVE_GAP_ALWAYS every one does."""
    from tracks.compiled import DRIVE_GAP_ALWAYS, DRIVE_GAP_NEVER

    offsets = np.arange(0.0, 2.0, 1 / 16)
    assert not any(_line_passes_slit(140.0 + o, DRIVE_GAP_NEVER) for o in offsets)
    assert all(_line_passes_slit(140.0 + o, DRIVE_GAP_ALWAYS) for o in offsets)


@pytest.mark.parametrize("degrees", [10.0, 15.0])
@pytest.mark.parametrize("offset", [(0.3, 1.1), (1.7, 0.6), (0.9, 1.9)])
def test_a_slanted_corridor_of_drive_gap_always_carries_the_line(degrees, offset):
    """A square ring whose top side narrows to a corridor DRIVE_GAP_ALWAYS wide and 160 long,
    all turned by ``degrees`` and shifted by ``offset``: the race line runs through the
    corridor (it does not double back the other way round). At 15 degrees a corridor of 13.3
    did double back."""
    from tracks.compiled import DRIVE_GAP_ALWAYS

    a = math.radians(degrees)
    turn = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
    centre = np.array([350.0, 350.0]) + offset

    def placed(points):
        return [[float(v) for v in np.round(turn @ np.array(p, float) + centre, 4)]
                for p in points]

    g = DRIVE_GAP_ALWAYS
    document = {
        "name": "corridor", "size": [700, 700],
        "walls": {"boundary": placed([(-200, -200), (-80, -200), (-80, -100 - g),
                                      (80, -100 - g), (80, -200), (200, -200), (200, 200),
                                      (-200, 200)]),
                  "obstacles": [placed([(-100, -100), (100, -100), (100, 100), (-100, 100)])]},
        "checkpoints": placed([(-150, -150), (150, -150), (150, 150), (-150, 150)]),
        "start": [[*placed([(-150, 60)])[0], (270.0 + degrees) % 360]],
    }
    track = tracks.parse(text(document), source="corridor.yaml")
    assert not [w for w in tracks.lint(track) if "runs back along itself" in w]


@pytest.mark.parametrize("offset", [0.0, 0.5, 1.25])
def test_a_car_drives_the_line_through_a_gap_the_loader_takes(offset):
    """A ring round a box, a wall hanging from the top border leaving a gap of
    DRIVE_GAP_ALWAYS above the box: the race line takes the gap, and the scripted driver,
    following it, completes the lap."""
    from tournaments.race import Race, run_race
    from tracks.compiled import DRIVE_GAP_ALWAYS

    bottom = 80.0 - offset - DRIVE_GAP_ALWAYS
    document = walls(boundary=[[0, 0], [400, 0], [400, 300], [0, 300]], obstacles=[
        [[80, 80 - offset], [320, 80 - offset], [320, 220], [80, 220]],
        [[195, 0], [205, 0], [205, bottom], [195, bottom]]]) | {
        "checkpoints": [[40, 150], [120, 40], [280, 40], [360, 150], [200, 260]], "laps": 1,
        "start": [[40, 200, -90]], "randomize": {"x": [0, 0], "y": [0, 0], "heading": [0, 0]}}
    track = tracks.parse(text(document), source="gap.yaml")
    race = Race(track, ["scripted"], ["a"], steps=600, rng=np.random.default_rng(0))
    run_race(race, lambda r: None)
    assert bool(race.state.finished[0])


def test_a_checkpoint_may_stand_as_near_a_wall_as_before_the_wider_race_line_clearance():
    """1.2 units from the border loads (as with the clearance of 3.5); 1.0 does not."""
    near = copy.deepcopy(WALLS_DOC)
    near["checkpoints"][0] = [1.2, 250]
    tracks.parse(text(near), source="near.yaml")
    near["checkpoints"][0] = [1.0, 250]
    with pytest.raises(TrackError, match=r"checkpoints\[0\]: \(1, 250\) is too close to a wall"):
        tracks.parse(text(near), source="near.yaml")


def test_consecutive_checkpoints_may_stand_exactly_twice_the_radius_apart():
    # checkpoints 1 and 2 are 100 apart: a car is closer than 50 to one of them at most
    assert tracks.parse(text(doc(WALLS_DOC, checkpoint_radius=50))).checkpoint_radius == 50
    error_of(doc(WALLS_DOC, checkpoint_radius=50.001))


def test_every_bundled_track_keeps_its_checkpoints_twice_the_radius_apart():
    for name in tracks.names():
        t = tracks.load(name)
        centres = [cp.center for cp in t.checkpoints]
        after = centres[1:] + centres[:1]
        gaps = [np.hypot(*np.subtract(a, b)) for a, b in zip(centres, after, strict=True)]
        assert min(gaps) >= 2 * t.checkpoint_radius, name


def test_the_default_radius_fits_generated_gates():
    """Gates the loader places itself never make the file invalid: without checkpoint_radius,
    the default 30 shrinks to half the closest pair's distance (rounded down to half units)."""
    t = tracks.parse(text(LINE_DOC))  # gates 7 and 8 stand 58.79 apart, the closest
    assert t.checkpoint_radius == 29
    assert tracks.parse(t.to_yaml()) == t
    wide = tracks.parse(text(doc(LINE_DOC, checkpoints={"count": 6})))
    assert wide.checkpoint_radius == 30  # gates far enough apart keep the default
    listed = doc(WALLS_DOC, checkpoint_radius=...)  # listed checkpoints: the default is 30
    listed["checkpoints"] = [[50, 250], [50, 200], [350, 250], [200, 60], [50, 50]]
    assert error_of(listed).field == "checkpoints[1]"


def test_the_most_generated_gates_named_fit_and_one_more_does_not():
    """The count an error names is the largest the loader takes, with a short or a long grid
    (whose gates share the rest of the lap) and with a checkpoint_radius given."""
    for changes in ({}, {"start": {"slots": 1}}, {"checkpoint_radius": 30},
                    {"checkpoint_radius": 12, "start": {"slots": 20}}):
        e = error_of(doc(LINE_DOC, checkpoints={"count": 1000}, **changes))
        most = int(re.search(r"at most (\d+) fit", e.reason)[1])
        if "checkpoint_radius" in changes:  # gates under 5 apart are named first; then these
            e = error_of(doc(LINE_DOC, checkpoints={"count": most}, **changes))
            most = int(re.search(r"at most (\d+) at this radius", e.reason)[1])
        track = tracks.parse(text(doc(LINE_DOC, checkpoints={"count": most}, **changes)))
        assert len(track.checkpoints) == most
        assert error_of(doc(LINE_DOC, checkpoints={"count": most + 1}, **changes)).field == (
            e.field)


def test_mapping_values_indicate_the_first_problem_line():
    e = error_of("name: box\nsize: [400, 300]\nwalls:\n  boundary: [[0, 0], [400, 0]\n")
    assert e.field.startswith("line ")


def test_field_path_names_the_exact_point_in_a_file(tmp_path):
    path = tmp_path / "bad.yaml"
    d = copy.deepcopy(WALLS_DOC)
    d["walls"]["obstacles"][1][3] = [195, True]
    path.write_text(text(d), encoding="utf-8")
    with pytest.raises(TrackError) as info:
        tracks.load(str(path))
    assert str(info.value) == (
        f"{path}: walls.obstacles[1][3][1]: expected a number, got true (a boolean)"
    )


def test_files_that_cannot_be_read(tmp_path):
    with pytest.raises(TrackError) as info:  # os.stat("") said ": no such file"
        tracks.load("")
    assert str(info.value) == (
        '"": the track name is empty; give a bundled track name or the path of a track file'
    )
    with pytest.raises(TrackError, match="no such file"):
        tracks.load(str(tmp_path / "missing.yaml"))
    with pytest.raises(TrackError, match="is a directory"):
        tracks.load(str(tmp_path) + "/")
    with pytest.raises(TrackError, match=r"cannot read the file \(File name too long\)"):
        tracks.load("x" * 5000)
    for nul in ("a\x00b.yaml", Path("a\x00b")):  # a tournament file can hold "\0"
        with pytest.raises(TrackError, match="not a file name: it holds a NUL character"):
            tracks.load(nul)
    with pytest.raises(TrackError, match="not a file name: it holds a character that no file "
                                         r"name can \(a lone surrogate\)"):
        tracks.load("a\ud800b.yaml")  # "\ud800" in a tournament file's YAML
    bad = tmp_path / "latin1.yaml"
    bad.write_bytes(b"name: caf\xe9\n")
    with pytest.raises(TrackError, match=r"line 1: the file is not UTF-8 text"):
        tracks.load(str(bad))
    archive = tmp_path / "replay.npz"  # given where a track goes
    np.savez(archive, header=np.zeros(3, np.uint8))
    with pytest.raises(TrackError, match=r"replay\.npz: a zip archive \(a replay or a "
                                         r"checkpoint\), not a track file: a track is YAML text$"):
        tracks.load(str(archive))
    if hasattr(os, "mkfifo"):  # reading a pipe nobody writes to would wait for ever
        os.mkfifo(tmp_path / "pipe.yaml")
        with pytest.raises(TrackError, match=r"pipe\.yaml: is a named pipe, not a regular file"):
            tracks.load(str(tmp_path / "pipe.yaml"))


def test_numbers_may_be_ints_floats_or_exponents():
    t = tracks.parse(
        text(WALLS_DOC)
        .replace("laps: 3", "laps: 3")
        .replace("checkpoint_radius: 30", "checkpoint_radius: 3.0e1")
    )
    assert t.checkpoint_radius == 30.0
    t = tracks.parse(text(WALLS_DOC).replace("checkpoint_radius: 30", "checkpoint_radius: 3e1"))
    assert t.checkpoint_radius == 30.0


def test_compiling_can_wait_for_first_use():
    from tracks import io

    eager = io.from_data(copy.deepcopy(LINE_DOC), source="ring.yaml")
    lazy = io.from_data(copy.deepcopy(LINE_DOC), source="ring.yaml", compile=False)
    assert "compiled" not in lazy._cache and lazy == eager
    assert np.array_equal(lazy.compiled.sdf, eager.compiled.sdf)
    cut_off = walls(obstacles=[[[195, 0], [205, 0], [205, 300], [195, 300]]]) | {
        "checkpoints": [[50, 250], [300, 150], [50, 50]]
    }
    track = io.from_data(cut_off, source="cut.yaml", compile=False)  # the other checks pass
    with pytest.raises(TrackError, match=r"^cut.yaml: checkpoints\[1\]: cannot be reached"):
        _ = track.compiled


def test_errors_on_generated_slots_and_gates_name_them_as_generated():
    """A file that asks for a generated grid has no start list: an error names the slots of
    the generated grid, also those its reason mentions."""
    from tracks.io import _generated

    reword = _generated("start", "slot {} of the generated grid")
    e = reword(TrackError("t.yaml", "start[3]", "a car standing here touches the car on "
                                                "start[2] (cars are 20 x 10)"))
    assert str(e) == ("t.yaml: start: slot 3 of the generated grid: a car standing here touches "
                      "the car on slot 2 of the generated grid (cars are 20 x 10)")
    other = TrackError("t.yaml", "checkpoints[1]", "is not in the drivable area")
    assert reword(other) is other
    # A randomize range too wide for a generated grid, as the loader says it.
    ring = "\n".join(["name: x", "size: [400, 300]", "centerline:",
                      "  points: [[100, 80], [300, 80], [300, 220], [100, 220]]", "  width: 30",
                      "randomize: {x: [-40, 40]}", ""])
    with pytest.raises(TrackError) as caught:
        tracks.parse(ring, source="r.yaml")
    assert str(caught.value) == (
        "r.yaml: randomize: a car on slot 0 of the generated grid moved within x -40..+40, "
        "y +0..+0, heading +0..+0 degrees touches a wall; narrow the ranges")


def test_strict_json_refuses_an_integer_of_thousands_of_digits_in_its_own_words():
    """Python's own refusal asks for sys.set_int_max_str_digits(); ours says what is wrong."""
    from tracks.files import MAX_INT_DIGITS, strict_json

    assert strict_json("-" + "9" * MAX_INT_DIGITS) == -int("9" * MAX_INT_DIGITS)
    with pytest.raises(ValueError, match=r"^an integer of 5000 digits \(at most 4300\)$"):
        strict_json('{"a": [' + "1" * 5000 + "]}")


def test_a_long_bad_name_is_shown_cut_with_its_length():
    name = "x" * 65
    e = error_of(doc(WALLS_DOC, name=name))
    assert e.field == "name"
    assert e.reason.startswith(f'"{"x" * 40}"... is not a track name (65 characters)')


def test_names_and_texts_in_any_script_are_shown_as_written():
    e = error_of(doc(WALLS_DOC, name="piñata"))
    assert e.reason.startswith('"piñata" is not a track name (6 characters)')
    e = error_of(doc(WALLS_DOC, name="トラック"))
    assert e.reason.startswith('"トラック" is not a track name (4 characters)')
    e = error_of(doc(WALLS_DOC, name="a\u202eb"))  # a character that does not print: escapes
    assert e.reason.startswith('"a\\u202eb" is not a track name')
    e = error_of(doc(WALLS_DOC, size=[400, "ü"]))
    assert (e.field, e.reason) == ("size[1]", 'expected a number, got the text "ü"')


def test_a_point_just_outside_the_size_is_shown_in_full():
    e = error_of(walls(boundary=[[0, 0], [400, 0], [400, 300], [0, 300.0000000001]]))
    assert e.field == "walls.boundary[3]"
    assert e.reason.startswith("(0, 300.0000000001) lies outside the size area [0, 400] x")
    e = error_of(walls(boundary=[[0, 0], [400, 0], [400, 300], [-2.5, 300]]))
    assert e.reason.startswith("(-2.5, 300) lies outside")  # exact values stay short


def test_a_driver_file_given_as_a_track_says_so():
    """A driver file (JSON, which YAML reads) was refused for its first key, ``version``, as
    unknown to a track: the message says what the file is instead."""
    driver = {"format": "racearena-driver", "version": 1, "kind": "sensor", "options": {},
              "sensors": {}, "genome": {}, "meta": {}}
    reason = "a driver file, not a track file (give it as a driver, such as race --drivers)"
    for document in (driver, {k: v for k, v in driver.items() if k != "format"}):
        e = error_of(json.dumps(document), source="d.json")
        assert (e.field, e.reason) == ("", reason)
    # a track with one key a driver file has is still a track with an unknown key
    assert error_of(doc(WALLS_DOC, kind="ring")).field == "kind"


#: A ring round a square island, with room for a wall above the island (``_thin``).
_RING: dict[str, Any] = {
    "name": "thin", "size": [300, 300],
    "walls": {"boundary": [[0, 0], [300, 0], [300, 300], [0, 300]],
              "obstacles": [[[80, 80], [220, 80], [220, 220], [80, 220]]]},
    "checkpoints": [[40, 40], [260, 40], [[220, 150], [300, 150]], [150, 260],
                    [[0, 150], [80, 150]]],
    "checkpoint_radius": 25, "start": [[30, 165, 270]],
}


def _thin(kind: str, thickness: float) -> dict[str, Any]:
    """``_RING`` with a wall ``thickness`` units thick: a bar 100 long standing alone above the
    island, a fin 50 long from the top wall, or a spike of the boundary itself as long."""
    d = copy.deepcopy(_RING)
    t = thickness
    if kind == "bar":
        d["walls"]["obstacles"].append([[100, 30], [200, 30], [200, 30 + t], [100, 30 + t]])
    elif kind == "fin":
        d["walls"]["obstacles"].append([[150, 0], [150 + t, 0], [150 + t, 50], [150, 50]])
    else:
        d["walls"]["boundary"] = [[0, 0], [150, 0], [150, 50], [150 + t, 50], [150 + t, 0],
                                  [300, 0], [300, 300], [0, 300]]
    return d


@pytest.mark.parametrize("thickness", [3e-6, 2e-6, 1e-6, 1e-7, 5e-8])
@pytest.mark.parametrize(("kind", "field", "where", "length"), [
    ("bar", "walls.obstacles[1]", "(150, 30)", 100),
    ("fin", "walls.obstacles[1]", "(150, 25)", 50),
    ("spike", "walls.boundary", "(150, 25)", 50),
])
def test_a_wall_of_any_thickness_under_the_least_is_refused(kind, field, where, length,
                                                            thickness):
    """Walls under about 2e-6 thick were let through (measuring the thin parts eroded them
    away, and cars drove through them: no cell of the grid holds them)."""
    e = error_of(_thin(kind, thickness))
    assert (e.field, e.reason) == (
        field,
        f"near {where}: the wall is under 3 units thick for about {length} units, where cars "
        "could drive into it or through it; make walls at least 3 thick (a thinner piece at "
        "most 4 long, a post at least 6 across), or blunt a sharp corner")


def test_a_wall_too_thin_to_have_an_area_says_so():
    e = error_of(_thin("bar", 1e-8))
    assert (e.field, e.reason) == ("walls.obstacles[1]",
                                   "the polygon has no area (its points lie on a line)")


def _pocket(gap: float | None) -> dict[str, Any]:
    """A box of 5-thick walls from (100, 100) to (300, 200) with a start slot inside it and
    the checkpoints outside: its right wall has a gap of ``gap`` units at y 150, or none."""
    right = ([[[295, 105], [300, 105], [300, 195], [295, 195]]] if gap is None else
             [[[295, 105], [300, 105], [300, 150 - gap / 2], [295, 150 - gap / 2]],
              [[295, 150 + gap / 2], [300, 150 + gap / 2], [300, 195], [295, 195]]])
    return {
        "name": "pocket", "size": [400, 300],
        "walls": {"boundary": [[0, 0], [400, 0], [400, 300], [0, 300]], "obstacles": [
            [[100, 100], [300, 100], [300, 105], [100, 105]],
            [[100, 195], [300, 195], [300, 200], [100, 200]],
            [[100, 105], [105, 105], [105, 195], [100, 195]], *right]},
        "checkpoints": [[350, 50], [50, 50], [50, 250], [350, 250]],
        "start": [[200, 150, 270]],
    }


@pytest.mark.parametrize("gap", [None, 8, 10])
def test_a_start_slot_no_car_can_drive_out_of_is_refused(gap):
    """A slot in a box whose way out is narrower than a car was accepted (the track positions
    fill through any gap); one in a closed box was said to be off the drivable area."""
    e = error_of(_pocket(gap))
    assert (e.field, e.reason) == (
        "start[0]",
        "checkpoint 0 cannot be reached from (200, 150) through the drivable area (only gaps a "
        "car can drive through count: a car is 10 wide and keeps off the walls, so a gap under "
        "11 units never does, one of 13.5 always does)")


def test_a_start_slot_behind_a_gap_a_car_drives_through_is_taken():
    t = tracks.parse(text(_pocket(20)))
    assert len(t.compiled.start_arc) == 1


@pytest.mark.parametrize(("document", "field", "reason"), [
    (doc(WALLS_DOC, size=[2000.0001, 300]), "size[0]", "2000.0001 is larger than the limit 2000"),
    (doc(WALLS_DOC, size=[5000.0, 300]), "size[0]", "5000 is larger than the limit 2000"),
    (doc(WALLS_DOC, randomize={"x": [5.0000001, 5]}), "randomize.x",
     "low 5.0000001 is greater than high 5"),
    (doc(WALLS_DOC, randomize={"heading": [-180, 180.0000001]}), "randomize.heading",
     "-180..+180.0000001 degrees is more than a full turn; at most 360 degrees wide"),
    (line(width=10.9999999), "centerline.width",
     "10.9999999 is narrower than a car can drive through (a car is 10 wide and keeps off the "
     "walls: at least 11)"),
    (doc(WALLS_DOC, start=[[50, 150.5, 1000000000.5]]), "start[0][2]",
     "1000000000.5 is out of range for any track (a track's sides are at most 2000 units; no "
     "number in its file may pass 1e+09)"),
    (doc(WALLS_DOC, size=[1e10, 300]), "size[0]", "1e+10 is larger than the limit 2000"),
    (doc(WALLS_DOC, size=[300, 10**10]), "size[1]", "10000000000 is larger than the limit 2000"),
    (doc(WALLS_DOC, size=[-1e10, 300]), "size[0]", "-1e+10 is out of range for any track (a "
     "track's sides are at most 2000 units; no number in its file may pass 1e+09)"),
    (doc(WALLS_DOC, checkpoint_radius=50.0001), "checkpoints[2]",
     "is 100 units from checkpoint 1, less than twice checkpoint_radius (50.0001): a car "
     "standing between them would reach both without moving; move them at least 100.0002 "
     "apart or lower checkpoint_radius"),
    (doc(WALLS_DOC, size=[400.00001, 300], walls={**WALLS_DOC["walls"], "boundary": [
        [0, 0], [400.5, 0], [400, 300], [0, 300]]}), "walls.boundary[1]",
     "(400.5, 0) lies outside the size area [0, 400.00001] x [0, 300]"),
])
def test_numbers_compared_with_a_limit_are_shown_in_full(document, field, reason):
    """``:g`` wrote 2000.0001 as 2000, so that the message said 2000 was larger than 2000."""
    e = error_of(document)
    assert (e.field, e.reason) == (field, reason)


@pytest.mark.parametrize("description", [
    "a\u00a0b",  # a no-break space
    "a\u3000b\u2003c\u202fd",  # an ideographic space, an em space, a narrow no-break space
    "\U0001f469\u200d\U0001f4bb coder",  # an emoji sequence, joined by U+200D
    "\u0645\u06cc\u200c\u062e\u0648\u0627\u0647\u0645",  # Persian, with a zero-width non-joiner
])
def test_a_description_may_hold_spaces_of_every_kind_and_the_joiners(description):
    t = tracks.parse(text(doc(WALLS_DOC, description=description)))
    assert t.description == description
    assert tracks.parse(t.to_yaml()) == t


@pytest.mark.parametrize(("description", "refused"), [
    ("two\nlines", "character 4 is U+000A (a line break)"),
    ("a\tb", "character 2 is U+0009 (a tab)"),
    ("abc\u202edcba", "character 4 is U+202E (RIGHT-TO-LEFT OVERRIDE)"),
    ("a\u2028b", "character 2 is U+2028 (LINE SEPARATOR)"),
    ("a\u2029b", "character 2 is U+2029 (PARAGRAPH SEPARATOR)"),
    ("soft\u00adhyphen", "character 5 is U+00AD (SOFT HYPHEN)"),
    ("\ufeffbom", "character 1 is U+FEFF (ZERO WIDTH NO-BREAK SPACE)"),
    ("a\x07", "character 2 is U+0007 (a control character)"),
    ("private \ue000", "character 9 is U+E000 (a private-use character)"),
])
def test_a_description_names_the_character_it_refuses(description, refused):
    e = error_of(doc(WALLS_DOC, description=description))
    assert (e.field, e.reason) == (
        "description",
        f"{refused}: a description is one line of at most 300 printable characters (spaces of "
        "every kind and the zero-width joiners U+200C and U+200D among them, no control or "
        "format characters)")


def test_a_description_too_long_says_how_long():
    e = error_of(doc(WALLS_DOC, description="x" * 301))
    assert (e.field, e.reason) == (
        "description", "must be one line of at most 300 printable characters, got 301")


_TOP_KEYS = ("format, name, description, size, walls, centerline, checkpoints, "
             "checkpoint_radius, start, randomize, laps")


@pytest.mark.parametrize(("document", "field", "reason"), [
    (doc(WALLS_DOC, **{"": 3}), '""', f"unknown key; allowed: {_TOP_KEYS}"),
    (doc(WALLS_DOC, **{" name": 3}), '" name"', "unknown key; did you mean 'name'?"),
    (doc(WALLS_DOC, **{"a: b": 3}), '"a: b"', f"unknown key; allowed: {_TOP_KEYS}"),
    (walls(**{"": []}), 'walls.""', "unknown key; allowed: boundary, obstacles"),
    (doc(WALLS_DOC, randomize={"": [0, 1]}), 'randomize.""', "unknown key; allowed: x, y, heading"),
    (doc(LINE_DOC, checkpoints={"": 4}), 'checkpoints.""', "unknown key; allowed: count"),
])
def test_an_empty_or_blank_key_is_named_in_quotes(document, field, reason):
    """``"": 3`` gave ``t.yaml: unknown key; ...``, naming no field."""
    e = error_of(document)
    assert (e.field, e.reason) == (field, reason)
