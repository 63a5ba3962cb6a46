"""``racearena reproduce table1`` on a tiny configuration: schema, resume, pool, paper values."""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
from pathlib import Path

import pytest

from tournaments.cli import main
from tournaments.errors import UserError
from tournaments.reproduce import (
    ROWS,
    TableConfig,
    markdown,
    reproduce_table1,
    saved_settings,
    settings_of_runs,
)

TINY = {"runs": 2, "generations": 2, "population": 4, "steps": 20}


def test_the_papers_numbers_are_table_1() -> None:
    assert [(r.label, r.paper_fixed, r.paper_randomized) for r in ROWS] == [
        ("Action sequence", 2.23, 1.36),
        ("Open loop neural", 2.72, 0.17),
        ("Force field", 1.16, 0.16),
        ("Newtonian neural", 2.94, 1.84),
        ("Sensor-based", 13.59, 12.4),
        ("No wall sensors", 11.76, 7.02),
        ("No aim point sensor", 10.97, 11.33),
    ]
    assert [r.figure for r in ROWS] == [2, 3, 4, 6, 9, 11, 12]
    assert [r.trace_figure for r in ROWS if r.trace_figure] == [5, 7, 10]


def test_one_run_has_no_spread(tmp_path: Path) -> None:
    """A standard deviation over one run is undefined: null in the JSON, n/a in the table."""
    config = TableConfig(rows=("newtonian",), regimes=("random",),  # type: ignore[arg-type]
                         **{**TINY, "runs": 1})
    data = reproduce_table1(config, tmp_path, log=lambda _: None)
    assert data["rows"][0]["randomized_std"] is None
    assert " ± n/a [" in (tmp_path / "table1.md").read_text()


def test_tiny_table_schema_and_resume(tmp_path: Path) -> None:
    config = TableConfig(rows=("sensor-based", "force-field"), **TINY)  # type: ignore[arg-type]
    lines: list[str] = []
    data = reproduce_table1(config, tmp_path, log=lines.append)
    assert data == json.loads((tmp_path / "table1.json").read_text())
    assert [r["controller"] for r in data["rows"]] == ["sensor-based", "force-field"]
    sensor = data["rows"][0]
    assert sensor["paper_fixed"] == 13.59 and sensor["paper_randomized"] == 12.4
    assert sensor["runs"] == 2 and len(sensor["fixed_runs"]) == 2
    for column in ("fixed", "randomized"):
        assert sensor[f"{column}_worst"] <= sensor[column] <= sensor[f"{column}_best"]
        assert sensor[f"{column}_std"] >= 0.0
    summaries = [
        json.loads(
            (
                tmp_path / "runs" / "sensor-based" / "fixed" / f"seed-{k}" / "summary.json"
            ).read_text()
        )["best_fitness"]
        for k in (0, 1)
    ]
    assert sensor["fixed"] == pytest.approx(sum(summaries) / 2)
    text = (tmp_path / "table1.md").read_text()
    assert text == markdown(data) and "| Sensor-based |" in text and "13.59" in text
    # the fresh-start test of the random column stands beside it, before the paper's
    assert f"Randomized: ours, {data['test_trials']} fresh starts | Randomized: paper" in text
    assert f"| {sensor['randomized_test']:.2f} | 12.40 |" in text
    for name in (
        "figure9-sensor-based.png",
        "figure4-force-field.png",
        "figure10-trace-sensor-based.png",
        "figure5-trace-force-field.png",
    ):
        assert (tmp_path / name).stat().st_size > 0, name

    with pytest.raises(FileExistsError, match="--resume"):
        reproduce_table1(config, tmp_path, log=lines.append)
    lines.clear()
    again = reproduce_table1(config, tmp_path, resume=True, log=lines.append)
    assert again == data
    assert any("8 of 8 runs already finished" in line for line in lines)
    # Other settings in the same folder are refused before anything runs, not reported as run:
    # those the reproduction keeps in settings.json, and fewer generations than its runs have.
    assert saved_settings(tmp_path) == dataclasses.replace(config, jobs=1)
    population = TINY["population"]
    for changes, match in (
        ({"population": population + 1}, f"^{tmp_path}: the reproduction there was started "
         f"with population {population}, not {population + 1}; leave --population out to keep "
         "it, or reproduce into another --out$"),
        ({"rows": ("sensor-based",)}, "started with rows sensor-based,force-field, not "
         "sensor-based;"),
        ({"generations": TINY["generations"] - 1}, "seed-0: the run .*more than the"),
    ):
        other = dataclasses.replace(config, **changes)
        with pytest.raises(UserError, match=match):
            reproduce_table1(other, tmp_path, resume=True, log=lines.append)
    assert json.loads((tmp_path / "table1.json").read_text()) == data
    assert saved_settings(tmp_path) == dataclasses.replace(config, jobs=1)  # kept as they were
    settings = (tmp_path / "settings.json").read_text()
    for text, reason in (("[]", "holds a JSON list, not an object"),
                         (settings.replace('"seed": 0', '"seed": true'),
                          "seed: missing or not a whole number")):
        (tmp_path / "settings.json").write_text(text)
        with pytest.raises(UserError, match=f"settings.json: {reason}; a damaged reproduction"):
            saved_settings(tmp_path)
    (tmp_path / "settings.json").write_text(settings)
    # --resume of a folder without runs is refused, as evolve's and tournament's are.
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "notes.txt").write_text("mine")
    with pytest.raises(UserError, match="other: no run to resume"):
        reproduce_table1(config, tmp_path / "other", resume=True, log=lines.append)
    assert sorted(p.name for p in (tmp_path / "other").iterdir()) == ["notes.txt"]


