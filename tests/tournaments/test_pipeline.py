"""The tournament pipeline on a tiny config: the outputs' schema, resume after an interruption
at any point, the command line."""

from __future__ import annotations

import dataclasses
import importlib.metadata
import json
import re
import shlex
import shutil
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
import pytest

import tracks as tracks_lib
from agents.base import Driver
from agents.files import load_driver, save_driver
from agents.registry import make_controller
from tournaments import checkpoints
from tournaments import config as C
from tournaments.backends import SerialBackend
from tournaments.cli import main
from tournaments.config import ConfigError
from tournaments.errors import UserError
from tournaments.evolution import load_state
from tournaments.pipeline import STAGES, prepare, run_tournament
from tournaments.report import write_report
from tournaments.stages import evaluation as evaluation_stage
from tournaments.stages.common import STAGE_HISTORY_COLUMNS, TrackSet, load_tracks

T = TypeVar("T")
R = TypeVar("R")

TINY = """
name: tiny
tracks: {training: [classic, oval], heldout: [twisty]}
generalist: {population: 5, generations: 3, trials: 1, steps: 40, finalists: 2,
             selection_trials: 1, threshold: 0.1}
specialists: {population: 4, generations: 2, trials: 1, steps: 40, finalists: 1,
              selection_trials: 1}
evaluation: {trials: 2, steps: 50}
races: {laps: 1, steps_per_lap: 50, qualifying_steps: 50, heat_size: 3,
        tracks: [oval, twisty], drivers: [old.json]}
standings: {bootstrap: 10}
report: {replay_every: 10, replay_scale: 0.3}
"""
#: Outputs of a finished tournament that must not depend on interruptions.
RESULTS = ("evaluation.json", "standings.json", "standings.md", "races/oval.json",
           "races/twisty.json", "drivers/generalist.json", "drivers/specialist-classic.json",
           "drivers/scratch-oval.json", "generalist/history.csv")


def _config(folder: Path) -> C.TournamentConfig:
    folder.mkdir(parents=True, exist_ok=True)
    c = make_controller("sensor")
    genome = c.clip(np.random.default_rng(0).normal(0.0, 0.5, (1, c.genome_size)))[0]
    old = Driver(c, genome, {"note": "old"})
    save_driver(old, folder / "old.json")
    (folder / "t.yaml").write_text(TINY)
    return C.load(folder / "t.yaml")


