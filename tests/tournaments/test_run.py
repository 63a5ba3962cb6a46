"""One evolution run: outputs, checkpoints, resume bit for bit, improvement."""

from __future__ import annotations

import csv
import dataclasses
import json
import math
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

import agents
import tracks
from tournaments.evolution import PAPER_FITNESS_NOISE, load_state
from tournaments.run import (
    HISTORY_COLUMNS,
    RunConfig,
    default_scoring,
    evolve,
    make_controller,
    make_strategy,
    read_history,
    resolve_options,
)


class Interrupt(Exception):
    """Stands for a kill after some generations."""


def _stop_after(generations: int) -> Callable[[int], None]:
    def hook(done: int) -> None:
        if done == generations:
            raise Interrupt

    return hook


def _tiny(**changes: object) -> RunConfig:
    values: dict[str, object] = {
        "kind": "sensor",
        "generations": 6,
        "population": 8,
        "steps": 60,
        "seed": 3,
        "test_trials": 4,
    }
    values.update(changes)
    return RunConfig(**values)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    "changes",
    # seed 1: the CMA-ES run keeps a best of an earlier generation (its per-track score
    # goes through the checkpoint)
    [{"regime": "random"}, {"regime": "fixed", "algorithm": "cmaes", "seed": 1}],
    ids=["paper-random", "cmaes-fixed"],
)
def test_resume_equals_an_uninterrupted_run(tmp_path: Path, changes: dict[str, object]) -> None:
    config = _tiny(**changes)
    whole = evolve(config, tmp_path / "whole", progress=False)
    with pytest.raises(Interrupt):
        evolve(config, tmp_path / "cut", progress=False, on_generation=_stop_after(3))
    assert not (tmp_path / "cut" / "summary.json").exists()
    cut = load_state(tmp_path / "cut" / "checkpoint.npz")
    assert int(cut["generation"]) == 3
    # The interrupted run's folder shows its history so far, as its checkpoint holds it.
    so_far = read_history(tmp_path / "cut" / "history.csv")
    np.testing.assert_array_equal(so_far, cut["run_history"])
    np.testing.assert_array_equal(
        so_far[:, :5], read_history(tmp_path / "whole" / "history.csv")[:3, :5])
    resumed = evolve(config, tmp_path / "cut", resume=True, progress=False)

    a = read_history(tmp_path / "whole" / "history.csv")
    b = read_history(tmp_path / "cut" / "history.csv")
    assert a.shape == b.shape == (6, len(HISTORY_COLUMNS))
    np.testing.assert_array_equal(a[:, :5], b[:, :5])  # all but the seconds
    da = agents.load_driver(tmp_path / "whole" / "best.json")
    db = agents.load_driver(tmp_path / "cut" / "best.json")
    np.testing.assert_array_equal(da.genome, db.genome)
    sa = load_state(tmp_path / "whole" / "checkpoint.npz")
    sb = load_state(tmp_path / "cut" / "checkpoint.npz")
    key = "population" if config.algorithm == "paper" else "mean"
    np.testing.assert_array_equal(sa[key], sb[key])
    for name in ("best_fitness", "best_per_track", "best_from", "test_fitness", "car_steps"):
        assert whole[name] == resumed[name]
    if config.algorithm == "cmaes":
        assert whole["best_from"] == "best ever"


def test_a_cmaes_run_keeps_its_best_of_every_generation_where_it_beats_the_last(
        tmp_path: Path) -> None:
    """CMA-ES is not elitist: under fixed starts (no luck) its best of all generations is
    kept, with its own score; the paper's algorithm keeps its last generation's best."""
    config = _tiny(regime="fixed", algorithm="cmaes", generations=8, steps=100, seed=1)
    summary = evolve(config, tmp_path / "cmaes", progress=False)
    bests = read_history(tmp_path / "cmaes" / "history.csv")[:, 1]
    assert bests.max() > bests[-1]  # this run's best came before its last generation
    assert summary["best_from"] == "best ever"
    assert summary["best_fitness"] == summary["best_ever_fitness"] == bests.max()
    assert summary["test_fitness"] == summary["best_fitness"]  # the same start, no luck
    assert summary["final_selection"]["fitness"] == [bests[-1], bests.max()]
    assert summary["best_per_track"]["classic"] == summary["best_fitness"]
    kept = agents.load_driver(tmp_path / "cmaes" / "best.json")
    assert kept.meta["fitness"] == summary["best_fitness"]
    paper = evolve(dataclasses.replace(config, algorithm="paper"), tmp_path / "paper",
                   progress=False)
    assert paper["best_from"] == "last generation" and "final_selection" not in paper
    assert paper["best_fitness"] == read_history(tmp_path / "paper" / "history.csv")[-1, 1]


