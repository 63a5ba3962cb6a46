"""The bundled library: every track loads, validates, renders and round-trips."""

from __future__ import annotations

import itertools
import math

import pytest
import shapely
from shapely.geometry import Point

import tracks
from tracks.geometry import car_footprint, drivable_area
from tracks.render import picture_size, title_height
from tracks.schema import StartSlot

NAMES = tracks.names()


def test_names_sorted_and_enough():
    assert list(NAMES) == sorted(NAMES)
    assert len(NAMES) >= 12
    assert "classic" in NAMES


@pytest.mark.parametrize("name", NAMES)
def test_bundled_track_is_valid(name):
    t = tracks.load(name)
    assert t.name == name
    assert t.description and "\n" not in t.description
    assert len(t.start) >= 4, "tournament races need at least 4 cars"
    assert len(t.checkpoints) >= 2
    compiled = t.compiled
    assert compiled.lap_length == pytest.approx(t.lap_length)
    assert compiled.start_poses.shape == (len(t.start), 3)
    assert t.drivable_area().area > 0
    w, h = t.size
    minx, miny, maxx, maxy = t.drivable_area().bounds
    assert 0 <= minx and 0 <= miny and maxx <= w and maxy <= h


@pytest.mark.parametrize("name", NAMES)
def test_bundled_track_round_trips(name):
    t = tracks.load(name)
    again = tracks.parse(t.to_yaml())
    assert again == t
    assert hash(again) == hash(t)
    assert again.lap_length == pytest.approx(t.lap_length)
    assert again.to_yaml() == t.to_yaml()


@pytest.mark.parametrize("name", NAMES)
def test_bundled_track_renders(name, tmp_path):
    t = tracks.load(name)
    out = tmp_path / f"{name}.png"
    img = tracks.render_track(t, out, scale=1.0)
    assert picture_size(t, 1.0) == (math.ceil(t.size[0]), math.ceil(t.size[1]))
    assert img.size == (picture_size(t, 1.0)[0], picture_size(t, 1.0)[1] + title_height(1.0))
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_library_mix():
    loaded = [tracks.load(n) for n in NAMES]
    styles = [t.style for t in loaded]
    assert styles.count("walls") >= 4
    assert styles.count("centerline") >= 4
    sizes = {t.size for t in loaded}
    assert len(sizes) >= 3
    assert (800.0, 600.0) in sizes
    assert all(w <= 800 and h <= 600 for w, h in sizes)
    assert any(cp.is_gate for t in loaded for cp in t.checkpoints)
    assert any(not cp.is_gate for t in loaded for cp in t.checkpoints)


def test_classic_is_the_reconstructed_arena():
    t = tracks.load("classic")
    assert t.style == "walls" and t.size == (400.0, 300.0)
    assert [cp.point for cp in t.checkpoints] == [
        (50, 250),
        (200, 250),
        (350, 150),
        (200, 75),
        (50, 50),
    ]
    assert not any(cp.is_gate for cp in t.checkpoints)
    assert (t.start[0].x, t.start[0].y, t.start[0].heading) == (50, 150, 90)
    assert (t.randomize.x, t.randomize.y, t.randomize.heading) == ((-10, 10), (-30, 30), (-30, 30))
    assert t.checkpoint_radius == 30
    area = t.drivable_area()
    # 400 x 300, less the box's walls (200 x 100 minus 190 x 90 minus the 5 x 40 gap) and the
    # 10 x 60 protrusion.
    assert area.area == pytest.approx(400 * 300 - (200 * 100 - 190 * 90 - 5 * 40) - 10 * 60)
    assert area.contains(Point(200, 150)), "the box is drivable: a dead end"
    assert area.contains(Point(297.5, 150)), "through the gap in the right wall"
    for wall in [(102, 150), (297.5, 120), (297.5, 180), (200, 102), (200, 198), (200, 30)]:
        assert not area.contains(Point(wall)), wall
    assert area.contains(Point(200, 62)), "below the protrusion"
    # A lap along the corridors' middle is about 1000 units; the race line cuts the corners.
    assert 850 < t.lap_length < 1050


