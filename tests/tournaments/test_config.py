"""Tournament files: defaults, round trips, one-line errors, the quick transform, the docs."""

from __future__ import annotations

import dataclasses
import os
import re
from pathlib import Path

import pytest

from tournaments import config as C

DOCS = Path(__file__).resolve().parents[2] / "docs" / "tournaments.md"


def test_the_bundled_default_states_every_default_and_is_big_enough():
    default = C.default()
    assert default == C.TournamentConfig()
    assert len(default.tracks.training) >= 6 and len(default.tracks.heldout) >= 2
    assert default.specialists.scratch and default.races.baseline
    text = C.default_text()
    for cls in C.SECTIONS:
        for f in dataclasses.fields(cls):
            assert re.search(rf"^\s*{f.name}:", text, re.M), f"{cls.__name__}.{f.name}"


def test_a_config_round_trips_through_json():
    cfg = C.parse(
        "name: t\nseed: 3\ndriver: {hidden: 4}\ntracks: {training: [oval], heldout: []}\n"
        "generalist: {scheme: all, population: 5}\nraces: {grids: [rotate], tracks: [oval]}\n",
        "t.yaml",
    )
    assert cfg.seed == 3 and cfg.generalist.scheme == "all" and cfg.race_tracks == ("oval",)
    assert C.from_data(cfg.to_json()) == cfg
    assert C.differences(cfg, C.TournamentConfig()) == sorted(C.differences(
        cfg, C.TournamentConfig()))
    assert "generalist.population" in C.differences(cfg, C.TournamentConfig())


