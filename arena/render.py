"""Frames of a race: the track, the cars, their trails, checkpoints and a standings panel.

A :class:`Renderer` draws one track for a fixed number of cars. The track picture
(:func:`tracks.render.draw_background`) is drawn once per track and scale and cached; each
frame copies it, draws the cars' recent trails, a ring in each car's colour round the
checkpoint it is due at, the cars as rotated rectangles with a dark nose (so the heading is
visible), and a panel of standings to the right of the track. Frames are ``(H, W, 3)`` uint8
arrays. Nothing here runs unless a frame is asked for.

:class:`Window` shows frames in a pygame window (the ``human`` render mode), and
:class:`KeyboardWindow` also reads the arrow keys (``racearena play``); pygame is imported only
when a window opens.
"""

from __future__ import annotations

import functools
import os
import sys
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from PIL import Image, ImageDraw, ImageFont

from tracks.render import draw_background, picture_size
from tracks.schema import Track

Frame = NDArray[np.uint8]
"""An RGB picture, ``(H, W, 3)`` uint8."""

PALETTE: tuple[tuple[int, int, int], ...] = (
    (214, 39, 40),
    (31, 119, 180),
    (44, 160, 44),
    (255, 127, 14),
    (148, 103, 189),
    (23, 190, 207),
    (227, 119, 194),
    (188, 189, 34),
    (140, 86, 75),
    (127, 127, 127),
)
"""Car colours, by car index (repeating after ten cars)."""
PANEL_BACKGROUND = (36, 38, 44)
"""Colour of the standings panel."""
PANEL_TEXT = (236, 236, 230)
"""Colour of the panel's text."""
NOSE = (25, 25, 28)
"""Colour of the front of each car."""
PANEL_WIDTH = 120.0
"""Width of the standings panel in pixels at scale 1 (it grows with the scale)."""


def car_colour(index: int) -> tuple[int, int, int]:
    """The colour of car ``index`` (:data:`PALETTE`, repeating)."""
    return PALETTE[index % len(PALETTE)]


@functools.lru_cache(maxsize=16)
def _background(track: Track, scale: float) -> Image.Image:
    return draw_background(track, scale)


@dataclass(frozen=True)
class Standing:
    """One line of the standings panel."""

    car: int
    """Car index (its colour)."""
    name: str
    """Who drives it."""
    rank: int
    """1 = leading."""
    laps: int
    """Completed laps."""
    progress: float
    """Checkpoints passed plus the fraction to the next one."""
    finished: bool
    """The car has completed the race's laps."""


def car_corners(
    x: ArrayLike, y: ArrayLike, heading: ArrayLike, length: float, width: float
) -> NDArray[np.float64]:
    """Corners of every car's rectangle.

    Args:
        x, y: (N,) centres, units.
        heading: (N,) rad (0 = +x, pi / 2 = +y).
        length, width: body size, units.

    Returns:
        (N, 4, 2) corners in order front-left, front-right, rear-right, rear-left (screen
        convention, the car's left is ``heading - pi / 2``), units.
    """
    h = np.asarray(heading, dtype=np.float64)
    c, s = np.cos(h), np.sin(h)
    fwd = np.stack([c, s], axis=-1) * (length / 2)
    right = np.stack([-s, c], axis=-1) * (width / 2)
    centre = np.stack([np.asarray(x, np.float64), np.asarray(y, np.float64)], axis=-1)
    return np.stack(
        [centre + fwd - right, centre + fwd + right, centre - fwd + right, centre - fwd - right],
        axis=1,
    )


