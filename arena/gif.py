"""Animated GIFs written a frame at a time, in memory that does not grow with the frames.

Pillow's own writer (``Image.save(..., save_all=True)``) keeps every frame until the end: a
long race at a large scale needed gigabytes. :func:`write_gif` streams instead, with Pillow's
GIF encoder for each frame: one palette for the whole animation (taken from the first frame,
which holds the track, every car and the panel), each frame cut to the rectangle that changed
since the one before, and a frame equal to the one before merged into it (its time added).
At most two frames are held at once.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from pathlib import Path
from typing import IO

import numpy as np
from numpy.typing import NDArray
from PIL import GifImagePlugin, Image, ImageChops

from tracks.atomic import write_atomic

#: Palette size of GIFs.
GIF_COLOURS = 128


def write_gif(
    frames: Iterable[NDArray[np.uint8]], path: str | os.PathLike[str], *, fps: float = 30.0
) -> Path:
    """Write ``frames`` as an animated GIF that loops for ever; returns the path.

    Args:
        frames: ``(H, W, 3)`` uint8 pictures, all of one size, at least one.
        path: the file to write (replaced only once the whole animation is written).
        fps: frames a second (each frame shows for ``round(1000 / fps)`` ms, GIF's delays
            being whole hundredths of a second).

    Raises:
        ValueError: no frames, or frames of different sizes.
    """
    if not fps > 0:
        raise ValueError(f"fps: must be positive, got {fps}")
    delay = round(1000 / fps)
    target = Path(path)
    return write_atomic(target, lambda out: _stream(frames, out, delay, target), binary=True)


def _stream(frames: Iterable[NDArray[np.uint8]], out: IO[bytes], delay: int,
            target: Path) -> None:
    """Write the whole GIF of ``frames`` into ``out``, each shown ``delay`` ms."""
    palette: Image.Image | None = None
    held: Image.Image | None = None  # the frame to write next, before its delay is known
    held_box = (0, 0, 0, 0)
    held_delay = 0
    for rgb in frames:
        picture = Image.fromarray(np.ascontiguousarray(rgb), "RGB")
        if palette is None:
            palette = picture.quantize(colors=GIF_COLOURS, method=Image.Quantize.MEDIANCUT)
            header, _ = GifImagePlugin.getheader(palette.copy(),
                                                 info={"loop": 0, "duration": delay})
            out.write(b"".join(header))
        elif held is not None and picture.size != held.size:
            raise ValueError(f"{target}: frames of {held.size} and {picture.size} pixels in "
                             "one GIF")
        # Each pixel takes its nearest palette colour (the median cut's own picture moves
        # some to their box's mean).
        frame = picture.quantize(palette=palette, dither=Image.Dither.NONE)
        if held is None:
            held, held_box, held_delay = frame, (0, 0, *frame.size), delay
            continue
        box = ImageChops.subtract_modulo(frame, held).getbbox(alpha_only=False)
        if box is None:  # the same picture: the one before shows for longer
            held_delay += delay
            continue
        _write_frame(out, held, held_box, held_delay)
        held, held_box, held_delay = frame, box, delay
    if held is None:
        raise ValueError(f"{target}: a GIF needs at least one frame")
    _write_frame(out, held, held_box, held_delay)
    out.write(b";")  # the GIF trailer


def _write_frame(out: IO[bytes], frame: Image.Image, box: tuple[int, int, int, int],
                 delay: int) -> None:
    """Append one frame, cut to ``box`` (left, top, right, bottom pixels), shown ``delay`` ms."""
    part = frame if box == (0, 0, *frame.size) else frame.crop(box)
    out.write(b"".join(GifImagePlugin.getdata(part, offset=box[:2], duration=delay)))
