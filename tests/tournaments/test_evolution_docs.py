"""docs/evolution.md stays true: its Python snippets run as written."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import pytest

from tournaments.evolution import TruncationES

PAGE = (Path(__file__).resolve().parents[2] / "docs" / "evolution.md").read_text(encoding="utf-8")
SNIPPETS = re.findall(r"```python\n(.*?)```", PAGE, flags=re.DOTALL)


def _run(first_line: str, folder: Path, monkeypatch: pytest.MonkeyPatch) -> dict[str, Any]:
    (code,) = [s for s in SNIPPETS if first_line in s]
    monkeypatch.chdir(folder)
    namespace: dict[str, Any] = {"__name__": "evolution_md"}
    exec(compile(code, "docs/evolution.md", "exec"), namespace)
    return namespace


def test_the_trials_snippet_drives_a_population(tmp_path: Path,
                                                monkeypatch: pytest.MonkeyPatch) -> None:
    ns = _run("controller.initial_population(100", tmp_path, monkeypatch)
    assert ns["final"].progress.shape == (100,) and ns["final"].step == 500


def test_the_own_fitness_snippet_evolves_on_that_fitness(tmp_path: Path,
                                                         monkeypatch: pytest.MonkeyPatch) -> None:
    ns = _run("es.tell(final.progress - 0.5 * final.wall_hits)", tmp_path, monkeypatch)
    es: TruncationES = ns["es"]
    final = ns["final"]
    told = final.progress - 0.5 * final.wall_hits
    assert es.generation == 10 and es.best_fitness == told.max()  # the fitness told was ours
    assert es.best_ever_fitness == es.history[:, 0].max() > 1.0  # and it learned to drive


def test_every_snippet_is_python() -> None:
    assert len(SNIPPETS) >= 3
    for code in SNIPPETS:
        compile(code, "docs/evolution.md", "exec")