@pytest.fixture(scope="module")
def finished(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("tiny")
    out = root / "out"
    run_tournament(_config(root), out, progress=False)
    return out


def _strip(text: str) -> list[list[str]]:
    """history.csv without its wall-time column."""
    return [row.split(",")[:-1] for row in text.splitlines()]


def _same(a: Path, b: Path) -> None:
    for name in RESULTS:
        # the saved driver's file, which each test keeps in its own folder, named as "ROOT"
        x = (a / name).read_text().replace(str(a.parent), "ROOT")
        y = (b / name).read_text().replace(str(b.parent), "ROOT")
        if name.endswith(".csv"):
            assert _strip(x) == _strip(y), name
        else:
            assert x == y, name


def test_outputs_and_their_schema(finished: Path):
    ev = json.loads((finished / "evaluation.json").read_text())
    assert set(ev["tracks"]) == {"classic", "oval"} and set(ev["heldout"]) == {"twisty"}
    for row in ev["tracks"].values():
        assert set(row) == {"generalist", "specialist", "scratch"}
    assert {"generalist", "specialist", "scratch"} <= set(ev["heldout"]["twisty"])
    keys = {"mean", "std", "sem", "min", "max", "n", "completed"}
    pooled = ev["heldout"]["twisty"]["scratch"]
    for value in [*ev["tracks"]["oval"].values(), pooled]:
        assert set(value) == (keys | {"drivers"} if value is pooled else keys)
        assert value["min"] <= value["mean"] <= value["max"]
    assert pooled["n"] == 2 * ev["trials"] and pooled["drivers"] == 2  # two controls pooled
    # the pooled error is that of the two drivers' means (they drove from the same starts)
    means = [ev["drivers"][f"scratch-{t}"]["twisty"]["mean"] for t in ("classic", "oval")]
    assert pooled["mean"] == pytest.approx(np.mean(means))
    assert pooled["sem"] == pytest.approx(abs(means[0] - means[1]) / 2)
    assert "laps" in ev["unit"] and set(ev["claims"]) == {
        "specialist_beats_generalist", "generalist_beats_scratch_on_heldout",
        "generalist_laps_on_heldout"}
    names = {p.stem for p in (finished / "drivers").glob("*.json")}
    assert names == {"generalist", "specialist-classic", "specialist-oval", "scratch-classic",
                     "scratch-oval"}
    generalist = load_driver(finished / "drivers" / "generalist.json")
    assert generalist.meta["role"] == "generalist" and not generalist.controller.params \
        .evolve_sensors
    special = load_driver(finished / "drivers" / "specialist-oval.json")
    assert special.controller.params.evolve_sensors and special.meta["tracks"] == ["oval"]
    # the generalist's sensors stayed frozen at their initial values
    np.testing.assert_array_equal(generalist.sensor_angles, np.radians([-45.0, 0.0, 45.0]))
    st = json.loads((finished / "standings.json").read_text())
    entrants = {row["name"] for row in st["entrants"]}
    assert entrants == {"generalist", "specialist-classic", "specialist-oval", "old",
                        "scripted"}
    assert st["model"] == "openskill PlackettLuce" and st["races"] > 0
    assert all({"mu", "sigma", "points", "wins", "podiums", "mean_progress", "wall_hits_per_race",
                "car_hits_per_race", "ci"} <= set(row) for row in st["entrants"])
    races = json.loads((finished / "races" / "oval.json").read_text())
    assert races["schedule"]["fewest_meetings"] >= 1
    assert len(races["qualifying"]["order"]) == 5
    assert (finished / "standings.md").read_text().startswith("# Standings: tiny")
    assert (finished / "report.html").is_file() and (finished / "replays" / "oval.npz").is_file()
    summary = json.loads((finished / "summary.json").read_text())
    assert set(summary["stage_seconds"]) == set(STAGES)
    assert summary["car_steps"]["evolution"] > 0 and summary["car_steps"]["races"] > 0
    assert summary["racearena"] == importlib.metadata.version("racearena")


def test_entrants_map_to_their_files(finished: Path, tmp_path: Path):
    sources = {"generalist": "drivers/generalist.json",
               "specialist-classic": "drivers/specialist-classic.json",
               "specialist-oval": "drivers/specialist-oval.json",
               "old": str(finished.parent / "old.json"), "scripted": "built-in"}
    assert json.loads((finished / "standings.json").read_text())["drivers"] == sources
    for track in ("oval", "twisty"):
        assert json.loads((finished / "races" / f"{track}.json").read_text())["drivers"] \
            == sources
    assert f"`old`: {finished.parent / 'old.json'}" in (finished / "standings.md").read_text()
    page = (finished / "report.html").read_text(encoding="utf-8")
    assert f"Saved drivers: old: {finished.parent / 'old.json'}</p>" in page
    # Saved drivers race under their files' names, numbered when the name is taken.
    from tournaments.stages.races import entrant_sources, entrants

    cfg = _config(tmp_path)
    files = [tmp_path / "e2" / "best.json", tmp_path / "e3a" / "best.json",
             tmp_path / "generalist.json", tmp_path / "scripted.json"]
    for path in files:
        path.parent.mkdir(exist_ok=True)
        shutil.copy(tmp_path / "old.json", path)
    cfg = dataclasses.replace(cfg, races=dataclasses.replace(
        cfg.races, drivers=tuple(map(str, files))))
    drivers = {n: load_driver(finished / "drivers" / f"{n}.json")
               for n in ("generalist", "specialist-classic", "scratch-classic")}
    sources = entrant_sources(cfg, drivers)
    assert sources == {"generalist": "drivers/generalist.json",
                       "specialist-classic": "drivers/specialist-classic.json",
                       "best": str(files[0]), "best#2": str(files[1]),
                       "generalist#2": str(files[2]), "scripted#2": str(files[3]),
                       "scripted": "built-in"}
    assert [e.name for e in entrants(cfg, drivers)] == list(sources)


def test_driver_files_record_their_scoring(finished: Path):
    from tournaments.race import scoring_warning

    for path in (finished / "drivers").glob("*.json"):
        driver = load_driver(path)
        assert driver.meta["scoring"] == "gates", path.name  # the tournament's
    warning = scoring_warning("race", [driver], [path.stem], "paper", None)
    assert warning is not None and f"{path.stem} was evolved with gates scoring" in warning


def test_a_saved_driver_evolved_with_the_other_scoring_is_warned_of(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]):
    cfg = _config(tmp_path)
    old = load_driver(tmp_path / "old.json")
    save_driver(Driver(old.controller, old.genome, {"scoring": "paper"}), tmp_path / "old.json")
    run_tournament(cfg, tmp_path / "out", progress=True, stop_after="generalist")
    lines = capsys.readouterr().err.splitlines()
    assert lines[0] == (f"racearena tournament: warning: {tmp_path / 'old.json'} was evolved "
                        "with paper scoring and this tournament scores with gates, so its aim "
                        "sensor points at other aim points")
    save_driver(Driver(old.controller, old.genome, {"scoring": "gates"}), tmp_path / "old.json")
    run_tournament(cfg, tmp_path / "again", progress=True, stop_after="generalist")
    assert "warning" not in capsys.readouterr().err


def test_the_final_selection_names_its_candidates(finished: Path, tmp_path: Path):
    generalist = load_driver(finished / "drivers" / "generalist.json")
    unchanged = []
    for folder in [finished / "generalist", *(finished / "specialists").iterdir()]:
        selection = json.loads((folder / "selection.json").read_text())
        names, winner = selection["candidates"], selection["winner"]
        assert len(names) == len(selection["laps"]) and selection["selected"] == names[winner]
        assert names[0].startswith("finalist 1") and any("best ever" in n for n in names)
        driver = load_driver(finished / "drivers" / f"{folder.name}.json")
        assert driver.meta["selected"] == names[winner]
        if folder.name.startswith("specialist-"):  # started from the generalist
            assert "generalist" in names[-1]
            same = np.array_equal(driver.genome, generalist.genome)
            assert selection["unchanged"] is driver.meta["unchanged"] is same
            assert same is ("generalist" in names[winner])
            if same:
                unchanged.append(folder.name.removeprefix("specialist-"))
        else:
            assert "unchanged" not in selection and "generalist" not in " ".join(names)
    ev = json.loads((finished / "evaluation.json").read_text())
    assert ev["unchanged_specialists"] == unchanged
    page = (finished / "report.html").read_text(encoding="utf-8")
    assert page.count("the generalist, unchanged*") == len(unchanged)
    # A specialist that kept the generalist is marked in the report (whatever this tiny
    # tournament's kept, its evaluation is told here that classic's did).
    copy = tmp_path / "copy"
    shutil.copytree(finished, copy)
    (copy / "evaluation.json").write_text(json.dumps({**ev, "unchanged_specialists": ["classic"]}))
    page = write_report(copy).read_text(encoding="utf-8")
    assert page.count("the generalist, unchanged*") == 1
    assert "* The final selection of the specialist of classic kept the generalist" in page


class _Interrupted(Exception):
    pass


class _Flaky(SerialBackend):
    """Serial, but interrupted after ``budget`` tasks (as by Ctrl-C or a lost machine)."""

    def __init__(self, budget: int) -> None:
        self.budget = budget

    def imap(self, fn: Callable[[T], R], tasks: Iterable[T]) -> Iterator[R]:
        for task in tasks:
            if self.budget <= 0:
                raise _Interrupted
            self.budget -= 1
            yield fn(task)