def test_an_empty_file_is_the_default_and_ints_are_numbers():
    assert C.parse("", "e.yaml") == C.TournamentConfig()
    assert C.parse("generalist: {threshold: 2}", "e.yaml").generalist.threshold == 2.0


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("generalist: {population: 1}", "t.yaml: generalist.population: must be >= 3, got 1"),
        ("generalist: {population: 1000000000}",
         "t.yaml: generalist.population: must be at most 1000000, got 1000000000"),
        ("specialists: {steps: 1000000}", "t.yaml: specialists.steps: must be at most 100000"),
        ("generalist: {population: 1000000, algorithm: paper}\ndriver: {hidden: 1000}",
         "t.yaml: generalist.population: 1,000,000 x 8,006 genes = 8,006,000,000 genes a "
         "generation, more than 50,000,000 (8,006 genes a driver of the driver options)"),
        ("generalist: {algorithm: paper}\nspecialists: {population: 1000}\n"
         "driver: {hidden: 1000, n_wall_sensors: 100}",
         "t.yaml: specialists.population: 1,000 x 105,200 genes = 105,200,000 genes a "
         "generation"),
        ("generalist: {population: 1000000}\ndriver: {hidden: 8}",
         "t.yaml: generalist.population: 1,000,000 x 70 genes + 70^2 of CMA-ES = 70,004,900 "),
        ("specialists: {scratch_sigma0: 1e300}",
         "t.yaml: specialists.scratch_sigma0: must lie in (0, 1000]"),
        ("generalist: {trials: 20000}", "t.yaml: generalist.trials: must be at most 10000"),
        ("specialists: {selection_trials: 20000}",
         "t.yaml: specialists.selection_trials: must be at most 10000"),
        ("evaluation: {trials: 1000000000}", "t.yaml: evaluation.trials: must be at most 10000"),
        ("evaluation: {steps: 1000000}", "t.yaml: evaluation.steps: must be at most 100000"),
        ("races: {laps: 1001}", "t.yaml: races.laps: must be at most 1000, got 1001"),
        ("races: {laps: 1000, steps_per_lap: 1001}",
         "t.yaml: races.steps_per_lap: laps x steps_per_lap must be at most 1000000, got "
         "1000 x 1001"),
        ("races: {qualifying_steps: 1000001}",
         "t.yaml: races.qualifying_steps: must be at most 1000000"),
        ("standings: {bootstrap: 100001}", "t.yaml: standings.bootstrap: must be at most 100000"),
        ("report: {replay_fps: 0.001}", "t.yaml: report.replay_fps: must lie in [0.1, 1000]"),
        ("report: {replay_scale: 1e-300}",
         "t.yaml: report.replay_scale: must lie in [0.1, 4], got 1e-300"),
        ("generalist: {population: 8, finalists: 9}",
         "t.yaml: generalist.finalists: must be at most the population (8), got 9"),
        ("standings: {points: []}",
         "t.yaml: standings.points: must give the points of at least the winner"),
        ("generalist: {populaton: 3}",
         "t.yaml: generalist.populaton: unknown key; did you mean 'population'?"),
        ("Generalist: {population: 3}",
         "t.yaml: Generalist: unknown key; did you mean 'generalist'?"),
        ("races: {grids: [foo]}",
         "t.yaml: races.grids[0]: must be one of qualifying, reversed, rotate, got 'foo'"),
        ("driver: {hidden: x}", 't.yaml: driver.hidden: expected a whole number, got the text "x"'),
        ("driver: {sigma: true}", "t.yaml: driver.sigma: expected a number, got true (a boolean)"),
        ("null: 3", "t.yaml: keys must be text, got nothing (null)"),
        ("races: {1: 3}", "t.yaml: races: keys must be text, got the number 1"),
        ("driver: {hidden: -3}", "t.yaml: driver.hidden: must lie in 1..1000, got -3"),
        ("driver: {max_reach: 0}", "t.yaml: driver.max_reach: must be a finite number > 0"),
        ("generalist: {population: 3}", "t.yaml: generalist.finalists: must be at most the "
         "population (3), got 4; the default finalists is 4: give finalists too"),
        ("driver: {evolve_sensors: true}", "t.yaml: driver.evolve_sensors: is set by each stage"),
        ("tracks: {training: [a, a]}", "t.yaml: tracks.training: 'a' appears twice"),
        ("tracks: {training: [a], heldout: [a]}",
         "t.yaml: tracks.heldout: 'a' is also a training track"),
        ("seed: 1.5", "t.yaml: seed: expected a whole number, got the number 1.5"),
        ("races: {collisions: 1}", "t.yaml: races.collisions: expected true or false"),
        ("- 1", "t.yaml: a tournament file is a mapping"),
        ("a: *b", "t.yaml: line 1: aliases (*name) are not allowed in tournament files"),
        ("name: !!python/object/apply:os.system [ls]", "t.yaml: line 1: the tag"),
        ("seed: 1\nseed: 2", "t.yaml: line 2: the key 'seed' appears twice"),
        ("standings: {confidence: 1.5}", "t.yaml: standings.confidence: must lie in (0, 1)"),
        ("report: {gif_every: 2, replay_every: 3}",
         "t.yaml: report.gif_every: the earlier name of report.replay_every: give one of the two"),
        ("standings: {points: [99999999999999999999999999]}",
         "t.yaml: standings.points[0]: must be at most 1000000, got 99999999999999999999999999"),
        ("standings: {points: [25, 1000001]}",
         "t.yaml: standings.points[1]: must be at most 1000000, got 1000001"),
        ("standings: {points: [1" + "0" * 40 + "]}",
         "t.yaml: standings.points[0]: must be at most 1000000, got a very large number"),
        ('name: "a\\nb"',
         "t.yaml: name: must be one line without control characters, got U+000A in 'a\\nb'"),
        ('name: "tab\\there"', "t.yaml: name: must be one line without control characters, "
                               "got U+0009"),
        ('name: "line\\Lsep"', "t.yaml: name: must be one line without control characters, "
                                "got U+2028"),
        ('name: "x\\ud800y"', "t.yaml: name: must be one line without control characters, "
                              "got U+D800 (a lone surrogate, not a character)"),
        ("races: {drivers: [scripted]}",
         "t.yaml: races.drivers[0]: 'scripted' is the built-in baseline, which races.baseline "
         "enters (true by default); races.drivers lists saved driver files (a file named "
         "scripted: ./scripted)"),
        ("driver: {sigma: 0}", "t.yaml: driver.sigma: must be above 0 (every gene would be "
                               "frozen)"),
        ("driver: {sigma: 0, wall_sensors: false}", "t.yaml: driver.sigma: must be above 0"),
        ("driver: {hiden: 3}", "t.yaml: driver.hiden: unknown option; did you mean 'hidden'?"),
        ("driver: {Sigma: 0.2}", "t.yaml: driver.Sigma: unknown option; did you mean 'sigma'?"),
        ("races: {scratch: true}\nspecialists: {scratch: false}",
         "t.yaml: races.scratch: the from-scratch specialists race only when they are evolved: "
         "give specialists.scratch: true, or leave races.scratch out"),
        ("races: {drivers: [a.json, a.json]}", "t.yaml: races.drivers: 'a.json' appears twice"),
    ],
)
def test_errors_are_one_line_naming_file_and_field(text: str, message: str):
    with pytest.raises(C.ConfigError) as info:
        C.parse(text, "t.yaml")
    assert str(info.value).startswith(message)
    assert "\n" not in str(info.value)


