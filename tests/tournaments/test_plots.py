"""Pictures of evolution runs: written whole, in the format their name asks for."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from matplotlib.figure import Figure
from PIL import Image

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
