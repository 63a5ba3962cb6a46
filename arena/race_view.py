"""What the envs' ``render()`` draws: a frame of one race, returned or shown in a window.

:class:`RaceView` serves :meth:`arena.RacingEnv.render` and :meth:`arena.VectorRacingEnv.render`
alike: the track, the race's cars with their trails and the checkpoints they are due at, and
the standings (:func:`arena.ranks`) in the panel (:class:`arena.render.Renderer`), as an
``(H, W, 3)`` uint8 array in the ``rgb_array`` mode or in a pygame window in the ``human`` one.
The renderer is made on the first frame and the window on the first frame shown; neither is
pickled.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from arena.params import CarParams
from arena.render import Frame, Renderer, Window, standings
from arena.scoring import ranks
from arena.state import CarState
from tracks.schema import Track

#: The envs' render modes.
RENDER_MODES = ("human", "rgb_array")
#: Frames a second of the ``human`` window.
RENDER_FPS = 30
#: The longest trail drawn behind a car, steps.
MAX_TRAIL = 10_000


def push_trail(trail: NDArray[np.float64], x: NDArray[Any], y: NDArray[Any]
               ) -> NDArray[np.float64]:
    """``trail`` (L, N, 2), oldest first, one step on: a new array with the centres ``x, y``
    (N,) as its last row and its first row dropped."""
    trail = np.roll(trail, -1, axis=0)
    trail[-1, :, 0] = x
    trail[-1, :, 1] = y
    return trail


class RaceView:
    """Frames of one race of ``n_cars`` cars on ``track``.

    Args:
        track: the track.
        names: (N,) who drives each car (the panel).
        mode: ``"rgb_array"`` (frames are returned) or ``"human"`` (shown in a window).
        scale: pixels per track unit.
        car: the cars' parameters (their body size).
    """

    def __init__(self, track: Track, names: Sequence[str], mode: str, scale: float,
                 car: CarParams) -> None:
        if mode not in RENDER_MODES:
            raise ValueError(f"render_mode: must be None, 'human' or 'rgb_array', not {mode!r}")
        self.track = track
        self.names = list(names)
        self.mode = mode
        self.scale = scale
        self.car = car
        self._renderer: Renderer | None = None
        self._window: Window | None = None

    def render(self, state: CarState, trails: NDArray[Any] | None, caption: str) -> Frame | None:
        """The frame of the race's cars ``state`` (N cars, in the order of ``names``).

        Args:
            state: the cars of the race.
            trails: (L, N, 2) their recent centres, oldest first, NaN where none; or None.
            caption: the panel's first line.

        Returns:
            ``(H, W, 3)`` uint8 in the ``rgb_array`` mode; None in the ``human`` mode, where
            the frame is shown.
        """
        if self._renderer is None:
            self._renderer = Renderer(self.track, len(self.names), names=self.names,
                                      scale=self.scale, car_length=self.car.length,
                                      car_width=self.car.width)
        panel = standings(ranks(state), state.laps, state.progress, state.finished, self.names)
        frame = self._renderer.frame(state.x, state.y, state.heading, panel, trails=trails,
                                     next_checkpoint=state.next_checkpoint, caption=caption)
        if self.mode == "rgb_array":
            return frame
        if self._window is None:
            self._window = Window(f"racearena: {self.track.name}", fps=float(RENDER_FPS))
        self._window.show(frame)
        return None

    def close(self) -> None:
        """Close the window, if one is open."""
        if self._window is not None:
            self._window.close()
            self._window = None

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state["_renderer"] = None
        state["_window"] = None
        return state