class Renderer:
    """Draws frames of one track with ``n_cars`` cars.

    Args:
        track: the track.
        n_cars: N, the number of cars drawn.
        names: (N,) who drives each car (the panel); default ``car_0`` ...
        scale: pixels per track unit.
        car_length, car_width: body size, units.
    """

    def __init__(
        self,
        track: Track,
        n_cars: int,
        *,
        names: Sequence[str] | None = None,
        scale: float = 2.0,
        car_length: float = 20.0,
        car_width: float = 10.0,
    ) -> None:
        if not scale > 0:
            raise ValueError(f"scale: must be positive, got {scale}")
        self.track = track
        self.n_cars = n_cars
        self.names = list(names) if names is not None else [f"car_{i}" for i in range(n_cars)]
        if len(self.names) != n_cars:
            raise ValueError(f"names: expected {n_cars} names, got {len(self.names)}")
        self.scale = float(scale)
        self.car_length = car_length
        self.car_width = car_width
        self._track_size = picture_size(track, self.scale)
        self._panel = max(90, round(PANEL_WIDTH * self.scale))
        self._font = ImageFont.load_default(size=max(9, round(6 * self.scale)))
        self._line = max(12, round(8 * self.scale))
        centres = [cp.center for cp in track.checkpoints]
        self._checkpoints = np.asarray(centres, dtype=np.float64).reshape(-1, 2)
        self._background = _background(track, self.scale)
        self._fitted: dict[tuple[str, int], str] = {}

    @property
    def size(self) -> tuple[int, int]:
        """(width, height) of a frame in pixels."""
        return (self._track_size[0] + self._panel, self._track_size[1])

    def frame(
        self,
        x: ArrayLike,
        y: ArrayLike,
        heading: ArrayLike,
        standings: Sequence[Standing] = (),
        *,
        trails: ArrayLike | None = None,
        next_checkpoint: ArrayLike | None = None,
        caption: str = "",
    ) -> Frame:
        """One frame.

        Args:
            x, y: (N,) car centres, units.
            heading: (N,) headings, rad.
            standings: panel lines, drawn in the given order (best first).
            trails: (L, N, 2) recent centres, oldest first, units; NaN rows are skipped.
            next_checkpoint: (N,) index of the checkpoint each car is due at.
            caption: a line at the top of the panel (e.g. the step).

        Returns:
            ``(H, W, 3)`` uint8, :attr:`size` pixels, a new writable array.
        """
        img = Image.new("RGB", self.size, PANEL_BACKGROUND)
        img.paste(self._background, (0, 0))
        draw = ImageDraw.Draw(img)
        s = self.scale
        if trails is not None:
            self._draw_trails(draw, np.asarray(trails, dtype=np.float64))
        if next_checkpoint is not None and len(self._checkpoints):
            self._draw_due(draw, np.asarray(next_checkpoint, dtype=np.int64))
        corners = car_corners(x, y, heading, self.car_length, self.car_width) * s
        outline = max(1, round(s / 2))
        for i in range(corners.shape[0]):
            # Drawing is one call per car; the simulation itself never loops over cars.
            quad = [tuple(p) for p in corners[i]]
            draw.polygon(quad, fill=car_colour(i), outline=NOSE, width=outline)
            fl, fr = corners[i, 0], corners[i, 1]
            mid_l = (corners[i, 0] + corners[i, 3]) / 2
            mid_r = (corners[i, 1] + corners[i, 2]) / 2
            nose = [tuple(fl), tuple(fr), tuple(0.6 * fr + 0.4 * mid_r),
                    tuple(0.6 * fl + 0.4 * mid_l)]
            draw.polygon(nose, fill=NOSE)
        self._draw_panel(draw, standings, caption)
        return np.array(img, dtype=np.uint8)  # a copy: numpy's view of the image is read-only

    def _draw_trails(self, draw: ImageDraw.ImageDraw, trails: NDArray[np.float64]) -> None:
        s = self.scale
        width = max(1, round(s))
        for i in range(min(trails.shape[1], self.n_cars)):
            pts = trails[:, i]
            pts = pts[np.isfinite(pts).all(axis=1)] * s
            if len(pts) >= 2:
                draw.line([tuple(p) for p in pts], fill=car_colour(i), width=width)

    def _draw_due(self, draw: ImageDraw.ImageDraw, due: NDArray[np.int64]) -> None:
        s = self.scale
        for i, k in enumerate(due[: self.n_cars]):
            cx, cy = self._checkpoints[int(k) % len(self._checkpoints)] * s
            r = (5.0 + 2.5 * (i % 8)) * s
            draw.ellipse((cx - r, cy - r, cx + r, cy + r), outline=car_colour(i),
                         width=max(1, round(s / 2)))

    def _draw_panel(
        self, draw: ImageDraw.ImageDraw, standings: Sequence[Standing], caption: str
    ) -> None:
        x0 = self._track_size[0] + max(4, round(3 * self.scale))
        y = max(4, round(3 * self.scale))
        if caption:
            draw.text((x0, y), caption, fill=PANEL_TEXT, font=self._font)
            y += self._line
        box = max(6, round(4 * self.scale))
        right = self._track_size[0] + self._panel - max(2, round(2 * self.scale))
        for row in standings:
            draw.rectangle((x0, y + 2, x0 + box, y + 2 + box), fill=car_colour(row.car))
            head = f"{row.rank}{'*' if row.finished else ' '} "
            tail = f"  L{row.laps} {row.progress:.2f}"
            room = right - (x0 + box + 4) - self._font.getlength(head + tail)
            text = head + self._fit(row.name, room) + tail
            draw.text((x0 + box + 4, y), text, fill=PANEL_TEXT, font=self._font)
            y += self._line

    def _fit(self, name: str, room: float) -> str:
        """``name``, or where it is wider than ``room`` pixels its start and (longer) end
        around an ellipsis (``spec…st-classic``): the ends tell the pipeline's drivers
        apart (``specialist-classic``, ``specialist-chicane``). Remembered per name and room,
        so a frame measures no text twice."""
        key = (name, round(room))
        if key not in self._fitted:
            self._fitted[key] = self._shortened(name, room)
        return self._fitted[key]

    def _shortened(self, name: str, room: float) -> str:
        """The longest shortening of ``name`` that fits (a text's width grows with the
        characters it keeps, so a bisection finds it: a name from a file of others may be
        any length, and measuring every shortening of it took minutes)."""
        if len(name) <= 4 or self._font.getlength(name) <= room:
            return name

        def short(keep: int) -> str:
            first = keep // 3
            return name[:first] + "\u2026" + name[len(name) - (keep - first):]

        low, high = 2, len(name) - 1  # short(low) stands in when nothing fits; short(high) is
        while low < high:  # the longest; find the most characters kept that fit
            middle = (low + high + 1) // 2
            if self._font.getlength(short(middle)) <= room:
                low = middle
            else:
                high = middle - 1
        return short(low) if low > 2 else name[:1] + "\u2026" + name[-2:]


