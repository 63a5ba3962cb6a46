"""A recorded race as a player in a web page: a canvas, play and pause, a slider, speeds.

:func:`player` returns the HTML of one player: a ``<canvas>`` and its controls around a
``<script type="application/json">`` holding everything it draws (:func:`player_data`): the
track's picture (:func:`tracks.render.draw_background`, base64 PNG), the drivers and their
colours (:data:`arena.render.PALETTE`), and the recorded columns :data:`COLUMNS` of every
shown step as one base64 block of little-endian float32, ``(K, N, len(COLUMNS))``, the
replay's own values. :data:`PLAYER_SCRIPT` (once per page) finds every player and draws its
frames as :meth:`arena.replay.Replay.frames` does: the cars as rectangles with a dark nose,
their trails, and the standings beside. :func:`page` is a whole page of one player
(:meth:`arena.replay.Replay.save_html`).

Nothing loads from elsewhere, so a page plays offline; the data is read with ``JSON.parse``
and the drivers' names reach the page as text, never as markup or code.
"""

from __future__ import annotations

import base64
import html
import io
import json
from typing import TYPE_CHECKING, Any

import numpy as np

from arena.params import CarParams
from arena.render import NOSE, PANEL_BACKGROUND, PANEL_TEXT, car_colour
from arena.replay import TRAIL
from tracks.files import ANIMATION_MARK
from tracks.render import draw_background

if TYPE_CHECKING:
    from arena.replay import Replay

COLUMNS = ("x", "y", "heading", "rank", "laps", "progress", "finished")
"""The recorded columns a player draws, in the order of its data block."""

PLAYER_CSS = """
.racearena-replay { display: inline-flex; flex-wrap: wrap; gap: .6em; align-items: flex-start;
  font-family: system-ui, sans-serif; font-size: .85em; }
.racearena-replay canvas { max-width: 100%; border: 1px solid #ddd; display: block; }
.racearena-replay .controls { display: flex; gap: .4em; align-items: center; margin-top: .3em; }
.racearena-replay .controls input { flex: 1; min-width: 8em; }
.racearena-replay ol { margin: 0; padding: .4em .6em; min-width: 12em; list-style: none;
  background: PANEL_BACKGROUND; color: PANEL_TEXT; border-radius: 4px; }
.racearena-replay li span { display: inline-block; width: .8em; height: .8em;
  margin-right: .4em; vertical-align: -.05em; }
""".replace("PANEL_BACKGROUND", "rgb({}, {}, {})".format(*PANEL_BACKGROUND)).replace(
    "PANEL_TEXT", "rgb({}, {}, {})".format(*PANEL_TEXT)
)
"""The players' styles (once per page)."""