def test_a_resumed_run_writes_its_history_from_the_checkpoint(tmp_path: Path) -> None:
    # As if stopped between the checkpoint and the history of its last generation.
    evolve(_tiny(generations=3), tmp_path / "run", progress=False)
    path = tmp_path / "run" / "history.csv"
    whole = path.read_text()
    path.write_text("".join(whole.splitlines(keepends=True)[:2]))
    evolve(_tiny(generations=3), tmp_path / "run", resume=True, progress=False)
    assert path.read_text() == whole


def test_extending_a_finished_run_equals_a_longer_run(tmp_path: Path) -> None:
    evolve(_tiny(generations=3), tmp_path / "short", progress=False)
    evolve(_tiny(generations=5), tmp_path / "short", resume=True, progress=False)
    evolve(_tiny(generations=5), tmp_path / "long", progress=False)
    np.testing.assert_array_equal(
        read_history(tmp_path / "short" / "history.csv")[:, :5],
        read_history(tmp_path / "long" / "history.csv")[:, :5],
    )


def test_tiny_evolve_improves_and_writes_every_output(tmp_path: Path) -> None:
    # Mutation 0.3 instead of the paper's 0.1: with 20 individuals, 0.1 needs more than 8
    # generations to leave the plateau of the all-zero networks (outputs within +-0.3 decode to
    # "neutral, centre", fitness 0) in most seeds.
    config = RunConfig(
        kind="sensor", options={"sigma": 0.3}, generations=8, population=20, steps=200, seed=2
    )
    summary = evolve(config, tmp_path, progress=False)
    history = read_history(tmp_path / "history.csv")
    assert history[0, 1] == 0.0  # generation 0: every weight 0, the car never moves
    assert summary["best_fitness"] == history[-1, 1] > 3.0 > history[3, 1]
    assert np.all(np.diff(history[:, 1]) >= -2 * PAPER_FITNESS_NOISE)  # elitism, fixed starts
    assert np.all(history[:, 4] <= history[:, 3]) and np.all(history[:, 3] <= history[:, 1])

    for name in (
        "summary.json",
        "history.csv",
        "best.json",
        "checkpoint.npz",
        "fitness.png",
        "trace.png",
    ):
        assert (tmp_path / name).stat().st_size > 0, name
    assert not list(tmp_path.glob(".*.tmp"))  # atomic writes leave no temporary files
    on_disk = json.loads((tmp_path / "summary.json").read_text())
    assert on_disk == summary
    for key in (
        "controller",
        "tracks",
        "regime",
        "generations",
        "population",
        "seed",
        "best_fitness",
        "wall_seconds",
        "car_steps",
        "algorithm",
        "scoring",
        "car_steps_per_second",
        "best_driver",
    ):
        assert key in summary, key
    assert summary["controller"] == "sensor" and summary["tracks"] == ["classic"]
    assert summary["scoring"] == "paper" and summary["algorithm"] == "paper"
    # At least a step a car a trial, at most all 200 (cars at rest stop early: the zero
    # networks of generation 0 after one step each)
    assert 8 * 20 * 1 < summary["car_steps"] <= 8 * 20 * 1 * 200
    # Fixed starts: the best driver scores its fitness again, without the ranking noise.
    assert summary["test_fitness"] == summary["best_fitness"]
    with open(tmp_path / "history.csv", newline="") as f:
        assert tuple(next(csv.reader(f))) == HISTORY_COLUMNS

    # The files by their names in the run folder: the summary is the same wherever it ran.
    assert (summary["best_driver"], summary["history"]) == ("best.json", "history.csv")
    driver = agents.load_driver(tmp_path / summary["best_driver"])
    assert driver.kind == "sensor"
    assert driver.meta["tracks"] == ["classic"] and driver.meta["regime"] == "fixed"
    assert driver.meta["fitness"] == summary["best_fitness"]
    assert driver.meta["seed"] == 2 and driver.meta["generation"] == 7