def test_an_unknown_driver_option_lists_only_the_options_a_file_may_give():
    with pytest.raises(C.ConfigError) as info:
        C.parse("driver: {zzzzzz: 1}", "t.yaml")
    message = str(info.value)
    assert message.startswith("t.yaml: driver.zzzzzz: unknown option; allowed: hidden, ")
    assert "sigma" in message and "evolve_sensors" not in message  # set by each stage


def test_driver_options_that_leave_genes_free_are_accepted():
    for text in ("driver: {sigma: 0.05}", "driver: {wall_sensors: false}",
                 "races: {scratch: true}"):
        C.parse(text, "t.yaml")


def test_points_up_to_the_bound_and_names_of_one_line_are_accepted():
    cfg = C.parse("name: Grand Prix — 2024 ✓\nstandings: {points: [1000000, 0]}", "t.yaml")
    assert cfg.name == "Grand Prix — 2024 ✓" and cfg.standings.points == (1_000_000, 0)


def test_the_builtin_baseline_is_refused_in_races_drivers_but_a_file_of_its_name_is_not(
    tmp_path: Path,
) -> None:
    from tournaments.race import SCRIPTED

    assert C.BUILTIN_DRIVERS == (SCRIPTED,)  # racearena race --drivers accepts these names
    (tmp_path / "t.yaml").write_text("races: {drivers: [./scripted]}\n")
    assert C.load(tmp_path / "t.yaml").races.drivers == (str(tmp_path / "scripted"),)


def test_earlier_names_of_keys_are_read_as_the_current_ones():
    old = C.parse("report: {gif_every: 5, gif_scale: 0.5, gif_fps: 12}", "o.yaml").report
    assert old == C.ReportConfig(replay_every=5, replay_scale=0.5, replay_fps=12.0)
    assert C.from_data(C.TournamentConfig().to_json()) == C.TournamentConfig()