def _interrupted(tmp_path: Path, budget: int) -> tuple[C.TournamentConfig, Path]:
    """The tiny tournament in ``tmp_path / "out"``, interrupted after ``budget`` tasks."""
    cfg = _config(tmp_path)
    out = tmp_path / "out"
    with pytest.raises(_Interrupted):
        run_tournament(cfg, out, backend=_Flaky(budget), progress=False)
    return cfg, out


@pytest.mark.parametrize("budget", [1, 5, 7, 9])
def test_an_interrupted_tournament_resumes_to_the_same_result(finished: Path, tmp_path: Path,
                                                              budget: int):
    # Serial tasks: 3 generations and the selection of the generalist, 2 rounds and the
    # selection of the specialists, the evaluation, one per raced track. Interrupted after
    # 1: in the generalist; 5: in the specialists; 7: before the evaluation; 9: between
    # the raced tracks.
    cfg, out = _interrupted(tmp_path, budget)
    assert not (out / "report.html").exists()
    before = json.loads((out / "summary.json").read_text()) if budget > 4 else {}
    summary = run_tournament(cfg, out, resume=True, progress=False)
    _same(finished, out)
    if before:  # interrupted after the generalist: its session's time still counts
        interrupted = {5: "specialists", 7: "evaluation", 9: "races"}[budget]
        seconds, earlier = summary["stage_seconds"], before["stage_seconds"]
        assert earlier["generalist"] > 0 and earlier[interrupted] > 0  # up to the interruption
        assert seconds[interrupted] > earlier[interrupted]  # and the resumed session's added
        assert seconds["generalist"] == earlier["generalist"]  # complete: not counted again
        assert summary["wall_seconds"] == pytest.approx(sum(seconds.values()))


def test_a_stop_after_a_stage_ended_keeps_its_time(finished: Path, tmp_path: Path,
                                                     monkeypatch: pytest.MonkeyPatch):
    """A stop that lands as a stage's summary is written (its results all on disk) still
    counts the stage's time: a resumed session passes over the stage and adds nothing."""
    from tournaments import pipeline

    written = pipeline.write_json
    summaries: list[Path] = []

    def stopped_once(path: Path, data: Any) -> None:
        if path.name == "summary.json":
            summaries.append(path)
            if len(summaries) == 1:  # the generalist's, its driver written
                raise _Interrupted
        written(path, data)

    monkeypatch.setattr(pipeline, "write_json", stopped_once)
    cfg = _config(tmp_path)
    out = tmp_path / "out"
    with pytest.raises(_Interrupted):
        run_tournament(cfg, out, progress=False)
    before = json.loads((out / "summary.json").read_text())["stage_seconds"]
    assert list(before) == ["generalist"] and before["generalist"] > 0
    summary = run_tournament(cfg, out, resume=True, progress=False)
    _same(finished, out)
    assert summary["stage_seconds"]["generalist"] == before["generalist"]


