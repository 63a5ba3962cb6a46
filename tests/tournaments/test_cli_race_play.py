"""``racearena race``, ``racearena replay`` and ``racearena play`` (headless, with synthetic key
events)."""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import numpy as np
import pytest

import agents
import tracks
from arena.replay import Replay
from tournaments import cli
from tournaments.errors import UserError
from tournaments.race import SCRIPTED, Race, run_race

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")


def _driver(path: Path) -> Path:
    """A saved sensor driver that follows the aim sensor at full throttle."""
    c = agents.SensorDriver()
    g = c.initial_population(1, np.random.default_rng(0))[0]
    w1, w2 = np.zeros((5, 6)), np.zeros((2, 5))
    w1[0, 0], w1[1, 5], w1[2, 1] = 1.0, 2.0, 0.3
    w2[0, 0], w2[0, 2], w2[1, 1] = 2.0, -1.0, 3.0
    g[: c.mlp.size] = np.concatenate([w1.ravel(), w2.ravel()])
    return agents.save_driver(agents.Driver(c, g), path)


def test_race_json(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    d = _driver(tmp_path / "follower.json")
    rc = cli.main(["race", "--track", "oval", "--drivers", "scripted", str(d), "--laps", "1",
                   "--json"])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    assert out["track"] == "oval" and 0 < out["steps"] <= 600
    assert [r["driver"] for r in out["results"]] in (["scripted", "follower"],
                                                     ["follower", "scripted"])
    for r in out["results"]:
        assert set(r) == {"driver", "rank", "laps", "progress", "finish_step", "wall_hits",
                          "car_hits"}
    assert sorted(r["rank"] for r in out["results"]) == [1, 2]
    winner = out["results"][0]
    assert winner["laps"] == 1 and isinstance(winner["finish_step"], int)


def test_race_json_maps_each_name_to_its_file(tmp_path: Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    a, b = _driver(tmp_path / "e2" / "best.json"), _driver(tmp_path / "e3a" / "best.json")
    rc = cli.main(["race", "--track", "oval", "--drivers", str(a), str(b), "scripted",
                   "--steps", "20", "--json"])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    assert out["drivers"] == {"best": str(a), "best#2": str(b), "scripted": "built-in"}
    assert {r["driver"] for r in out["results"]} == set(out["drivers"])
    # The baseline keeps its name, given after a file of that name or not (as in a tournament).
    c = _driver(tmp_path / "scripted.json")
    assert cli.main(["race", "--track", "oval", "--drivers", str(c), "scripted", "scripted",
                     "--steps", "20", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["drivers"] == {
        "scripted#3": str(c), "scripted": "built-in", "scripted#2": "built-in"}


def test_race_record_and_gif(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    replay, gif = tmp_path / "r.npz", tmp_path / "r.gif"
    rc = cli.main(["race", "--track", "classic", "--drivers", "scripted", "scripted",
                   "--steps", "40", "--record", str(replay), "--gif", str(gif),
                   "--gif-every", "10", "--gif-scale", "1"])
    assert rc == 0
    text = capsys.readouterr().out
    assert "classic: 40 steps" in text and f"wrote {gif}" in text
    loaded = Replay.load(replay)
    assert loaded.drivers == ["scripted", "scripted#2"] and loaded.steps == 40
    assert gif.read_bytes()[:6] == b"GIF89a"
    page = tmp_path / "r.html"
    assert cli.main(["race", "--track", "classic", "--drivers", "scripted", "--steps", "20",
                     "--gif", str(page), "--gif-every", "5", "--gif-scale", "1"]) == 0
    text = page.read_text(encoding="utf-8")
    assert text.startswith("<!DOCTYPE html>") and text.count('class="racearena-replay"') == 1


def test_replay_turns_a_replay_file_into_animations(tmp_path: Path,
                                                     capsys: pytest.CaptureFixture[str]) -> None:
    recorded = tmp_path / "r.npz"
    assert cli.main(["race", "--track", "oval", "--drivers", "scripted", "scripted",
                     "--steps", "30", "--laps", "1", "--record", str(recorded)]) == 0
    capsys.readouterr()
    assert cli.main(["replay", str(recorded)]) == 0
    assert Replay.load(recorded).header["laps"] == 1
    assert capsys.readouterr().out.strip() == (
        f"{recorded}: oval, 30 steps, 1 lap, drivers: scripted, scripted#2")
    gif, page = tmp_path / "r.gif", tmp_path / "r.html"
    assert cli.main(["replay", str(recorded), "--out", str(gif), "--every", "10"]) == 0
    assert cli.main(["replay", str(recorded), "--out", str(page), "--scale", "0.5"]) == 0
    assert f"wrote {page}" in capsys.readouterr().out
    assert gif.read_bytes()[:6] == b"GIF89a"
    assert page.read_text(encoding="utf-8").count('class="racearena-replay"') == 1
    for argv, needle in (
        ([str(recorded), "--out", str(tmp_path / "r.avi")], "r.avi: the animation must end in"),
        ([str(recorded), "--out", str(tmp_path / "nowhere" / "r.gif")],  # was made
         f"r.gif: cannot write (no folder {tmp_path / 'nowhere'})"),
        ([str(tmp_path / "none.npz")], "none.npz: no such file"),
        ([str(recorded), "--out", str(gif), "--every", "0"],
         "racearena replay: --every must be >= 1, got 0"),
        ([str(recorded), "--out", str(gif), "--scale", "1000"],
         "racearena replay: --scale must be in (0, 8], got 1000"),
        ([str(recorded), "--every", "3"], "racearena replay: --every applies only with --out"),
        ([str(recorded), "--scale", "3"], "racearena replay: --scale applies only with --out"),
        ([str(recorded), "--fps", "10"], "racearena replay: --fps applies only with --out"),
        ([str(recorded), "--out", str(gif), "--fps", "0.001"], "--fps must be 0.1..1000"),
        ([str(recorded), "--out", str(page), "--fps", "inf"], "--fps must be 0.1..1000, got inf"),
        ([str(recorded), "--out", str(gif), "--scale", "0.01"],
         "racearena replay: --scale 0.01 gives a picture of 6 x 4 pixels, less than 16"),
    ):
        assert cli.main(["replay", *argv]) == 2
        err = capsys.readouterr().err
        assert needle in err and err.count("\n") == 1 and "Traceback" not in err
    assert not (tmp_path / "nowhere").exists()


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["--drivers", "missing.json"], "missing.json: no such file"),
        (["--drivers", "BAD"], "BAD: not a driver file"),
        (["--drivers", "scripted", "scripted", "scripted", "scripted", "scripted"],
         "racearena race: 5 drivers, but track 'classic' has only 4 start slots"),
        (["--drivers", "scripted", "--steps", "0"], "--steps"),
        (["--drivers", "scripted", "--record", "nowhere/r.npz"],
         "nowhere/r.npz: cannot write (no folder nowhere)"),
        (["--drivers", "scripted", "--record", "dir.npz"], "dir.npz: cannot write (is a folder)"),
        (["--drivers", "scripted", "--record", "BAD"], "BAD: a replay file ends in .npz"),
        (["--drivers", "scripted", "--seed", "-1"], "racearena race: --seed must be >= 0"),
        (["--drivers", "scripted", "--laps", "1001"], "--laps must be 0..1000, got 1001"),
        (["--drivers", "scripted", "--laps", str(10**30)], "must be 0..1000, got a very large"),
        (["--drivers", "scripted", "--steps", str(10**30)], "--steps must be 1..1000000"),
        (["--drivers", "scripted", "--gif-every", "3"],
         "racearena race: --gif-every applies only with --gif"),
        (["--drivers", "scripted", "--gif-scale", "3"],
         "racearena race: --gif-scale applies only with --gif"),
        (["--drivers", "scripted", "--gif", "r.gif", "--gif-every", "0"],
         "racearena race: --gif-every must be >= 1, got 0"),
        (["--drivers", "scripted", "--gif", "r.gif", "--gif-scale", "1000"],
         "racearena race: --gif-scale must be in (0, 8], got 1000"),
        (["--drivers", "scripted", "--record", "checkpoint.npz"],
         "checkpoint.npz: exists and is not a racearena replay; will not replace it"),
        (["--drivers", "scripted", "--gif", "r.gif", "--gif-scale", "0.01"],
         "racearena race: --gif-scale 0.01 gives a picture of 4 x 3 pixels, less than 16"),
    ],
)
def test_race_bad_input_is_one_line_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], argv: list[str], needle: str,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "BAD").write_bytes(b"\x80\x04pickle")
    (tmp_path / "dir.npz").mkdir()
    np.savez(tmp_path / "checkpoint.npz", genomes=np.zeros(3))
    rc = cli.main(["race", "--track", "classic", *argv])
    err = capsys.readouterr().err
    assert rc == 2 and needle in err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert not (tmp_path / "r.gif").exists()
    assert set(np.load(tmp_path / "checkpoint.npz")) == {"genomes"}  # left as it was