def test_a_process_pool_gives_the_same_table(tmp_path: Path) -> None:
    config = TableConfig(rows=("no-aim-sensor",), regimes=("random",), **TINY)  # type: ignore[arg-type]
    serial = reproduce_table1(config, tmp_path / "serial", log=lambda _: None)
    pooled = reproduce_table1(
        TableConfig(rows=("no-aim-sensor",), regimes=("random",), jobs=2, **TINY),  # type: ignore[arg-type]
        tmp_path / "pool",
        log=lambda _: None,
    )
    assert pooled["rows"] == serial["rows"]
    assert "fixed" not in serial["rows"][0]


def test_cli_table1(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    argv = [
        "reproduce",
        "table1",
        "--rows",
        "action-sequence",
        "--regimes",
        "fixed",
        "--runs",
        "1",
        "--generations",
        "2",
        "--population",
        "4",
        "--steps",
        "20",
        "--algorithm",
        "cmaes",
        "--out",
        str(tmp_path),
    ]
    assert main(argv) == 0
    captured = capsys.readouterr()
    out = captured.out
    assert "| Action sequence (paper algorithm) |" in out and "2.23" in out
    assert "wrote" in captured.err  # the progress lines
    assert main(["reproduce", "table1", "--resume", str(tmp_path), "--quiet"]) == 0
    quiet = capsys.readouterr()
    assert quiet.err == "" and quiet.out == out  # the same table, no progress
    row = json.loads((tmp_path / "table1.json").read_text())["rows"][0]
    assert row["algorithm"] == "paper" and row["controller"] == "action-sequence"

    # A finished run's damaged history is one line naming it, on --resume.
    history = tmp_path / "runs" / "action-sequence" / "fixed" / "seed-0" / "history.csv"
    whole = history.read_text()
    for damage, message in (
        (lambda: history.write_text(whole.splitlines()[0] + "\n"),
         "holds 0 generations, not the run's 2; a damaged run"),
        (lambda: os.mkfifo(history), "is a named pipe, not a regular file (a history file)"),
        (lambda: None, "no such file"),
    ):
        history.unlink()
        damage()
        assert main([*argv, "--resume"]) == 2
        err = capsys.readouterr().err.splitlines()
        assert err[-1] == f"{history}: {message}" and "Traceback" not in str(err)
    history.write_text(whole)

    # A damaged summary is one line (before anything is logged) naming it and what is wrong.
    summary = history.parent / "summary.json"
    good = json.loads(summary.read_text())
    damaged = "a damaged run summary (remove it and --resume finishes the run again)"
    for text, message in (
        ("{bad", "not readable JSON (Expecting property name enclosed in double quotes, "
                 f"line 1); {damaged}"),
        ("[1]", f"holds a JSON list, not an object; {damaged}"),
        (json.dumps({k: v for k, v in good.items() if k != "best_fitness"}),
         f"best_fitness: missing; {damaged}"),
        (json.dumps({**good, "test_fitness": "high"}),
         f"test_fitness: str is not a finite number; {damaged}"),
    ):
        summary.write_text(text)
        assert main([*argv, "--resume"]) == 2
        assert capsys.readouterr().err == f"{summary}: {message}\n"
    summary.unlink()  # as the message says: --resume finishes the run again
    assert main([*argv, "--resume"]) == 0
    assert json.loads(summary.read_text())["best_fitness"] == good["best_fitness"]
    capsys.readouterr()
    # --resume DIR, as evolve's and tournament's, names the folder without --out.
    table = (tmp_path / "table1.json").read_text()
    assert main([*argv[:-2], "--resume", str(tmp_path)]) == 0
    assert (tmp_path / "table1.json").read_text() == table
    # The options left out are those the reproduction was started with, not the defaults.
    assert main(["reproduce", "table1", "--resume", str(tmp_path)]) == 0
    assert (tmp_path / "table1.json").read_text() == table
    assert "1 row x 1 regime x 1 run = 1 run of 2 x 4" in capsys.readouterr().err
    # A reproduction that kept no settings takes its rows, regimes, runs and seed from its run
    # folders; the run's own check names a setting that differs from its defaults.
    (tmp_path / "settings.json").unlink()
    assert settings_of_runs(tmp_path) == TableConfig(rows=("action-sequence",),
                                                     regimes=("fixed",), runs=1, seed=0)
    assert main(["reproduce", "table1", "--resume", str(tmp_path)]) == 2
    assert "the run was made with options {'length': 20" in capsys.readouterr().err
    assert not (tmp_path / "settings.json").exists()
    assert main(["reproduce", "table1", "--resume", str(tmp_path), "--generations", "2",
                 "--population", "4", "--steps", "20", "--algorithm", "cmaes"]) == 0
    assert (tmp_path / "table1.json").read_text() == table
    assert saved_settings(tmp_path) is not None
    assert main([*argv[:-2], "--out", "elsewhere", "--resume", str(tmp_path)]) == 2
    assert capsys.readouterr().err.endswith(
        f"--out elsewhere is not the --resume folder {tmp_path}; a resumed run writes into "
        f"{tmp_path} (give --out {tmp_path} or leave it out)\n")
    assert main(argv[:-2]) == 2
    assert capsys.readouterr().err == "racearena reproduce: give --out DIR (or --resume DIR)\n"

    # A file where a run's folder (or a folder above it) should be is named.
    for name in ("seed-file", "row-file"):
        copy = tmp_path.parent / f"{tmp_path.name}-{name}"
        shutil.copytree(tmp_path, copy)
        where = copy / "runs" / "action-sequence"
        where = where / "fixed" / "seed-0" if name == "seed-file" else where
        shutil.rmtree(where)
        where.write_text("not a folder")
        assert main([*argv[:-1], str(copy), "--resume"]) == 2
        assert capsys.readouterr().err == (
            f"{where}: not a folder, where the reproduction keeps its runs; move it away or "
            "reproduce into another --out\n")


@pytest.mark.parametrize(
    ("extra", "match"),
    [
        (["--rows", "steering-wheel"], "steering-wheel"),
        (["--regimes", "wet"], "wet"),
        (["--runs", "0"], "racearena reproduce: --runs must be 1..10000, got 0"),
        (["--runs", "100000000"], "racearena reproduce: --runs must be 1..10000, got 100000000"),
        (["--generations", "0"], "racearena reproduce: --generations must be >= 1, got 0"),
        (["--population", "2000000"],
         "racearena reproduce: --population must be 3..1000000, got 2000000"),
        (["--steps", "1000000"], "racearena reproduce: --steps must be 1..100000, got 1000000"),
        (["--sigma0", "inf"], "racearena reproduce: --sigma0 must be in (0, 1000], got inf"),
        (["--jobs", "0"], "racearena reproduce: --jobs must be >= 1, got 0"),
        (["--seed", "-1"], "racearena reproduce: --seed must be >= 0, got -1"),
        (["--rows", ""], "racearena reproduce: --rows: unknown row ''"),
        (["--regimes", ""], "racearena reproduce: --regimes: unknown regime ''"),
        (["--sigma0", "3"], "racearena reproduce: --sigma0 applies to --algorithm cmaes only"),
        (["--algorithm", "paper", "--sigma0", "1"],
         "racearena reproduce: --sigma0 applies to --algorithm cmaes only"),
    ],
)
def test_cli_bad_arguments(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch,
    extra: list[str], match: str
) -> None:
    import tournaments.reproduce

    def ran(*args: object, **kwargs: object) -> None:
        raise AssertionError("refused arguments ran the reproduction")

    monkeypatch.setattr(tournaments.reproduce, "reproduce_table1", ran)
    assert main(["reproduce", "table1", "--out", str(tmp_path), *extra]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and match in err


def test_cli_resume_of_no_reproduction_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["reproduce", "table1", "--rows", "action-sequence", "--regimes", "fixed",
            "--runs", "1", "--generations", "1", "--population", "3", "--steps", "5",
            "--resume", "--out"]
    missing = tmp_path / "rep" / "missing"
    assert main([*argv, str(missing)]) == 2
    assert capsys.readouterr().err == (
        f"{missing}: no run to resume (runs missing; is the folder right?)\n")
    assert not (tmp_path / "rep").exists()
    (tmp_path / "empty").mkdir()
    assert main([*argv, str(tmp_path / "empty")]) == 2
    assert "no run to resume" in capsys.readouterr().err
    assert list((tmp_path / "empty").iterdir()) == []
    (tmp_path / "file").write_text("x")
    assert main([*argv, str(tmp_path / "file")]) == 2
    assert capsys.readouterr().err == f"{tmp_path / 'file'}: not a folder; choose another --out\n"