def test_an_interrupted_evolution_stage_keeps_its_generations(
        finished: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    # Checkpoints paced an hour apart: on disk only the first generation, until the
    # interruption writes the generations done (two of the generalist's three).
    monkeypatch.setattr(checkpoints, "CHECKPOINT_SECONDS", 3600.0)
    cfg, out = _interrupted(tmp_path, 2)
    state = load_state(out / "generalist" / "checkpoint.npz")
    assert int(state["generation"]) == 2
    history = (out / "generalist" / "history.csv").read_text().splitlines()
    assert len(history) == 3 and history[0] == ",".join(STAGE_HISTORY_COLUMNS)
    np.testing.assert_array_equal(
        [[float(v) for v in line.split(",")] for line in history[1:]], state["job_history"])
    run_tournament(cfg, out, resume=True, progress=False)
    _same(finished, out)


def test_an_interrupted_evaluation_keeps_its_finished_rounds(
        finished: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    # One driver a round: 7 tasks of evolution, then one task a driver; interrupted after 2.
    monkeypatch.setattr(evaluation_stage, "ROUND_CAR_STEPS", 1)
    cfg, out = _interrupted(tmp_path, 9)
    kept = sorted(p.name for p in (out / "evaluation").iterdir())
    assert kept == ["generalist.json", "specialist-classic.json"]
    assert not (out / "evaluation.json").exists()
    run_tournament(cfg, out, resume=True, backend=_Flaky(100), progress=False)
    _same(finished, out)


def test_evaluation_rounds_hold_enough_work() -> None:

    class Task:
        def __init__(self, cars: int) -> None:
            self.cars, self.steps = cars, 1_000

    tasks = [Task(c) for c in (6_000, 4_000, 20_000, 1, 2)]
    rounds = evaluation_stage._rounds(tasks, 1)
    assert [list(r) for r in rounds] == [[0, 1], [2], [3, 4]]  # 10 M, 20 M, the rest
    # two workers: at least 20 M and two drivers a round, so that both have work
    assert [list(r) for r in evaluation_stage._rounds(tasks, 2)] == [[0, 1, 2], [3, 4]]
    assert [list(r) for r in evaluation_stage._rounds([Task(10**5)] * 5, 3)] == [
        [0, 1, 2], [3, 4]]  # 100 M each, but three drivers for three workers
    assert evaluation_stage._rounds([], 1) == []


def test_resuming_a_finished_stage_adds_no_time(tmp_path: Path):
    cfg = _config(tmp_path)
    out = tmp_path / "out"
    first = run_tournament(cfg, out, progress=False, stop_after="races")
    assert first["complete"] is False and set(first["outputs"]) == {"evaluation", "drivers"}
    second = run_tournament(cfg, out, resume=True, progress=False)
    third = run_tournament(cfg, out, resume=True, progress=False)
    assert second["complete"] is True and second["outputs"] == {
        "evaluation": "evaluation.json", "standings": "standings.json",
        "standings_md": "standings.md", "report": "report.html",
        "drivers": [f"drivers/{n}.json" for n in ("generalist", "scratch-classic",
                                                 "scratch-oval", "specialist-classic",
                                                 "specialist-oval")]}
    assert all((out / f).is_file() for f in [*list(second["outputs"].values())[:4],
                                             *second["outputs"]["drivers"]])
    for summary in (first, second, third):
        assert summary["wall_seconds"] == pytest.approx(sum(summary["stage_seconds"].values()))
    computed = ("generalist", "specialists", "evaluation", "races")
    for stage in computed:  # the resumes pass over the complete stages
        assert first["stage_seconds"][stage] == second["stage_seconds"][stage] \
            == third["stage_seconds"][stage]
    # standings and report, computed again by every session, count their last computation
    assert set(third["stage_seconds"]) == set(STAGES)
    redone = sum(third["stage_seconds"][s] for s in ("standings", "report"))
    assert third["wall_seconds"] == pytest.approx(
        sum(first["stage_seconds"][s] for s in computed) + redone)


def test_stop_after_and_resume(finished: Path, tmp_path: Path):
    cfg = _config(tmp_path)
    out = tmp_path / "out"
    run_tournament(cfg, out, progress=False, stop_after="specialists")
    assert (out / "drivers" / "specialist-oval.json").is_file()
    assert not (out / "evaluation.json").exists()
    # As if the generalist had stopped between its last checkpoint and its history file: the
    # resumed tournament rewrites the history from the checkpoint, then selects its driver.
    history = out / "generalist" / "history.csv"
    history.write_text("".join(history.read_text().splitlines(keepends=True)[:2]))
    (out / "drivers" / "generalist.json").unlink()
    run_tournament(cfg, out, resume=True, progress=False)
    _same(finished, out)
    # Stopping a finished tournament early again leaves its summary's contents as they were.
    before = json.loads((out / "summary.json").read_text())
    run_tournament(cfg, out, resume=True, progress=False, stop_after="generalist")
    after = json.loads((out / "summary.json").read_text())
    assert len(before["drivers"]) == 5 and before["complete"]
    for key in ("drivers", "car_steps", "outputs", "complete", "claims"):
        assert after[key] == before[key], key


def test_folders_are_guarded(tmp_path: Path, finished: Path,
                             monkeypatch: pytest.MonkeyPatch):
    with pytest.raises(UserError, match="already holds a tournament"):
        prepare(C.TournamentConfig(), finished)
    # A taken folder is refused at once, before the tracks are read and compiled.
    def unread(*args: Any) -> None:
        raise AssertionError("tracks read for a folder that holds a tournament")

    monkeypatch.setattr("tournaments.pipeline.load_tracks", unread)
    with pytest.raises(UserError, match="already holds a tournament"):
        run_tournament(C.TournamentConfig(), finished, progress=False)
    with pytest.raises(UserError, match="no tournament to resume"):
        prepare(C.TournamentConfig(), tmp_path / "none", resume=True)
    (tmp_path / "t.yaml").write_text("name: x\n")
    with pytest.raises(UserError, match=r"t\.yaml: not a folder, so it holds no tournament "
                                        r"to resume$"):
        prepare(C.TournamentConfig(), tmp_path / "t.yaml", resume=True)


def test_a_taken_folder_is_refused_in_the_callers_words(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    taken = tmp_path / "taken"
    taken.mkdir()
    (taken / "config.json").write_text("{}")
    with pytest.raises(UserError) as err:
        run_tournament(C.TournamentConfig(), taken, progress=False)
    assert str(err.value) == (f"{taken}: already holds a tournament; continue it with "
                              "resume=True or choose another output folder")
    with pytest.raises(UserError, match=r"choose another output folder$"):
        prepare(C.TournamentConfig(), taken)
    assert main(["tournament", "--quick", "--quiet", "--out", str(taken)]) == 2
    assert capsys.readouterr().err == (f"{taken}: already holds a tournament; continue it "
                                       f"with --resume {taken} or choose another --out\n")


def test_heats_must_fit_the_grid(tmp_path: Path):
    cfg = _config(tmp_path)
    cfg = C.from_data({**cfg.to_json(), "races": {**cfg.to_json()["races"], "heat_size": 6}})
    with pytest.raises(ConfigError, match=re.escape(
            "races.heat_size: 6: heats of all 5 entrants, but track 'twisty' has only 4 start "
            "slots")):
        run_tournament(cfg, tmp_path / "out", progress=False, stop_after="races",
                       source="t.yaml")
    assert not (tmp_path / "out").exists()  # checked before anything is written


def _cli(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    code = main(argv)
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def test_the_command_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]):
    _config(tmp_path)
    out = tmp_path / "cli"
    code, stdout, err = _cli(["tournament", str(tmp_path / "t.yaml"), "--out", str(out),
                              "--backend", "serial", "--stop-after", "generalist", "--json"],
                             capsys)
    assert code == 0, err
    assert json.loads(stdout)["backend"] == "serial"
    assert "stage 1/6: generalist" in err and "generalist [" in err
    code, _, err = _cli(["tournament", "--resume", str(out), "--seed", "5", "--quiet"], capsys)
    assert code == 2 and err.strip().count("\n") == 0
    assert "config.json: seed: the tournament was made with 0, not 5; give --seed 0, or resume " \
               "without" in err
    (tmp_path / "t2.yaml").write_text(TINY.replace("generations: 3", "generations: 2"))
    code, _, err = _cli(["tournament", str(tmp_path / "t2.yaml"), "--resume", str(out),
                         "--quiet"], capsys)
    assert code == 2 and err.strip().count("\n") == 0
    assert "generalist.generations: the tournament was made with 3, not 2;" in err
    (tmp_path / "t3.yaml").write_text(TINY.replace("generations: 3", "generations: 2")
                                      .replace("name: tiny", "name: tiny2")
                                      .replace("bootstrap: 10", "bootstrap: 11"))
    code, _, err = _cli(["tournament", str(tmp_path / "t3.yaml"), "--resume", str(out),
                         "--quiet"], capsys)
    assert code == 2 and err.strip().count("\n") == 0
    assert ("generalist.generations: the tournament was made with 3, not 2 (and 2 more: name, "
            "standings.bootstrap); resume without") in err
    code, _, err = _cli(["tournament", "--resume", str(out), "--out", str(tmp_path / "x"),
                         "--stop-after", "generalist"], capsys)
    assert code == 2 and f"--out {tmp_path / 'x'} is not the --resume folder {out}" in err
    code, _, err = _cli(["tournament", "--resume", str(out), "--out", str(out), "--quiet",
                         "--stop-after", "generalist"], capsys)
    assert code == 0, err
    code, stdout, err = _cli(["tournament", "--resume", str(out), "--backend", "serial",
                              "--stop-after", "specialists", "--quiet"], capsys)
    again = f"racearena tournament --resume {shlex.quote(str(out))}"
    assert code == 0 and stdout.endswith(f"stopped after specialists; continue with: {again}\n")
    code, stdout, err = _cli(["tournament", "--resume", str(out), "--backend", "process",
                              "--jobs", "1", "--stop-after", "specialists", "--quiet"], capsys)
    assert code == 0, err
    assert stdout.endswith(f"{again} --backend process --jobs 1\n")  # where it ran, again
    (tmp_path / "bad.yaml").write_text("generalist: {population: 1}\n")
    code, _, err = _cli(["tournament", str(tmp_path / "bad.yaml"), "--out",
                         str(tmp_path / "b")], capsys)
    assert code == 2 and err.strip() == (f"{tmp_path / 'bad.yaml'}: generalist.population: "
                                         "must be >= 3, got 1")
    (tmp_path / "track.yaml").write_text("tracks: {training: [nowhere]}\n")
    code, _, err = _cli(["tournament", str(tmp_path / "track.yaml"), "--out",
                         str(tmp_path / "c"), "--backend", "serial"], capsys)
    assert code == 2 and err.startswith(f"{tmp_path / 'track.yaml'}: tracks.training[0]: "
                                        "nowhere: no bundled track")
    assert err.count("\n") == 1 and not (tmp_path / "c").exists()
    code, _, err = _cli(["tournament", "--quick"], capsys)
    assert code == 2 and "give --out DIR" in err


def test_tracks_without_randomize_ranges_are_named(tmp_path: Path):
    """Random starts on such a track all stand on the pole: the evaluation says which."""
    import yaml

    doc = yaml.safe_load(tracks_lib.generate(seed=1).to_yaml())
    del doc["randomize"]
    generated = tmp_path / "g.yaml"
    generated.write_text(yaml.safe_dump(doc))
    cfg = C.from_data({"tracks": {"training": ["classic", str(generated)],
                                  "heldout": ["oval"]}})
    assert load_tracks(cfg).fixed_starts == ("generated-1",)
    assert load_tracks(C.TournamentConfig()).fixed_starts == ()


def test_a_tournament_warns_of_what_validate_warns_of_its_track_files(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]):
    """A track file whose race line doubles back (tracks.lint) is warned of before the
    stages, under --quiet too."""
    from test_cli_race_play import _DOUBLED

    path = tmp_path / "doubled.yaml"
    path.write_text(_DOUBLED)
    cfg = C.from_data({"tracks": {"training": ["classic", str(path)], "heldout": ["oval"]}})
    (lint,) = tracks_lib.lint(tracks_lib.load(str(path)))
    assert load_tracks(cfg).warnings == (f"{path}: {lint}",)
    assert load_tracks(C.TournamentConfig()).warnings == ()
    monkeypatch.setattr("tournaments.pipeline._run_stages", lambda *args: {})
    run_tournament(cfg, tmp_path / "t", progress=False)
    assert capsys.readouterr().err == f"racearena tournament: warning: {path}: {lint}\n"


def _truncate(path: Path) -> None:
    path.write_bytes(path.read_bytes()[:100])


def _edit(path: Path, edit: Callable[[Any], object]) -> None:
    """Change the JSON document of ``path`` in place with ``edit``."""
    doc = json.loads(path.read_text())
    edit(doc)
    path.write_text(json.dumps(doc).replace('"__HUGE__"', "1e400"))


def _edit_state(path: Path, **fields: object) -> None:
    """Overwrite fields of the strategy state in checkpoint ``path``."""
    from tournaments.evolution import load_state, save_state

    save_state({**load_state(path), **fields}, path)


@pytest.mark.parametrize(("damage", "message"), [
    (lambda d: _truncate(d / "generalist" / "checkpoint.npz"),
     "generalist/checkpoint.npz: not a readable checkpoint (not an .npz archive"),
    (lambda d: _edit_state(d / "generalist" / "checkpoint.npz", job_history=np.zeros(7)),
     "generalist/checkpoint.npz: not a readable checkpoint (job_history: expected an array "
     "of 2 dimensions, got shape (7,))"),
    (lambda d: _edit_state(d / "generalist" / "checkpoint.npz", job_active=1.5),
     "generalist/checkpoint.npz: not a readable checkpoint (job_active: expected an integer, "
     "got 1.5)"),
    (lambda d: _edit_state(d / "generalist" / "checkpoint.npz", population_size=10**15),
     "generalist/checkpoint.npz: not a readable checkpoint (population_size: the state "
     "holds 1000000000000000 individuals, the run 5)"),
    (lambda d: (d / "drivers" / "generalist.json").write_text("garbage"),
     "drivers/generalist.json: not a driver file"),
    (lambda d: (d / "races" / "oval.json").write_text("garbage"),
     "races/oval.json: not readable JSON (Expecting value, line 1)"),
    (lambda d: (d / "evaluation" / "generalist.json").write_text("{}"),
     "evaluation/generalist.json: laps: missing; a damaged tournament file"),
    (lambda d: (d / "config.json").write_text('{"name": "x",'),
     "config.json: not readable JSON"),
    (lambda d: _edit(d / "evaluation" / "generalist.json",
                     lambda doc: doc["laps"].update(classic=["x"])),
     "evaluation/generalist.json: laps: ValueError could not convert string to float"),
    (lambda d: (d / "evaluation" / "generalist.json").write_text('{"laps": NaN}'),
     "evaluation/generalist.json: not readable JSON (NaN is not a number JSON allows)"),
    (lambda d: (d / "evaluation" / "generalist.json").write_text("[" * 100_000),
     "evaluation/generalist.json: not readable JSON (nested too deeply)"),
    (lambda d: _edit(d / "races" / "oval.json", lambda doc: doc.update(races=5)),
     "races/oval.json: races: int is not the type it holds; a damaged tournament file"),
    (lambda d: _edit(d / "races" / "oval.json",
                     lambda doc: doc["races"][0]["results"][0].pop("rank")),
     "races/oval.json: races: KeyError 'rank'; a damaged tournament file"),
    (lambda d: _edit(d / "races" / "oval.json",
                     lambda doc: doc["races"][0]["results"][0].update(driver="ghost")),
     "races/oval.json: races: 'ghost' is not an entrant; a damaged tournament file"),
    (lambda d: _edit(d / "races" / "oval.json",
                     lambda doc: [c.update(rank=0) for c in doc["races"][0]["results"]]),
     "races/oval.json: races: ValueError ranks [0, 0, 0]: not the competition ranks of a race (1 "
     "+ the cars ahead; ties share a rank); a damaged tournament file"),
    (lambda d: _edit(d / "races" / "oval.json", lambda doc: doc["qualifying"].update(laps=[])),
     "races/oval.json: qualifying: an entrant in its order without a lap, or not an entrant"),
    (lambda d: _edit(d / "races" / "oval.json", lambda doc: doc.update(qualifying=[1])),
     "races/oval.json: qualifying: list is not the type it holds"),
    (lambda d: _edit(d / "races" / "oval.json",
                     lambda doc: doc["schedule"].update(races="<script>")),
     "races/oval.json: schedule: races or fewest_meetings not a count"),
    (lambda d: _edit(d / "generalist" / "selection.json", lambda doc: doc.update(car_steps="x")),
     "generalist/selection.json: car_steps: str is not the type it holds"),
    (lambda d: (d / "summary.json").write_text('{"wall_seconds": 1, "stage_seconds": [1]}'),
     "summary.json: stage_seconds: list is not the type it holds"),
    (lambda d: _edit(d / "evaluation" / "generalist.json",
                     lambda doc: doc["laps"].update(classic=["__HUGE__"])),
     "evaluation/generalist.json: not readable JSON (1e400 is beyond float64's range)"),
    (lambda d: (d / "generalist" / "history.csv").write_text("generation,x\n1,a\n"),
     "generalist/history.csv: not a history file of 7 numbers a row"),
    (lambda d: (d / "generalist" / "history.csv").write_text("garbage\n"),
     "generalist/history.csv: not a history file of 7 numbers a row under the header"),
    (lambda d: (d / "specialists" / "specialist-oval" / "history.csv").unlink(),
     "specialists/specialist-oval/history.csv: missing, though its run finished"),
    (lambda d: (d / "replays" / "oval.npz").write_bytes(bytes(range(100))),
     "replays/oval.npz: not a replay file"),
    (lambda d: (d / "report.html").mkdir(),  # named, not the folder or a temporary file
     "report.html: cannot write the tournament (Is a directory)"),
])
def test_resuming_a_damaged_folder_names_the_file(
    finished: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str],
    damage: Callable[[Path], object], message: str,
):
    out = tmp_path / "copy"
    shutil.copytree(finished, out)
    # Remove what comes after the damaged file, so that resuming reads it.
    for name in ("evaluation.json", "standings.json", "summary.json", "report.html"):
        (out / name).unlink(missing_ok=True)
    if "checkpoint" in message or "drivers" in message:
        (out / "drivers" / "generalist.json").unlink()
        shutil.rmtree(out / "evaluation")
    damage(out)
    code, _, err = _cli(["tournament", "--resume", str(out), "--quiet"], capsys)
    assert code == 2 and err.strip().count("\n") == 0, err
    assert err.startswith(f"{out}/") and message in err


