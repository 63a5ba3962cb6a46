"""Animated GIFs written a frame at a time (arena.gif)."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from arena.gif import GIF_COLOURS, write_gif


def _frames(positions: list[int], size: tuple[int, int] = (60, 40)) -> list[np.ndarray]:
    """A grey field with a red square at each of ``positions`` (pixels from the left)."""
    w, h = size
    out = []
    for x in positions:
        f = np.full((h, w, 3), 200, np.uint8)
        f[10:18, x : x + 8] = (220, 30, 30)
        out.append(f)
    return out


def test_every_frame_reads_back_as_drawn(tmp_path: Path) -> None:
    frames = _frames([0, 1, 1, 2, 3, 3, 3, 4])  # pictures repeat
    out = write_gif(iter(frames), tmp_path / "a.gif", fps=20)
    with Image.open(out) as gif:
        assert gif.size == (60, 40) and gif.info["loop"] == 0
        shown = []
        for k in range(gif.n_frames):
            gif.seek(k)
            shown.append((np.asarray(gif.convert("RGB")), gif.info["duration"]))
    # The palette holds both colours exactly, so each distinct picture comes back as drawn;
    # a picture equal to the one before is merged into it, shown twice as long.
    expect: list[tuple[np.ndarray, int]] = []
    for f in frames:
        if expect and np.array_equal(expect[-1][0], f):
            expect[-1] = (f, expect[-1][1] + 50)
        else:
            expect.append((f, 50))
    assert [d for _, d in expect] == [50, 100, 50, 150, 50]
    assert [d for _, d in shown] == [d for _, d in expect]
    for (got, _), (want, _) in zip(shown, expect, strict=True):
        np.testing.assert_array_equal(got, want)


def test_many_colours_share_one_palette(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    frames = [rng.integers(0, 256, (30, 40, 3), dtype=np.uint8) for _ in range(3)]
    out = write_gif(frames, tmp_path / "noise.gif")
    with Image.open(out) as gif:
        assert gif.n_frames == 3
        assert len(gif.getpalette() or []) // 3 <= GIF_COLOURS


def test_bad_input_leaves_no_file(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="at least one frame"):
        write_gif([], tmp_path / "none.gif")
    with pytest.raises(ValueError, match=r"frames of \(60, 40\) and \(40, 30\) pixels"):
        write_gif([_frames([0])[0], np.zeros((30, 40, 3), np.uint8)], tmp_path / "mixed.gif")
    with pytest.raises(ValueError, match="fps"):
        write_gif(_frames([0, 1]), tmp_path / "still.gif", fps=0)
    assert list(tmp_path.iterdir()) == []  # nothing written, no temporary file left


_PEAK = textwrap.dedent("""
    import resource, sys
    import numpy as np
    from arena.gif import write_gif
    n = int(sys.argv[1])
    def frames():
        for k in range(n):
            f = np.full((450, 600, 3), 200, np.uint8)
            f[200:220, k % 580 : k % 580 + 20] = (220, 30, 30)
            yield f
    write_gif(frames(), sys.argv[2])
    print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)  # KiB on Linux
""")


@pytest.mark.skipif(sys.platform != "linux", reason="ru_maxrss in KiB is Linux's")
def test_memory_does_not_grow_with_the_frames(tmp_path: Path) -> None:
    """Ten times the frames of 600 x 450 pixels, about the same peak memory: holding every
    frame (as Pillow's own writer does) would add at least 270 x 270 kB (one byte a pixel)."""
    peaks = {}
    for n in (30, 300):
        run = subprocess.run([sys.executable, "-c", _PEAK, str(n), str(tmp_path / f"{n}.gif")],
                             capture_output=True, text=True, check=True)
        peaks[n] = int(run.stdout.strip())
    assert peaks[300] - peaks[30] < 20_000  # KiB
    with Image.open(tmp_path / "300.gif") as gif:
        assert gif.n_frames == 300


def test_pixels_that_stay_are_left_transparent(tmp_path: Path) -> None:
    """Two squares moving at opposite corners of a speckled picture: each frame's changed
    rectangle is nearly the whole picture, yet only the squares' pixels are written again,
    so ten frames take less than twice the room of one; every frame reads back as drawn."""
    rng = np.random.default_rng(3)
    colours = rng.integers(0, 256, (48, 3), dtype=np.uint8)
    field = colours[rng.integers(0, 48, (60, 80))]
    frames = []
    for k in range(10):
        f = field.copy()
        f[2:8, 2 + k : 8 + k] = (255, 0, 0)
        f[52:58, 70 - k : 76 - k] = (0, 0, 255)
        frames.append(f)
    one = write_gif(frames[:1], tmp_path / "one.gif").stat().st_size
    ten = write_gif(frames, tmp_path / "ten.gif")
    assert ten.stat().st_size < 2 * one
    with Image.open(ten) as gif:
        assert gif.n_frames == 10
        for k, want in enumerate(frames):
            gif.seek(k)
            np.testing.assert_array_equal(np.asarray(gif.convert("RGB")), want)
