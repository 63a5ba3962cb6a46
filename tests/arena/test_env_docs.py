"""docs/env.md stays true: its Python snippets run as written, and do what the page says."""

from __future__ import annotations

import inspect
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from PIL import Image
from test_env import aim_follower

import agents
import arena
import arena.replay
import tracks
from tournaments.evaluate import evaluate

PAGE = (Path(__file__).resolve().parents[2] / "docs" / "env.md").read_text(encoding="utf-8")
SNIPPETS = re.findall(r"```python\n(.*?)```", PAGE, flags=re.DOTALL)


def _snippet(first_line: str) -> str:
    """The page's one Python snippet that holds ``first_line``."""
    (found,) = [s for s in SNIPPETS if first_line in s]
    return found


def _run(code: str, folder: Path, monkeypatch: pytest.MonkeyPatch) -> dict[str, Any]:
    monkeypatch.chdir(folder)
    namespace: dict[str, Any] = {"__name__": "env_md"}
    exec(compile(code, "docs/env.md", "exec"), namespace)
    return namespace


@pytest.fixture
def paper_driver(tmp_path: Path) -> Path:
    """``best.json`` in ``tmp_path``: a driver evolved (its meta says) under paper scoring."""
    d = aim_follower()
    d.meta["scoring"] = "paper"
    return agents.save_driver(d, tmp_path / "best.json")


def test_every_snippet_runs(tmp_path: Path, paper_driver: Path,
                            monkeypatch: pytest.MonkeyPatch) -> None:
    assert len(SNIPPETS) >= 4
    for code in SNIPPETS:
        _run(code, tmp_path, monkeypatch)


def test_a_saved_driver_races_under_its_own_scoring(
    tmp_path: Path, paper_driver: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    ns = _run(_snippet('agents.load_driver("best.json")'), tmp_path, monkeypatch)
    assert ns["env"].world.params.scoring.mode == "paper"
    # what it prints is the driver's fitness, as evaluate measures it: 500 steps, no finish
    d = ns["d"]
    fitness = evaluate(d.controller, d.genome[None], [tracks.load("classic")],
                       rng=np.random.default_rng(0)).fitness[0]
    assert ns["env"].car_state.step == 500 and ns["infos"]["car_0"]["progress"] == fitness
    assert fitness > 2.0  # it drove


def test_the_random_loop_repeats(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The first snippet seeds the env and every action space, so it runs the same twice."""
    code = _snippet("env.action_space(agent).sample()")
    runs = [_run(code, tmp_path, monkeypatch) for _ in range(2)]
    assert runs[0]["env"].car_state.step == 500
    np.testing.assert_array_equal(runs[0]["env"].state(), runs[1]["env"].state())


def test_the_recording_snippet_writes_a_replay_and_a_gif(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    ns = _run(_snippet("ReplayRecorder"), tmp_path, monkeypatch)
    assert ns["states"].shape == (201, 2, 12) and ns["states"].dtype == np.float32
    assert ns["header"]["steps"] == 200 and ns["header"]["track"] == "oval"
    assert ns["header"] == arena.replay.Replay.load(tmp_path / "episode.npz").header
    with Image.open(tmp_path / "episode.gif") as gif:
        assert gif.n_frames > 50


def test_documented_rewards_defaults_and_missing_opponents() -> None:
    page = " ".join(PAGE.split())
    env = arena.parallel_env(track="oval", n_cars=1)
    env.reset()
    gains = [env.step({"car_0": 7})[1]["car_0"] for _ in range(4)]
    shown = ", ".join(str(round(g, 4)) for g in gains)
    assert f"read {shown}, ..." in page
    defaults = {k: p.default for k, p in inspect.signature(arena.vector_env).parameters.items()
                if p.default is not p.empty}
    assert ("arena.vector_env(track={track!r}, n_envs={n_envs}, n_cars={n_cars}, "
            "max_steps={max_steps}, **options)` (these are its defaults".format(**defaults)
            ).replace("'", '"') in page
    obs, _ = arena.parallel_env(track="oval", n_cars=2, n_opponents=2).reset()
    assert np.all(obs["car_0"][-3:] == 0.0) and obs["car_0"][-6] > 0  # the one missing: zeros
    assert "fewer than `n_opponents + 1` cars: each reads (0, 0, 0)" in page