def test_a_finished_stage_with_a_damaged_checkpoint_names_it(
    finished: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str],
):
    """The generalist's driver is done, but the summary still counts its checkpoint's
    car-steps: a damaged one is one line too."""
    out = tmp_path / "copy"
    shutil.copytree(finished, out)
    (out / "summary.json").unlink()
    _truncate(out / "generalist" / "checkpoint.npz")
    code, _, err = _cli(["tournament", "--resume", str(out), "--quiet"], capsys)
    assert code == 2 and err.strip().count("\n") == 0, err
    assert err.startswith(f"{out / 'generalist' / 'checkpoint.npz'}: not a readable checkpoint")


@pytest.mark.parametrize("lost", ["generalist/checkpoint.npz",
                                  "specialists/specialist-oval/selection.json"])
def test_a_finished_run_whose_counted_files_are_lost_names_them(
    finished: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], lost: str,
):
    """The summary counts a finished run's car-steps from its checkpoint and selection: one
    lost is named, not counted as none."""
    out = tmp_path / "copy"
    shutil.copytree(finished, out)
    (out / "summary.json").unlink()
    (out / lost).unlink()
    code, _, err = _cli(["tournament", "--resume", str(out), "--quiet"], capsys)
    assert code == 2 and err.strip().count("\n") == 0, err
    driver = lost.split("/")[-2]
    assert err.startswith(f"{out / lost}: missing, though drivers/{driver}.json is there")


