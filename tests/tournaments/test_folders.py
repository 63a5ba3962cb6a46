"""Output folders: a new run starts only in a new or empty folder, and one process at a time
writes to a folder."""

from __future__ import annotations

from pathlib import Path

import pytest

from tournaments.cli import main
from tournaments.errors import UserError
from tournaments.folders import check_new, exclusive, leftovers

LEFTOVER = ".checkpoint.npz.k2x9_q0a.tmp"  # what a run killed while writing leaves
PICTURE_LEFTOVER = ".trace.png.0a1b2c3d.tmp.png"  # the same, of a writer that keeps the suffix


def test_a_new_run_needs_a_new_or_empty_folder(tmp_path: Path) -> None:
    check_new(tmp_path / "missing", "checkpoint.npz", "run")
    check_new(tmp_path, "checkpoint.npz", "run")  # empty
    (tmp_path / LEFTOVER).write_bytes(b"PK")
    check_new(tmp_path, "checkpoint.npz", "run")  # only a leftover: as empty
    (tmp_path / "notes.txt").write_text("mine")
    with pytest.raises(UserError, match=r"not empty, and holds no run; a new run needs a new"):
        check_new(tmp_path, "checkpoint.npz", "run")
    (tmp_path / "checkpoint.npz").write_bytes(b"")
    held = f"{tmp_path}: already holds a run; continue it with --resume {tmp_path} or"
    with pytest.raises(UserError, match=held):
        check_new(tmp_path, "checkpoint.npz", "run")
    with pytest.raises(UserError, match=r"notes.txt: not a folder; choose another --out"):
        check_new(tmp_path / "notes.txt", "checkpoint.npz", "run")
    # A Python call's words: its resume=True and its output folder, not the options
    with pytest.raises(UserError, match=r"holds a run; continue it with resume=True or choose "
                                        r"another output folder$"):
        check_new(tmp_path, "checkpoint.npz", "run", python=True)
    with pytest.raises(UserError, match=r"not a folder; choose another output folder$"):
        check_new(tmp_path / "notes.txt", "checkpoint.npz", "run", python=True)


def test_one_process_at_a_time_and_leftovers_removed(tmp_path: Path) -> None:
    folder = tmp_path / "run"
    (folder / "sub").mkdir(parents=True)
    for name in (LEFTOVER, f"sub/{LEFTOVER}", PICTURE_LEFTOVER, "mine.tmp", ".mine.tmp",
                 ".mine.tmp.png"):
        (folder / name).write_text("x")
    assert leftovers(folder) == sorted([folder / PICTURE_LEFTOVER, folder / LEFTOVER,
                                        folder / "sub" / LEFTOVER])
    with exclusive(folder):
        assert leftovers(folder) == []
        assert (folder / "mine.tmp").exists() and (folder / ".mine.tmp").exists()
        assert (folder / ".mine.tmp.png").exists()
        # Another descriptor of the folder is another holder, as another process would be.
        with pytest.raises(UserError, match="another racearena process is writing to this"):
            with exclusive(folder):
                pass
        # A run another process is writing is busy, not one to continue with --resume.
        (folder / "checkpoint.npz").write_text("x")
        with pytest.raises(UserError, match=r"run: another racearena process is writing to this "
                                            r"folder; wait for it to end or choose another --out"):
            check_new(folder, "checkpoint.npz", "run")
    with pytest.raises(UserError, match="already holds a run; continue it with --resume"):
        check_new(folder, "checkpoint.npz", "run")  # released
    with exclusive(folder):  # released
        pass


def test_the_commands_refuse_a_folder_of_other_files_and_leave_it_alone(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    mine = tmp_path / "mine"
    (mine / "other").mkdir(parents=True)
    (mine / "summary.json").write_text("precious")
    (mine / "other" / LEFTOVER).write_text("another run's, in flight")
    evolve = ["evolve", "--controller", "sensor", "--generations", "1", "--population", "4",
              "--steps", "20", "--quiet", "--out", str(mine)]
    tournament = ["tournament", "--quick", "--quiet", "--out", str(mine)]
    for argv in (evolve, tournament):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert err.strip().endswith("needs a new or empty --out") and len(err.splitlines()) == 1
    assert sorted(p.name for p in mine.iterdir()) == ["other", "summary.json"]
    assert (mine / "summary.json").read_text() == "precious"
    assert (mine / "other" / LEFTOVER).exists()  # a refused folder is not cleaned either


def test_an_out_that_is_a_file_is_one_line_and_left_alone(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    mine = tmp_path / "notes.txt"
    mine.write_text("precious")
    small = ["--generations", "1", "--population", "4", "--steps", "20"]
    for argv in (["evolve", "--controller", "sensor", *small, "--quiet", "--out", str(mine)],
                 ["evolve", "--resume", str(mine)],
                 ["tournament", "--quick", "--quiet", "--out", str(mine)],
                 ["reproduce", "table1", "--runs", "1", *small, "--out", str(mine)],
                 ["reproduce", "table1", "--runs", "1", *small, "--resume", "--out", str(mine)]):
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        assert err == f"{mine}: not a folder; choose another --out\n" or (
            argv[1] == "--resume" and err.startswith(f"{mine}: ") and err.count("\n") == 1), err
    assert mine.read_text() == "precious"


def test_a_run_is_refused_while_another_process_writes_its_folder(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "run"
    argv = ["evolve", "--controller", "sensor", "--generations", "1", "--population", "4",
            "--steps", "20", "--quiet"]
    assert main([*argv, "--out", str(out)]) == 0
    capsys.readouterr()
    with exclusive(out):
        assert main(["evolve", "--resume", str(out), "--generations", "2", "--quiet"]) == 2
    assert "another racearena process is writing" in capsys.readouterr().err
    fresh = tmp_path / "fresh"
    with exclusive(fresh):  # another process is starting a run there
        assert main([*argv, "--out", str(fresh)]) == 2
    assert "another racearena process is writing" in capsys.readouterr().err
    assert main(["evolve", "--resume", str(out), "--generations", "2", "--quiet"]) == 0


def test_a_failed_write_names_the_file_not_its_temporary_one(tmp_path: Path) -> None:
    """An error while writing ``config.json`` atomically names ``config.json``, not the
    temporary file it was being written as."""
    from tournaments.commands import failed_path
    from tracks.atomic import target_of

    assert target_of(tmp_path / LEFTOVER) == tmp_path / "checkpoint.npz"
    assert target_of(tmp_path / PICTURE_LEFTOVER) == tmp_path / "trace.png"
    for name in ("mine.tmp", ".mine.tmp", "config.json"):
        assert target_of(tmp_path / name) == tmp_path / name
    denied = PermissionError(13, "Permission denied", str(tmp_path / ".config.json.1vouyxy6.tmp"))
    assert failed_path(denied, tmp_path / "out") == tmp_path / "config.json"
    assert failed_path(OSError(28, "No space left on device"), tmp_path) == tmp_path
