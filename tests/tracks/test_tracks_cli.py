"""`racearena tracks ...`: smoke tests through `tournaments.cli.main` and the real command."""

from __future__ import annotations

import importlib.metadata
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from PIL import Image
from track_docs import WALLS_DOC, doc, text

import tracks
from tournaments.cli import main
from tracks.render import title_height

BAD = text(doc(WALLS_DOC, start=[[50, 150, 90], [200, 150, 90]]))


def test_list_prints_every_track(capsys):
    assert main(["tracks", "list"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0].split() == ["name", "style", "size", "lap", "checkpoints", "description"]
    assert [line.split()[0] for line in out[1:]] == list(tracks.names())
    classic = next(line for line in out if line.startswith("classic "))
    assert "walls" in classic and "400 x 300" in classic
    assert str(round(tracks.load("classic").lap_length)) in classic


def test_list_json(capsys):
    assert main(["tracks", "list", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert [r["name"] for r in rows] == list(tracks.names())
    oval = next(r for r in rows if r["name"] == "oval")
    assert oval["style"] == "centerline" and oval["size"] == [600, 400]
    assert oval["checkpoints"] == 12 and oval["start_slots"] == 8
    assert oval["lap_length"] == pytest.approx(tracks.load("oval").lap_length, abs=0.1)


def test_validate_good_and_bad(tmp_path, capsys):
    good, bad = tmp_path / "good.yaml", tmp_path / "bad.yaml"
    good.write_text(text(WALLS_DOC), encoding="utf-8")
    bad.write_text(BAD, encoding="utf-8")
    assert main(["tracks", "validate", str(good)]) == 0
    assert capsys.readouterr().out == f"ok {good}\n"
    assert main(["tracks", "validate", str(good), str(bad), "classic"]) == 2
    captured = capsys.readouterr()
    assert captured.out.splitlines() == [f"ok {good}", "ok classic"]
    assert captured.err == f"{bad}: start[1]: (200, 150) is not in the drivable area\n"
    # --json: one list, in the files' order, on stdout only; the status as without it.
    assert main(["tracks", "validate", str(good), str(bad), "classic", "--json"]) == 2
    captured = capsys.readouterr()
    report = json.loads(captured.out)
    assert captured.err == ""
    assert [(r["file"], r["ok"]) for r in report] == [(str(good), True), (str(bad), False),
                                                      ("classic", True)]
    assert report[1] == {"file": str(bad), "ok": False, "field": "start[1]",
                         "error": f"{bad}: start[1]: (200, 150) is not in the drivable area"}
    classic = tracks.load("classic")
    assert report[2]["name"] == "classic" and report[2]["start_slots"] == len(classic.start)
    assert report[2]["checkpoints"] == len(classic.checkpoints)
    assert main(["tracks", "validate", str(good), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)[0]["ok"] is True


def test_render_one_and_all(tmp_path, capsys):
    out = tmp_path / "classic.png"
    assert main(["tracks", "render", "classic", "--out", str(out), "--scale", "1"]) == 0
    assert Image.open(out).size == (400, 300 + title_height(1.0))  # the title above the track
    folder = tmp_path / "all"
    assert main(["tracks", "render", "--all", str(folder), "--scale", "0.5"]) == 0
    assert sorted(p.stem for p in folder.glob("*.png")) == list(tracks.names())
    assert "wrote" in capsys.readouterr().out


def test_render_needs_a_track_and_a_picture(tmp_path, capsys):
    assert main(["tracks", "render", "classic"]) == 2
    assert (
        main(["tracks", "render", "classic", "--out", str(tmp_path / "x.png"), "--scale", "-1"])
        == 2
    )
    assert main(["tracks", "render", "classic", "--out", str(tmp_path / "x.nope")]) == 2
    assert main(["tracks", "render", "classic", "--out", str(tmp_path)]) == 2
    assert main(["tracks", "render", "classic", "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 5
    assert "--out" in err[0] and "--scale" in err[1] and "x.nope" in err[2]
    assert err[3] == f"{tmp_path}: is a folder; give the picture's file name, such " \
        f"as {tmp_path / 'track.png'}"
    assert err[4] == f"{tmp_path / 'x'}: a picture's name ends in its kind, such as .png"


def test_render_to_paths_that_cannot_be_folders_is_one_line(tmp_path, capsys):
    file = tmp_path / "c.png"
    file.write_bytes(b"")
    out = str(tmp_path / "x.png")
    assert main(["tracks", "render", "classic", "--out", out, "--scale", "nan"]) == 2
    assert main(["tracks", "render", "--all", str(file)]) == 2
    assert main(["tracks", "render", "--all", str(file / "sub")]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 3
    assert "--scale must be in (0, 8], got nan" in err[0]
    assert err[1] == (f"racearena tracks render: --all {file}: is a file, not a folder; give "
                      "the folder to draw the pictures into")  # was "{file}: File exists"
    assert err[2] == (f"racearena tracks render: --all {file / 'sub'}: cannot make the folder "
                      "(Not a directory)")
    assert file.read_bytes() == b""


def test_render_all_into_an_empty_name_is_refused(tmp_path, capsys, monkeypatch):
    """``--all ''`` drew every picture into the current folder."""
    monkeypatch.chdir(tmp_path)
    assert main(["tracks", "render", "--all", ""]) == 2
    assert capsys.readouterr().err == "racearena tracks render: --all: an empty folder name\n"
    assert not list(tmp_path.iterdir())


def test_render_and_generate_refuse_a_missing_folder_as_race_does(tmp_path, capsys):
    missing = tmp_path / "no" / "such"
    picture, track = missing / "r.png", missing / "t.yaml"
    assert main(["tracks", "render", "classic", "--out", str(picture)]) == 2
    assert main(["tracks", "generate", "--seed", "1", "--out", str(track)]) == 2
    assert capsys.readouterr().err.splitlines() == [  # both were written, the folders made
        f"{picture}: cannot write (no folder {missing})",
        f"{track}: cannot write (no folder {missing})",
    ]
    assert list(tmp_path.iterdir()) == []
    # --all DIR is a folder to draw into, made as evolve makes its --out folder
    assert main(["tracks", "render", "--all", str(missing), "--scale", "0.1"]) == 0
    assert sorted(p.stem for p in missing.glob("*.png")) == list(tracks.names())


def test_render_refuses_pictures_too_large_or_too_small(tmp_path, capsys):
    from tracks.render import MAX_PICTURE_PIXELS  # (a 16000 x 16000 picture is refused)

    assert MAX_PICTURE_PIXELS == 40_000_000
    big = tmp_path / "g.yaml"
    big.write_text(text(doc(WALLS_DOC, size=[2000, 2000])), encoding="utf-8")
    out = tmp_path / "big.png"
    assert main(["tracks", "render", str(big), "--out", str(out), "--scale", "8"]) == 2
    assert main(["tracks", "render", str(big), "--out", str(out), "--scale", "1e-9"]) == 2
    assert main(["tracks", "render", "classic", "--out", str(out), "--scale", "0.05"]) == 2
    assert main(["tracks", "render", "--all", str(tmp_path / "all"), "--scale", "0.01"]) == 2
    err = capsys.readouterr().err.splitlines()
    assert err == [
        f"racearena tracks render: {big}: --scale 8 gives a picture of 16000 x 16112 pixels "
        "(258 megapixels), more than the limit of 40 megapixels; at most 3.15 for this track "
        "(2000 x 2000 units)",
        f"racearena tracks render: {big}: --scale 1e-09 gives a picture of 1 x 1 pixels, less "
        "than 16 pixels a side; at least 0.008 for this track (2000 x 2000 units)",
        "racearena tracks render: classic: --scale 0.05 gives a picture of 20 x 15 pixels, less "
        "than 16 pixels a side; at least 0.0534 for this track (400 x 300 units)",
        "racearena tracks render: chicane: --scale 0.01 gives a picture of 6 x 4 pixels, less "
        "than 16 pixels a side; at least 0.04 for this track (600 x 400 units)",
    ]
    assert not out.exists() and not (tmp_path / "all").exists()
    assert main(["tracks", "render", "classic", "--out", str(out), "--scale", "0.06"]) == 0
    assert Image.open(out).size == (24, 18 + title_height(0.06))


def test_render_names_an_empty_track_argument(tmp_path, capsys):
    out = str(tmp_path / "x.png")
    assert main(["tracks", "render", "", "--out", out]) == 2
    assert main(["tracks", "validate", ""]) == 2
    err = capsys.readouterr().err.splitlines()
    assert err == [  # was ": no such file"
        "racearena tracks render: NAME|FILE is empty; give a bundled track name or the path "
        "of a track file",
        '"": the track name is empty; give a bundled track name or the path of a track file',
    ]


def test_generate_writes_the_generated_track(tmp_path, capsys):
    out = tmp_path / "g.yaml"
    assert main(["tracks", "generate", "--seed", "4", "--out", str(out)]) == 0
    assert tracks.load(str(out)) == tracks.generate(seed=4)
    assert "wrote" in capsys.readouterr().out
    assert main(["tracks", "generate", "--seed", "4", "--size", "800", "600", "--name", "g"]) == 0
    printed = capsys.readouterr().out
    assert tracks.parse(printed) == tracks.generate(seed=4, size=(800, 600), name="g")


def test_generate_takes_the_widths_and_control_points_and_names_the_option(capsys):
    argv = ["tracks", "generate", "--seed", "5", "--width", "45", "60", "--points", "6", "9"]
    assert main(argv) == 0
    printed = tracks.parse(capsys.readouterr().out)
    assert printed == tracks.generate(seed=5, width=(45, 60), n_points=(6, 9))
    assert printed != tracks.generate(seed=5)
    for options, line in (
        (["--width", "60", "40"], "--width: expected finite 0 < low <= high, got (60.0, 40.0)"),
        (["--points", "3", "5"], "--points: expected 4 <= low <= high <= 100, got (3, 5)"),
        (["--size", "300", "300"], "--size: 300 x 300 is too small for widths up to 80 (each "
                                   "side at least 360)"),
        (["--width", "40", "110"], "--size: 600 x 450 is too small for widths up to 110"),
        # no size holds widths over 490: the widths are at fault
        (["--width", "600", "600"], "--width: 600 to 600: each side of the area must be at "
                                    "least 4 times the widest width plus 40, and a side is at "
                                    "most 2000, so the widest width is at most 490\n"),
        (["--width", "1e308", "1e308"], "--width: 1e+308 to 1e+308: each side of the area"),
        (["--seed", str(2**64)], f"--seed: expected a whole number in 0..2**64-1, got {2**64}"),
        (["--width", "30", "30"], "no valid track in 200 attempts for seed 5"),  # no option
    ):
        assert main(["tracks", "generate", "--seed", "5", *options]) == 2
        err = capsys.readouterr().err
        assert err.startswith(f"racearena tracks generate: {line}") and err.count("\n") == 1


def test_generate_refuses_force_without_out(capsys):
    assert main(["tracks", "generate", "--seed", "2", "--force"]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert captured.err == ("racearena tracks generate: --force replaces an --out file; without "
                            "--out the track goes to standard output\n")


def test_generate_writes_only_yaml_files(tmp_path, capsys):
    driver = tmp_path / "victim.json"
    driver.write_text('{"kind": "driver"}', encoding="utf-8")
    for name in ("victim.json", "x.png", "track", "track.yaml.bak"):
        assert main(["tracks", "generate", "--seed", "3", "--out", str(tmp_path / name)]) == 2
    err = capsys.readouterr().err.splitlines()
    assert err[0] == (f"racearena tracks generate: --out {driver}: a track file's name ends in "
                      ".yaml or .yml (such as track.yaml)")
    assert len(err) == 4 and all("ends in .yaml or .yml" in line for line in err)
    assert driver.read_text(encoding="utf-8") == '{"kind": "driver"}'
    assert sorted(p.name for p in tmp_path.iterdir()) == ["victim.json"]
    assert main(["tracks", "generate", "--seed", "3", "--out", str(tmp_path / "t.yml")]) == 0
    assert tracks.load(str(tmp_path / "t.yml")) == tracks.generate(seed=3)


def test_generate_replaces_another_track_only_with_force(tmp_path, capsys):
    mine = tmp_path / "mine.yaml"
    mine.write_text(tracks.load("oval").to_yaml(), encoding="utf-8")
    assert main(["tracks", "generate", "--seed", "1", "--out", str(mine)]) == 2
    assert capsys.readouterr().err == (f"{mine}: exists and is not this track (a track file "
                                       "may be someone's work, or a tournament's input); add "
                                       "--force to replace it\n")
    assert tracks.load(str(mine)) == tracks.load("oval")
    for argv in (["--force"], []):  # replaced; then the same track again needs no --force
        assert main(["tracks", "generate", "--seed", "1", "--out", str(mine), *argv]) == 0
        assert tracks.load(str(mine)) == tracks.generate(seed=1)


def test_bad_input_is_one_line_and_status_2(capsys):
    assert main(["tracks", "generate", "--seed", "-3"]) == 2
    assert main(["tracks", "validate"]) == 2
    assert main(["tracks", "frobnicate"]) == 2
    assert main(["tracks", "render", "no-such-track", "--out", "x.png"]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 4
    assert "no-such-track: no bundled track" in err[3]


def test_help_exits_0(capsys):
    assert main(["--help"]) == 0
    assert main(["tracks", "--help"]) == 0
    assert "validate" in capsys.readouterr().out


def test_help_and_reading_tracks_import_no_simulator():
    """`racearena --help` and a usage error answer at once: building the parser imports none
    of the heavy libraries, and ``import tracks`` and checking a document without compiling
    it leave out scipy, numba, torch and the simulator."""
    probe = (
        "import sys\n"
        "from tournaments.cli import build_parser\n"
        "build_parser()\n"
        "import tracks\n"
        "from tracks.io import from_data, load_yaml\n"
        "from_data(load_yaml(sys.stdin.read(), 'x.yaml'), 'x.yaml', compile=False)\n"
        "heavy = ('torch', 'numba', 'scipy', 'matplotlib', 'arena', 'agents', 'pettingzoo')\n"
        "print(sorted(m for m in heavy if m in sys.modules))\n"
    )
    run = subprocess.run([sys.executable, "-c", probe], input=text(doc(WALLS_DOC)),
                         capture_output=True, text=True, check=True)
    assert run.stdout.strip() == "[]", run.stderr


def test_version_is_the_installed_distribution(capsys):
    assert main(["--version"]) == 0
    assert capsys.readouterr().out == f"racearena {importlib.metadata.version('racearena')}\n"


def _racearena() -> list[str]:
    script = Path(sys.executable).with_name("racearena")
    if script.exists():
        return [str(script)]
    found = shutil.which("racearena")
    return [found] if found else [sys.executable, "-m", "tournaments.cli"]


def test_real_command_line_error_is_one_line_without_traceback(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text(BAD, encoding="utf-8")
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[2]))
    result = subprocess.run(
        [*_racearena(), "tracks", "validate", str(bad)],
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
    )
    assert result.returncode == 2
    assert result.stdout == ""
    assert result.stderr.count("\n") == 1
    assert "Traceback" not in result.stderr
    assert result.stderr.startswith(f"{bad}: start[1]: ")


def test_a_file_name_the_terminal_cannot_encode_is_printed_escaped(tmp_path, monkeypatch):
    """A file name of bytes that are not UTF-8 (read with surrogate escapes) prints as a
    backslash escape on a strict UTF-8 stdout, as on stderr, instead of failing."""
    import io

    from tracks.library import _data

    if os.fsencode("\udcff") != b"\xff":  # pragma: no cover - not a POSIX file system
        pytest.skip("file names here are not bytes")
    odd = tmp_path / "\udcff.yaml"
    with (_data() / "oval.yaml").open("rb") as src, open(odd, "wb") as dst:
        shutil.copyfileobj(src, dst)
    raw = io.BytesIO()
    strict = io.TextIOWrapper(raw, encoding="utf-8", errors="strict", write_through=True)
    monkeypatch.setattr(sys, "stdout", strict)
    assert main(["tracks", "validate", str(odd)]) == 0
    assert raw.getvalue().decode("ascii") == f"ok {tmp_path}/\\udcff.yaml\n"


def test_validate_shows_a_terminal_escape_of_a_file_name_escaped(tmp_path, capsys):
    good = tmp_path / "esc\x1b[31mred.yaml"
    good.write_text(text(WALLS_DOC), encoding="utf-8")
    assert main(["tracks", "validate", str(good)]) == 0
    captured = capsys.readouterr()
    assert "esc\\x1b[31mred.yaml" in captured.out
    assert "\x1b" not in captured.out + captured.err