def test_files_load_with_paths_relative_to_them(tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    sub = tmp_path / "sub"
    sub.mkdir()
    (sub / "t.yaml").write_text(
        "tracks: {training: [classic, mine/loop.yaml], heldout: [/abs/far.yaml]}\n"
        "races: {drivers: [old.json, /abs/d.json], tracks: [mine/loop.yaml, oval]}\n")
    cfg = C.load(sub / "t.yaml")
    assert cfg.races.drivers == (str(sub / "old.json"), "/abs/d.json")
    # Track files too; bundled names stay names.
    assert cfg.tracks.training == ("classic", str(sub / "mine" / "loop.yaml"))
    assert cfg.tracks.heldout == ("/abs/far.yaml",)
    assert cfg.races.tracks == (str(sub / "mine" / "loop.yaml"), "oval")
    # A file named from the working folder still gives absolute paths, so a tournament
    # resumed from another folder finds them.
    (sub / "u.yaml").write_text("races: {drivers: [../old.json]}\n")
    monkeypatch.chdir(sub)
    assert C.load("u.yaml").races.drivers == (str(tmp_path / "old.json"),)
    with pytest.raises(C.ConfigError, match="no such file"):
        C.load(tmp_path / "missing.yaml")
    (tmp_path / "bin.yaml").write_bytes(b"\xff\xfe\x00")
    with pytest.raises(C.ConfigError, match="not UTF-8"):
        C.load(tmp_path / "bin.yaml")


@pytest.mark.parametrize(
    ("text", "field", "reason"),
    [
        ("tracks: {training: [a.yaml, ./a.yaml]}", "tracks.training", "appears twice"),
        ("tracks: {training: [a.yaml], heldout: [sub/../a.yaml]}", "tracks.heldout",
         "is also a training track"),
        ("races: {tracks: [classic, a.yaml, ./a.yaml]}", "races.tracks", "appears twice"),
        ("races: {drivers: [a.yaml, sub/../a.yaml]}", "races.drivers", "appears twice"),
    ],
)
def test_one_file_spelled_two_ways_is_one_file(
    tmp_path: Path, text: str, field: str, reason: str
) -> None:
    (tmp_path / "t.yaml").write_text(text)
    with pytest.raises(C.ConfigError) as caught:
        C.load(tmp_path / "t.yaml")
    message = str(caught.value)
    assert message.startswith(f"{tmp_path / 't.yaml'}: {field}: '{tmp_path / 'a.yaml'}'")
    assert message.endswith(reason)


def test_what_is_not_a_tournament_file_is_refused_in_one_line(tmp_path: Path) -> None:
    (tmp_path / "dir.yaml").mkdir()
    with pytest.raises(C.ConfigError, match=r"dir\.yaml: is a directory, not a tournament file$"):
        C.load(tmp_path / "dir.yaml")
    (tmp_path / "big.yaml").write_text("#" * (C.MAX_FILE_BYTES + 1))
    too_big = f"big\\.yaml: the file is larger than {C.MAX_FILE_BYTES} bytes"
    with pytest.raises(C.ConfigError, match=too_big):
        C.load(tmp_path / "big.yaml")
    if hasattr(os, "mkfifo"):  # reading a pipe nobody writes to would wait for ever
        os.mkfifo(tmp_path / "pipe.yaml")
        with pytest.raises(C.ConfigError, match=r"pipe\.yaml: is a named pipe, not a regular"):
            C.load(tmp_path / "pipe.yaml")


def test_quick_caps_budgets_and_keeps_the_rest():
    big = C.parse("generalist: {population: 100, generations: 500}\nseed: 4", "b.yaml")
    q = C.quick(big)
    assert q.generalist.population == C.QUICK_CAPS["generalist.population"]
    assert q.generalist.generations == C.QUICK_CAPS["generalist.generations"]
    assert q.seed == 4 and q.tracks == big.tracks and q.races.grids == big.races.grids[:1]
    small = C.parse("generalist: {population: 4, generations: 2}", "s.yaml")
    assert C.quick(small).generalist.population == 4  # caps never raise a budget
    assert C.quick(q) == q
    assert C.with_seed(q, 9).seed == 9
    with pytest.raises(C.ConfigError, match="must be >= 0"):
        C.with_seed(q, -1)


def test_every_field_is_documented():
    page = DOCS.read_text(encoding="utf-8")
    for cls in C.SECTIONS:
        for f in dataclasses.fields(cls):
            assert f"`{f.name}`" in page, f"{cls.__name__}.{f.name} missing in the docs"
