"""Pictures of evolution: fitness curves (matplotlib, Agg) and movement traces (Pillow).

* :func:`fitness_plot`: best and mean fitness per generation of one run.
* :func:`curves_plot`: the paper's figures 2, 3, 4, 6, 9, 11, 12: the best fitness per
  generation averaged over runs, one line per regime, with the spread over runs shaded.
* :func:`trace_picture`: the paper's figures 5, 7, 10: where a car drove, drawn over the track.

Figures are drawn on a :class:`matplotlib.figure.Figure` with the Agg canvas directly, so no
global pyplot state or display is involved.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from numpy.typing import NDArray
from PIL import Image, ImageDraw, ImageFont

import tracks as tracks_lib
from tracks.atomic import write_atomic_path
from tracks.render import draw_background, save_picture, to_pixels

#: Letter size of a picture's title band (:func:`title_band`), pixels.
TITLE_PIXELS = 14.0
#: Colours of the title band and its text (RGB).
TITLE_BACKGROUND, TITLE_TEXT = (40, 40, 46), (245, 245, 245)
#: Colours of the traces of successive cars (RGB).
TRACE_COLOURS = ((200, 30, 60), (30, 110, 200), (20, 150, 70), (150, 60, 180), (230, 140, 20))


def _wrap(title: str, font: Any, width: float) -> list[str]:
    """``title`` in lines at most ``width`` pixels wide, broken at spaces (a word wider than
    that is a line of its own)."""
    lines: list[str] = []
    for word in title.split():
        if lines and font.getlength(f"{lines[-1]} {word}") <= width:
            lines[-1] += f" {word}"
        else:
            lines.append(word)
    return lines


def title_band(img: Image.Image, title: str, *, pixels: float = TITLE_PIXELS) -> Image.Image:
    """``img`` under a dark band that holds ``title`` in letters ``pixels`` high, wrapped to
    the picture's width: the whole title shows, however long, and covers nothing.

    Args:
        img: the picture, RGB.
        title: the text.
        pixels: the letters' size, pixels.

    Returns:
        A new RGB picture, as wide as ``img`` and taller by the band.
    """
    font = ImageFont.load_default(size=max(6, round(pixels)))
    pad = max(3, round(pixels / 3))
    lines = _wrap(title, font, img.width - 2 * pad)
    step = round(pixels * 1.25)
    band = 2 * pad + step * len(lines)
    out = Image.new("RGB", (img.width, img.height + band), TITLE_BACKGROUND)
    draw = ImageDraw.Draw(out)
    for k, line in enumerate(lines):
        draw.text((pad, pad + k * step), line, fill=TITLE_TEXT, font=font)
    out.paste(img, (0, band))
    return out


def save_figure(
    fig: Figure, out: str | os.PathLike[str], *, dpi: int = 110, tight: bool = False
) -> Path:
    """Draw ``fig`` on the Agg canvas (its layout tightened with ``tight``) and write it to
    ``out`` atomically (the format follows the suffix); returns the path."""
    FigureCanvasAgg(fig)
    if tight:
        fig.tight_layout()
    return write_atomic_path(out, lambda tmp: fig.savefig(tmp, dpi=dpi), keep_suffix=True)


def fitness_plot(
    best: Sequence[float] | NDArray[Any],
    mean: Sequence[float] | NDArray[Any],
    out: str | os.PathLike[str],
    *,
    title: str = "",
) -> Path:
    """Best and mean fitness per generation of one run, written as a PNG.

    Args:
        best: (generations,) best fitness of each generation.
        mean: (generations,) mean fitness of each generation.
        out: the picture to write.
        title: the figure's title.
    """
    best_a = np.asarray(best, dtype=float)
    mean_a = np.asarray(mean, dtype=float)
    fig = Figure(figsize=(6.0, 3.6))
    ax = fig.subplots()
    gens = np.arange(best_a.shape[0])
    ax.plot(gens, best_a, label="best", color="#c81e3c")
    ax.plot(gens, mean_a, label="mean", color="#1e6ec8")
    ax.set_xlabel("generation")
    ax.set_ylabel("fitness (checkpoints)")
    ax.set_ylim(bottom=min(0.0, float(np.min(mean_a, initial=0.0))))
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right")
    if title:
        ax.set_title(title, fontsize=10)
    return save_figure(fig, out, tight=True)


def curves_plot(
    curves: Mapping[str, NDArray[Any]],
    out: str | os.PathLike[str],
    *,
    title: str = "",
    reference: Mapping[str, float] | None = None,
) -> Path:
    """Mean over runs of the best fitness per generation, one line per label.

    Args:
        curves: label -> (runs, generations) best fitness of each run and generation.
        out: the picture to write.
        title: the figure's title.
        reference: label -> a value drawn as a dashed line of the same colour (for example the
            paper's Table 1 figure).
    """
    fig = Figure(figsize=(6.0, 3.6))
    ax = fig.subplots()
    colours = ["#c81e3c", "#1e6ec8", "#14964a", "#963cb4"]
    for k, (label, runs) in enumerate(curves.items()):
        data = np.atleast_2d(np.asarray(runs, dtype=float))
        colour = colours[k % len(colours)]
        gens = np.arange(data.shape[1])
        mean = data.mean(axis=0)
        ax.plot(gens, mean, color=colour, label=f"{label} (mean of {data.shape[0]})")
        if data.shape[0] > 1:
            ax.fill_between(gens, data.min(axis=0), data.max(axis=0), color=colour, alpha=0.15,
                            label=f"{label}: lowest to highest run")
        if reference and label in reference:
            ax.axhline(reference[label], color=colour, linestyle="--", linewidth=1.0)
    ax.set_xlabel("generation")
    ax.set_ylabel("best fitness (checkpoints)")
    ax.set_ylim(bottom=0.0)
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize=8)  # four entries: where they hide the least
    if title:
        ax.set_title(title, fontsize=10)
    return save_figure(fig, out, tight=True)


def trace_picture(
    track: tracks_lib.Track,
    xy: NDArray[Any],
    out: str | os.PathLike[str],
    *,
    scale: float = 2.0,
    title: str = "",
) -> Path:
    """The paths of K cars drawn over the track, each from a circle (start) to a square (end).

    Args:
        track: the track.
        xy: (steps + 1, K, 2) car centres every step, units.
        out: the picture to write (PNG).
        scale: pixels per track unit.
        title: written above the track in a band of its own, wrapped at spaces to the
            picture's width (:func:`title_band`).
    """
    positions = np.asarray(xy, dtype=float)
    if positions.ndim != 3 or positions.shape[2] != 2:
        raise ValueError(f"xy must have shape (steps + 1, K, 2), got {positions.shape}")
    img = draw_background(track, scale)
    draw = ImageDraw.Draw(img)
    width = max(1, round(scale))
    r = 3.0 * scale
    for k in range(positions.shape[1]):
        colour = TRACE_COLOURS[k % len(TRACE_COLOURS)]
        points = to_pixels(positions[:, k], scale)
        if len(points) > 1:
            draw.line(points, fill=colour, width=width, joint="curve")
        (x0, y0), (x1, y1) = points[0], points[-1]
        draw.ellipse((x0 - r, y0 - r, x0 + r, y0 + r), outline=colour, width=width)
        draw.rectangle((x1 - r, y1 - r, x1 + r, y1 + r), fill=colour)
    if title:
        img = title_band(img, title, pixels=max(TITLE_PIXELS, 6.0 * scale))
    path = Path(out)
    save_picture(img, path)
    return path


__all__ = ["curves_plot", "fitness_plot", "title_band", "trace_picture"]
