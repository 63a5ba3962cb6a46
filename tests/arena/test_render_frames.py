"""Frames: track, cars with a visible heading, trails, standings; never drawn unasked."""

from __future__ import annotations

import math
import os

import numpy as np
import pytest

import arena
import arena.render as render
import tracks
from arena.render import NOSE, PALETTE, Renderer, car_colour, car_corners, standings

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")


def test_frame_shape_and_size() -> None:
    track = tracks.load("classic")
    r = Renderer(track, 2, scale=1.5)
    frame = r.frame([50, 100], [150, 150], [math.pi / 2, 0.0])
    w, h = r.size
    assert frame.shape == (h, w, 3) and frame.dtype == np.uint8
    assert h == math.ceil(300 * 1.5) and w > 400 * 1.5  # the track plus the panel


def test_cars_are_drawn_in_their_colour_with_a_dark_nose() -> None:
    track = tracks.load("oval")
    r = Renderer(track, 3, scale=2.0)
    x, y, h = np.array([200.0, 300.0, 400.0]), np.array([40.0, 40.0, 40.0]), np.zeros(3)
    frame = r.frame(x, y, h)
    for i in range(3):
        # Body centre in the car's colour; just behind the front edge, the nose.
        assert tuple(frame[int(y[i] * 2), int(x[i] * 2)]) == car_colour(i)
        assert tuple(frame[int(y[i] * 2), int((x[i] + 8.5) * 2)]) == NOSE
        assert tuple(frame[int(y[i] * 2), int((x[i] - 8.5) * 2)]) == car_colour(i)
    # Turned round, the nose is at the other end.
    back = r.frame(x, y, np.full(3, math.pi))
    assert tuple(back[int(y[0] * 2), int((x[0] - 8.5) * 2)]) == NOSE


def test_car_corners_follow_the_heading() -> None:
    c = car_corners([0.0], [0.0], [math.pi / 2], 20.0, 10.0)[0]
    # Facing +y (down the screen): the front corners are at y = +10, its left at +x.
    np.testing.assert_allclose(c, [[5, 10], [-5, 10], [-5, -10], [5, -10]], atol=1e-12)


def test_trails_are_drawn() -> None:
    r = Renderer(tracks.load("oval"), 1, scale=1.0)
    x, y = np.array([300.0]), np.array([40.0])
    plain = r.frame(x, y, [0.0])
    trail = np.stack([np.linspace(150, 280, 30), np.full(30, 40.0)], axis=1)[:, None, :]
    with_trail = r.frame(x, y, [0.0], trails=trail)
    colour = np.all(with_trail == PALETTE[0], axis=2).sum()
    assert colour > np.all(plain == PALETTE[0], axis=2).sum() + 100


def test_standings_best_first() -> None:
    rows = standings([2, 1, 3], [0, 1, 0], [3.5, 6.0, 1.0], [False, True, False], ["a", "b", "c"])
    assert [r.name for r in rows] == ["b", "a", "c"]
    assert rows[0].finished and rows[0].laps == 1 and rows[1].progress == 3.5


def test_background_is_drawn_once(monkeypatch: pytest.MonkeyPatch) -> None:
    track = tracks.generate(seed=11)
    calls = []
    real = render.draw_background

    def counting(*args, **kwargs):
        calls.append(1)
        return real(*args, **kwargs)

    monkeypatch.setattr(render, "draw_background", counting)
    render._background.cache_clear()
    r = Renderer(track, 2, scale=1.0)
    for _ in range(3):
        r.frame([100, 120], [100, 100], [0, 0])
    Renderer(track, 4, scale=1.0).frame([100] * 4, [100] * 4, [0] * 4)
    assert len(calls) == 1


def test_env_rgb_array(monkeypatch: pytest.MonkeyPatch) -> None:
    env = arena.parallel_env(n_cars=4, render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame.ndim == 3 and frame.shape[2] == 3 and frame.dtype == np.uint8
    # Rendering happens only when asked for: steps never draw.
    monkeypatch.setattr(Renderer, "frame", lambda *a, **k: pytest.fail("drew in a step"))
    for _ in range(10):
        env.step({a: 7 for a in env.agents})
    quiet = arena.parallel_env(n_cars=2)
    quiet.reset()
    for _ in range(10):
        quiet.step({a: 7 for a in quiet.agents})
    assert quiet.render() is None  # no render mode: a warning, no frame


def test_render_accepts_rllibs_extra_argument() -> None:
    env = arena.parallel_env(n_cars=1, render_mode="rgb_array")
    env.reset()
    assert env.render("rgb_array").shape == env.render().shape


def test_human_mode_headless() -> None:
    env = arena.parallel_env(n_cars=2, render_mode="human")
    env.reset()
    env.step({a: 7 for a in env.agents})
    assert env.render() is None
    env.close()