def test_defaults_follow_the_paper_and_the_tracks() -> None:
    assert default_scoring(["classic"]) == "paper"
    assert default_scoring(["oval"]) == "gates"
    assert default_scoring(["classic", "oval"]) == "gates"
    fixed = RunConfig(kind="sensor")
    random = RunConfig(kind="sensor", regime="random", tracks=("oval",))
    assert (fixed.n_trials, fixed.noise, fixed.scoring) == (1, PAPER_FITNESS_NOISE, "paper")
    assert (random.n_trials, random.noise, random.scoring) == (3, 0.0, "gates")
    assert RunConfig.from_json(random.to_json()) == random


def test_options_follow_the_track_and_the_trial_length() -> None:
    oval = tracks.load("oval")
    ff = resolve_options(RunConfig(kind="force-field", tracks=("oval",)), [oval])
    assert ff.options == {"width": oval.size[0], "height": oval.size[1]}
    seq = resolve_options(RunConfig(kind="action-sequence", steps=60), [oval])
    assert seq.options == {"length": 60, "max_changes": 60}
    loop = resolve_options(RunConfig(kind="open-loop", steps=300), [oval])
    assert loop.options == {"horizon": 300}
    kept = resolve_options(RunConfig(kind="open-loop", options={"horizon": 10}), [oval])
    assert kept.options == {"horizon": 10}


