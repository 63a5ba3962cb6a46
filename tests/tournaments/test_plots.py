"""Pictures of evolution runs: written whole, in the format their name asks for."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from matplotlib.figure import Figure
from PIL import Image, ImageFont

from tournaments import plots


def test_fitness_plot_writes_a_png(tmp_path: Path) -> None:
    out = plots.fitness_plot([0.0, 1.0, 2.5], [0.0, 0.5, 1.0], tmp_path / "fitness.png",
                             title="run")
    assert out == tmp_path / "fitness.png"
    with Image.open(out) as img:
        assert img.format == "PNG" and img.size == (660, 396)  # 6.0 x 3.6 in at 110 dpi
    assert [p.name for p in tmp_path.iterdir()] == ["fitness.png"]


def test_an_interrupted_figure_leaves_the_older_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    out = tmp_path / "curves.png"
    out.write_bytes(b"before")
    real_savefig = Figure.savefig

    def interrupted(self: Figure, fname: object, **kwargs: object) -> None:
        real_savefig(self, fname, **kwargs)
        assert str(fname).endswith(".tmp.png")  # matplotlib picks the format by suffix
        raise KeyboardInterrupt

    monkeypatch.setattr(Figure, "savefig", interrupted)
    with pytest.raises(KeyboardInterrupt):
        plots.curves_plot({"fixed": np.ones((2, 3))}, out)
    assert out.read_bytes() == b"before"
    assert [p.name for p in tmp_path.iterdir()] == ["curves.png"]


def test_a_trace_title_is_wrapped_in_a_band_above_the_track(tmp_path: Path) -> None:
    import tracks
    from tracks.render import draw_background

    track = tracks.load("oval")
    title = "sensor on classic+oval+chicane+speedway, random starts: progress " + ", ".join(
        ["17.55"] * 12)
    xy = np.zeros((3, 2, 2)) + 50.0
    out = plots.trace_picture(track, xy, tmp_path / "trace.png", scale=1.0, title=title)
    background = draw_background(track, 1.0)
    with Image.open(out) as img:
        assert img.width == background.width and img.height > background.height
        band = img.height - background.height
    font = ImageFont.load_default(size=14)
    lines = plots._wrap(title, font, background.width - 2 * 5)  # 5: the band's margin
    assert len(lines) > 1 and " ".join(lines) == title  # every word, none cut off
    assert all(font.getlength(line) <= background.width - 10 for line in lines)
    assert band >= 14 * len(lines)  # letters of 14 pixels at least, one row a line


def test_the_specialists_plot_names_its_shaded_ranges(tmp_path: Path,
                                                       monkeypatch: pytest.MonkeyPatch) -> None:
    from tournaments import report

    figures: list[Figure] = []
    real = plots.save_figure
    monkeypatch.setattr(plots, "save_figure",
                        lambda fig, out, **kw: (figures.append(fig), real(fig, out, **kw))[1])
    runs = np.array([[0.0, 1.0, 1.5], [0.5, 1.2, 2.0]])
    report._specialists_plot({"specialist": runs, "from scratch": runs / 2}, tmp_path / "s.png")
    legend = figures[0].axes[0].get_legend()
    texts = [t.get_text().replace("\n", " ") for t in legend.get_texts()]
    assert texts == ["specialist (mean of 2)", "specialist: lowest to highest run",
                     "from scratch (mean of 2)", "from scratch: lowest to highest run"]