PLAYER_SCRIPT = """
(function () {
  "use strict";
  function decode(b64) {
    var bytes = Uint8Array.from(atob(b64), function (c) { return c.charCodeAt(0); });
    return new Float32Array(bytes.buffer);
  }
  function setup(root) {
    var data = JSON.parse(root.querySelector("script[type='application/json']").textContent);
    var canvas = root.querySelector("canvas"), ctx = canvas.getContext("2d");
    var slider = root.querySelector("input"), button = root.querySelector("button");
    var speed = root.querySelector("select"), label = root.querySelector(".step");
    var list = root.querySelector("ol");
    var v = decode(data.states), n = data.drivers.length, f = data.columns.length;
    var frames = data.steps.length, col = {};
    data.columns.forEach(function (name, j) { col[name] = j; });
    function at(k, i, name) { return v[(k * n + i) * f + col[name]]; }
    var items = data.drivers.map(function (name, i) {
      var li = document.createElement("li"), box = document.createElement("span");
      var text = document.createElement("b");
      box.style.background = data.colours[i];
      li.appendChild(box); li.appendChild(text); list.appendChild(li);
      return {car: i, text: text, li: li};
    });
    var picture = new Image(), k = 0, playing = true, last = null, owed = 0;
    slider.max = String(frames - 1);
    function polygon(points) {
      ctx.beginPath();
      ctx.moveTo(points[0][0], points[0][1]);
      for (var m = 1; m < points.length; m++) { ctx.lineTo(points[m][0], points[m][1]); }
      ctx.closePath();
      ctx.fill();
    }
    function draw() {
      var s = data.scale, hl = data.car[0] / 2, hw = data.car[1] / 2;
      ctx.drawImage(picture, 0, 0);
      ctx.lineWidth = Math.max(1, Math.round(s));
      var first = Math.max(0, k - Math.ceil(data.trail / data.every));
      for (var i = 0; i < n; i++) {
        ctx.strokeStyle = data.colours[i];
        ctx.beginPath();
        for (var j = first; j <= k; j++) {
          var px = at(j, i, "x") * s, py = at(j, i, "y") * s;
          if (j === first) { ctx.moveTo(px, py); } else { ctx.lineTo(px, py); }
        }
        ctx.stroke();
      }
      for (i = 0; i < n; i++) {
        var x = at(k, i, "x"), y = at(k, i, "y"), h = at(k, i, "heading");
        var c = Math.cos(h), sn = Math.sin(h);
        var corner = function (a, b) {  // a forward, b right, units
          return [(x + a * c - b * sn) * s, (y + a * sn + b * c) * s];
        };
        var quad = [corner(hl, -hw), corner(hl, hw), corner(-hl, hw), corner(-hl, -hw)];
        ctx.fillStyle = data.colours[i];
        polygon(quad);
        var nose = [corner(hl, -hw), corner(hl, hw), corner(0.6 * hl, hw), corner(0.6 * hl, -hw)];
        ctx.fillStyle = data.nose;
        polygon(nose);
      }
      items.slice().sort(function (a, b) {
        return at(k, a.car, "rank") - at(k, b.car, "rank") || a.car - b.car;
      }).forEach(function (item) {
        var done = at(k, item.car, "finished") > 0.5 ? " (finished)" : "";
        item.text.textContent = at(k, item.car, "rank") + ". " + data.drivers[item.car] +
          "  lap " + at(k, item.car, "laps") + " (" + at(k, item.car, "progress").toFixed(2) +
          " checkpoints)" + done;
        list.appendChild(item.li);
      });
      slider.value = String(k);
      label.textContent = "step " + data.steps[k] + " / " + data.steps[frames - 1];
    }
    function tick(now) {
      if (playing && last !== null) {
        owed += (now - last) / 1000 * data.fps * Number(speed.value);
        var ahead = Math.floor(owed);
        owed -= ahead;
        // The last frame (the finish) always shows before the replay starts again.
        if (ahead > 0) { k = k === frames - 1 ? 0 : Math.min(k + ahead, frames - 1); draw(); }
      }
      last = now;
      window.requestAnimationFrame(tick);
    }
    button.addEventListener("click", function () {
      playing = !playing;
      button.textContent = playing ? "pause" : "play";
    });
    slider.addEventListener("input", function () {
      k = Number(slider.value); playing = false; button.textContent = "play"; draw();
    });
    picture.onload = function () { draw(); window.requestAnimationFrame(tick); };
    picture.src = data.picture;
  }
  document.querySelectorAll(".racearena-replay").forEach(setup);
})();
"""
"""The players' code (once per page, after them)."""


def _hex(rgb: tuple[int, int, int]) -> str:
    return "#{:02x}{:02x}{:02x}".format(*rgb)