def test_a_resumed_evaluation_counts_every_driver_in_its_bar(
    finished: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str],
):
    """As the races' bar does: a resume that evaluates one driver of N shows N of N at the
    end, not 1 of 1."""
    out = tmp_path / "copy"
    shutil.copytree(finished, out)
    for name in ("evaluation.json", "standings.json", "summary.json", "report.html"):
        (out / name).unlink()
    evaluated = sorted((out / "evaluation").iterdir())
    evaluated[0].unlink()
    code, _, err = _cli(["tournament", "--resume", str(out)], capsys)
    assert code == 0, err
    bars = [line for line in err.splitlines() if line.startswith("evaluation [")]
    assert bars and bars[-1].split()[2] == f"{len(evaluated)}/{len(evaluated)}", bars


def test_lost_replays_are_raced_again_on_resume(finished: Path, tmp_path: Path,
                                              capsys: pytest.CaptureFixture[str]):
    """A replay lost from a finished tournament is recorded again by a resume (the same seed
    races the track the same way), not left out of the report."""
    out = tmp_path / "copy"
    shutil.copytree(finished, out)
    shutil.rmtree(out / "replays")
    (out / "report.html").unlink()
    code, _, err = _cli(["tournament", "--resume", str(out), "--quiet"], capsys)
    assert code == 0, err
    for old in sorted((finished / "replays").iterdir()):
        assert (out / "replays" / old.name).read_bytes() == old.read_bytes(), old.name
    races = sorted((finished / "races").iterdir())
    assert [(out / "races" / r.name).read_text() for r in races] == [r.read_text() for r in races]
    report = (out / "report.html").read_text()
    assert report.count("<figure") == (finished / "report.html").read_text().count("<figure")