@pytest.mark.parametrize(
    ("changes", "match"),
    [
        ({"generations": 0}, "generations"),
        ({"population": 2}, "population"),
        ({"regime": "moving"}, "regime"),
        ({"algorithm": "sgd"}, "algorithm"),
        ({"scoring": "laps"}, "scoring"),
        ({"tracks": ()}, "track"),
        ({"trials": 10_001}, r"trials must be 1\.\.10000, got 10001"),
        ({"test_trials": 10**12}, r"test trials must be 1\.\.10000, got 1000000000000"),
        ({"steps": 2.5}, r"^steps must be an integer, got 2\.5$"),
        ({"generations": True}, r"^generations must be an integer, got True$"),
        ({"sigma0": "3"}, r"^sigma0 must be a real number, got '3'$"),
        ({"fitness_noise": 1j}, r"^fitness_noise must be a real number, got 1j$"),
        ({"tracks": "classic"}, r"^tracks must be a list of names, got 'classic'$"),
        ({"tracks": ("classic", 3)}, r"^tracks must be a list of names"),
        ({"options": [1]}, r"^options must be a mapping of names, got \[1\]$"),
        ({"regime": ["fixed"]}, r"^regime must be text, got \['fixed'\]$"),
    ],
)
def test_bad_settings(changes: dict[str, object], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        _tiny(**changes)


def test_numpy_integers_and_floats_become_python_ones() -> None:
    config = _tiny(steps=np.int64(60), sigma0=np.float32(2.5), trials=np.uint8(2))
    assert (type(config.steps), type(config.sigma0), type(config.trials)) == (int, float, int)
    assert json.loads(json.dumps(config.to_json()))["steps"] == 60


@pytest.mark.parametrize(("data", "match"), [
    (None, r"^expected a mapping of fields, got None$"),
    ({"kind": "sensor", "speed": 3}, r"^unknown field 'speed'$"),
    ({"tracks": ["classic"]}, r"^the field 'kind' is missing$"),
])
def test_a_config_from_json_that_is_not_one(data: object, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        RunConfig.from_json(data)


def test_resume_without_a_checkpoint(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="checkpoint"):
        evolve(_tiny(), tmp_path, resume=True, progress=False)


@pytest.mark.slow
def test_the_papers_protocol_gives_its_main_finding(tmp_path: Path) -> None:
    """The paper's section 5 at its full size (100 generations of 100 on ``classic``, fixed
    start, its algorithm and scoring): the sensor-based network learns to race, at least as
    well as the paper's mean (13.59), and far above the Newtonian network of the same budget
    (the paper's 2.94; 10 seeds here gave 16.31 to 17.10 and at most 4.74, docs/reproduction.md).
    """
    best = {}
    for kind in ("sensor", "newtonian"):
        config = RunConfig(kind=kind, tracks=("classic",), regime="fixed", generations=100,
                           population=100, seed=0)
        summary = evolve(config, tmp_path / kind, progress=False)
        assert summary["test_fitness"] == summary["best_fitness"]  # fixed start, no noise
        best[kind] = summary["best_fitness"]
    assert best["sensor"] >= 13.59  # about 2.7 laps of classic's 5 aim points in 500 steps
    assert best["newtonian"] < 8.0 and best["sensor"] > 2 * best["newtonian"]


@pytest.mark.parametrize(("edit", "message"), [
    ({"run_config": {**_tiny(generations=2).to_json(), "steps": 60.5}},
     "run_config: steps must be an integer, got 60.5"),
    ({"run_config": {**_tiny(generations=2).to_json(), "generations": 1}},
     "run_config: generations 1 is fewer than the 2 the strategy has run"),
    ({"run_config": {**_tiny(generations=2).to_json(), "population": [6] * 1000}},
     "run_config: population must be an integer, got [6, 6, 6, 6, 6, 6, 6, 6, 6, 6, 6, 6, ..."),
    ({"run_history": np.zeros(6)},
     "run_history: expected an array of 2 dimensions, got shape (6,)"),
    ({"run_best_per_track": np.zeros(3)}, "run_best_per_track: 3 figures for 1 tracks"),
    ({"run_car_steps": np.asarray("many")}, "run_car_steps: expected an integer, got 'many'"),
    ({"run_tracks": {"sha256": "ab"}},
     "run_tracks: not the fingerprints and folder of the run's tracks"),
])
def test_a_checkpoint_field_of_the_wrong_kind_names_it(
    tmp_path: Path, edit: dict[str, object], message: str
) -> None:
    """An edited checkpoint is one ValueError naming the field, before anything runs (a float
    step count once escaped as a TypeError from the evaluation)."""
    from tournaments.evolution import save_state
    from tournaments.run import CHECKPOINT, load_checkpoint

    evolve(_tiny(generations=2), tmp_path / "run", progress=False)
    path = tmp_path / "run" / CHECKPOINT
    save_state({**load_state(path), **edit}, path)
    with pytest.raises(ValueError) as caught:
        load_checkpoint(tmp_path / "run")
    assert str(caught.value) == f"{path}: not a readable checkpoint ({message})"


def test_a_checkpoint_missing_a_field_names_it(tmp_path: Path) -> None:
    from tournaments.evolution import save_state
    from tournaments.run import CHECKPOINT, load_checkpoint

    evolve(_tiny(generations=2), tmp_path / "run", progress=False)
    path = tmp_path / "run" / CHECKPOINT
    state = load_state(path)
    del state["run_car_steps"]
    save_state(state, path)
    with pytest.raises(ValueError, match=r"checkpoint\.npz: not a readable checkpoint \(the "
                                         r"field 'run_car_steps' is missing\)$"):
        load_checkpoint(tmp_path / "run")


def test_a_start_genome_is_the_first_generation_and_the_first_mean() -> None:
    config = _tiny(options={"hidden": 3})
    controller = make_controller(config)
    genome = controller.clip(np.random.default_rng(4).normal(
        size=(1, controller.genome_size)))[0]
    started = dataclasses.replace(config, start=tuple(genome))
    np.testing.assert_array_equal(make_strategy(started, controller).ask(),
                                  np.tile(genome, (config.population, 1)))
    cmaes = dataclasses.replace(started, algorithm="cmaes")
    np.testing.assert_array_equal(make_strategy(cmaes, controller).state_dict()["template"],
                                  genome)  # the mean it starts from, in genes
    assert RunConfig.from_json(started.to_json()) == started
    assert json.loads(json.dumps(started.to_json()))["start"] == list(genome)
    with pytest.raises(ValueError, match=r"^start: 3 genes, but a sensor driver of these "):
        make_strategy(dataclasses.replace(config, start=(0.0, 0.0, 0.0)), controller)
    illegal = genome.copy()
    illegal[-1] = 5.0  # a reach gene beyond 1
    with pytest.raises(ValueError, match=r"^start: a gene lies outside its legal range"):
        make_strategy(dataclasses.replace(config, start=tuple(illegal)), controller)
    for bad in ([0.0, math.nan], "0,1", [True, 1.0]):
        with pytest.raises(ValueError, match=r"^start must be a list of finite numbers"):
            dataclasses.replace(config, start=bad)
