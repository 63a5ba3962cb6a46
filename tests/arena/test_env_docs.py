"""docs/env.md stays true: its Python snippets run as written, and do what the page says."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import pytest
from test_env import aim_follower

import agents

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
