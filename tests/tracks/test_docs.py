"""docs/track-format.md stays true: its examples load, its messages are the loader's, and the
gallery shows every bundled track."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from track_docs import LINE_DOC, WAIST, WALLS_DOC, doc, text

import tracks

DOCS = Path(__file__).resolve().parents[2] / "docs"
PAGE = (DOCS / "track-format.md").read_text(encoding="utf-8")
MY_LOOP = next(b for b in re.findall(r"```yaml\n(.*?)```", PAGE, re.S) if "name: my-loop" in b)


def test_worked_examples_are_valid_tracks():
    examples = [b for b in re.findall(r"```yaml\n(.*?)```", PAGE, re.S) if "format: 1" in b]
    assert len(examples) >= 2
    styles = {tracks.parse(b, source="docs").style for b in examples}
    assert styles == {"walls", "centerline"}


def test_every_bundled_track_is_in_the_gallery_and_the_table():
    for name in tracks.names():
        assert f"![{name}](img/tracks/{name}.png)" in PAGE
        picture = DOCS / "img" / "tracks" / f"{name}.png"
        assert picture.is_file() and picture.stat().st_size < 60_000
        row = re.search(rf"^\| `{re.escape(name)}` \| ([^|]+) \| ([^|]+) \| (\d+) \|", PAGE, re.M)
        assert row, name
        t = tracks.load(name)
        assert row[1].strip().replace("centre line", "centerline") == t.style
        assert row[2].strip() == f"{t.size[0]:g} x {t.size[1]:g}"
        assert int(row[3]) == pytest.approx(t.lap_length, rel=0.05)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("name: box\nsize: [400, 300\n",
         "line 3: expected ',' or ']', but got '<stream end>' (is the '[' of line 2 closed?)"),
        ("name: a\nname: b\n", "line 2: the key 'name' appears twice"),
        ("name: a\n? [a, b]\n: 3\n", "line 2: a list or a mapping as a key; keys are words "
         "(name: ...)"),
        ("name: a\nsize: [1, 2]\nlaps: 1\nlaps:3\nx: 1\n",  # PyYAML finds it on line 5
         "line 4: a key without its ':' (write 'key: value', a space after the colon)"),
        ('name: a\nsize: [1, 2]\ndescription: "a ring\nlaps: 3\n',  # not the end of the file
         "line 3: a quoted text starts here and is never closed"),
        ("name: box\nsize: [400, 300]\nwalls:\n  boundary: [[0, 0], [400, 0], [0, 300]]\n"
         "checkpoints:\n  - [50, 50]\n   - [60, 60]\n",
         "line 7: expected <block end>, but found '<block sequence start>' (check the "
         "indentation of lines 6 and 7)"),
        (
            "name: !!python/object/apply:os.system [ls]\n",
            "line 1: the tag '!!python/object/apply:os.system' is not allowed: track files hold "
            "plain values only",
        ),
        ("name: a\nsise: [1, 2]\n", "sise: unknown key; did you mean 'size'?"),
        ('{"format": "racearena-driver", "version": 1, "kind": "sensor"}',
         "a driver file, not a track file (give it as a driver, such as race --drivers)"),
        (
            text(doc(LINE_DOC, centerline={**LINE_DOC["centerline"], "width": 130})),
            "centerline.points[1]: near (280.2, 179): the track overlaps itself here: a corner "
            "tighter than half the track width (65), so its inner edge folds back",
        ),
        (
            text(doc(LINE_DOC, centerline={"points": WAIST, "width": 40})),
            "centerline.points[0]: near (175.9, 150): the track overlaps itself here: a corner "
            "tighter than half the track width, or two parts of the track closer than their "
            "widths",
        ),
        (
            text(doc(WALLS_DOC, checkpoint_radius=60)),
            "checkpoints[2]: is 100 units from checkpoint 1, less than twice checkpoint_radius "
            "(60): a car standing between them would reach both without moving; move them at "
            "least 120 apart or lower checkpoint_radius",
        ),
        (
            text(doc(WALLS_DOC, checkpoint_radius=40, checkpoints=[
                [50, 175], [350, 250], [[300, 150], [400, 150]], [200, 60], [50, 100]])),
            "checkpoints[0]: is 75 units from checkpoint 4 (the finish line), less than twice "
            "checkpoint_radius (40): a car standing between them would reach both without "
            "moving; move them at least 80 apart or lower checkpoint_radius",
        ),
        (
            text(doc(WALLS_DOC, checkpoint_radius=1e9)),
            "checkpoint_radius: 1e+09 is more than half the distance between consecutive "
            "checkpoints (checkpoints 1 and 2 are 100 units apart), so a car standing still "
            "would reach them one after another; at most 50 here",
        ),
        (
            text(doc(WALLS_DOC, start=[[50, 150, 90], [75, 125, -450]])),
            "start[1]: heading -450 (270) faces against the race, which runs towards heading 90 "
            "here (degrees, 0 = +x, 90 = down; where the way ahead is blocked, by a wall or a "
            "gap under 13.5 units, the race may run the other way round)",
        ),
        # two straights 40 wide whose centres are 40.5 apart: half a unit of wall between them
        (text({"name": "u", "size": [400, 300], "start": {"slots": 1}, "centerline": {
            "points": [[40, 40], [360, 40], [360, 260], [260, 260], [260, 80.5], [40, 80.5]],
            "width": 40, "smooth": False}}),
         "centerline.points[4]: near (170.7, 60.5): the wall is under 3 units thick for about "
         "221 units, where cars could drive into it or through it; make walls at least 3 "
         "thick (a thinner piece at most 4 long, a post at least 6 across), or blunt a sharp "
         "corner"),
        # the protrusion from the top wall, 2 units thick instead of 10
        (text(doc(WALLS_DOC, walls={**WALLS_DOC["walls"], "obstacles": [
            WALLS_DOC["walls"]["obstacles"][0], [[199, 0], [201, 0], [201, 40], [199, 40]]]})),
         "walls.obstacles[1]: near (200, 20): the wall is under 3 units thick for about 40 "
         "units, where cars could drive into it or through it; make walls at least 3 thick (a "
         "thinner piece at most 4 long, a post at least 6 across), or blunt a sharp corner"),
        # a positive width no car can drive is refused at the width, not at the generated gates
        (text(doc(LINE_DOC, centerline={**LINE_DOC["centerline"], "width": 8})),
         "centerline.width: 8 is narrower than a car can drive through (a car is 10 wide and "
         "keeps off the walls: at least 11)"),
        # the first point written again at the end of a polygon, and of a centre line
        (text(doc(WALLS_DOC, walls={**WALLS_DOC["walls"], "boundary": [
            [0, 0], [400, 0], [400, 300], [0, 300], [0, 0]]})),
         "walls.boundary: points 4 and 0 are the same point (0, 0); a polygon closes itself, "
         "so leave the last point out"),
        (text(doc(LINE_DOC, centerline={**LINE_DOC["centerline"], "points": [
            *LINE_DOC["centerline"]["points"], [200, 250]]})),
         "centerline.points[0]: is the same point as point 8; the line closes itself, so leave "
         "the last point out"),
        # more generated gates than the lap holds, and generated gates too close for the radius
        (text(doc(LINE_DOC, checkpoints={"count": 200})),
         "checkpoints.count: 200 gates do not fit this lap of 808 units: gates 36 and 37 would "
         "stand 3.34 units apart, and consecutive checkpoints must be at least 5 apart; at most "
         "133 fit"),
        (text(doc(LINE_DOC, checkpoint_radius=30)),
         "checkpoints: gate 8 of the generated gates: is 58.79 units from gate 7, less than "
         "twice checkpoint_radius (30): a car standing between them would reach both without "
         "moving; give fewer gates (at most 11 at this radius) or lower checkpoint_radius to "
         "at most 29.396"),
        # a 12-wide corridor round a ring: a car's width fits, not with the skin it keeps
        ("name: near\nsize: [300, 200]\nwalls:\n  boundary: [[0, 0], [300, 0], [300, 200], "
         "[0, 200]]\n  obstacles: [[[12, 12], [288, 12], [288, 188], [12, 188]]]\n"
         "checkpoints: [[150, 6], [294, 100], [150, 194], [[0, 100], [12, 100]]]\n"
         "start: [[6, 80, 90]]\n",
         "checkpoints[3]: (6, 100) is too close to a wall to be driven to (a car is 10 wide)"),
        # the worked example my-loop with more slots than half its lap holds
        (re.sub(r"slots: \d+", "slots: 27", MY_LOOP),
         "start.slots: 27 slots make a grid 428 units long, more than half the lap (840 units) "
         "allows; at most 26 fit"),
        # a description holding a line break: the character is named
        (text(doc(WALLS_DOC, description="a ring\nround")),
         "description: character 7 is U+000A (a line break): a description is one line of at "
         "most 300 printable characters (spaces of every kind and the zero-width joiners U+200C "
         "and U+200D among them, no control or format characters)"),
        # a slot in a box whose only way out is an 8-unit gap
        (text({"name": "pocket", "size": [400, 300], "walls": {
            "boundary": [[0, 0], [400, 0], [400, 300], [0, 300]], "obstacles": [
                [[100, 100], [300, 100], [300, 105], [100, 105]],
                [[100, 195], [300, 195], [300, 200], [100, 200]],
                [[100, 105], [105, 105], [105, 195], [100, 195]],
                [[295, 105], [300, 105], [300, 146], [295, 146]],
                [[295, 154], [300, 154], [300, 195], [295, 195]]]},
            "checkpoints": [[350, 50], [50, 50], [50, 250], [350, 250]],
            "start": [[200, 150, 270]]}),
         "start[0]: checkpoint 0 cannot be reached from (200, 150) through the drivable area "
         "(only gaps a car can drive through count: a car is 10 wide and keeps off the walls, "
         "so a gap under 11 units never does, one of 13.5 always does)"),
        # 4.0 is a whole number (accepted); 4.5 is not
        (text(doc(LINE_DOC, start={"slots": 4.5})),
         "start.slots: expected a whole number, got the number 4.5"),
    ],
)
def test_documented_messages_are_the_loaders(text, message):
    with pytest.raises(tracks.TrackError) as info:
        tracks.parse(text, source="mytrack.yaml")
    assert str(info.value) == f"mytrack.yaml: {message}"
    assert f"mytrack.yaml: {message}" in PAGE


def test_generated_gates_crowd_ahead_of_the_start_as_documented():
    """my-loop's six-slot grid is longer than its even spacing (84 units): nine gates share
    the rest of the lap; so do the gates ahead of a slot listed 200 units behind point 0."""
    import math

    from tracks import geometry

    block = next(b for b in re.findall(r"```yaml\n(.*?)```", PAGE, re.S) if "my-loop" in b)
    assert "# ten gates: the last at point 0, nine evenly ahead of the grid" in block
    gaps = [d for d, _, _ in geometry._gaps(tracks.parse(block).checkpoints)]
    others = gaps[:8] + gaps[9:]
    assert gaps[8] > 105 > 85 > max(others) and max(others) - min(others) < 5
    curve = geometry.sample_centerline(tracks.parse(text(LINE_DOC)).centerline)
    p, normal, _ = curve.at(curve.length - 200)
    slot = [float(p[0]), float(p[1]), math.degrees(math.atan2(normal[0], -normal[1]))]
    gaps = [d for d, _, _ in geometry._gaps(tracks.parse(text(doc(LINE_DOC, start=[slot])))
                                            .checkpoints)]
    assert gaps[-2] > 175 > 55 > max(gaps[:-2] + gaps[-1:])


def test_the_documented_swing_of_a_smooth_line_is_measured():
    from tracks import geometry
    from tracks.schema import Centerline

    corners = [[100, 80], [300, 80], [300, 220], [100, 220]]
    assert f"`points: {corners}`" in " ".join(PAGE.split())
    curve = geometry.sample_centerline(Centerline(tuple(map(tuple, corners)), 30.0, True))
    top = curve.points[curve.points[:, 1] < 150]
    middle = top[np.argmin(abs(top[:, 0] - 200))]
    assert 80 - middle[1] == pytest.approx(22.8, abs=0.05) and abs(middle[0] - 200) < 1.5
    assert 100 - curve.points[:, 0].min() == pytest.approx(19, abs=0.1)
    with pytest.raises(tracks.TrackError, match=r"start\[0\]: \(200, 80\) is not in the "
                                                "drivable area"):
        tracks.parse(text({"name": "r", "size": [400, 300], "centerline": {
            "points": corners, "width": 30}, "start": [[200, 80, 0]]}))
    held = geometry.sample_centerline(Centerline(
        ((100, 80), (200, 80), (300, 80), (300, 220), (200, 220), (100, 220)), 30.0, True))
    assert 80 - held.points[:, 1].min() == pytest.approx(8, abs=0.05)


def test_documented_empty_name_message_is_the_loaders():
    with pytest.raises(tracks.TrackError) as info:
        tracks.load("")
    assert f"\n{info.value}\n" in PAGE


@pytest.mark.slow
def test_the_documented_counts_of_generated_control_points_are_measured():
    """The generator draws the count evenly, but replaces more of the candidates with many
    points: the page gives the counts of seeds 0 to 199 (not "8 to 14" evenly)."""
    from collections import Counter

    said = " ".join(PAGE.split())
    m = re.search(r"of seeds 0 to 199 with the defaults, (.*?) \((\S+) on average\)", said)
    assert m, "the page gives the counts"
    documented = {int(points): int(seeds) for seeds, points in
                  re.findall(r"(\d+) ha(?:ve|s) (\d+)", m[1])}
    counts = Counter(len(tracks.generate(seed=s).centerline.points) for s in range(200))
    assert documented == dict(counts)
    assert float(m[2]) == pytest.approx(sum(k * v for k, v in counts.items()) / 200, abs=0.05)
    assert "`--points N N` (`n_points=(N, N)`) fixes the count" in said
