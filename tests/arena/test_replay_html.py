"""The replay player of web pages: its data is the replay's, and (run in node on a fake page)
it draws the cars, the standings and the step as the frames of the replay do."""

from __future__ import annotations

import base64
import io
import itertools
import json
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from arena.render import car_corners, standings
from arena.replay import Replay
from arena.replay_html import COLUMNS, PLAYER_SCRIPT, page, player, player_data
from tracks.render import picture_size

HARNESS = Path(__file__).with_name("player_harness.js")


def _steps(replay: Replay, every: int) -> list[int]:
    steps = list(range(0, replay.steps + 1, every))
    return steps if steps[-1] == replay.steps else [*steps, replay.steps]


def test_player_data_holds_the_replays_own_values(recorded) -> None:
    replay = recorded[0].replay()
    data = player_data(replay, scale=0.5, every=7, fps=20.0)
    steps = _steps(replay, 7)
    assert data["steps"] == steps and steps[-1] == 60 and data["drivers"] == ["a", "b"]
    block = np.frombuffer(base64.b64decode(data["states"]), "<f4")
    block = block.reshape(len(steps), 2, len(COLUMNS))
    for j, name in enumerate(COLUMNS):
        np.testing.assert_array_equal(block[:, :, j], replay.column(name)[steps], err_msg=name)
    picture = Image.open(io.BytesIO(base64.b64decode(data["picture"].split(",", 1)[1])))
    assert picture.format == "PNG" and picture.size == picture_size(replay.track, 0.5)
    assert (data["width"], data["height"]) == picture.size
    assert data["colours"][0] == "#d62728" and data["fps"] == 20.0
    with pytest.raises(ValueError, match="every must be >= 1"):
        player_data(replay, every=0)


def test_names_reach_the_page_as_text(recorded, tmp_path: Path) -> None:
    replay = recorded[0].replay()
    header = {**replay.header, "drivers": ["</script><b>x</b>", "b & c"]}
    odd = Replay(header, replay.states, replay.track)
    html = page(odd, scale=0.5)
    inline = re.search(r'<script type="application/json">(.*?)</script>', html, re.S)
    assert inline is not None and "</" not in inline[1]
    assert json.loads(inline[1])["drivers"] == header["drivers"]
    path = odd.save_video(tmp_path / "race.html", every=3, scale=0.5)
    text = path.read_text(encoding="utf-8")
    width, height = picture_size(replay.track, 0.5)
    assert text.count(f'<canvas width="{width}" height="{height}"') == 1


@pytest.mark.skipif(shutil.which("node") is None, reason="needs node to run the player")
@pytest.mark.skipif(shutil.which("node") is None, reason="needs node to run the player")
def test_a_player_that_jumps_frames_still_shows_the_finish(recorded, tmp_path: Path) -> None:
    """At 7 times the speed each animation frame moves 7 steps on: the last (the finish) is
    shown before the replay starts again, whichever step a jump would pass it from."""
    replay = recorded[0].replay()
    (tmp_path / "player.html").write_text(player(replay, scale=1.0, every=2, fps=32.0))
    (tmp_path / "player.js").write_text(PLAYER_SCRIPT)
    run = subprocess.run(
        ["node", str(HARNESS), str(tmp_path / "player.html"), str(tmp_path / "player.js"), "12",
         "7"], capture_output=True, text=True, timeout=60, check=True)
    labels = [d["label"] for d in json.loads(run.stdout)["drawn"][:-1]]  # the slider's last
    steps = [int(label.split()[1]) for label in labels]
    again = steps.index(0, 1)  # where it starts again
    assert steps[again - 1] == 60 and steps[:again] == sorted(steps[:again])
    assert all(b - a == 14 for a, b in itertools.pairwise(steps[: again - 1]))  # 7 x every 2


def test_the_player_draws_what_the_frames_draw(recorded, tmp_path: Path) -> None:
    replay = recorded[0].replay()
    scale, every = 1.0, 2
    (tmp_path / "player.html").write_text(player(replay, scale=scale, every=every, fps=32.0))
    (tmp_path / "player.js").write_text(PLAYER_SCRIPT)
    run = subprocess.run(
        ["node", str(HARNESS), str(tmp_path / "player.html"), str(tmp_path / "player.js"), "12"],
        capture_output=True, text=True, timeout=60, check=True,
    )
    out = json.loads(run.stdout)
    steps = _steps(replay, every)
    drawn = out["drawn"]
    # Playing at 32 frames a second, each animation frame at 32 fps shows the next step.
    assert [d["label"] for d in drawn[:5]] == [f"step {t} / 60" for t in steps[:5]]
    assert out["paused"] == "play" and out["max"] == str(len(steps) - 1)
    assert drawn[-1]["label"] == "step 60 / 60" and drawn[-1]["slider"] == out["max"]
    x, y, h = (replay.column(c) for c in ("x", "y", "heading"))
    rank, laps = replay.column("rank"), replay.column("laps")
    progress, finished = replay.column("progress"), replay.column("finished")
    for d in (drawn[0], drawn[3], drawn[-1]):
        t = int(d["label"].split()[1])
        # Two polygons a car, its body then its nose, in the car's colour then dark.
        bodies = np.array([p["points"] for p in d["polygons"][0::2]])
        expected = car_corners(x[t], y[t], h[t], 20.0, 10.0) * scale
        np.testing.assert_allclose(bodies, expected, atol=1e-3)
        assert [p["colour"] for p in d["polygons"][0::2]] == ["#d62728", "#1f77b4"]
        lines = standings(rank[t], laps[t], progress[t], finished[t] > 0.5, replay.drivers)
        assert [s.split()[1] for s in d["standings"]] == [row.name for row in lines]
        assert [s.split()[0] for s in d["standings"]] == [f"{row.rank}." for row in lines]
