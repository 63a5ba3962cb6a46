"""Pictures: size, colours where walls and road are, and the helpers a car renderer reuses."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from PIL import Image

import tracks
from tracks import render


def close(a, b, tol=30):
    return all(abs(x - y) <= tol for x, y in zip(a, b, strict=True))


def test_background_colours_follow_the_geometry():
    t = tracks.load("classic")
    img = render.draw_background(t, scale=2.0)
    assert img.size == (800, 600)
    assert close(img.getpixel((2 * 150, 2 * 280)), render.ROAD)  # bottom corridor
    assert close(img.getpixel((2 * 200, 2 * 30)), render.WALL)  # the protrusion
    assert close(img.getpixel((2 * 200 + 1, 2 * 197)), render.WALL)  # the box's bottom wall
    assert close(img.getpixel((2 * 200, 2 * 150)), render.ROAD)  # inside the box


def test_centerline_track_is_road_inside_the_ribbon_only():
    t = tracks.load("oval")
    img = render.draw_background(t, scale=1.0)
    assert close(img.getpixel((300, 200)), render.WALL)  # the infield
    # Half-way between two gates, 20 units inwards of the centre line (clear of its arrows),
    # then 60 units outwards (beyond the edge of the 70-wide track).
    for k in range(len(t.checkpoints) - 1):
        a, b = t.checkpoints[k].center, t.checkpoints[k + 1].center
        m = np.array([(a[0] + b[0]) / 2, (a[1] + b[1]) / 2])
        inwards = (np.array([300.0, 200.0]) - m) / np.hypot(*(np.array([300.0, 200.0]) - m))
        road, wall = m + 20 * inwards, m - 60 * inwards
        assert close(img.getpixel((int(road[0]), int(road[1]))), render.ROAD), k
        if 0 <= wall[0] < 600 and 0 <= wall[1] < 400:
            assert close(img.getpixel((int(wall[0]), int(wall[1]))), render.WALL), k


def test_start_grid_and_pole_are_drawn():
    t = tracks.load("classic")
    img = render.draw_background(t, scale=4.0)
    pole_nose = render.to_pixels([(50, 156)], 4.0)[0]
    assert close(img.getpixel(tuple(map(int, pole_nose))), render.FINISH, tol=60)
    tail = render.to_pixels([(50, 143)], 4.0)[0]
    assert close(img.getpixel(tuple(map(int, tail))), render.CAR)


def test_render_track_writes_the_picture(tmp_path):
    out = tmp_path / "t.png"
    img = tracks.render_track(tracks.load("twisty"), out, scale=1.5)
    assert img.size == (600, 450 + render.title_height(1.5))
    assert out.stat().st_size > 1000


def test_the_title_band_lies_above_the_track_and_hides_nothing():
    t = tracks.load("classic")
    band = render.title_height(2.0)
    assert 20 <= band <= 40
    img = tracks.render_track(t, scale=2.0)
    np.testing.assert_array_equal(np.asarray(img)[band:], np.asarray(render.draw_background(t)))
    title = np.asarray(img)[:band]
    assert (title == render.CAR).all(-1).any()  # the title's letters, on wall colour
    assert (title == render.WALL).all(-1).mean() > 0.5


@pytest.mark.parametrize("scale", [1.0, 4.0])
def test_a_title_too_wide_for_a_small_picture_is_made_to_fit(scale):
    # "tiny  80 x 60  lap 183" is wider than 80 pixels in 11-pixel letters.
    img = np.asarray(tracks.render_track(tracks.parse(TINY), scale=scale))
    band = img[: render.title_height(scale)]
    letters = np.flatnonzero((np.abs(band.astype(int) - render.CAR) < 60).all(-1).any(0))
    assert letters.size and letters.max() < img.shape[1] - 1  # the last letter ends inside


TINY = """
name: tiny
size: [80, 60]
walls:
  boundary: [[0, 0], [80, 0], [80, 60], [0, 60]]
  obstacles: [[[25, 20], [55, 20], [55, 40], [25, 40]]]
