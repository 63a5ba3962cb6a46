"""docs/track-format.md stays true: its examples load, its messages are the loader's, and the
gallery shows every bundled track."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from track_docs import LINE_DOC, WAIST, WALLS_DOC, doc, text

import tracks

DOCS = Path(__file__).resolve().parents[2] / "docs"
PAGE = (DOCS / "track-format.md").read_text(encoding="utf-8")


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
        ("name: box\nsize: [400, 300\n", "line 3: expected ',' or ']', but got '<stream end>'"),
        ("name: a\nname: b\n", "line 2: the key 'name' appears twice"),
        (
            "name: !!python/object/apply:os.system [ls]\n",
            "line 1: the tag '!!python/object/apply:os.system' is not allowed: track files hold "
            "plain values only",
        ),
        ("name: a\nsise: [1, 2]\n", "sise: unknown key; did you mean 'size'?"),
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


def test_documented_empty_name_message_is_the_loaders():
    with pytest.raises(tracks.TrackError) as info:
        tracks.load("")
    assert f"\n{info.value}\n" in PAGE
