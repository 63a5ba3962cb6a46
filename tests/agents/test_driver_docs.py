"""docs/driver-format.md stays true: its fields are a saved file's, its message is the
loader's and its snippets run."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

import agents

PAGE = (Path(__file__).resolve().parents[2] / "docs" / "driver-format.md").read_text("utf-8")


def test_the_field_table_names_every_field_of_a_saved_file(tmp_path: Path) -> None:
    controller = agents.make_controller("sensor")
    driver = agents.Driver(controller, [0.0] * controller.genome_size)
    path = agents.save_driver(driver, tmp_path / "d.json")
    saved = json.loads(path.read_text(encoding="utf-8"))
    table = re.findall(r"^\| `([a-z]+)`(?:, `([a-z]+)`)? \|", PAGE, re.M)
    assert {name for row in table for name in row if name} == set(saved)
    assert saved["format"] == "racearena-driver" and saved["version"] == 1


def test_the_documented_message_is_the_loaders(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    controller = agents.make_controller("sensor")
    agents.save_driver(agents.Driver(controller, [0.0] * controller.genome_size), "best.json")
    doc = json.loads(Path("best.json").read_text(encoding="utf-8"))
    doc["genome"]["size"] = 40
    Path("best.json").write_text(json.dumps(doc), encoding="utf-8")
    with pytest.raises(agents.DriverFileError) as info:
        agents.load_driver("best.json")
    message = re.search(r"\(`(best\.json: genome\.size: [^`]+)`\)", PAGE)
    assert message and str(info.value) == message[1]


def test_the_documented_track_file_message_is_the_loaders(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import tracks

    monkeypatch.chdir(tmp_path)
    Path("t.yaml").write_text(tracks.load("oval").to_yaml(), encoding="utf-8")
    with pytest.raises(agents.DriverFileError) as info:
        agents.load_driver("t.yaml")
    message = re.search(r"\(`(t\.yaml: [^`]+)`\)", " ".join(PAGE.split()))
    assert message and str(info.value) == message[1]


def test_the_snippets_run(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    writing, reading = re.findall(r"```python\n(.*?)```", PAGE, re.S)
    exec(writing, {})  # writes mine.json
    assert agents.load_driver("mine.json").meta == {"origin": "mine"}
    Path("best.json").write_bytes(Path("mine.json").read_bytes())
    exec(reading, {})