def standings(
    ranks: ArrayLike,
    laps: ArrayLike,
    progress: ArrayLike,
    finished: ArrayLike,
    names: Sequence[str],
) -> list[Standing]:
    """Panel lines of every car, best first (ties in car order).

    Args:
        ranks, laps, progress, finished: (N,) as :func:`arena.ranks` and :class:`CarState`.
        names: (N,) who drives each car.
    """
    r = np.asarray(ranks)
    order = np.lexsort((np.arange(r.shape[0]), r))
    lp, pr, fi = np.asarray(laps), np.asarray(progress), np.asarray(finished)
    return [
        Standing(int(i), names[i], int(r[i]), int(lp[i]), float(pr[i]), bool(fi[i]))
        for i in order
    ]


#: pygame's video drivers that show nothing: without a display it falls back to one of them.
HEADLESS_DRIVERS = ("offscreen", "dummy")


def open_window(pygame: Any, size: tuple[int, int], title: str) -> Any:
    """Open pygame's window of ``size`` (width, height) pixels with ``title``; its surface.

    Without a display, pygame opens an invisible window on its ``offscreen`` driver rather
    than failing. Unless ``SDL_VIDEODRIVER`` asks for that driver (tests, recordings), that
    counts as no display; so does a Linux session with neither ``DISPLAY`` nor
    ``WAYLAND_DISPLAY`` set, found before pygame starts (and prints its own complaints).

    Raises:
        pygame.error: no window can be shown.
    """
    env = os.environ
    if (sys.platform.startswith("linux") and not env.get("SDL_VIDEODRIVER")
            and not env.get("DISPLAY") and not env.get("WAYLAND_DISPLAY")):
        raise pygame.error("no display: neither DISPLAY nor WAYLAND_DISPLAY is set")
    pygame.display.init()
    driver = pygame.display.get_driver()
    if driver in HEADLESS_DRIVERS and env.get("SDL_VIDEODRIVER") != driver:
        pygame.display.quit()
        raise pygame.error(f"no display (pygame fell back to its {driver!r} video driver)")
    screen = pygame.display.set_mode(size)
    pygame.display.set_caption(title)
    return screen


def present(pygame: Any, screen: Any, clock: Any, frame: Frame, fps: float) -> None:
    """Draw ``frame`` ``(H, W, 3)`` on pygame's ``screen``, show it, and with ``fps`` > 0 wait
    on ``clock`` for the next frame's time."""
    surface = pygame.surfarray.make_surface(np.ascontiguousarray(frame.transpose(1, 0, 2)))
    screen.blit(surface, (0, 0))
    pygame.display.flip()
    if fps > 0:
        clock.tick(fps)


