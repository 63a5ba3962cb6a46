"""Animated GIFs written a frame at a time, in memory that does not grow with the frames.

Pillow's own writer (``Image.save(..., save_all=True)``) keeps every frame until the end: a
long race at a large scale needed gigabytes. :func:`write_gif` streams instead, with Pillow's
GIF encoder for each frame: one palette for the whole animation (taken from the first frame,
which holds the track, every car and the panel), each frame cut to the rectangle that changed
since the one before, its pixels that did not change left transparent (the frame before shows
through, and the runs of one index compress well), and a frame equal to the one before merged
into it (its time added). At most three frames are held at once.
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
from tracks.files import ANIMATION_MARK

#: Palette size of GIFs: colours of the pictures, and one more index that stands for "as the
#: frame before" (:data:`UNCHANGED`).
GIF_COLOURS = 128
#: The palette index of a pixel left as the frame before showed it (transparent).
UNCHANGED = GIF_COLOURS - 1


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
    shown: Image.Image | None = None  # the last frame written: what a viewer shows
    held_delay = 0
    for rgb in frames:
        picture = Image.fromarray(np.ascontiguousarray(rgb), "RGB")
        if palette is None:
            # Quantised to the pictures' colours alone, so that no pixel takes UNCHANGED.
            palette = picture.quantize(colors=UNCHANGED, method=Image.Quantize.MEDIANCUT)
            colours = (palette.getpalette() or [])[: 3 * UNCHANGED]
            table = colours + [0] * (3 * GIF_COLOURS - len(colours))
            whole = palette.copy()
            whole.putpalette(table)
            header, _ = GifImagePlugin.getheader(whole, info={"loop": 0, "duration": delay})
            out.write(b"".join(header))
            out.write(b"\x21\xfe" + bytes([len(ANIMATION_MARK)]) + ANIMATION_MARK + b"\x00")
        elif held is not None and picture.size != held.size:
            raise ValueError(f"{target}: frames of {held.size} and {picture.size} pixels in "
                             "one GIF")
        # Each pixel takes its nearest palette colour (the median cut's own picture moves
        # some to their box's mean).
        frame = picture.quantize(palette=palette, dither=Image.Dither.NONE)
        if held is not None and ImageChops.subtract_modulo(frame, held).getbbox(
                alpha_only=False) is None:  # the same picture: the one before shows longer
            held_delay += delay
            continue
        if held is not None:
            _write_frame(out, held, shown, held_delay)
            shown = held
        held, held_delay = frame, delay
    if held is None:
        raise ValueError(f"{target}: a GIF needs at least one frame")
    _write_frame(out, held, shown, held_delay)
    out.write(b";")  # the GIF trailer


def _write_frame(out: IO[bytes], frame: Image.Image, shown: Image.Image | None,
                 delay: int) -> None:
    """Append one frame, shown ``delay`` ms: whole (the first), else cut to the rectangle
    where it differs from ``shown``, the frame before, with the pixels equal to that frame's
    :data:`UNCHANGED`."""
    if shown is None:
        out.write(b"".join(GifImagePlugin.getdata(frame, duration=delay)))
        return
    box = ImageChops.subtract_modulo(frame, shown).getbbox(alpha_only=False)
    assert box is not None  # equal frames were merged
    part = np.array(frame.crop(box))
    part[part == np.asarray(shown.crop(box))] = UNCHANGED
    cut = Image.fromarray(part, "P")
    colours = (frame.getpalette() or [])[: 3 * UNCHANGED]
    cut.putpalette(colours + [0] * (3 * GIF_COLOURS - len(colours)))
    out.write(b"".join(GifImagePlugin.getdata(cut, offset=box[:2], duration=delay,
                                              transparency=UNCHANGED, disposal=1)))