def test_a_missing_saved_driver_names_the_config_and_field(tmp_path: Path,
                                                           capsys: pytest.CaptureFixture[str]):
    (tmp_path / "t.yaml").write_text("races: {drivers: [nosuch.json]}\n")
    code, _, err = _cli(["tournament", str(tmp_path / "t.yaml"), "--quick", "--out",
                         str(tmp_path / "x")], capsys)
    assert code == 2 and err.strip().count("\n") == 0
    assert err.startswith(f"{tmp_path / 't.yaml'}: races.drivers[0]: "
                          f"{tmp_path / 'nosuch.json'}: no such file")  # resolved from the config
    assert not (tmp_path / "x").exists()


def test_the_tracks_the_generalist_trained_on_are_named_by_their_names(tmp_path: Path):
    cfg = _config(tmp_path)
    track = tmp_path / "loop.yaml"
    track.write_text(tracks_lib.load("oval").to_yaml().replace("name: oval", "name: loop"))
    cfg = dataclasses.replace(  # the file first: the generalist trains on it from the start
        cfg, tracks=dataclasses.replace(cfg.tracks, training=(str(track), "classic")),
        races=dataclasses.replace(cfg.races, tracks=()))
    out = tmp_path / "out"
    run_tournament(cfg, out, progress=False, stop_after="evaluation")
    evaluation = json.loads((out / "evaluation.json").read_text())
    assert list(evaluation["tracks"]) == ["loop", "classic"]
    trained = evaluation["generalist_trained_on"]
    assert trained[0] == "loop" and set(trained) <= {"loop", "classic"}  # not the file's path


def test_a_resumed_tournament_reads_the_files_it_started_with(tmp_path: Path):
    """The SHA-256 of every track file and saved driver is kept in inputs.json; a resumed
    tournament whose files changed or went says which, and runs once they are back."""
    cfg = _config(tmp_path)
    track = tmp_path / "loop.yaml"
    track.write_text(tracks_lib.load("oval").to_yaml().replace("name: oval", "name: loop"))
    cfg = dataclasses.replace(cfg, tracks=dataclasses.replace(
        cfg.tracks, heldout=(str(track),)), races=dataclasses.replace(cfg.races, tracks=()))
    out = tmp_path / "out"
    run_tournament(cfg, out, progress=False, stop_after="generalist")
    recorded = json.loads((out / "inputs.json").read_text())["sha256"]
    assert set(recorded) == {str(track), str(tmp_path / "old.json")}
    driver = tmp_path / "old.json"
    original = driver.read_bytes()
    driver.write_bytes(original.replace(b'"old"', b'"new"'))
    with pytest.raises(UserError, match=r"races.drivers\[0\]: .*old.json has changed since "
                                        r"the tournament started"):
        run_tournament(cfg, out, resume=True, progress=False, stop_after="specialists")
    driver.write_bytes(original)
    track_text = track.read_bytes()
    track.unlink()
    with pytest.raises(UserError, match=r"tracks.heldout\[0\]: .*loop.yaml is gone"):
        run_tournament(cfg, out, resume=True, progress=False, stop_after="specialists")
    track.write_bytes(track_text)
    run_tournament(cfg, out, resume=True, progress=False, stop_after="specialists")
    assert (out / "drivers" / "specialist-oval.json").is_file()


def test_a_tournament_without_its_inputs_record_says_so_and_records_them(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]):
    """As after a stop between config.json and inputs.json (or a lost inputs.json): a
    resume cannot tell whether the files changed, says so, and records them as they are."""
    cfg = _config(tmp_path)
    out = tmp_path / "out"
    prepare(cfg, out)
    recorded = (out / "inputs.json").read_bytes()
    (out / "inputs.json").unlink()
    (out / ".inputs.json.abcd1234.tmp").write_text("{")  # an interrupted write's leftover
    run_tournament(cfg, out, resume=True, progress=False, stop_after="generalist")
    first = capsys.readouterr().err.splitlines()[0]  # a warning, even without progress
    assert first == (f"racearena tournament: warning: {out / 'inputs.json'}: missing, so "
                     "whether config.json and the track and driver files changed since the "
                     "tournament started cannot be told; it goes on with them as they are "
                     "now, recorded anew")
    assert (out / "inputs.json").read_bytes() == recorded
    run_tournament(cfg, out, resume=True, progress=True, stop_after="generalist")
    assert "warning" not in capsys.readouterr().err