class Window:
    """A pygame window that shows frames (the ``human`` render mode).

    Without a display (and no ``SDL_VIDEODRIVER`` set), opening the window fails once with a
    warning and :meth:`show` does nothing from then on, so a program meant for a screen still
    runs on a headless machine.

    Args:
        title: the window's caption.
        fps: frames a second :meth:`show` waits for (0: no waiting).
    """

    def __init__(self, title: str = "racearena", fps: float = 30.0) -> None:
        self.title = title
        self.fps = fps
        self._screen: Any = None
        self._clock: Any = None
        self._failed = False

    def _open(self, size: tuple[int, int]) -> bool:
        if self._screen is not None:
            return True
        if self._failed:
            return False
        os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
        try:
            import pygame
        except ImportError:
            warnings.warn("render_mode 'human' needs pygame (pip install racearena[play]); "
                          "no window is shown", RuntimeWarning, stacklevel=3)
            self._failed = True
            return False
        try:
            self._screen = open_window(pygame, size, self.title)
        except pygame.error as err:
            warnings.warn(f"no window can be opened ({err}); set SDL_VIDEODRIVER=dummy to run "
                          "headless", RuntimeWarning, stacklevel=3)
            self._failed = True
            return False
        self._clock = pygame.time.Clock()
        return True

    def show(self, frame: Frame) -> None:
        """Show ``frame`` ``(H, W, 3)`` and handle the window's events."""
        h, w = frame.shape[:2]
        if not self._open((w, h)):
            return
        import pygame

        pygame.event.pump()
        present(pygame, self._screen, self._clock, frame, self.fps)

    def close(self) -> None:
        """Close the window (if one is open)."""
        if self._screen is not None:
            import pygame

            pygame.display.quit()
            self._screen = None


class NoWindowError(RuntimeError):
    """pygame cannot open a window (no display, or a video driver that shows nothing)."""


class KeyboardWindow:
    """A pygame window that shows frames and turns the arrow keys held into the paper's action:
    a person's driver.

    Up drives forward, down backward (neither or both: neutral), left and right steer. Keys
    are read from pygame's event queue only (not the keyboard state), so a test can drive it
    headless (``SDL_VIDEODRIVER=dummy``) by posting ``KEYDOWN`` / ``KEYUP`` events.

    Args:
        size: (width, height) of the window, pixels.
        title: its caption.
        fps: frames a second :meth:`show` waits for (0: no waiting).

    Raises:
        ImportError: pygame is not installed.
        NoWindowError: no window can be shown (see :func:`open_window`).
    """

    def __init__(self, size: tuple[int, int], title: str, fps: float = 30.0) -> None:
        os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
        import pygame

        self._pg = pygame
        try:
            self._screen = open_window(pygame, size, title)
        except pygame.error as err:
            raise NoWindowError(str(err)) from None
        self._clock = pygame.time.Clock()
        self.fps = fps
        self._held: set[int] = set()

    def poll(self, any_key_quits: bool = False) -> bool:
        """Read the events since the last call; True when the person ends the game: the window
        closed, Escape, or with ``any_key_quits`` any key pressed."""
        pg, quits = self._pg, False
        for event in pg.event.get():
            if event.type == pg.QUIT:
                quits = True
            elif event.type == pg.KEYDOWN:
                quits = quits or event.key == pg.K_ESCAPE or any_key_quits
                self._held.add(event.key)
            elif event.type == pg.KEYUP:
                self._held.discard(event.key)
        return quits

    def action(self) -> int:
        """The paper's action (``drive * 3 + steer``) of the arrow keys held."""
        pg, held = self._pg, self._held
        up, down = pg.K_UP in held, pg.K_DOWN in held
        left, right = pg.K_LEFT in held, pg.K_RIGHT in held
        drive = 2 if up and not down else 0 if down and not up else 1
        steer = 0 if left and not right else 2 if right and not left else 1
        return drive * 3 + steer

    def show(self, frame: Frame) -> None:
        """Show ``frame`` ``(H, W, 3)``, then wait for the next frame's time."""
        present(self._pg, self._screen, self._clock, frame, self.fps)

    def close(self) -> None:
        """Close the window."""
        self._pg.display.quit()


__all__ = [
    "PALETTE",
    "Frame",
    "KeyboardWindow",
    "NoWindowError",
    "Renderer",
    "Standing",
    "Window",
    "car_colour",
    "car_corners",
    "open_window",
    "present",
    "standings",
]
