"""``racearena evolve`` from the command line: outputs, resume, one-line errors."""

from __future__ import annotations

import importlib.metadata
import json
import signal
from pathlib import Path

import numpy as np
import pytest

import agents
import tracks
from tournaments.cli import main
from tournaments.evaluate import evaluate
from tournaments.run import read_history

TINY = ["--population", "6", "--steps", "40", "--seed", "1", "--quiet"]


def _one_line_error(capsys: pytest.CaptureFixture[str], argv: list[str], match: str) -> None:
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1, err
    assert "Traceback" not in err and match in err


def test_evolve_writes_the_run_and_resumes(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "run"
    argv = ["evolve", "--controller", "sensor", "--tracks", "classic", "--regime", "random"]
    assert main([*argv, "--generations", "2", *TINY, "--out", str(out), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary == json.loads((out / "summary.json").read_text())
    assert summary["generations"] == 2 and summary["regime"] == "random"
    assert summary["trials"] == 3 and summary["scoring"] == "paper"
    assert main(["evolve", "--resume", str(out), "--generations", "4", "--quiet"]) == 0
    assert "best fitness" in capsys.readouterr().out
    whole = tmp_path / "whole"
    assert main([*argv, "--generations", "4", *TINY, "--out", str(whole)]) == 0
    np.testing.assert_array_equal(
        read_history(out / "history.csv")[:, :5], read_history(whole / "history.csv")[:, :5]
    )


def test_evolve_lesion_and_other_tracks(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "run"
    argv = [
        "evolve",
        "--controller",
        "sensor",
        "--no-wall-sensors",
        "--tracks",
        "oval,classic",
        "--generations",
        "1",
        *TINY,
        "--out",
        str(out),
        "--json",
    ]
    assert main(argv) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["options"] == {"wall_sensors": False}
    assert summary["tracks"] == ["oval", "classic"] and summary["scoring"] == "gates"
    assert set(summary["best_per_track"]) == {"oval", "classic"}
    assert summary["racearena"] == importlib.metadata.version("racearena")


def test_progress_bar_on_stderr(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    argv = [
        "evolve",
        "--controller",
        "open-loop",
        "--generations",
        "2",
        "--population",
        "4",
        "--steps",
        "20",
        "--out",
        str(tmp_path / "run"),
    ]
    assert main(argv) == 0
    err = capsys.readouterr().err
    assert "2/2" in err and "best" in err and "mean" in err


def test_bad_controller(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    _one_line_error(
        capsys, ["evolve", "--controller", "telepathy", "--out", str(tmp_path)], "--controller"
    )


def test_bad_track_file(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("format: 1\nname: bad\n")
    argv = ["evolve", "--controller", "sensor", "--tracks", str(bad), "--out", str(tmp_path / "r")]
    _one_line_error(capsys, argv, str(bad))
    assert not (tmp_path / "r").exists()


def test_missing_resume_folder(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    _one_line_error(capsys, ["evolve", "--resume", str(tmp_path / "nowhere")], "nowhere")


def test_resume_with_other_settings(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    out = tmp_path / "run"
    argv = ["evolve", "--controller", "newtonian", "--generations", "1", *TINY, "--out", str(out)]
    assert main(argv) == 0
    capsys.readouterr()
    _one_line_error(capsys, ["evolve", "--resume", str(out), "--seed", "9"], "seed")
    _one_line_error(capsys, argv, "--resume")  # the folder already holds a run


def test_resume_takes_every_setting_equal_to_the_stored_one(
        capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    out = tmp_path / "run"
    argv = ["evolve", "--controller", "sensor", "--algorithm", "cmaes", "--generations", "1",
            *TINY, "--sigma0", "2", "--no-aim-sensor", "--out", str(out), "--quiet"]
    assert main(argv) == 0
    capsys.readouterr()
    # Every setting the run was made with is accepted again, --out naming the folder too.
    assert main(["evolve", "--resume", str(out), *argv[1:], "--generations", "2"]) == 0
    resume = ["evolve", "--resume", str(out), "--quiet"]
    checkpoint = out / "checkpoint.npz"
    for given, message in [
        (["--steps", "41"], "--steps: the run was made with 40, not 41"),
        (["--sigma0", "2.5"], "--sigma0: the run was made with 2.0, not 2.5"),
        (["--population", "5"], "--population: the run was made with 6, not 5"),
        (["--controller", "newtonian"], "--controller: the run was made with sensor, not "
                                        "newtonian"),
        (["--tracks", "oval"], "--tracks: the run was made with classic, not oval"),
        (["--no-wall-sensors"], "--no-wall-sensors: the run was made with wall sensors"),
    ]:
        _one_line_error(capsys, [*resume, *given], f"{checkpoint}: {message}")
    _one_line_error(capsys, [*resume, "--out", str(tmp_path / "other")],
                    f"racearena evolve: --out {tmp_path / 'other'} is not the --resume folder "
                    f"{out}")
    paper = tmp_path / "paper"
    assert main(["evolve", "--controller", "sensor", "--generations", "1", *TINY, "--out",
                 str(paper), "--quiet"]) == 0
    _one_line_error(capsys, ["evolve", "--resume", str(paper), "--sigma0", "3"],
                    "--sigma0: the run was made with --algorithm paper, and --sigma0 applies "
                    "to cmaes only")


def _edited_checkpoint(src: Path, dst: Path, edit: dict[str, object]) -> None:
    """A copy of ``src``'s checkpoint with its entries (or the ``run_config`` / ``rng`` of its
    JSON) changed as ``edit`` says (``None``: removed)."""
    with np.load(src / "checkpoint.npz") as data:
        arrays = {k: data[k] for k in data.files}
    nested = json.loads(str(arrays["__json__"]))
    for key, value in edit.items():
        target = nested if key in nested else arrays
        if value is None:
            del target[key]
        else:
            target[key] = value
    arrays["__json__"] = np.asarray(json.dumps(nested))
    dst.mkdir()
    np.savez(dst / "checkpoint.npz", **arrays)  # type: ignore[arg-type]


def test_a_damaged_checkpoint_is_one_line(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    run = tmp_path / "run"
    assert main(["evolve", "--controller", "newtonian", "--generations", "2", *TINY,
                 "--out", str(run)]) == 0
    with np.load(run / "checkpoint.npz") as data:
        population, config = data["population"], json.loads(str(data["__json__"]))["run_config"]
    edits: list[tuple[dict[str, object], str]] = [
        ({"generation": np.asarray(-5)}, "generation: -5 is negative"),
        ({"rng": None}, "'rng'"),
        ({"history": np.zeros(3)}, "history: expected an array of 2 dimensions, got shape (3,)"),
        ({"run_config": {**config, "kind": "sensor"}}, "not sensor of size"),
        ({"population": np.full_like(population, np.nan)}, "population: holds a NaN"),
        ({"run_config": {**config, "population": 7}},
         "population_size: the state holds 6 individuals, the run 7"),
    ]
    for i, (edit, match) in enumerate(edits):
        folder = tmp_path / f"edited{i}"
        _edited_checkpoint(run, folder, edit)
        _one_line_error(capsys, ["evolve", "--resume", str(folder), "--generations", "3"],
                        match)
        assert not (folder / "history.csv").exists(), "nothing ran"


def test_another_npz_is_not_an_evolve_checkpoint(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    """A race replay (or any .npz) in a run's place, or a strategy state without the run's
    config (a tournament stage's), is named as no checkpoint of evolve, not a raw KeyError."""
    replay = tmp_path / "replay"
    replay.mkdir()
    np.savez(replay / "checkpoint.npz", header=np.asarray("{}"), states=np.zeros((2, 3)))
    _one_line_error(capsys, ["evolve", "--resume", str(replay)],
                    f"{replay / 'checkpoint.npz'}: not a checkpoint of racearena evolve (it has "
                    "no __json__ entry; another .npz file, such as a race replay?)")
    run = tmp_path / "run"
    assert main(["evolve", "--controller", "newtonian", "--generations", "1", *TINY,
                 "--out", str(run)]) == 0
    _edited_checkpoint(run, tmp_path / "stage", {"run_config": None})
    _one_line_error(capsys, ["evolve", "--resume", str(tmp_path / "stage")],
                    "not a checkpoint of racearena evolve (it has no run_config entry; the "
                    "state of another kind of run, such as a tournament stage's?)")


def test_a_track_given_twice_is_refused(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import tracks

    monkeypatch.chdir(tmp_path)
    (tmp_path / "mine.yaml").write_text(tracks.load("oval").to_yaml(), encoding="utf-8")
    argv = ["evolve", "--controller", "newtonian", "--generations", "1", *TINY]
    _one_line_error(capsys, [*argv, "--tracks", "classic,oval,classic", "--out", "a"],
                    "racearena evolve: --tracks: 'classic' appears twice; give each track once")
    _one_line_error(capsys, [*argv, "--tracks", "mine.yaml,./mine.yaml", "--out", "b"],
                    "racearena evolve: --tracks: 'mine.yaml' and './mine.yaml' are one file")
    (tmp_path / "r,1.yaml").write_text(tracks.load("oval").to_yaml(), encoding="utf-8")
    _one_line_error(capsys, [*argv, "--tracks", "r,1.yaml", "--out", "c"],
                    "racearena evolve: --tracks: 'r,1.yaml' is a file, but --tracks is a list "
                    "split at commas ('r', '1.yaml'); rename the file without commas")
    # A file's copy, or a file of a bundled track's name: one track, by the name it loads as.
    _one_line_error(capsys, [*argv, "--tracks", "classic,oval,mine.yaml", "--out", "d"],
                    "racearena evolve: --tracks: 'mine.yaml' is a second track named 'oval' "
                    "(after 'oval'); give each track once")
    assert not any((tmp_path / out).exists() for out in "abcd")


def test_a_track_file_named_classic_is_scored_as_classic(tmp_path: Path) -> None:
    """The default scoring follows the name the only track loads as: paper for classic's
    file, given by its path, as for the bundled name."""
    import tracks

    (tmp_path / "mine.yaml").write_text(tracks.load("classic").to_yaml(), encoding="utf-8")
    for name, scoring in ((str(tmp_path / "mine.yaml"), "paper"), ("oval", "gates")):
        out = tmp_path / f"run-{scoring}"
        assert main(["evolve", "--controller", "newtonian", "--generations", "1", *TINY,
                     "--tracks", name, "--out", str(out)]) == 0
        assert json.loads((out / "summary.json").read_text())["scoring"] == scoring


def test_a_resumed_run_reads_the_tracks_it_started_on(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import tracks

    first, other = tmp_path / "first", tmp_path / "other"
    first.mkdir()
    other.mkdir()
    (first / "mine.yaml").write_text(tracks.load("oval").to_yaml(), encoding="utf-8")
    (other / "mine.yaml").write_text(tracks.load("twisty").to_yaml(), encoding="utf-8")
    monkeypatch.chdir(first)
    assert main(["evolve", "--controller", "newtonian", "--tracks", "mine.yaml",
                 "--generations", "1", *TINY, "--out", str(tmp_path / "run")]) == 0
    monkeypatch.chdir(other)
    _one_line_error(capsys, ["evolve", "--resume", str(tmp_path / "run"), "--generations", "2"],
                    f"tracks[0]: 'mine.yaml' is not the track the run started on (the file "
                    f"changed, or another file of that name); the run started in {first}")
    monkeypatch.chdir(first)
    assert main(["evolve", "--resume", str(tmp_path / "run"), "--generations", "2"]) == 0


@pytest.mark.parametrize(
    ("argv", "match"),
    [
        (["evolve", "--controller", "sensor"], "--out"),
        (["evolve", "--controller", "newtonian", "--no-aim-sensor"], "sensor"),
        (["evolve", "--controller", "action-sequence", "--algorithm", "cmaes"], "integers"),
        (["evolve", "--controller", "sensor", "--population", "1"], "--population"),
        (["evolve", "--controller", "sensor", "--generations", "0"], "--generations"),
        (["evolve", "--controller", "sensor", "--tracks", "nowhere-track"], "nowhere-track"),
        (["evolve", "--controller", "sensor", "--regime", "sometimes"], "--regime"),
        (["evolve", "--controller", "sensor", "--sigma0", "2"], "--sigma0"),
        (["evolve", "--controller", "sensor", "--population", str(10**9)],
         "--population must be 3..1000000, got 1000000000"),
        (["evolve", "--controller", "sensor", "--steps", str(10**30)],
         "--steps must be 1..100000, got a very large number"),
        (["evolve", "--controller", "sensor", "--algorithm", "cmaes", "--sigma0", "inf"],
         "racearena evolve: --sigma0 must be in (0, 1000], got inf"),
    ],
)
def test_bad_arguments(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, argv: list[str], match: str
) -> None:
    if "--out" not in " ".join(argv) and match != "--out":
        argv = [*argv, "--out", str(tmp_path / "run")]
    _one_line_error(capsys, argv, match)


def test_cuda_backend_without_a_device(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from arena import gpu

    monkeypatch.setattr(gpu, "available", lambda: False)
    out = tmp_path / "run"
    _one_line_error(capsys, ["evolve", "--controller", "sensor", *TINY, "--backend", "cuda",
                             "--out", str(out)], "--backend cuda: no CUDA device")
    assert not out.exists()


def test_cuda_backend_runs_the_generations_through_the_gpu_path(
    tmp_path: Path, gpu_on_host: list[int]
) -> None:
    """With the device's kernel run on the host (bit for bit the core), --backend cuda
    evolves the serial run's generations, each through arena.gpu.drive."""
    calls = gpu_on_host
    argv = ["evolve", "--controller", "sensor", "--generations", "2", *TINY]
    assert main([*argv, "--out", str(tmp_path / "cpu")]) == 0
    assert main([*argv, "--backend", "cuda", "--out", str(tmp_path / "gpu")]) == 0
    assert calls == [6, 6]  # one trial of each of 6 individuals, every generation
    np.testing.assert_array_equal(read_history(tmp_path / "cpu" / "history.csv")[:, :5],
                                  read_history(tmp_path / "gpu" / "history.csv")[:, :5])
    summary = json.loads((tmp_path / "gpu" / "summary.json").read_text())
    assert summary["device"] == "cuda"
    assert json.loads((tmp_path / "cpu" / "summary.json").read_text())["device"] == "cpu"


def test_a_run_resumes_only_on_the_device_it_started_on(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], gpu_on_host: list[int]
) -> None:
    """The device rounds otherwise than the CPU: a run begun on one and extended on the other
    would be neither's, so it is refused in one line (the run left as it was); extended where
    it began, it goes on."""
    argv = ["evolve", "--controller", "sensor", "--generations", "2", *TINY]
    for device, backend, other in (("CPU", "serial", "cuda"), ("CUDA", "cuda", "serial")):
        out = tmp_path / device
        assert main([*argv, "--backend", backend, "--out", str(out)]) == 0
        before = (out / "checkpoint.npz").read_bytes()
        assert main(["evolve", "--resume", str(out), "--generations", "3", "--quiet",
                     "--backend", other]) == 2
        assert capsys.readouterr().err == (
            f"{out}: its 2 generations so far ran on the {device} and these would run on the "
            f"{'CUDA' if device == 'CPU' else 'CPU'}, which rounds otherwise: resume it with "
            f"--backend {backend} (the same seed gives the same run only on one), or start a "
            "new run\n")
        assert (out / "checkpoint.npz").read_bytes() == before
        assert main(["evolve", "--resume", str(out), "--generations", "3", "--quiet",
                     "--backend", backend]) == 0
        assert len(read_history(out / "history.csv")) == 3


@pytest.mark.parametrize("checkpointed", [True, False])
def test_ctrl_c_says_how_to_continue(capsys: pytest.CaptureFixture[str], tmp_path: Path,
                                     monkeypatch: pytest.MonkeyPatch, checkpointed: bool) -> None:
    """After Ctrl-C, the line says how to continue the run, once it has a checkpoint to
    continue from (stopped before its first generation, it has none: run it again)."""
    import tournaments.run as run_module

    out = tmp_path / "my run"

    def interrupted(config, folder, **_):
        if checkpointed:
            (Path(folder) / run_module.CHECKPOINT).write_bytes(b"")
        raise KeyboardInterrupt

    monkeypatch.setattr(run_module, "evolve", interrupted)
    out.mkdir()
    argv = ["evolve", "--controller", "sensor", "--tracks", "classic", "--out", str(out), *TINY]
    assert main(argv) == 130
    err = capsys.readouterr().err.splitlines()[-1]
    if checkpointed:
        assert err == f"racearena: interrupted; continue with: racearena evolve --resume '{out}'"
    else:
        assert err == "racearena: interrupted"


def test_ctrl_c_of_an_extension_says_to_extend_it_again(
        capsys: pytest.CaptureFixture[str], tmp_path: Path,
        monkeypatch: pytest.MonkeyPatch) -> None:
    """A resume that runs a finished run on to more generations, stopped before it wrote one
    of them, is continued with its --generations again (without them the run ends at once)."""
    import tournaments.run as run_module

    out = tmp_path / "run"
    assert main(["evolve", "--controller", "sensor", "--generations", "1", *TINY, "--out",
                 str(out), "--quiet"]) == 0

    def interrupted(config, folder, **_):
        raise KeyboardInterrupt

    monkeypatch.setattr(run_module, "evolve", interrupted)
    capsys.readouterr()
    assert main(["evolve", "--resume", str(out), "--generations", "3", "--quiet"]) == 130
    assert capsys.readouterr().err.splitlines()[-1] == (
        f"racearena: interrupted; continue with: racearena evolve --resume {out} "
        "--generations 3")


@pytest.mark.parametrize(("stop", "status", "what"), [
    ("Terminated", 143, "terminated"), ("HungUp", 129, "hung up")])
def test_sigterm_and_sighup_say_how_to_continue_a_folder_named_like_an_option(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
    stop: str, status: int, what: str,
) -> None:
    import tournaments.cli as cli
    import tournaments.run as run_module

    def stopped(config, folder, **_):
        (Path(folder) / run_module.CHECKPOINT).write_bytes(b"")
        raise getattr(cli, stop)

    monkeypatch.setattr(run_module, "evolve", stopped)
    monkeypatch.chdir(tmp_path)
    (tmp_path / "-run").mkdir()
    argv = ["evolve", "--controller", "sensor", "--tracks", "classic", "--out=-run", *TINY]
    assert main(argv) == status
    err = capsys.readouterr().err.splitlines()[-1]
    assert err == f"racearena: {what}; continue with: racearena evolve --resume ./-run"


def test_a_lost_worker_says_how_to_continue(capsys: pytest.CaptureFixture[str], tmp_path: Path,
                                           monkeypatch: pytest.MonkeyPatch) -> None:
    import tournaments.run as run_module
    from tournaments.errors import WorkerLost

    def lost(config, folder, **_):
        (Path(folder) / run_module.CHECKPOINT).write_bytes(b"")
        raise WorkerLost("--backend process: a worker process ended before its task did")

    monkeypatch.setattr(run_module, "evolve", lost)
    out = tmp_path / "run"
    out.mkdir()
    argv = ["evolve", "--controller", "sensor", "--tracks", "classic", "--out", str(out), *TINY]
    assert main(argv) == 2
    assert capsys.readouterr().err == (
        "--backend process: a worker process ended before its task did; continue with: "
        f"racearena evolve --resume {out}\n")


@pytest.mark.skipif(not hasattr(signal, "SIGHUP"), reason="no SIGHUP")
def test_sighup_is_caught_only_where_nothing_set_its_handling(monkeypatch) -> None:
    import tournaments.cli as cli

    seen = {}

    def run(argv):
        seen["hup"] = signal.getsignal(signal.SIGHUP)
        return 0

    monkeypatch.setattr(cli, "_run", run)
    for before in (signal.SIG_IGN, signal.SIG_DFL):  # as nohup leaves it, and as a shell does
        previous = signal.signal(signal.SIGHUP, before)
        try:
            assert cli.main([]) == 0
            assert (seen["hup"] is before) == (before is signal.SIG_IGN)
            assert signal.getsignal(signal.SIGHUP) is before  # put back
        finally:
            signal.signal(signal.SIGHUP, previous)


@pytest.fixture
def no_population_allocated(monkeypatch: pytest.MonkeyPatch) -> None:
    """A run that got as far as making its generation 0 fails the test (and allocates
    nothing): the refusals below must come first."""
    from agents.base import Controller

    def refuse(self: Controller, n: int, rng: np.random.Generator) -> np.ndarray:
        raise AssertionError(f"a population of {n} x {self.genome_size} genes was made")

    monkeypatch.setattr(Controller, "initial_population", refuse)


@pytest.mark.parametrize(
    ("argv", "match"),
    [
        (["--controller", "action-sequence", "--population", "1000000", "--steps", "100000"],
         "--population 1000000 with --controller action-sequence (100,000 genes, one a step "
         "of --steps 100000): 1,000,000 x 100,000 genes = 100,000,000,000 genes a "
         "generation, more than 50,000,000; lower --population or --steps"),
        (["--controller", "force-field", "--population", "1000000"],
         "(600 genes, 2 a cell of 20 units over classic's 400 x 300): 1,000,000 x 600 genes "
         "= 600,000,000 genes a generation"),
        (["--controller", "newtonian", "--population", "1000000", "--algorithm", "cmaes"],
         "1,000,000 x 63 genes + 63^2 of CMA-ES = 63,003,969 genes a generation"),
    ],
)
def test_a_generation_beyond_the_gene_bound_is_refused_before_it_is_made(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, no_population_allocated: None,
    argv: list[str], match: str
) -> None:
    out = tmp_path / "run"
    _one_line_error(capsys, ["evolve", *argv, "--generations", "1", "--quiet", "--out",
                             str(out)], match)
    assert not out.exists()


def test_the_gene_bound_holds_for_runs_from_python(no_population_allocated: None) -> None:
    """:func:`tournaments.run.make_strategy` refuses what the command line does, so an
    evolve() from Python or a reproduction never allocates it either."""
    from tournaments.config import MAX_GENERATION_GENES, generation_genes
    from tournaments.run import RunConfig, make_controller, make_strategy

    config = RunConfig(kind="action-sequence", options={"length": 100_000, "max_changes": 100},
                       population=1_000_000, steps=100_000)
    with pytest.raises(ValueError, match="population x genome size of action-sequence: "
                                         "1,000,000 x 100,000 genes"):
        make_strategy(config, make_controller(config))
    # The paper's protocol, the documented examples and a million paper sensor drivers fit.
    assert generation_genes(100, 46, "paper") == 4_600
    assert generation_genes(1_000_000, 46, "paper") <= MAX_GENERATION_GENES
    assert generation_genes(100, 150, "cmaes") == 15_000 + 22_500  # a full covariance
    assert generation_genes(100, 600, "cmaes") == 60_000  # separable: vectors only


def test_a_reproduction_beyond_the_gene_bound_is_refused_before_any_run(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, no_population_allocated: None
) -> None:
    out = tmp_path / "table"
    _one_line_error(capsys, ["reproduce", "table1", "--runs", "1", "--generations", "1",
                             "--population", "1000000", "--steps", "100000", "--out",
                             str(out)],
                    "--population 1000000: 1,000,000 x 63 genes = 63,000,000 genes a generation")
    assert not (out / "runs").exists()


def test_cuda_backend_refuses_a_controller_beyond_the_device_before_the_run(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """evolve's controllers fit arena.gpu's kernel; where they would not (its limit lowered
    here), the run is refused by name before it starts, fresh or resumed."""
    from arena import gpu

    monkeypatch.setattr(gpu, "available", lambda: True)
    monkeypatch.setattr(gpu, "MAX_HIDDEN", 4)
    out = tmp_path / "run"
    _one_line_error(capsys, ["evolve", "--controller", "sensor", *TINY, "--backend", "cuda",
                             "--out", str(out)],
                    "racearena evolve: --backend cuda: --controller sensor: hidden: at most 4 "
                    "hidden neurons on the CUDA device (--backend cuda), got 5")
    assert not (out / "checkpoint.npz").exists()
    assert main(["evolve", "--controller", "sensor", "--generations", "1", *TINY,
                 "--out", str(out)]) == 0
    _one_line_error(capsys, ["evolve", "--resume", str(out), "--generations", "2", "--quiet",
                             "--backend", "cuda"], "--controller sensor: hidden: at most 4")


def _driver_file(folder: Path, kind: str = "sensor", seed: int = 0, **options: object) -> Path:
    controller = agents.make_controller(kind, **options)
    genes = np.random.default_rng(seed).normal(0.0, 1.0, (1, controller.genome_size))
    path = folder / f"{kind}-{seed}.json"
    agents.save_driver(agents.Driver(controller, controller.clip(genes)[0], {}), path)
    return path


def test_evolve_starts_from_a_driver_file(tmp_path: Path,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    start = _driver_file(tmp_path, hidden=4, n_wall_sensors=2, biases=True)
    out = tmp_path / "run"
    argv = ["evolve", "--start", str(start), "--tracks", "oval", "--generations", "3", *TINY]
    assert main([*argv, "--out", str(out), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["start"] == "genome" and summary["controller"] == "sensor"
    assert summary["options"]["hidden"] == 4 and summary["options"]["biases"] is True
    # Generation 0 is the start six times over: one fitness, the start driver's own.
    history = read_history(out / "history.csv")
    driver = agents.load_driver(start)
    alone = evaluate(driver.controller, driver.genome[None], [tracks.load("oval")], trials=1,
                     start="fixed", steps=40, scoring="gates",
                     rng=np.random.default_rng(0)).fitness[0]  # fixed: no draws
    assert history[0, 1] == history[0, 4] == alone  # best and worst
    best = agents.load_driver(out / "best.json")
    assert best.meta["start"] == "genome"
    assert best.controller.options() == driver.controller.options()
    # Resumed with the same --start; another is refused, naming it.
    assert main(["evolve", "--resume", str(out), "--start", str(start), "--generations", "4",
                 "--quiet"]) == 0
    capsys.readouterr()
    other = _driver_file(tmp_path, seed=1, hidden=4, n_wall_sensors=2, biases=True)
    _one_line_error(capsys, ["evolve", "--resume", str(out), "--start", str(other)],
                    f"--start: the run was not started from {other}")
    # A plain run records that it started from the kind's initial population.
    plain = tmp_path / "plain"
    assert main(["evolve", "--controller", "newtonian", "--generations", "1", *TINY, "--out",
                 str(plain), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["start"] == "initial"
    _one_line_error(capsys, ["evolve", "--resume", str(plain), "--start", str(start)],
                    "--start: the run was not started from")


def test_evolve_start_refusals(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    start = _driver_file(tmp_path)
    out = str(tmp_path / "run")
    _one_line_error(capsys, ["evolve", "--start", str(start), "--controller", "newtonian",
                             "--out", out],
                    f"--controller newtonian, but --start {start} is a driver of kind sensor; "
                    "leave out --controller")
    _one_line_error(capsys, ["evolve", "--start", str(start), "--no-aim-sensor", "--out", out],
                    "--no-aim-sensor with --start")
    broken = tmp_path / "broken.json"
    broken.write_text("{")
    _one_line_error(capsys, ["evolve", "--start", str(broken), "--out", out],
                    f"racearena evolve: --start: {broken}")
    _one_line_error(capsys, ["evolve", "--start", str(tmp_path / "none.json"), "--out", out],
                    "none.json")
    sequence = _driver_file(tmp_path, "action-sequence", length=40, max_changes=10)
    _one_line_error(capsys, ["evolve", "--start", str(sequence), "--algorithm", "cmaes",
                             "--out", out], "action-sequence genes are integers")


def test_evolve_start_warns_of_a_driver_of_another_scoring(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    controller = agents.make_controller("sensor")
    path = tmp_path / "gates.json"
    agents.save_driver(agents.Driver(controller, np.zeros(controller.genome_size),
                                     {"scoring": "gates"}), path)
    argv = ["evolve", "--start", str(path), "--generations", "1", *TINY]  # classic: paper
    assert main([*argv, "--out", str(tmp_path / "a")]) == 0
    err = capsys.readouterr().err
    assert err == ("racearena evolve: warning: gates.json was evolved with gates scoring and "
                   "this run scores with paper, so its aim sensor points at other aim points; "
                   "add --scoring gates to evolve as evolved\n")
    assert main([*argv, "--scoring", "gates", "--out", str(tmp_path / "b")]) == 0
    assert capsys.readouterr().err == ""


@pytest.mark.parametrize("kind, options, scoring", [
    ("sensor", {"aim_sensor": False}, "gates"),  # no aim sensor: nothing points elsewhere
    ("force-field", {}, "gates"),
    ("sensor", {}, "bogus"),  # not a scoring: no advice to use it
])
def test_evolve_start_warns_only_of_an_aim_sensor_of_another_scoring(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], kind: str,
        options: dict[str, object], scoring: str) -> None:
    controller = agents.make_controller(kind, **options)
    path = tmp_path / "d.json"
    genome = controller.clip(np.zeros((1, controller.genome_size)))[0]
    agents.save_driver(agents.Driver(controller, genome, {"scoring": scoring}), path)
    assert main(["evolve", "--start", str(path), "--generations", "1", *TINY, "--out",
                 str(tmp_path / "run")]) == 0
    assert capsys.readouterr().err == ""


def test_a_cmaes_start_beyond_its_arithmetic_is_one_line(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    controller = agents.make_controller("sensor")
    genome = np.zeros(controller.genome_size)
    genome[0] = 1.7e308  # legal for a weight, but CMA-ES squares it
    path = tmp_path / "huge.json"
    agents.save_driver(agents.Driver(controller, genome, {}), path)
    _one_line_error(capsys, ["evolve", "--start", str(path), "--algorithm", "cmaes",
                             "--out", str(tmp_path / "run")],
                    f"racearena evolve: --start {path}: start: gene 0 is 1.7e+308, beyond the "
                    "1e+149 (1e+150 mutation steps) that CMA-ES's arithmetic takes; use "
                    "--algorithm paper")


@pytest.mark.parametrize("kind, options, argv, said", [
    ("action-sequence", {"length": 30, "max_changes": 5}, ["--steps", "40"],
     "is an action sequence of 30 steps and the trials run 40 (--steps), the rest neutral"),
    ("open-loop", {"horizon": 30}, ["--steps", "40"],
     "reads the time over a horizon of 30 steps and the trials run 40 (--steps)"),
    ("force-field", {"width": 400.0, "height": 300.0}, ["--steps", "40", "--tracks", "oval"],
     "covers 400 x 300 units and oval is "),
])
def test_evolve_start_says_which_options_of_the_file_stand(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], kind: str,
        options: dict[str, object], argv: list[str], said: str) -> None:
    path = _driver_file(tmp_path, kind, **options)
    tiny = [a for a in TINY if a not in ("--steps", "40")]
    assert main(["evolve", "--start", str(path), "--generations", "1", *tiny, *argv,
                 "--out", str(tmp_path / "run")]) == 0
    err = capsys.readouterr().err
    assert err.startswith(f"racearena evolve: warning: {path.name} {said}")
    assert err.endswith(": the file's options stand\n") and err.count("\n") == 1