checkpoints: [[67, 50], [67, 10], [12, 10], [[0, 30], [25, 30]]]
checkpoint_radius: 8
start: [[12.5, 45, 90]]
"""


def test_labels_at_the_edges_move_inside_the_picture():
    # The finish gate's centre lies 12.5 units from the left edge: its label "3 finish",
    # centred there, would start left of the picture.
    img = np.asarray(render.draw_background(tracks.parse(TINY), scale=4.0))
    red = (np.abs(img.astype(int) - render.FINISH) < 40).all(-1)
    assert red[:, 0].any()  # the gate starts at the wall
    label_rows = red[: 4 * 28]  # above the gate (y 30, 2 units wide): the label
    columns = np.flatnonzero(label_rows.any(0))
    # Centred on the gate, the label would start left of the picture, its red at column 0;
    # moved in, it starts just inside, its outline (road colour) first.
    assert 1 <= columns.min() <= 10


def test_saved_pngs_keep_every_key_colour_exactly(tmp_path):
    """A long track with many gates: a median cut of the picture alone merged the finish's red,
    the gates' orange and the pole's nose into one brown."""
    t = tracks.generate(seed=1, size=(2000, 400))
    out = tmp_path / "long.png"
    img = tracks.render_track(t, out, scale=1.0)
    with Image.open(out) as saved:
        assert saved.mode == "P" and len(saved.getpalette()) // 3 <= render.PNG_COLOURS
        got = np.asarray(saved.convert("RGB"))
    for colour in (render.WALL, render.ROAD, render.GATE, render.FINISH, render.CAR):
        assert (got == colour).all(-1).any(), colour
    # Each pixel takes the nearest palette colour: few move, and not far.
    error = np.abs(got.astype(int) - np.asarray(img, dtype=int)).max(-1)
    assert error.mean() < 1 and (error <= 16).mean() > 0.99


def test_to_pixels_scales_positions():
    assert render.to_pixels([(1.5, 2.0), (0, 0)], 2.0) == [(3.0, 4.0), (0.0, 0.0)]
    assert render.picture_size(tracks.load("classic"), 0.5) == (200, 150)


@pytest.mark.parametrize("name", ["slalom", "esses"])
def test_every_checkpoint_is_marked(name):
    t = tracks.load(name)
    img = render.draw_background(t, scale=2.0)
    for k, cp in enumerate(t.checkpoints[:-1]):
        colour = render.GATE if cp.is_gate else render.AIM
        # A point a quarter along the gate (the label sits at its middle).
        x = cp.point[0] + 0.25 * (cp.end[0] - cp.point[0])
        y = cp.point[1] + 0.25 * (cp.end[1] - cp.point[1])
        px, py = render.to_pixels([(x, y)], 2.0)[0]
        near = [
            img.getpixel((int(px) + dx, int(py) + dy)) for dx in (-1, 0, 1) for dy in (-1, 0, 1)
        ]
        assert any(close(c, colour, tol=70) for c in near), (name, k)



def test_a_circle_round_the_whole_picture_is_left_out(monkeypatch: pytest.MonkeyPatch) -> None:
    """Aim points whose radius holds the whole track draw no circle (nothing of it would show,
    and Pillow takes minutes over one of a million units at scales below 1). The loader refuses
    such radii now (consecutive checkpoints must stand twice the radius apart), but a Track
    built in code is drawn too."""
    classic = tracks.load("classic")
    outlines: list[object] = []
    ellipse = render.ImageDraw.ImageDraw.ellipse

    def spy(self, xy, *args, **kwargs):
        if kwargs.get("outline") is not None:
            outlines.append(xy)
        return ellipse(self, xy, *args, **kwargs)

    monkeypatch.setattr(render.ImageDraw.ImageDraw, "ellipse", spy)
    for radius, circles in ((30, 1), (500, 0), (1_000_000, 0)):  # 500: the diagonal
        outlines.clear()
        t = dataclasses.replace(classic, checkpoint_radius=radius)
        render.render_track(t, scale=0.5)
        assert len(outlines) == circles * sum(cp.end is None for cp in t.checkpoints), radius


def test_pictures_are_capped_in_pixels():
    """A 2000 x 2000 track at scale 8 would be 16000 x 16000 pixels (drawn at twice that: about
    8 GB); every picture stops at MAX_PICTURE_PIXELS, before anything is drawn."""
    assert render.MAX_PICTURE_PIXELS == 40_000_000 and render.MIN_PICTURE_SIDE == 16
    big = dataclasses.replace(tracks.load("classic"), size=(2000.0, 2000.0))
    assert render.picture_problem(big, 8) == (
        "gives a picture of 16000 x 16000 pixels (256 megapixels), more than the limit of 40 "
        "megapixels; at most 3.16 for this track (2000 x 2000 units)"
    )
    assert render.picture_problem(big, 3.16) is None  # 6320 x 6320: the largest shown
    assert render.picture_problem(big, 3.17) is not None
    # Just over the limit, the megapixels are told from it (not "40 megapixels, more than 40").
    assert "6325 x 6325 pixels (40.01 megapixels)" in str(render.picture_problem(big, 3.1622))
    # render_track's picture counts its title band: 43 rows above the track at scale 3.16.
    assert render.picture_problem(big, 3.16, titled=True) == (
        "gives a picture of 6320 x 6363 pixels (40.2 megapixels), more than the limit of 40 "
        "megapixels; at most 3.15 for this track (2000 x 2000 units)")
    assert render.picture_problem(big, 3.15, titled=True) is None
    assert math.prod(render.picture_size(big, 3.15)) + 6300 * render.title_height(3.15) \
        <= render.MAX_PICTURE_PIXELS
    with pytest.raises(tracks.TrackError, match=r"^classic\.yaml: scale 3\.16 gives a picture "
                                                r"of 6320 x 6363 pixels"):
        render.render_track(big, scale=3.16)
    assert "2e+303 x 2e+303 pixels" in str(render.picture_problem(big, 1e300))
    for scale in (8, 1e300, float("inf"), float("nan"), 0, -1, "2"):
        with pytest.raises(tracks.TrackError, match=r"^classic\.yaml: scale "):
            render.draw_background(big, scale)  # type: ignore[arg-type]


def test_pictures_too_small_to_show_anything_are_a_problem():
    classic = tracks.load("classic")
    assert render.picture_problem(classic, 1e-9) == (
        "gives a picture of 1 x 1 pixels, less than 16 pixels a side; at least 0.0534 for this "
        "track (400 x 300 units)"
    )
    assert render.picture_problem(classic, 0.0534) is None  # 22 x 16
    assert render.picture_problem(classic, 1e-9, minimum=False) is None


def test_a_picture_is_written_whole_or_not_at_all(tmp_path, monkeypatch):
    from pathlib import Path

    from PIL import Image

    out = tmp_path / "t.png"
    out.write_bytes(b"before")
    real_save = Image.Image.save
    names = []

    def interrupted(self, fp, *args, **kwargs):
        real_save(self, fp, *args, **kwargs)  # the whole picture, at the temporary path
        names.append(Path(fp).name)
        raise KeyboardInterrupt

    monkeypatch.setattr(Image.Image, "save", interrupted)
    with pytest.raises(KeyboardInterrupt):
        tracks.render_track(tracks.load("classic"), out, scale=0.5)
    assert out.read_bytes() == b"before"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.png"]  # no temporary file left
    # Pillow picks the format by the name's suffix, so the temporary name keeps it.
    assert names[0].startswith(".t.png.") and names[0].endswith(".tmp.png")
    monkeypatch.undo()
    tracks.render_track(tracks.load("classic"), out, scale=0.5)
    with Image.open(out) as img:
        assert img.format == "PNG" and img.size == (200, 150 + render.title_height(0.5))
    with pytest.raises(ValueError, match=r"pictures are \.png, \.jpg, .* files"):
        render.save_picture(Image.new("RGB", (4, 4)), tmp_path / "t.nosuchformat")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.png"]