@pytest.mark.parametrize("argv", [["bench", "--bogus"],
                                  ["race", "--track", "oval", "--drivers", "scripted", "--bogus"],
                                  ["tracks", "render", "classic", "--bogus", "x"]])
def test_an_unknown_option_is_said_by_its_command(
        argv: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    """``racearena bench --bogus`` names ``racearena bench``, in one line (argparse named the
    top-level command, which has no such options to look up)."""
    command = " ".join(argv[:2] if argv[0] == "tracks" else argv[:1])
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    extra = "--bogus x" if argv[0] == "tracks" else "--bogus"
    assert err == f"racearena {command}: error: unrecognized arguments: {extra} (see --help)\n"


@pytest.mark.parametrize("argv", [["tournament", "--quick", "--out", ""],
                                  ["tournament", "--resume", ""],
                                  ["evolve", "--out", "", "--generations", "1"],
                                  ["bench", "--quick", "--out", ""],
                                  ["race", "--track", "oval", "--record", ""],
                                  ["replay", ""]])
def test_an_empty_path_is_refused_not_taken_as_the_current_folder(
        argv: list[str], capsys: pytest.CaptureFixture[str], tmp_path: Path,
        monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    option = argv[argv.index("") - 1] if argv[argv.index("") - 1].startswith("--") else "REPLAY"
    assert err == (f"racearena {argv[0]}: error: argument {option}: an empty path; name a "
                   "file or folder (see --help)\n")
    assert not any(tmp_path.iterdir())


@pytest.mark.parametrize("name", ["a\x00b.json", "a\nb.json", "a\x1b[2Jb.json"])
def test_an_error_shows_control_characters_of_a_name_escaped(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], name: str
) -> None:
    """A NUL, a newline or a terminal escape in a file name reaches the terminal as Python
    writes it (``a\\x00b.json``), on one line, never raw."""
    rc = cli.main(["race", "--track", "classic", "--drivers", str(tmp_path / name)])
    err = capsys.readouterr().err
    escaped = repr(name)[1:-1]
    assert rc == 2 and f"{tmp_path / escaped}: " in err
    assert err.endswith("\n") and err.count("\n") == 1
    assert all(c.isprintable() for c in err[:-1])


def test_names_from_file_names_reach_the_tables_escaped(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A driver file named with a terminal escape is shown as Python writes it in the race's
    table and in what replay says of its recording; --json keeps the name itself."""
    d = _driver(tmp_path / "esc\x1b[31mred.json")
    record = tmp_path / "r\x1b[0m.npz"
    argv = ["race", "--track", "classic", "--drivers", str(d), "--steps", "5", "--quiet"]
    assert cli.main([*argv, "--record", str(record)]) == 0
    out = capsys.readouterr().out
    assert "esc\\x1b[31mred" in out and f"wrote {tmp_path}/r\\x1b[0m.npz" in out
    assert "\x1b" not in out
    assert cli.main(["replay", str(record)]) == 0
    out = capsys.readouterr().out
    assert "drivers: esc\\x1b[31mred" in out and "\x1b" not in out
    assert cli.main([*argv, "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["results"][0]["driver"] == "esc\x1b[31mred"


def test_race_record_replaces_only_an_older_replay(tmp_path: Path,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    recorded = tmp_path / "r.npz"
    for steps in (10, 20):  # the second run replaces the first one's replay
        assert cli.main(["race", "--track", "oval", "--drivers", "scripted", "--steps",
                         str(steps), "--record", str(recorded)]) == 0
        assert Replay.load(recorded).steps == steps
    text = tmp_path / "notes.npz"
    text.write_text("mine")
    capsys.readouterr()
    assert cli.main(["race", "--track", "oval", "--drivers", "scripted", "--steps", "10",
                     "--record", str(text)]) == 2
    assert "notes.npz: exists and is not a racearena replay" in capsys.readouterr().err
    assert text.read_text() == "mine"


def test_animations_and_pictures_replace_only_their_own_kind(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A tournament's report.html, a page or a picture of the user's is never replaced by
    race --gif, replay --out or tracks render --out; what they wrote before is."""
    race = ["race", "--track", "oval", "--drivers", "scripted", "--steps", "10", "--quiet"]
    recorded = tmp_path / "r.npz"
    for suffix in (".gif", ".html"):
        animation = tmp_path / f"race{suffix}"
        for _ in range(2):  # the second replaces the first
            assert cli.main([*race, "--gif", str(animation), "--record", str(recorded)]) == 0
        assert cli.main(["replay", str(recorded), "--out", str(animation), "--quiet"]) == 0
    for suffix in (".png", ".jpg", ".gif", ".webp", ".tif"):  # every kind it writes is marked
        picture = tmp_path / f"oval{suffix}"
        for _ in range(2):
            assert cli.main(["tracks", "render", "oval", "--out", str(picture)]) == 0, suffix
    capsys.readouterr()
    assert cli.main(["tracks", "render", "oval", "--out", str(tmp_path / "oval.bmp")]) == 2
    assert capsys.readouterr().err == (
        f"{tmp_path / 'oval.bmp'}: cannot write this kind of picture; use .png (or .jpg, "
        ".jpeg, .gif, .webp, .tif, .tiff)\n")
    assert not (tmp_path / "oval.bmp").exists()
    report = tmp_path / "report.html"
    report.write_text("<html>the tournament's report</html>")
    mine = tmp_path / "mine.png"
    mine.write_bytes((tmp_path / "race.gif").read_bytes())  # an animation is no picture
    for argv, path, option in (
            ([*race, "--gif", str(report)], report, "an animation racearena made; will not "
             "replace it (remove it or choose another --gif)"),
            (["replay", str(recorded), "--out", str(report)], report, "an animation"),
            (["tracks", "render", "oval", "--out", str(mine)], mine, "a picture racearena "
             "made; will not replace it (remove it or choose another --out)")):
        before = path.read_bytes()
        assert cli.main(argv) == 2
        err = capsys.readouterr().err
        assert err == f"{path}: exists and is not {option}\n" or (
            err.startswith(f"{path}: exists and is not {option}") and err.count("\n") == 1)
        assert path.read_bytes() == before
    assert cli.main(["replay", str(recorded), "--out", str(tmp_path)]) == 2  # a folder
    assert capsys.readouterr().err == f"{tmp_path}: cannot write (is a folder)\n"


def test_race_progress_on_stderr_quiet_and_json_clean(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    from tournaments.commands import race as race_cmd

    argv = ["race", "--track", "oval", "--drivers", "scripted", "--laps", "1", "--json"]
    monkeypatch.setattr(race_cmd, "PROGRESS_AFTER", 60.0)  # a race shorter than that
    assert cli.main(argv) == 0  # prints no progress at all
    out, err = capsys.readouterr()
    assert err == "" and json.loads(out)["track"] == "oval"
    monkeypatch.setattr(race_cmd, "PROGRESS_AFTER", 0.0)  # as if the race were long
    monkeypatch.setattr(race_cmd, "PROGRESS_EVERY", 0.0)
    assert cli.main(argv) == 0
    out, err = capsys.readouterr()
    steps = json.loads(out)["steps"]  # stdout is the JSON alone
    lines = err.splitlines()
    assert lines and all(line.startswith("race oval: leader ") for line in lines)
    assert lines[0].startswith("race oval: leader 0/1 laps, steps [")
    assert f"leader 1/1 laps, steps [{'#' * 24}] {steps}/{steps}" in lines[-1]
    assert cli.main([*argv, "--quiet"]) == 0
    out, err = capsys.readouterr()
    assert err == "" and json.loads(out)["steps"] == steps


def test_drawing_an_animation_shows_its_progress_unless_quiet(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    from tournaments.commands import race as race_cmd

    gif, recorded = tmp_path / "r.gif", tmp_path / "r.npz"
    argv = ["race", "--track", "oval", "--drivers", "scripted", "--steps", "40",
            "--gif", str(gif), "--gif-every", "10", "--record", str(recorded)]
    monkeypatch.setattr(race_cmd, "PROGRESS_AFTER", 60.0)  # work shorter than that: silent
    assert cli.main(argv) == 0  # (even on a first run that compiles the kernels)
    assert capsys.readouterr().err == ""
    monkeypatch.setattr(race_cmd, "PROGRESS_AFTER", 0.0)  # as if the drawing were long
    monkeypatch.setattr(race_cmd, "PROGRESS_EVERY", 0.0)
    for command in (argv, ["replay", str(recorded), "--out", str(gif), "--every", "10"]):
        assert cli.main(command) == 0
        lines = [line for line in capsys.readouterr().err.splitlines()
                 if line.startswith("drawing r.gif: frames [")]
        assert lines and lines[-1].startswith(f"drawing r.gif: frames [{'#' * 24}] 5/5")
        assert lines[0].startswith("drawing r.gif: frames [") and " 1/5 " in lines[0]
        assert cli.main([*command, "--quiet"]) == 0
        assert capsys.readouterr().err == ""


def test_race_grid_order_and_finished_cars_coast() -> None:
    track = tracks.load("oval")
    race = Race(track, [SCRIPTED, SCRIPTED], laps=1, rng=np.random.default_rng(0))
    start = race.state
    np.testing.assert_allclose(start.x, [s.x for s in track.start[:2]])
    result = run_race(race)
    assert result.results[0].finish_step is not None
    assert race.done and bool(race.state.finished.all())
    assert race.actions().tolist() == [4, 4]


def test_play_headless_with_synthetic_keys() -> None:
    pygame = pytest.importorskip("pygame")
    from tournaments.commands.play import play_game

    track = tracks.load("oval")

    def press(keys_at: dict[int, list[tuple[int, int]]]):
        def on_frame(i: int) -> None:
            for kind, key in keys_at.get(i, []):
                pygame.event.post(pygame.event.Event(kind, key=key))
        return on_frame

    idle = play_game(track, ["scripted"], steps=500, frames=20, fps=0, scale=1.0,
                     on_frame=press({}))
    assert idle.frames == 20 and idle.steps == 20 and idle.fitness == 0.0
    up = play_game(track, ["scripted"], steps=500, frames=40, fps=0, scale=1.0,
                   on_frame=press({0: [(pygame.KEYDOWN, pygame.K_UP)]}))
    assert up.fitness > 0.5
    # Released after 10 frames: less progress than holding the key all along.
    tap = play_game(track, [], steps=500, frames=40, fps=0, scale=1.0,
                    on_frame=press({0: [(pygame.KEYDOWN, pygame.K_UP)],
                                    10: [(pygame.KEYUP, pygame.K_UP)]}))
    assert 0.0 < tap.fitness < up.fitness
    quit_early = play_game(track, [], steps=500, frames=50, fps=0, scale=1.0,
                           on_frame=press({5: [(pygame.KEYDOWN, pygame.K_ESCAPE)]}))
    assert quit_early.frames == 6 and quit_early.steps == 5


def test_an_empty_driver_name_is_named_so(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["race", "--track", "classic", "--drivers", "", "scripted"]) == 2
    assert capsys.readouterr().err == ('"": the driver name is empty; give a driver file or '
                                       "'scripted'\n")


def test_play_starts_on_the_grid_or_at_random_as_asked(monkeypatch: pytest.MonkeyPatch) -> None:
    import tournaments.race as race_module

    seen: list[tuple[str, float]] = []

    def started(*args, start="fixed", rng=None, **kwargs):
        seen.append((start, rng.random()))  # the race's generator, as its seed made it
        raise KeyboardInterrupt  # the game itself is not needed

    monkeypatch.setattr(race_module, "Race", started)
    for argv in ([], ["--start", "random", "--seed", "3"], ["--start", "random"]):
        assert cli.main(["play", "--track", "oval", *argv]) == 130
    assert [start for start, _ in seen] == ["fixed", "random", "random"]
    assert seen[1][1] != seen[2][1] and seen[0][1] == seen[2][1]  # seed 3, then the default 0


def test_play_names_an_opponent_file_called_you_apart_from_the_person(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import tournaments.race as race_module

    seen: list[list[str]] = []

    def started(track, entrants, names, **kwargs):
        seen.append(list(names))
        raise KeyboardInterrupt  # the game itself is not needed

    monkeypatch.setattr(race_module, "Race", started)
    you = str(_driver(tmp_path / "you.json"))
    assert cli.main(["play", "--track", "oval", "--against", you, you, "scripted"]) == 130
    assert seen == [["you", "you#2", "you#3", "scripted"]]


@pytest.mark.parametrize(("argv", "needle"), [
    (["--seed", "-1"], "racearena play: --seed must be >= 0, got -1"),
    (["--steps", "0"], "racearena play: --steps must be 1..1000000, got 0"),
    (["--fps", "5000"], "racearena play: --fps must be 0..1000, got 5000"),
    (["--scale", "0"], "racearena play: --scale must be in (0, 8], got 0"),
    (["--track", "classic", "--scale", "0.01"], "racearena play: --scale 0.01 gives a picture "
     "of 4 x 3 pixels, less than 16 pixels a side; at least 0.0534 for this track (400 x 300 "
     "units)"),
])
def test_play_bad_numbers_are_one_line_exit_2(
    capsys: pytest.CaptureFixture[str], argv: list[str], needle: str
) -> None:
    assert cli.main(["play", *argv]) == 2  # before any window opens
    err = capsys.readouterr().err
    assert err == needle + "\n"


def test_play_bad_opponent_is_exit_2(capsys: pytest.CaptureFixture[str]) -> None:
    rc = cli.main(["play", "--track", "classic", "--against", "nobody.json"])
    assert rc == 2 and "nobody.json" in capsys.readouterr().err


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="DISPLAY is Linux's")
def test_play_without_a_display_is_exit_2(monkeypatch: pytest.MonkeyPatch,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    for name in ("DISPLAY", "WAYLAND_DISPLAY", "SDL_VIDEODRIVER"):
        monkeypatch.delenv(name, raising=False)
    rc = cli.main(["play", "--track", "classic"])
    err = capsys.readouterr().err
    assert rc == 2
    assert err.strip().count("\n") == 0 and "no display" in err


def test_race_warns_when_drivers_were_evolved_under_another_scoring(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A driver evolved with paper scoring (evolve's default on classic, in its meta) races
    by default with gates, its aim sensor pointing elsewhere: said on stderr, in one line;
    nothing with --scoring given or a driver evolved with gates."""
    c = agents.SensorDriver()
    paper = agents.save_driver(
        agents.Driver(c, np.zeros(c.genome_size), {"scoring": "paper"}), tmp_path / "p.json")
    gates = agents.save_driver(
        agents.Driver(c, np.zeros(c.genome_size), {"scoring": "gates"}), tmp_path / "g.json")
    argv = ["race", "--track", "classic", "--steps", "3", "--quiet", "--drivers"]
    assert cli.main([*argv, str(gates), str(paper), "scripted"]) == 0
    err = capsys.readouterr().err
    assert err == ("racearena race: warning: p was evolved with paper scoring and this race "
                   "scores with gates, so its aim sensor points at other aim points; add "
                   "--scoring paper to race as evolved\n")
    for more in (["--scoring", "gates"], ["--scoring", "paper"]):
        assert cli.main([*argv, str(paper), *more]) == 0
        assert capsys.readouterr().err == ""
    assert cli.main([*argv, str(gates), "scripted", "--json"]) == 0
    assert capsys.readouterr().err == ""
    from tournaments.race import scoring_warning

    assert scoring_warning("play", [agents.load_driver(gates), SCRIPTED], ["g", "scripted"],
                           "paper", None) == (
        "racearena play: warning: g was evolved with gates scoring and this race scores with "
        "paper, so its aim sensor points at other aim points")
    g = agents.load_driver(gates)
    assert scoring_warning("play", [g, g, g], ["a", "b", "c"], "paper", None) == (
        "racearena play: warning: a (and 2 more) were evolved with gates scoring and this race "
        "scores with paper, so their aim sensors point at other aim points")


def test_race_warns_of_drivers_whose_files_do_not_fit_it(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """As evolve --start says it: a force field made for another extent, an action sequence
    shorter than the race; nothing for drivers that fit."""
    field = agents.make_controller("force-field")  # 400 x 300, classic's extent
    sequence = agents.make_controller("action-sequence", length=50, max_changes=5)
    ff = agents.save_driver(agents.Driver(field, np.zeros(field.genome_size)), tmp_path / "ff.json")
    seq = agents.save_driver(agents.Driver(sequence, np.full(sequence.genome_size, 7.0)),
                             tmp_path / "seq.json")
    argv = ["race", "--steps", "60", "--quiet", "--scoring", "gates", "--drivers", str(ff),
            str(seq)]
    assert cli.main([*argv, "--track", "grand-prix"]) == 0
    assert capsys.readouterr().err.splitlines() == [
        "racearena race: warning: ff covers 400 x 300 units and grand-prix is 800 x 600",
        "racearena race: warning: seq is an action sequence of 50 steps and the race runs up "
        "to 60, the rest neutral"]
    assert cli.main([*argv[:2], "50", *argv[3:], "--track", "classic"]) == 0
    assert capsys.readouterr().err == ""


def test_a_race_no_car_finished_in_the_default_limit_says_so(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    controller = agents.make_controller("sensor")
    still = tmp_path / "still.json"  # zero weights: it never moves
    agents.save_driver(agents.Driver(controller, np.zeros(controller.genome_size), {}), still)
    argv = ["race", "--track", "oval", "--drivers", str(still), "--laps", "1", "--quiet"]
    assert cli.main(argv) == 0
    err = capsys.readouterr().err
    assert err == ("racearena race: warning: no car finished its 1 lap in the 600 steps of "
                   "the default limit (600 a lap); give --steps for a longer race\n")
    assert cli.main([*argv, "--steps", "50"]) == 0  # a limit of one's own: not warned of
    assert capsys.readouterr().err == ""
    assert cli.main(["race", "--track", "oval", "--drivers", "scripted", "--laps", "1",
                     "--quiet"]) == 0  # a car finished
    assert capsys.readouterr().err == ""


_DOUBLED = """name: doubled
size: [300, 300]
walls:
  boundary: [[0, 0], [300, 0], [300, 300], [0, 300]]
  obstacles:
    - [[80, 80], [220, 80], [220, 220], [80, 220]]
    - [[0, 150], [80, 150], [80, 155], [0, 155]]
checkpoints: [[40, 40], [260, 40], [260, 260], [40, 260]]
start:
  - [30, 190, 270]
  - [55, 205, 270]
  - [30, 220, 270]
  - [55, 235, 270]
"""


def test_race_and_evolve_warn_of_what_validate_warns_of_a_track_file(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A wall across the way ahead makes the race line double back (tracks.lint): the
    commands that race or evolve on the file say so on stderr, and that random starts on a
    track without ranges all start on the pole; a bundled track warns of nothing."""
    path = tmp_path / "doubled.yaml"
    path.write_text(_DOUBLED)
    (lint,) = tracks.lint(tracks.load(str(path)))
    fixed = ("doubled gives no randomize ranges: every start there is the pole, so its trials "
             "repeat one start")
    grid = "doubled gives no randomize ranges: random starts there are its grid slots exactly"
    argv = ["race", "--track", str(path), "--drivers", "scripted", "--steps", "3", "--quiet"]
    assert cli.main(argv) == 0
    assert capsys.readouterr().err == f"racearena race: warning: {path}: {lint}\n"
    assert cli.main([*argv, "--start", "random"]) == 0
    assert capsys.readouterr().err == (f"racearena race: warning: {path}: {lint}\n"
                                       f"racearena race: warning: {path}: {grid}\n")
    assert cli.main(["evolve", "--controller", "open-loop", "--tracks", str(path), "--regime",
                     "random", "--generations", "1", "--population", "4", "--quiet", "--out",
                     str(tmp_path / "run")]) == 0
    assert capsys.readouterr().err == (f"racearena evolve: warning: {path}: {lint}\n"
                                       f"racearena evolve: warning: {path}: {fixed}\n")
    assert cli.main(["race", "--track", "oval", "--drivers", "scripted", "--steps", "3",
                     "--start", "random", "--quiet"]) == 0
    assert capsys.readouterr().err == ""


def test_a_race_from_python_takes_a_track_name_and_refuses_fractional_lengths() -> None:
    """``Race("oval", ...)`` loads the track, as the env and evaluate take names; laps and
    steps that are not whole numbers are refused, not truncated."""
    import numpy as np

    race = Race("oval", [SCRIPTED, SCRIPTED], rng=np.random.default_rng(0), laps=1)
    assert race.track.name == "oval" and race.laps == 1
    for lengths, message in [({"laps": 1.7}, "race: laps: must be an integer in 0..1000, got 1.7"),
                             ({"steps": 2.5}, "race: steps: must be an integer >= 0, got 2.5"),
                             ({"laps": -1}, "race: laps: must be an integer in 0..1000, got -1")]:
        with pytest.raises(UserError) as caught:
            Race("oval", [SCRIPTED], rng=np.random.default_rng(0), **lengths)
        assert str(caught.value) == message


def test_a_value_just_beyond_its_range_is_shown_as_it_was_given() -> None:
    """``%g`` shows 1000.0001 as the 1000 it lies beyond: the message gives it in full."""
    from tournaments.commands import check_range

    with pytest.raises(UserError) as caught:
        check_range("replay", "fps", 1000.0001, 0.1, 1000.0)
    assert str(caught.value) == "racearena replay: --fps must be 0.1..1000, got 1000.0001"
    with pytest.raises(UserError, match=r"--steps must be 1\.\.1000000, got 0$"):
        check_range("race", "steps", 0, 1, 1_000_000)
