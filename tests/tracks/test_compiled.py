"""The compiled arrays of a track against geometry computed by hand."""

from __future__ import annotations

import numpy as np
import pytest
import shapely
from shapely.geometry import box

from tracks.compiled import CompileError, compile_track

CLASSIC_AIMS = [(50, 250), (200, 250), (350, 150), (200, 75), (50, 50)]


def classic_area() -> shapely.Polygon:
    walls = [
        box(100, 100, 300, 105),
        box(100, 195, 300, 200),
        box(100, 100, 105, 200),
        box(295, 100, 300, 130),
        box(295, 170, 300, 200),
        box(195, 0, 205, 60),
    ]
    return box(0, 0, 400, 300).difference(shapely.union_all(walls))


@pytest.fixture(scope="module")
def classic():
    return compile_track(
        name="classic",
        size=(400, 300),
        drivable=classic_area(),
        checkpoints=CLASSIC_AIMS,
        checkpoint_radius=30,
        start=[(50, 150, 90)],
        randomize=((-10, 10), (-30, 30), (-30, 30)),
    )


def test_grid_shapes_and_read_only(classic):
    assert classic.wall_mask.shape == (300, 400) == classic.sdf.shape
    assert classic.track_position.shape == (300, 400)
    with pytest.raises(ValueError):
        classic.sdf[0, 0] = 1.0


def test_signed_distance_is_exact_near_walls(classic):
    # Cell (ix, iy) has its centre at (ix + 0.5, iy + 0.5).
    assert classic.sdf[150, 50] == pytest.approx(49.5, abs=0.6)  # 50.5 from the left wall
    assert classic.sdf[150, 2] == pytest.approx(2.5, abs=1e-5)  # 2.5 from the left border
    assert classic.sdf[102, 200] == pytest.approx(-2.5, abs=1e-5)  # inside the box's top wall
    assert classic.wall_mask[102, 200] and not classic.wall_mask[150, 50]
    # Inside the top protrusion (x 195..205, y 0..60): 4.5 from its nearer side.
    assert classic.sdf[30, 199] == pytest.approx(-4.5, abs=1e-5)


def test_wall_segments_cover_every_edge(classic):
    assert classic.segments.shape[1] == 4
    lengths = np.hypot(
        classic.segments[:, 2] - classic.segments[:, 0],
        classic.segments[:, 3] - classic.segments[:, 1],
    )
    drivable = classic_area()
    assert lengths.sum() == pytest.approx(drivable.length)


def test_checkpoints_lie_along_the_line_in_order(classic):
    arc = classic.checkpoint_arc
    assert np.all(np.diff(arc) > 0)
    assert arc[-1] == classic.lap_length
    # A lap through the corridors' middle is about 1000 units (track-format.md).
    assert 850 < classic.lap_length < 1100
    # The leg from the finish (50, 50) to the first aim point (50, 250) is straight: 200 units.
    assert arc[0] == pytest.approx(200, abs=8)


def test_track_position_grows_along_the_race_direction(classic):
    down_left_corridor = [classic.track_position[y, 50] for y in range(60, 240, 20)]
    assert np.all(np.diff(down_left_corridor) > 0)
    along_bottom = [classic.track_position[250, x] for x in range(60, 340, 20)]
    assert np.all(np.diff(along_bottom) > 0)
    assert np.isnan(classic.track_position[102, 200])  # in a wall


def test_track_position_is_measured_around_walls_not_through_them(classic):
    # Inside the dead-end box, right behind its left wall: straight-line distance says the left
    # corridor (position about 100), but the only way there is through the gap on the right.
    behind_left_wall = classic.track_position[150, 110]
    at_gap = classic.track_position[150, 310]
    left_corridor = classic.track_position[150, 90]
    assert abs(behind_left_wall - at_gap) < 5
    assert abs(behind_left_wall - left_corridor) > 300


def test_start_arc_and_randomize(classic):
    assert classic.start_poses[0] == pytest.approx([50, 150, np.pi / 2])
    assert 0 < classic.start_arc[0] < classic.checkpoint_arc[0]
    assert classic.randomize[2] == pytest.approx(np.deg2rad([-30, 30]))


def test_gates_cross_the_corridor(classic):
    gate = classic.gates[1]  # through (200, 250): the bottom corridor is y 200..300
    ys = sorted(gate[:, 1])
    assert ys[0] == pytest.approx(200, abs=3) and ys[1] == pytest.approx(300, abs=3)


def test_unreachable_checkpoint_names_it():
    area = box(0, 0, 400, 300).difference(box(195, 0, 205, 300))  # two separate halves
    with pytest.raises(CompileError) as err:
        compile_track(
            name="split",
            size=(400, 300),
            drivable=area,
            checkpoints=[(50, 250), (300, 250), (50, 50)],
            checkpoint_radius=30,
            start=[(50, 150, 90)],
        )
    assert err.value.field == "checkpoints[1]"