def test_reversed_pairs_share_their_layout():
    classic, reverse = tracks.load("classic"), tracks.load("classic-reverse")
    assert classic.walls == reverse.walls
    points = [cp.point for cp in classic.checkpoints]
    back = [cp.point for cp in reverse.checkpoints]
    assert back == points[::-1]
    assert reverse.start[0].heading == 270
    oval, oval_rev = tracks.load("oval"), tracks.load("oval-reverse")
    assert oval.centerline is not None and oval_rev.centerline is not None
    pts = oval.centerline.points
    assert oval_rev.centerline.points == (pts[0], *pts[:0:-1])
    diff = shapely.symmetric_difference(oval.drivable_area(), oval_rev.drivable_area())
    assert diff.area < 1e-3 * oval.drivable_area().area  # edges simplified to 0.05 units
    assert oval_rev.lap_length == pytest.approx(oval.lap_length, rel=1e-3)


def test_load_by_path_and_by_name(tmp_path):
    path = tmp_path / "mine.yaml"
    path.write_text(tracks.load("oval").to_yaml(), encoding="utf-8")
    assert tracks.load(str(path)) == tracks.load("oval")
    assert tracks.load(path).source == str(path)
    assert tracks.load("oval") is tracks.load("oval"), "bundled tracks are parsed once"


def test_a_bundled_name_wins_over_a_file_of_that_name(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "oval").write_text("name: x\n", encoding="utf-8")
    (tmp_path / "mine").write_text(tracks.load("oval").to_yaml(), encoding="utf-8")
    assert tracks.load("oval") is tracks.load("oval") and tracks.load("oval").source == "oval.yaml"
    with pytest.raises(tracks.TrackError, match=r"^\./oval: size: required key is missing$"):
        tracks.load("./oval")
    assert tracks.load("mine") == tracks.load("oval"), "a file that is no bundled name is read"
    (tmp_path / "folder").mkdir()
    with pytest.raises(tracks.TrackError, match=r"^folder: is a directory, not a track file$"):
        tracks.load("folder")


def test_an_error_is_one_line_whatever_the_name():
    with pytest.raises(tracks.TrackError) as info:
        tracks.load("oval\n")
    assert str(info.value).startswith("oval\\n: ") and "\n" not in str(info.value)


@pytest.mark.parametrize("name", ["clasic", "CLASSIC", "Clasic"])
def test_unknown_name_suggests_one(name):
    with pytest.raises(tracks.TrackError, match="did you mean 'classic'"):
        tracks.load(name)


@pytest.mark.parametrize("name", tracks.names())
def test_random_starts_vary_and_keep_every_car_clear_of_the_walls(name):
    """Every bundled track has randomize ranges (so random starts are random), and a car on
    any slot moved by any corner of them (world x, y and heading, as a reset moves it) stands
    clear of the walls."""
    t = tracks.load(name)
    r = t.randomize
    assert all(hi > lo for lo, hi in (r.x, r.y, r.heading))
    area = drivable_area(t)
    for slot in t.start:
        for dx, dy, dh in itertools.product(r.x, r.y, r.heading):
            moved = StartSlot(x=slot.x + dx, y=slot.y + dy, heading=slot.heading + dh)
            assert area.contains_properly(car_footprint(moved)), (slot, dx, dy, dh)


def test_a_track_read_again_shares_its_compiled_arrays():
    """One document compiles once per process while its compiled track is in use (a replay's
    copy of a bundled track); another document compiles its own, and nothing is kept alive."""
    import gc

    from tracks import io

    oval = tracks.load("oval")
    again = tracks.parse(oval.to_yaml(), "copy.yaml")
    assert again == oval and again.compiled is oval.compiled
    wider = tracks.parse(oval.to_yaml().replace("width: 70", "width: 72"), "wider.yaml")
    assert wider.compiled is not oval.compiled
    assert wider.compiled.sdf.max() > oval.compiled.sdf.max()
    key = wider.to_yaml()
    assert key in io._COMPILED
    del wider
    gc.collect()
    assert key not in io._COMPILED
