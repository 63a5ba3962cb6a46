"""Frames: track, cars with a visible heading, trails, standings; never drawn unasked."""

from __future__ import annotations

import math
import os
import sys

import numpy as np
import pytest

import arena
import arena.render as render
import tracks
from arena.render import (
    NOSE,
    PALETTE,
    Renderer,
    car_colour,
    car_corners,
    open_window,
    standings,
)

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
    frame = env.render()
    frame[0, 0] = 7  # a frame is the caller's to draw on
    assert frame.flags.writeable and (env.render()[0, 0] != 7).any()


def test_human_mode_headless() -> None:
    env = arena.parallel_env(n_cars=2, render_mode="human")
    env.reset()
    env.step({a: 7 for a in env.agents})
    assert env.render() is None
    env.close()


def _no_display(monkeypatch: pytest.MonkeyPatch) -> None:
    for name in ("DISPLAY", "WAYLAND_DISPLAY", "SDL_VIDEODRIVER"):
        monkeypatch.delenv(name, raising=False)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="DISPLAY is Linux's")
def test_human_mode_without_a_display_warns_once(monkeypatch: pytest.MonkeyPatch) -> None:
    _no_display(monkeypatch)
    env = arena.parallel_env(n_cars=2, render_mode="human")
    with pytest.warns(RuntimeWarning, match="no display") as caught:
        env.reset()
        for _ in range(3):
            env.step({a: 7 for a in env.agents})
    assert len(caught) == 1
    env.close()


class _FakeDisplay:
    """pygame.display with a chosen video driver; records whether it was shut again."""

    def __init__(self, driver: str) -> None:
        self.driver, self.opened, self.closed = driver, False, False

    def init(self) -> None:
        pass

    def get_driver(self) -> str:
        return self.driver

    def quit(self) -> None:
        self.closed = True

    def set_mode(self, size: tuple[int, int]) -> str:
        self.opened = True
        return f"screen {size}"

    def set_caption(self, title: str) -> None:
        pass


class _FakePygame:
    class error(RuntimeError):
        pass

    def __init__(self, driver: str) -> None:
        self.display = _FakeDisplay(driver)


def test_open_window_treats_pygames_silent_fallback_as_no_display(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setenv("DISPLAY", ":0")
    monkeypatch.delenv("SDL_VIDEODRIVER", raising=False)
    fake = _FakePygame("offscreen")
    with pytest.raises(fake.error, match="offscreen"):
        open_window(fake, (40, 30), "t")
    assert fake.display.closed and not fake.display.opened
    # Asked for by name, the headless driver is what the caller wants.
    monkeypatch.setenv("SDL_VIDEODRIVER", "offscreen")
    assert open_window(_FakePygame("offscreen"), (40, 30), "t") == "screen (40, 30)"
    monkeypatch.delenv("SDL_VIDEODRIVER")
    assert open_window(_FakePygame("x11"), (40, 30), "t") == "screen (40, 30)"


def test_a_long_name_keeps_its_start_and_its_end_in_the_panel() -> None:
    """At scale 1 the panel cuts the pipeline's long names in the middle, so that two
    specialists stay apart; at scale 2 they fit whole."""
    names = ["specialist-classic", "specialist-chicane", "generalist"]
    small = Renderer(tracks.load("classic"), 3, names=names, scale=1.0)
    room = 60.0
    cut = [small._fit(n, room) for n in names]
    assert cut[0] != cut[1] and all(small._font.getlength(c) <= room for c in cut)
    assert cut[0].startswith("spec") and cut[0].endswith("classic") and "\u2026" in cut[0]
    assert cut[2] == "generalist"
    assert Renderer(tracks.load("classic"), 3, names=names, scale=2.0)._fit(names[0], 200.0) \
        == names[0]


def test_a_name_is_cut_to_the_most_characters_that_fit_whatever_its_length() -> None:
    """The cut keeps as many characters as fit, found by bisection: the same as trying every
    length from the longest down, and quick for a name of any length (a replay's names come
    from others' files; one of 10,000 characters took minutes a frame)."""
    r = Renderer(tracks.load("classic"), 2, names=["a", "b"], scale=1.0)

    def every_length(name: str, room: float) -> str:
        if len(name) <= 4 or r._font.getlength(name) <= room:
            return name
        for keep in range(len(name) - 1, 2, -1):
            short = name[:keep // 3] + "\u2026" + name[len(name) - (keep - keep // 3):]
            if r._font.getlength(short) <= room:
                return short
        return name[:1] + "\u2026" + name[-2:]

    for name in ("specialist-classic", "scratch-oval-reverse", "W" * 30 + "i" * 30, "a" * 50):
        for room in (5.0, 20.0, 45.0, 80.0, 150.0):
            assert r._shortened(name, room) == every_length(name, room), (name, room)
    long = "a" * 100_000
    cut = r._shortened(long, 80.0)
    assert r._font.getlength(cut) <= 80.0 < r._font.getlength(cut.replace("\u2026", "a\u2026"))
