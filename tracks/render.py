"""Pictures of tracks (Pillow): drivable area, walls, numbered checkpoints, start grid and
race-direction arrows.

:func:`draw_background` gives the picture without title, for renderers that draw cars on top;
:func:`to_pixels` maps track units to its pixels. Pixel (0, 0) is the track's (0, 0); both
grow right and down, so the picture is the track as seen on screen.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike
from PIL import Image, ImageDraw, ImageFont
from PIL.PngImagePlugin import PngInfo
from shapely.geometry import MultiPolygon, Polygon

from tracks.atomic import write_atomic_path
from tracks.files import PICTURE_MARK
from tracks.geometry import car_footprint
from tracks.schema import CAR_LENGTH, CAR_WIDTH, Track, TrackError

WALL = (62, 64, 70)
"""Colour of walls and of everything outside the boundary."""
ROAD = (226, 224, 214)
"""Colour of the drivable area."""
EDGE = (30, 30, 34)
"""Colour of wall outlines."""
ARROW = (160, 158, 150)
"""Colour of the race-direction arrows."""
AIM = (40, 110, 200)
"""Colour of aim points and their radius."""
GATE = (220, 110, 20)
"""Colour of gates."""
FINISH = (200, 30, 60)
"""Colour of the last checkpoint (the finish line)."""
CAR = (250, 250, 250)
"""Fill of the start-grid cars."""
ARROW_SPACING = 70.0
"""Units along the reference line between race-direction arrows."""
PNG_COLOURS = 64
"""Palette size of saved PNG pictures."""
KEY_COLOURS = (WALL, ROAD, EDGE, ARROW, AIM, GATE, FINISH, CAR)
"""The colours the pictures' key names: every saved PNG's palette holds them exactly, so that
no picture, however many gates or however much wall it shows, merges two of them."""
SUPERSAMPLE = 2
"""Pictures are drawn this many times larger, then reduced (smooth edges)."""
MAX_PICTURE_PIXELS = 40_000_000
"""Most pixels (width x height) of a track picture: about 6300 x 6300, a 2000 x 2000 track at
scale 3.16 (drawn :data:`SUPERSAMPLE` times larger first, such a picture takes about 1.2 GB of
memory while it is drawn)."""
MIN_PICTURE_SIDE = 16
"""Fewest pixels along the shorter side of a picture that ``racearena tracks render`` draws
(a smaller one shows nothing)."""


def to_pixels(xy: ArrayLike, scale: float) -> list[tuple[float, float]]:
    """Track positions (..., 2) in units -> pixel positions in a picture drawn at ``scale``."""
    a = np.asarray(xy, dtype=float).reshape(-1, 2) * scale
    return [(float(x), float(y)) for x, y in a]


def picture_size(track: Track, scale: float) -> tuple[int, int]:
    """(width, height) in pixels of a picture of ``track`` at ``scale`` pixels per unit."""
    return (max(1, math.ceil(track.size[0] * scale)), max(1, math.ceil(track.size[1] * scale)))


def _significant(x: float, up: bool) -> float:
    """``x`` to 3 significant digits, rounded up or down."""
    step = 10.0 ** (math.floor(math.log10(x)) - 2)
    return (math.ceil(x / step) if up else math.floor(x / step)) * step


def _megapixels(pixels: int) -> str:
    """``pixels`` in megapixels to 3 significant digits, or as many more as tell it from the
    limit (``40.0061``, not ``40``, for a picture just over it)."""
    digits = 3
    while (pixels != MAX_PICTURE_PIXELS and digits < 12
           and float(f"{pixels / 1e6:.{digits}g}") == MAX_PICTURE_PIXELS / 1e6):
        digits += 1
    return f"{pixels / 1e6:.{digits}g}"


def _picture_pixels(track: Track, scale: float, titled: bool) -> tuple[int, int]:
    """(width, height) of the picture at ``scale``, with the title band when ``titled``."""
    width, height = picture_size(track, scale)
    return width, height + (title_height(scale) if titled else 0)


def picture_problem(track: Track, scale: float, *, minimum: bool = True,
                    titled: bool = False) -> str | None:
    """Why a picture of ``track`` cannot be drawn at ``scale``, or None when it can.

    The picture (with ``titled``, the track and :func:`render_track`'s title band above it)
    may have at most :data:`MAX_PICTURE_PIXELS` pixels and (with ``minimum``) at least
    :data:`MIN_PICTURE_SIDE` pixels along the track's shorter side. The reason reads after
    the scale, as in ``f"scale {scale:g} {reason}"``: ``"gives a picture of 16000 x 16000
    pixels (256 megapixels), more than the limit of 40 megapixels; at most 3.16 for this track
    (2000 x 2000 units)"``.
    """
    if isinstance(scale, bool) or not isinstance(scale, int | float):
        return f"is not a number ({type(scale).__name__})"
    if not (math.isfinite(scale) and scale > 0):
        return "is not a finite number above 0"
    w, h = track.size
    units = f"this track ({w:g} x {h:g} units)"
    if max(w, h) * scale > 1e15:  # far beyond the limit (and ceil() of 1e300 is too long)
        size = f"{w * scale:.3g} x {h * scale:.3g} pixels"
    else:
        width, height = _picture_pixels(track, scale, titled)
        size = f"{width} x {height} pixels ({_megapixels(width * height)} megapixels)"
        if width * height <= MAX_PICTURE_PIXELS:
            track_width, track_height = picture_size(track, scale)
            if minimum and min(track_width, track_height) < MIN_PICTURE_SIDE:
                low = _significant(MIN_PICTURE_SIDE / min(w, h), up=True)
                return (f"gives a picture of {track_width} x {track_height} pixels, less than "
                        f"{MIN_PICTURE_SIDE} pixels a side; at least {low:g} for {units}")
            return None
    high = _significant(math.sqrt(MAX_PICTURE_PIXELS / (w * h)), up=False)
    while math.prod(_picture_pixels(track, high, titled)) > MAX_PICTURE_PIXELS:
        high = _significant(high * 0.999, up=False)
    return (f"gives a picture of {size}, more than the limit of "
            f"{MAX_PICTURE_PIXELS / 1e6:g} megapixels; at most {high:g} for {units}")


def _font(pixels: float) -> ImageFont.FreeTypeFont | ImageFont.ImageFont:
    return ImageFont.load_default(size=max(6, round(pixels)))


def _polygons(area: Polygon | MultiPolygon) -> Sequence[Polygon]:
    return list(area.geoms) if isinstance(area, MultiPolygon) else [area]


def _draw_area(draw: ImageDraw.ImageDraw, track: Track, s: float) -> None:
    line = max(1, round(s))
    for poly in _polygons(track.drivable_area()):
        if poly.is_empty:
            continue
        draw.polygon(to_pixels(poly.exterior.coords, s), fill=ROAD, outline=EDGE, width=line)
        for hole in poly.interiors:
            draw.polygon(to_pixels(hole.coords, s), fill=WALL, outline=EDGE, width=line)


def _draw_arrows(draw: ImageDraw.ImageDraw, track: Track, s: float) -> None:
    line = np.asarray(track.compiled.reference_line, dtype=float)
    closed = np.vstack([line, line[:1]])
    arc = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(closed, axis=0).T))])
    lap = float(arc[-1])
    n = max(3, int(lap // ARROW_SPACING))
    size = 6.0
    for k in range(n):
        at = (k + 0.5) * lap / n
        p = np.array([np.interp(at, arc, closed[:, 0]), np.interp(at, arc, closed[:, 1])])
        q = np.array([np.interp(at + 3, arc, closed[:, 0]), np.interp(at + 3, arc, closed[:, 1])])
        d = q - p
        d = d / max(float(np.hypot(*d)), 1e-9)
        n_ = np.array([-d[1], d[0]])
        tip, back = p + d * size, p - d * size
        chevron = [back + n_ * size, tip, back - n_ * size]
        draw.line(to_pixels(chevron, s), fill=ARROW, width=max(1, round(1.5 * s)), joint="curve")


def _draw_grid(draw: ImageDraw.ImageDraw, track: Track, s: float) -> None:
    """Each start slot as the car's rectangle, its front shaded; the pole's front in red."""
    for k, slot in enumerate(track.start):
        car = car_footprint(slot)
        draw.polygon(
            to_pixels(car.exterior.coords, s), fill=CAR, outline=EDGE, width=max(1, round(s))
        )
        h = math.radians(slot.heading)
        c, n = (math.cos(h), math.sin(h)), (-math.sin(h), math.cos(h))
        half_l, half_w = CAR_LENGTH / 2, CAR_WIDTH / 2
        front = [
            (slot.x + c[0] * half_l, slot.y + c[1] * half_l),
            (slot.x + n[0] * half_w * 0.8, slot.y + n[1] * half_w * 0.8),
            (slot.x - n[0] * half_w * 0.8, slot.y - n[1] * half_w * 0.8),
        ]
        draw.polygon(to_pixels(front, s), fill=FINISH if k == 0 else EDGE)


def _draw_checkpoints(
    draw: ImageDraw.ImageDraw,
    track: Track,
    s: float,
    font: ImageFont.ImageFont | ImageFont.FreeTypeFont,
) -> None:
    last = len(track.checkpoints) - 1
    for i, cp in enumerate(track.checkpoints):
        colour = FINISH if i == last else (GATE if cp.is_gate else AIM)
        label = f"{i} finish" if i == last else str(i)
        if cp.end is None:
            (x, y), r = cp.point, track.checkpoint_radius
            w, h = track.size
            if r < max(math.hypot(x - cx, y - cy) for cx in (0, w) for cy in (0, h)):
                # (A circle round the whole picture is not drawn: nothing of it would show,
                # and Pillow takes minutes over a huge one.)
                box = to_pixels([(x - r, y - r), (x + r, y + r)], s)
                draw.ellipse([box[0], box[1]], outline=colour, width=max(1, round(s)))
            dot = to_pixels([(x - 2.5, y - 2.5), (x + 2.5, y + 2.5)], s)
            draw.ellipse([dot[0], dot[1]], fill=colour)
            at = (x, y - 8)
        else:
            draw.line(to_pixels([cp.point, cp.end], s), fill=colour, width=max(2, round(2 * s)))
            at = cp.center
        stroke = max(1, round(s))
        xy = _inside(draw, to_pixels([at], s)[0], label, font, stroke)
        draw.text(xy, label, fill=colour, font=font, anchor="mb", stroke_width=stroke,
                  stroke_fill=ROAD)


def _inside(
    draw: ImageDraw.ImageDraw,
    xy: tuple[float, float],
    label: str,
    font: ImageFont.ImageFont | ImageFont.FreeTypeFont,
    stroke: int,
) -> tuple[float, float]:
    """Where to anchor (middle, bottom) ``label`` near ``xy`` so that all of it lies inside
    the picture (a label at an edge of the track moves in, not off the picture)."""
    width, height = draw.im.size
    left, top, right, bottom = draw.textbbox(xy, label, font=font, anchor="mb",
                                             stroke_width=stroke)
    dx = max(0.0, -left) - max(0.0, right - width)
    dy = max(0.0, -top) - max(0.0, bottom - height)
    return xy[0] + dx, xy[1] + dy


def draw_background(track: Track, scale: float = 2.0) -> Image.Image:
    """The track without title: walls, drivable area, arrows, checkpoints and start grid.

    Args:
        track: the track.
        scale: pixels per track unit.

    Returns:
        An RGB picture of :func:`picture_size` pixels.

    Raises:
        TrackError: the picture would have more than :data:`MAX_PICTURE_PIXELS` pixels
            (:func:`picture_problem`), or the scale is not a number above 0.
    """
    problem = picture_problem(track, scale, minimum=False)
    if problem is not None:
        shown = f"{scale:g}" if isinstance(scale, int | float) else repr(scale)
        raise TrackError(track.source, "", f"scale {shown} {problem}")
    big = scale * SUPERSAMPLE
    size = picture_size(track, scale)
    img = Image.new("RGB", (size[0] * SUPERSAMPLE, size[1] * SUPERSAMPLE), WALL)
    draw = ImageDraw.Draw(img)
    font = _font(11 * big)
    _draw_area(draw, track, big)
    _draw_arrows(draw, track, big)
    _draw_checkpoints(draw, track, big, font)
    _draw_grid(draw, track, big)
    return img.resize(size, Image.Resampling.LANCZOS)


def title_height(scale: float) -> int:
    """Pixels of the title band above a :func:`render_track` picture drawn at ``scale``."""
    _, top, _, bottom = _font(max(9.0, 11 * scale)).getbbox("Hg")
    return math.ceil(bottom - top) + 2 * _pad(scale)


def _pad(scale: float) -> int:
    return max(2, round(2 * scale))


def render_track(track: Track, out: str | Path | None = None, *, scale: float = 2.0) -> Image.Image:
    """A picture of ``track`` with its name, size and lap length as a title, in a band of
    :func:`title_height` pixels above the track (so that it hides nothing of it).

    Args:
        track: the track.
        out: where to save the picture (the format follows the suffix, e.g. ``.png``), or None.
        scale: pixels per track unit.

    Returns:
        The RGB picture: :func:`picture_size` wide, and as high as that size and the title
        band together; the track's (0, 0) at pixel (0, :func:`title_height`).

    Raises:
        TrackError: as :func:`draw_background`, the title band counted in the pixels.
    """
    problem = picture_problem(track, scale, minimum=False, titled=True)
    if problem is not None:
        raise TrackError(track.source, "", f"scale {scale:g} {problem}")
    track_picture = draw_background(track, scale)
    band = title_height(scale)
    img = Image.new("RGB", (track_picture.width, track_picture.height + band), WALL)
    img.paste(track_picture, (0, band))
    draw = ImageDraw.Draw(img)
    pad = _pad(scale)
    room = img.width - 2 * pad
    size = max(9.0, 11 * scale)
    name_size = f"{track.name}  {track.size[0]:g} x {track.size[1]:g}"
    # In a small picture, smaller letters (to 6 pixels), then without the lap, the size.
    for title in (f"{name_size}  lap {track.lap_length:.0f}", name_size, track.name):
        font = _font(min(size, size * room / max(draw.textlength(title, font=_font(size)), 1)))
        if draw.textlength(title, font=font) <= room:
            break
    draw.text((pad, band / 2), title, fill=CAR, font=font, anchor="lm")
    if out is not None:
        save_picture(img, out)
    return img


#: Pillow's save options that write :data:`tracks.files.PICTURE_MARK` into a picture of each
#: format racearena writes (PNG: a ``Software`` text), so that it may replace it later.
_MARKED_BY: dict[str, dict[str, bytes | str]] = {
    "PNG": {},
    "JPEG": {"comment": PICTURE_MARK},
    "GIF": {"comment": PICTURE_MARK},
    "WEBP": {"xmp": PICTURE_MARK},
    "TIFF": {"description": PICTURE_MARK.decode()},
}
PICTURE_SUFFIXES = (".png", ".jpg", ".jpeg", ".gif", ".webp", ".tif", ".tiff")
"""The suffixes of the pictures :func:`save_picture` writes."""


def picture_format(out: str | Path) -> str | None:
    """Pillow's name of the format of a picture named ``out`` (``PNG``, ``JPEG``, ...), None
    where :func:`save_picture` writes no such picture."""
    suffix = Path(out).suffix.lower()
    return Image.registered_extensions().get(suffix) if suffix in PICTURE_SUFFIXES else None


def save_picture(img: Image.Image, out: str | Path) -> None:
    """Save a picture atomically, marked as racearena's (:data:`tracks.files.PICTURE_MARK`);
    PNGs get a 64-colour palette (a third of the size, the same look).

    Raises:
        ValueError: the suffix is none of :data:`PICTURE_SUFFIXES`.
        OSError: the file cannot be written.
    """
    kind = picture_format(out)
    if kind is None:
        raise ValueError(f"pictures are {', '.join(PICTURE_SUFFIXES)} files")
    if kind == "PNG":
        img = _paletted(img)

    def fill(tmp: Path) -> None:
        if kind == "PNG":
            info = PngInfo()
            info.add_text("Software", PICTURE_MARK.decode())
            img.save(tmp, format=kind, optimize=True, pnginfo=info)
        else:
            img.save(tmp, format=kind, **_MARKED_BY[kind])

    write_atomic_path(out, fill, keep_suffix=True)


def _paletted(img: Image.Image) -> Image.Image:
    """``img`` with at most :data:`PNG_COLOURS` colours: :data:`KEY_COLOURS` exactly, and the
    rest (edges, blends, cars' colours) from a median cut.

    Pillow maps each pixel to a near palette colour (its search is approximate: a key
    colour's pixels could take a median-cut colour a level or two off), then every pixel of
    a key colour is given that colour's entry.
    """
    rgb = img.convert("RGB")
    cut = rgb.quantize(colors=PNG_COLOURS - len(KEY_COLOURS), method=Image.Quantize.MEDIANCUT)
    used = np.flatnonzero(np.bincount(np.asarray(cut).ravel(), minlength=256))
    found = np.asarray(cut.getpalette() or [], dtype=np.int64).reshape(-1, 3)[used]
    colours = [c for colour in KEY_COLOURS for c in colour] + found.ravel().tolist()
    n = len(colours) // 3
    palette = Image.new("P", (1, 1))
    palette.putpalette(colours + colours[:3] * (256 - n))  # the rest: copies of entry 0
    index = np.array(rgb.quantize(palette=palette, dither=Image.Dither.NONE))
    index[index >= n] = 0  # a copy of entry 0 is entry 0
    pixels = np.asarray(rgb)
    for k, (r, g, b) in enumerate(KEY_COLOURS):
        index[(pixels[..., 0] == r) & (pixels[..., 1] == g) & (pixels[..., 2] == b)] = k
    out = Image.frombytes("P", rgb.size, index.tobytes())
    out.putpalette(colours)
    return out


__all__ = [
    "MAX_PICTURE_PIXELS",
    "MIN_PICTURE_SIDE",
    "PICTURE_SUFFIXES",
    "draw_background",
    "picture_format",
    "picture_problem",
    "picture_size",
    "render_track",
    "save_picture",
    "title_height",
    "to_pixels",
]