def player_data(replay: Replay, *, scale: float = 1.0, every: int = 1, fps: float = 30.0
                ) -> dict[str, Any]:
    """What a player of ``replay`` draws, as JSON-ready values.

    Args:
        replay: the race.
        scale: pixels per track unit.
        every: show every ``every``-th step (the last one always).
        fps: frames a second at normal speed.

    Returns:
        ``{"track", "drivers", "colours", "nose", "scale", "width", "height", "car", "trail",
        "every", "fps", "steps", "columns", "states", "picture"}``: ``steps`` (K,) the shown
        step numbers, ``states`` the base64 float32 block (K, N, len(columns)), ``picture``
        the track as a PNG data URL of ``width`` x ``height`` pixels (the canvas), ``car`` the
        body's length and width in units.

    Raises:
        ValueError: ``every`` below 1, ``scale`` or ``fps`` not positive.
    """
    if every < 1 or not scale > 0 or not fps > 0:
        raise ValueError(f"replay player: every must be >= 1 and scale, fps > 0, got {every}, "
                         f"{scale}, {fps}")
    steps = list(range(0, replay.steps + 1, every))
    if steps[-1] != replay.steps:
        steps.append(replay.steps)
    block = np.stack([replay.column(name)[steps] for name in COLUMNS], axis=-1)
    picture = draw_background(replay.track, scale)
    png = io.BytesIO()
    picture.save(png, format="PNG", optimize=True)
    car = CarParams()  # the body :meth:`Replay.frames` draws
    return {
        "track": replay.track.name,
        "drivers": replay.drivers,
        "colours": [_hex(car_colour(i)) for i in range(len(replay.drivers))],
        "nose": _hex(NOSE),
        "scale": float(scale),
        "width": picture.size[0],
        "height": picture.size[1],
        "car": [car.length, car.width],
        "trail": TRAIL,
        "every": int(every),
        "fps": float(fps),
        "steps": steps,
        "columns": list(COLUMNS),
        "states": base64.b64encode(block.astype("<f4").tobytes()).decode("ascii"),
        "picture": "data:image/png;base64," + base64.b64encode(png.getvalue()).decode("ascii"),
    }


def player(replay: Replay, *, scale: float = 1.0, every: int = 1, fps: float = 30.0) -> str:
    """The HTML of one player of ``replay`` (see :func:`player_data` for the arguments); the
    page needs :data:`PLAYER_CSS` and, after its players, :data:`PLAYER_SCRIPT`."""
    data = player_data(replay, scale=scale, every=every, fps=fps)
    # "</" cannot end the script element early: JSON allows "\\/" for "/".
    text = json.dumps(data, allow_nan=False).replace("</", "<\\/")
    speeds = "".join(f'<option value="{v}"{" selected" if v == 1 else ""}>{v}x</option>'
                     for v in (0.25, 0.5, 1, 2, 4))
    return (
        f'<div class="racearena-replay"><div><canvas width="{data["width"]}" '
        f'height="{data["height"]}" '
        f'aria-label="race on {html.escape(replay.track.name)}"></canvas>'
        f'<div class="controls"><button type="button">pause</button>'
        f'<input type="range" min="0" max="0" value="0" aria-label="step">'
        f'<select aria-label="speed">{speeds}</select><span class="step"></span></div></div>'
        f'<ol></ol><script type="application/json">{text}</script></div>'
    )


def page(replay: Replay, *, scale: float = 1.5, every: int = 1, fps: float = 30.0) -> str:
    """A whole page of one player of ``replay``."""
    title = html.escape(f"racearena replay: {replay.track.name}")
    return (
        f'<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        f'<meta name="generator" content="{ANIMATION_MARK.decode()}"><title>{title}</title>'
        f"<style>body {{ margin: 1.5em; }}{PLAYER_CSS}</style></head><body><h1 "
        f'style="font: 600 1.2em system-ui, sans-serif">{title}</h1>'
        f"{player(replay, scale=scale, every=every, fps=fps)}<script>{PLAYER_SCRIPT}</script>"
        "</body></html>\n"
    )


__all__ = ["COLUMNS", "PLAYER_CSS", "PLAYER_SCRIPT", "page", "player", "player_data"]