def test_checkpoint_in_a_wall_names_it():
    with pytest.raises(CompileError) as err:
        compile_track(
            name="x",
            size=(400, 300),
            drivable=classic_area(),
            checkpoints=[(50, 250), (200, 150 - 48), (50, 50)],
            checkpoint_radius=30,
            start=[(50, 150, 90)],
        )
    assert err.value.field == "checkpoints[1]"


def test_start_beyond_the_first_checkpoint_is_refused():
    with pytest.raises(CompileError) as err:
        compile_track(
            name="x",
            size=(400, 300),
            drivable=classic_area(),
            checkpoints=CLASSIC_AIMS,
            checkpoint_radius=30,
            start=[(50, 150, 90), (250, 250, 0)],
        )
    assert err.value.field == "start[1]"


def test_given_reference_line_of_a_circle():
    theta = np.linspace(0, 2 * np.pi, 400, endpoint=False)
    line = np.stack([300 + 200 * np.cos(theta), 225 + 150 * np.sin(theta)], axis=1)
    area = shapely.LineString(np.vstack([line, line[:1]])).buffer(30)
    aims = [tuple(line[i]) for i in (100, 200, 300, 399)]
    ct = compile_track(
        name="ellipse",
        size=(600, 450),
        drivable=area,
        checkpoints=aims,
        checkpoint_radius=20,
        start=[(*line[20], 90)],
        reference_line=line,
    )
    perimeter = shapely.LineString(np.vstack([line, line[:1]])).length
    assert ct.lap_length == pytest.approx(perimeter)
    # The finish is the last aim point: vertex 0 of the line.
    assert ct.reference_line[0] == pytest.approx(line[399])
    quarter = shapely.LineString(np.vstack([line[399:], line[:101]])).length
    assert ct.checkpoint_arc[0] == pytest.approx(quarter, rel=1e-6)
    with pytest.raises(CompileError):
        compile_track(
            name="ellipse",
            size=(600, 450),
            drivable=area,
            checkpoints=aims[::-1],
            checkpoint_radius=20,
            start=[(*line[20], 90)],
            reference_line=line,
        )


def _ring_with_a_gap(gap: float):
    """A 400 x 300 ring whose right-hand corridor a wall closes but for a gap of ``gap``."""
    half = gap / 2
    area = box(0, 0, 400, 300).difference(box(100, 100, 300, 200))
    area = area.difference(box(300, 140, 350 - half, 160))
    area = area.difference(box(350 + half, 140, 400, 160))
    return compile_track(
        name="gap", size=(400, 300), drivable=area, checkpoints=[(200, 50), (350, 100),
                                                                  (350, 200), (200, 250)],
        checkpoint_radius=30.0, start=[(50, 175, 270.0)],
    )


def test_race_line_never_squeezes_through_a_gap_narrower_than_a_car():
    wide, slit = _ring_with_a_gap(40.0), _ring_with_a_gap(6.0)
    line = np.vstack([slit.reference_line, slit.reference_line[:1]])
    samples = shapely.LineString(line).segmentize(1.0).coords
    assert min(abs(y - 150) + (0 if 340 <= x <= 360 else 100) for x, y in samples) > 10
    # Through the wide gap the lap is the ring; past the slit it runs back the long way.
    assert wide.lap_length < 900 < 1.5 * wide.lap_length < slit.lap_length


def test_race_line_search_stopped_early_finds_the_same_line():
    """Each leg's search first stops at a bound on its cost; where the path is far longer than
    the straight distance (round a long wall) it runs on, and the line is the full search's."""
    from tracks.compiled import GRID_CELL, _CoarseGraph, _distance_grids

    round_a_wall = box(0, 0, 400, 300).difference(box(40, 140, 360, 160))
    cases = [(round_a_wall, [(200.0, 130.0), (200.0, 170.0), (20.0, 150.0)]),
             (classic_area(), CLASSIC_AIMS)]
    lines = []
    for area, aims in cases:
        _, sdf = _distance_grids(area, 400.0, 300.0, GRID_CELL)
        graph = _CoarseGraph(sdf, GRID_CELL)
        early, early_vertex = graph.race_line(np.array(aims, dtype=float))
        full, full_vertex = graph.race_line(np.array(aims, dtype=float), stop_early=False)
        np.testing.assert_array_equal(early, full)
        np.testing.assert_array_equal(early_vertex, full_vertex)
        lines.append((early, early_vertex))
    # The leg between the first two aims, 40 units apart, runs round an end of the wall.
    line, vertex = lines[0]
    leg = line[vertex[1]: vertex[2] + 1]
    assert np.abs(leg[:, 0] - 200).max() > 160


