"""``import tournaments`` gives the names scripts need, imported from their modules on use."""

from __future__ import annotations

import importlib
import subprocess
import sys
from pathlib import Path

import pytest

import tournaments


def test_every_export_is_its_modules_object() -> None:
    for name, (module, attribute) in tournaments._EXPORTS.items():
        assert getattr(tournaments, name) is getattr(importlib.import_module(module), attribute)
    assert set(tournaments.__all__) == set(tournaments._EXPORTS) <= set(dir(tournaments))
    with pytest.raises(AttributeError, match="has no attribute 'evolv'"):
        _ = tournaments.evolv


def test_importing_the_package_imports_none_of_them() -> None:
    code = ("import sys, tournaments; print(sorted(m for m in sys.modules if m.split('.')[0] "
            "in ('tournaments', 'torch', 'numba', 'arena')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    assert out.strip() == "['tournaments']"


def test_an_evolution_through_the_package_names(tmp_path: Path) -> None:
    config = tournaments.RunConfig(kind="sensor", generations=2, population=4, steps=50)
    summary = tournaments.evolve(config, tmp_path / "run", progress=False)
    assert summary["generations"] == 2 and (tmp_path / "run" / "summary.json").is_file()
    assert tournaments.default_config().seed == tournaments.load_config(
        Path(tournaments.__file__).parent / "data" / "default.yaml").seed


def test_the_evolution_page_names_every_export() -> None:
    page = (Path(__file__).resolve().parents[2] / "docs" / "evolution.md").read_text("utf-8")
    paragraph = " ".join(page.split("The package itself holds")[1].split("\n\n")[0].split())
    assert {n for n in tournaments.__all__ if f"`{n}`" not in paragraph} <= {"RunConfig"}
    assert "`tournaments.RunConfig`" in paragraph