def test_a_resumed_tournament_runs_the_configuration_it_started_with(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]):
    """inputs.json keeps the SHA-256 of config.json's canonical text: a hand-edited value is
    refused on resume, a file laid out anew is not, and a folder from before the fingerprint
    resumes as it did."""
    cfg = _config(tmp_path)
    out = tmp_path / "out"
    run_tournament(cfg, out, progress=False, stop_after="generalist")
    path = out / "config.json"
    original = path.read_text()
    doc = json.loads(original)
    doc["generalist"]["generations"] += 1
    path.write_text(json.dumps(doc))
    code, _, err = _cli(["tournament", "--resume", str(out), "--quiet"], capsys)
    assert code == 2 and err.count("\n") == 1, err
    assert err.startswith(f"{path}: differs from the configuration the tournament started "
                          "with (its SHA-256 in inputs.json); a resumed tournament runs")
    with pytest.raises(UserError, match="differs from the configuration"):
        run_tournament(cfg, out, resume=True, progress=False)
    assert not (out / "drivers" / "specialist-oval.json").exists()  # nothing computed
    path.write_text(json.dumps(json.loads(original), indent=4, sort_keys=True))  # same values
    run_tournament(cfg, out, resume=True, progress=False, stop_after="generalist")
    inputs = out / "inputs.json"
    record = json.loads(inputs.read_text())
    assert set(record) == {"sha256", "config_sha256", "device"}
    inputs.write_text(json.dumps({"sha256": record["sha256"]}))  # an earlier folder's record
    path.write_text(json.dumps(doc))
    run_tournament(cfg, out, resume=True, progress=False, stop_after="generalist")


def test_stopping_after_the_report_says_the_tournament_is_done(
        finished: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]):
    out = tmp_path / "copy"
    shutil.copytree(finished, out)
    code, stdout, err = _cli(["tournament", "--resume", str(out), "--quiet",
                              "--stop-after", "report"], capsys)
    assert code == 0, err
    assert stdout.startswith(f"{out}: tournament done: ") and "stopped" not in stdout


def test_quick_without_config_on_resume_says_it_means_the_default(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]):
    _config(tmp_path)
    out = tmp_path / "q"
    code, _, err = _cli(["tournament", str(tmp_path / "t.yaml"), "--quick", "--quiet",
                         "--out", str(out), "--stop-after", "generalist"], capsys)
    assert code == 0, err
    code, _, err = _cli(["tournament", "--resume", str(out), "--quick", "--quiet"], capsys)
    assert code == 2 and err.count("\n") == 1, err
    assert err.startswith(f"{out / 'config.json'}: ")
    assert err.rstrip().endswith(
        "; without CONFIG, --quick is the bundled default tournament's small budget: pass "
        "this tournament's CONFIG again with --quick to resume it, or resume without CONFIG "
        "and --quick")
    code, _, err = _cli(["tournament", str(tmp_path / "t.yaml"), "--resume", str(out),
                         "--quiet"], capsys)  # the CONFIG without the --quick it was made with
    assert code == 2 and err.count("\n") == 1, err
    assert err.rstrip().endswith("; the tournament was made from CONFIG with --quick: add "
                                 "--quick, or resume without CONFIG")
    code, _, err = _cli(["tournament", str(tmp_path / "t.yaml"), "--resume", str(out),
                         "--quick", "--quiet", "--stop-after", "generalist"], capsys)
    assert code == 0, err


def test_a_resume_that_differs_only_in_its_seed_or_quick_says_what_to_give(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]):
    """The bundled default made with --quick --seed 2, resumed with --quick alone: the seed
    is what differs, and no CONFIG is asked for; a CONFIG made with --quick --seed 1,
    resumed with the CONFIG alone: add both."""
    out = tmp_path / "d"
    code, _, err = _cli(["tournament", "--quick", "--seed", "2", "--quiet", "--out", str(out),
                         "--stop-after", "generalist"], capsys)
    assert code == 0, err
    code, _, err = _cli(["tournament", "--resume", str(out), "--quick", "--quiet"], capsys)
    assert code == 2 and err.count("\n") == 1, err
    assert err == (f"{out / 'config.json'}: seed: the tournament was made with 2, not 0; give "
                   "--seed 2, or resume without CONFIG, --quick and --seed\n")
    _config(tmp_path)
    out = tmp_path / "c"
    code, _, err = _cli(["tournament", str(tmp_path / "t.yaml"), "--quick", "--seed", "1",
                         "--quiet", "--out", str(out), "--stop-after", "generalist"], capsys)
    assert code == 0, err
    code, _, err = _cli(["tournament", str(tmp_path / "t.yaml"), "--resume", str(out),
                         "--quiet"], capsys)
    assert code == 2 and err.count("\n") == 1, err
    assert err.rstrip().endswith("; the tournament was made from CONFIG with --quick --seed 1: "
                                 "add --quick --seed 1, or resume without CONFIG")


def test_a_config_that_freezes_every_gene_is_refused_before_anything_is_written(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]):
    (tmp_path / "DS.yaml").write_text("driver: {sigma: 0}\n"
                                      "tracks: {training: [oval], heldout: []}\n")
    code, _, err = _cli(["tournament", str(tmp_path / "DS.yaml"), "--quick", "--out",
                         str(tmp_path / "o")], capsys)
    assert code == 2
    assert err == (f"{tmp_path / 'DS.yaml'}: driver.sigma: must be above 0 (every gene would "
                   "be frozen)\n")
    assert not (tmp_path / "o").exists()


def test_heats_larger_than_a_grid_of_one_slot_say_slot_once():
    from tournaments.stages.races import check_races

    cfg = C.parse("tracks: {training: [oval], heldout: []}\nraces: {heat_size: 2}", "t.yaml")
    ts = TrackSet(entries=("oval",), names=("oval",), training=("oval",), heldout=(),
                  raced=("oval",), checkpoints={"oval": 10}, start_slots={"oval": 1})
    with pytest.raises(ConfigError, match=r"races.heat_size: 2 cars, but track 'oval' has only "
                                          r"1 start slot$"):
        check_races(cfg, ts, "t.yaml")