def _shapely_grids(drivable, width: float, height: float, cell: float):
    """The wall mask and distance field computed with shapely alone: every centre through
    ``contains_xy``, every distance in the band through an STRtree's nearest segment."""
    from scipy import ndimage

    from tracks.compiled import EXACT_BAND_CELLS, _wall_segments

    n_x, n_y = int(np.ceil(width / cell)), int(np.ceil(height / cell))
    gx, gy = np.meshgrid((np.arange(n_x) + 0.5) * cell, (np.arange(n_y) + 0.5) * cell)
    inside = shapely.contains_xy(drivable, gx.ravel(), gy.ravel()).reshape(n_y, n_x)
    padded = np.pad(inside, 1, constant_values=False)
    to_wall = ndimage.distance_transform_edt(padded)[1:-1, 1:-1]
    to_free = ndimage.distance_transform_edt(~padded)[1:-1, 1:-1]
    approx = np.where(inside, to_wall - 0.5, -(to_free - 0.5)) * cell
    near = np.abs(approx) < EXACT_BAND_CELLS * cell
    tree = shapely.STRtree(shapely.linestrings(_wall_segments(drivable).reshape(-1, 2, 2)))
    _, dist = tree.query_nearest(shapely.points(gx[near], gy[near]), return_distance=True,
                                 all_matches=False)
    approx[near] = np.where(inside[near], dist, -dist)
    return ~inside, approx.astype(np.float32)


def _odd_areas():
    """Areas whose walls pass through cell centres, slant, or hold a hole."""
    yield box(0.5, 0.5, 99.5, 49.5).difference(box(20.5, 10.5, 40.5, 30)), 100.0, 50.0
    yield shapely.Polygon([(0, 0), (100, 0), (100, 50), (50, 25.5), (0, 50)]), 100.0, 50.0
    yield box(0, 0, 100, 50).difference(shapely.Polygon([(10, 10), (30, 10.5), (20, 40)])), \
        100.0, 50.0
    yield classic_area(), 400.0, 300.0


@pytest.mark.parametrize("cell", [1.0, 0.7])
def test_distance_grids_equal_shapely_bit_for_bit(cell):
    """The compiled rows and band distances give exactly what shapely's predicates and
    distances give, on walls through centres, slanted walls and holes."""
    import tracks
    from tracks.compiled import _distance_grids

    areas = [*_odd_areas(), *((t.drivable_area(), *t.size) for t in
                              (tracks.load("twisty"), tracks.generate(seed=3)))]
    for area, width, height in areas:
        mask, sdf = _distance_grids(area, width, height, cell)
        want_mask, want_sdf = _shapely_grids(area, width, height, cell)
        np.testing.assert_array_equal(mask, want_mask)
        np.testing.assert_array_equal(sdf, want_sdf)


def test_distance_grids_mend_a_centre_the_rows_got_wrong(monkeypatch):
    """A centre the rows' even-odd rule puts on the wrong side of a wall (as rounding can,
    within a hair of the wall) is checked again by shapely, and the grids come out right."""
    from tracks import raster
    from tracks.compiled import _distance_grids

    area, width, height = next(_odd_areas())
    rows = raster.inside_by_rows

    def one_wrong(edges, n_y, n_x, cell):
        inside = rows(edges, n_y, n_x, cell)
        inside[0, 0] = not inside[0, 0]  # on the boundary's corner at (0.5, 0.5)
        inside[10, 30] = not inside[10, 30]  # the centre (30.5, 10.5), on the hole's edge
        return inside

    monkeypatch.setattr(raster, "inside_by_rows", one_wrong)
    mask, sdf = _distance_grids(area, width, height, 1.0)
    want_mask, want_sdf = _shapely_grids(area, width, height, 1.0)
    np.testing.assert_array_equal(mask, want_mask)
    np.testing.assert_array_equal(sdf, want_sdf)


def test_a_grid_where_the_line_passes_twice_starts_on_the_pass_it_faces():
    """A ring whose top corridor a post narrows to 12.5 units (the race line needs 13.5):
    from checkpoint 0 at the top left the line goes back down past the grid and round the
    other way, so the grid's corridor is raced down (to checkpoint 1) and up (to the finish).
    The grid faces up: it starts on the way to the finish, behind it, and is not refused as
    lying between checkpoints 0 and 1 or facing against the race."""
    import tracks

    text = """name: narrowed
size: [300, 300]
walls:
  boundary: [[0, 0], [300, 0], [300, 300], [0, 300]]
  obstacles:
    - [[80, 80], [220, 80], [220, 220], [80, 220]]
    - [[140, 0], [160, 0], [160, 67.5], [140, 67.5]]
checkpoints:
  - [40, 40]
  - [260, 40]
  - [[220, 150], [300, 150]]
  - [150, 260]
  - [[0, 150], [80, 150]]
checkpoint_radius: 25
start: [[30, 165, 270], [55, 185, 270], [30, 205, 270], [55, 225, 270]]
"""
    compiled = tracks.parse(text, source="narrowed.yaml").compiled
    assert compiled.track_position_alt.shape[0] >= 1
    assert np.all(compiled.start_arc < 0.0)  # behind the finish line, on the last leg
    assert np.all(compiled.start_arc > compiled.checkpoint_arc[-2] - compiled.lap_length)
