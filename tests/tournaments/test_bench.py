"""``racearena bench``: every code path at tiny sizes, the JSON keys, positive finite figures.

Wall-clock figures are never compared with limits here; only their presence and sign.
"""

from __future__ import annotations

import contextlib
import importlib.metadata
import io
import json
import math
import os
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import tracks
from agents.registry import make_controller
from tournaments.bench import (
    TARGETS,
    BenchConfig,
    _targets,
    batch_rate,
    bench_genomes,
    numba_threads,
    same_state,
    sample_trials,
    tile_batch,
)
from tournaments.bench_limit import TRANSCENDENTAL_FLOPS, state_bytes_per_car, work_per_car_step
from tournaments.bench_table import format_table
from tournaments.cli import main

#: Keys of the JSON object that docs/performance.md documents and scripts read.
REQUIRED = (
    "time_trial_car_steps_per_second",
    "time_trial_car_steps_per_second_by_batch",
    "time_trial_car_steps_per_second_by_tracks",
    "race_car_steps_per_second",
    "race_step_loop_car_steps_per_second",
    "env_steps_per_second",
    "vector_env_car_steps_per_second",
    "paper_protocol_seconds",
    "paper_protocol_paper_seconds",
    "naive_car_steps_per_second",
    "ratio_to_naive",
    "peak_memory_bytes_per_car",
    "machine",
    "process_backend",
    "limit",
    "targets",
    "compiled_matches_step_loop",
)
#: The figures measured again on one numba thread.
ONE_THREAD = (
    "time_trial_car_steps_per_second_1_thread",
    "time_trial_car_steps_per_second_by_batch_1_thread",
    "time_trial_car_steps_per_second_by_tracks_1_thread",
    "race_car_steps_per_second_1_thread",
    "paper_protocol_seconds_1_thread",
)


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict[str, Any], str, Path]:
    """One ``racearena bench --quick --json --profile --out FILE`` for the whole module."""
    out = tmp_path_factory.mktemp("bench") / "bench.json"
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        status = main(["bench", "--quick", "--json", "--profile", "--quiet", "--out", str(out)])
    assert status == 0
    return json.loads(buf.getvalue()), buf.getvalue(), out


def _positive_finite(value: Any, where: str) -> None:
    assert isinstance(value, int | float) and not isinstance(value, bool), where
    assert math.isfinite(value) and value > 0, f"{where} = {value}"


def test_json_has_every_key_and_positive_figures(quick_run: tuple[dict[str, Any], str, Path]
                                                 ) -> None:
    result, _, _ = quick_run
    for key in (*REQUIRED, *ONE_THREAD):
        assert key in result, key
    assert not any("torch" in key for key in result), "no torch thread figures any more"
    for key in ("time_trial_car_steps_per_second", "race_car_steps_per_second",
                "race_step_loop_car_steps_per_second", "env_steps_per_second",
                "vector_env_car_steps_per_second",
                "paper_protocol_seconds", "naive_car_steps_per_second",
                "peak_memory_bytes_per_car", "paper_protocol_speedup",
                "time_trial_car_steps_per_second_1_thread", "race_car_steps_per_second_1_thread",
                "paper_protocol_seconds_1_thread"):
        _positive_finite(result[key], key)
    assert result["paper_protocol_paper_seconds"] == 262
    config = BenchConfig.quick()
    by_batch = result["time_trial_car_steps_per_second_by_batch"]
    assert {str(n) for n in config.batch_sizes} <= set(by_batch)
    assert set(by_batch) == set(result["time_trial_car_steps_per_second_by_batch_1_thread"])
    assert set(by_batch) == set(result["time_trial_step_loop_car_steps_per_second_by_batch"])
    assert set(result["time_trial_car_steps_per_second_by_tracks"]) == {
        str(n) for n in config.track_counts
    } == set(result["time_trial_car_steps_per_second_by_tracks_1_thread"])
    for series in ("time_trial_car_steps_per_second_by_batch",
                   "time_trial_car_steps_per_second_by_batch_1_thread",
                   "time_trial_step_loop_car_steps_per_second_by_batch",
                   "time_trial_car_steps_per_second_by_tracks",
                   "time_trial_car_steps_per_second_by_tracks_1_thread"):
        for k, v in result[series].items():
            _positive_finite(v, f"{series}[{k}]")
    for key in ("time_trials_by_batch", "time_trials_by_batch_1_thread", "time_trials_by_tracks",
                "time_trials_by_tracks_1_thread"):
        for k, row in result[key].items():
            for figure in ("car_steps_per_second", "car_steps_per_cpu_second",
                           "step_loop_car_steps_per_second",
                           "step_loop_car_steps_per_cpu_second", "core_car_steps_per_second",
                           "policy_car_steps_per_second"):
                _positive_finite(row[figure], f"{key}[{k}] {figure}")
            assert row["repeats"] >= 1 and row["steps"] >= len(config.snapshot_steps)
            assert row["matches_step_loop"] is True, f"{key}[{k}]"
            assert 0 < row["simulated_fraction"] <= 1, f"{key}[{k}]"  # fixed points skipped
            # The loop's time is the core's plus act's (plus the loop itself).
            loop_time = 1 / row["step_loop_car_steps_per_second"]
            assert loop_time >= 1 / row["core_car_steps_per_second"], k
            assert loop_time >= 1 / row["policy_car_steps_per_second"], k
    for key in ("race", "race_1_thread"):
        race = result[key]
        _positive_finite(race["step_loop_car_steps_per_second"], f"{key} step loop")
        assert race["matches_step_loop"] is True, key
        assert race["car_hits_per_car"] > 0, "the quick races must reach car contacts"
    assert result["compiled_matches_step_loop"] is True
    assert 0 < result["time_trial"]["simulated_fraction"] <= 1
    for key in ("paper_protocol", "paper_protocol_1_thread"):
        protocol = result[key]
        assert 0 < protocol["car_steps"] <= protocol["trial_car_steps"] == (
            protocol["generations"] * protocol["population"] * protocol["steps"])
    ratios = result["ratio_to_naive"]
    _positive_finite(ratios["time_trial_car_steps_per_second"], "ratio")
    for k, v in ratios["time_trial_car_steps_per_second_by_batch"].items():
        assert math.isclose(v, by_batch[k] / result["naive_car_steps_per_second"]), k
    for key in ("time_trial_car_steps_per_second_1_thread", "race_car_steps_per_second",
                "race_car_steps_per_second_1_thread", "race_step_loop_car_steps_per_second",
                "env_car_steps_per_second", "paper_protocol_seconds",
                "paper_protocol_1_thread_seconds"):
        _positive_finite(ratios[key], f"ratio {key}")
    machine = result["machine"]
    assert machine["cpu"] and machine["usable_cores"] >= 1
    assert machine["numpy"] == np.__version__ and machine["numba"] and machine["torch"]
    assert machine["racearena"] == importlib.metadata.version("racearena")
    assert machine["numba_threads"] >= 1 and machine["numba_threading_layer"]
    memory = result["memory"]
    _positive_finite(memory["step_loop_peak_bytes_per_car"], "step loop memory")
    limit = result["limit"]
    for key in ("memory_bandwidth_bytes_per_second", "blas_flops_per_second",
                "numpy_elementwise_flops_per_second", "numpy_call_seconds",
                "limit_car_steps_per_second", "compute_bound_car_steps_per_second",
                "memory_bound_car_steps_per_second", "fraction_of_limit",
                "best_car_steps_per_second", "best_fraction_of_limit",
                "best_core_car_steps_per_second", "core_fraction_of_limit"):
        _positive_finite(limit[key], f"limit {key}")
    assert 0 <= limit["near_wall_fraction"] <= 1
    assert set(result["targets"]) == {"time_trial_car_steps_per_second",
                                      "race_car_steps_per_second", "env_steps_per_second",
                                      "paper_protocol_speedup"}
    pool = result["process_backend"]
    if pool["available"]:
        _positive_finite(pool["process_car_steps_per_second"], "process pool")
        _positive_finite(pool["serial_car_steps_per_second"], "serial backend")
    else:
        assert pool["note"]


def test_out_file_holds_the_printed_object(quick_run: tuple[dict[str, Any], str, Path]) -> None:
    result, _, out = quick_run
    assert json.loads(out.read_text()) == result


def test_the_table_names_every_figure(quick_run: tuple[dict[str, Any], str, Path]) -> None:
    result, _, _ = quick_run
    table = format_table(result)
    for text in ("time trials", "races", "env", "vector env", "paper protocol",
                 "hand-written baseline",
                 "peak memory", "machine limit", "cProfile", "1 numba thread", "step loop",
                 "bit for bit: yes"):
        assert text in table, text
    assert "torch" not in table
    # Quick sizes are not the ones the targets are for: each is shown, none judged.
    assert result["quick"] and "no target is judged" in table
    assert table.count("not judged") == len(result["targets"]) == 4
    assert all(t["met"] is None and t["measured"] > 0 for t in result["targets"].values())


def test_targets_are_judged_at_the_bench_sizes(
    quick_run: tuple[dict[str, Any], str, Path],
) -> None:
    result, _, _ = quick_run
    full = {**result, "quick": False}
    full["time_trial_car_steps_per_second"] = TARGETS["time_trial_car_steps_per_second"] / 2
    full["race_car_steps_per_second"] = TARGETS["race_car_steps_per_second"] * 2
    full["targets"] = _targets(full)
    assert full["targets"]["time_trial_car_steps_per_second"]["met"] is False
    assert full["targets"]["race_car_steps_per_second"]["met"] is True
    table = format_table(full)
    assert "no target is judged" not in table and "not judged" not in table
    assert table.count(" met") + table.count(" missed") >= 4


def test_profiles_name_the_arena(quick_run: tuple[dict[str, Any], str, Path]) -> None:
    result, _, _ = quick_run
    assert len(result["profile"]) == 3
    assert all("tottime" in text for text in result["profile"].values())
    assert any("arena/" in text for text in result["profile"].values())
    # The time trials' profiles are of the step loop: its kernels appear by name.
    loops = [text for name, text in result["profile"].items() if "step loop" in name]
    assert len(loops) == 2 and all("step_kernel" in text for text in loops)


def test_a_missing_output_folder_is_one_line_and_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    status = main(["bench", "--quick", "--out", str(tmp_path / "no" / "bench.json")])
    err = capsys.readouterr().err
    assert status == 2
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert "cannot write (no folder" in err
    status = main(["bench", "--quick", "--out", "/proc/bench.json"])  # refused before measuring
    err = capsys.readouterr().err
    assert status == 2 and err.startswith("/proc/bench.json: cannot write") and "bench:" not in err
    os.mkfifo(tmp_path / "pipe")  # opening it to write would wait for a reader for ever
    status = main(["bench", "--quick", "--out", str(tmp_path / "pipe")])
    err = capsys.readouterr().err
    assert status == 2
    assert err == f"{tmp_path / 'pipe'}: cannot write (is a named pipe, not a file)\n"


@pytest.mark.skipif(not os.path.exists("/dev/full"), reason="no /dev/full here")
def test_an_out_that_refuses_writes_is_refused_before_measuring(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    import tournaments.bench

    def measured(*args: object, **kwargs: object) -> None:
        raise AssertionError("measured before the --out check")

    monkeypatch.setattr(tournaments.bench, "run_bench", measured)
    status = main(["bench", "--quick", "--quiet", "--out", "/dev/full"])  # every write: ENOSPC
    assert status == 2
    assert capsys.readouterr().err == "/dev/full: cannot write (No space left on device)\n"
    status = main(["bench", "--quick", "--quiet", "--out", str(tmp_path)])
    assert status == 2 and capsys.readouterr().err == f"{tmp_path}: cannot write (is a folder)\n"
    # An existing file is replaced only when it holds an earlier result, else refused.
    kept = tmp_path / "best.json"
    kept.write_text('{"genome": [1, 2]}')
    assert main(["bench", "--quick", "--quiet", "--out", str(kept)]) == 2
    assert capsys.readouterr().err == (
        f"{kept}: holds something other than a bench result, which --out would replace; "
        "give another --out, or remove the file first\n")
    assert kept.read_text() == '{"genome": [1, 2]}'
    earlier = tmp_path / "bench.json"  # probed with an empty write: left as it was
    earlier.write_text('{"time_trial_car_steps_per_second": 1.0}')
    with pytest.raises(AssertionError, match="measured"):
        main(["bench", "--quick", "--quiet", "--out", str(earlier)])
    assert earlier.read_text() == '{"time_trial_car_steps_per_second": 1.0}'


def test_gpu_script_is_valid_bash() -> None:
    import subprocess

    script = Path(__file__).resolve().parents[2] / "scripts" / "gpu_bench.sh"
    assert subprocess.run(["bash", "-n", str(script)], check=False).returncode == 0
    assert "installs nothing" in script.read_text()


def test_work_per_car_step_counts_as_documented() -> None:
    t = TRANSCENDENTAL_FLOPS
    far = work_per_car_step(3, 5, 24, 10, near_wall_fraction=0.0, substeps_per_near_car=3.0,
                            state_bytes=139)
    # The network of the paper's driver: 5 x 6 and 2 x 5 multiply-adds, 7 tanh, decoding.
    assert far["flops"]["network"] == 2 * 5 * 6 + 2 * 2 * 5 + 7 * t + 10
    # 33 ray samples of 13 operations, and per ray the angle, step and its cos and sin.
    assert far["flops"]["wall sensors"] == 3 * (8 + 2 * t) + 33 * 13
    assert far["flops"]["walls, near (mean over all car-steps)"] == 0.0
    # State read and written, 40 weights, 6 sensor genes, 10 world entries, 8 bytes each.
    assert far["bytes_streamed"] == 2 * 139 + 40 * 8 + 6 * 8 + 10 * 8
    assert far["flops_total"] == pytest.approx(sum(far["flops"].values()))
    near = work_per_car_step(3, 5, 24, 10, near_wall_fraction=0.5, substeps_per_near_car=2.0,
                             state_bytes=139)
    push_out = 24 * 42 + 10 * 14 + 60 + 2 * t
    assert near["flops_total"] - far["flops_total"] == pytest.approx(1.0 * (20 + t + push_out))


def test_a_cars_state_is_eleven_reals_six_counts_and_three_flags() -> None:
    """x, y, vx, vy, heading, omega, arc, progress, start x, y and arc in float64; next
    checkpoint, checkpoints passed, laps, finish step, wall and car hits in int64; finished
    and the two contact flags as booleans."""
    assert state_bytes_per_car(tracks.load("classic").compiled) == 11 * 8 + 6 * 8 + 3 * 1


def test_bench_genomes_are_seeded_and_in_range() -> None:
    controller = make_controller("sensor")
    a = bench_genomes(controller, 8, np.random.default_rng(5))  # type: ignore[arg-type]
    b = bench_genomes(controller, 8, np.random.default_rng(5))  # type: ignore[arg-type]
    np.testing.assert_array_equal(a, b)
    assert a.shape == (8, controller.genome_size)
    np.testing.assert_array_equal(controller.clip(a), a)
    with pytest.raises(ValueError, match="aim sensor"):
        bench_genomes(make_controller("sensor", aim_sensor=False), 2,  # type: ignore[arg-type]
                      np.random.default_rng(0))


def test_tiled_batches_copy_the_sampled_cars() -> None:
    config = BenchConfig.quick()
    loaded = [tracks.load("classic"), tracks.load("oval")]
    sample = sample_trials(loaded, 2, 1, config, "gates")
    assert len(sample.states) == len(config.snapshot_steps)
    assert [s.step for s in sample.states] == list(config.snapshot_steps)
    batch = tile_batch(sample, 5, n_tracks=1)
    pool = np.flatnonzero(sample.track_id < 1)
    idx = pool[np.arange(5) % pool.size]
    np.testing.assert_array_equal(batch.world.track_id, np.zeros(5))
    for state, source in zip(batch.states, sample.states, strict=True):
        np.testing.assert_array_equal(state.x, source.x[idx])
        np.testing.assert_array_equal(state.progress, source.progress[idx])


def test_one_numba_thread_is_restored_and_changes_no_result() -> None:
    import numba

    config = BenchConfig.quick()
    sample = sample_trials([tracks.load("classic")], 2, 1, config, "paper")
    batch = tile_batch(sample, 9)
    before = numba.get_num_threads()
    row = batch_rate(batch, config)
    with numba_threads(1):
        assert numba.get_num_threads() == 1
        one = batch_rate(batch, config)
    assert numba.get_num_threads() == before
    assert row["matches_step_loop"] is True and one["matches_step_loop"] is True
    assert row["repeats"] >= 1 and row["steps"] == one["steps"]


def test_same_state_sees_every_field() -> None:
    config = BenchConfig.quick()
    sample = sample_trials([tracks.load("classic")], 2, 1, config, "paper")
    a = sample.states[0]
    assert same_state(a, a.select(np.arange(a.n_cars)))
    assert not same_state(a, a.replace(step=a.step + 1))
    bumped = a.wall_hits.copy()
    bumped[0] += 1
    assert not same_state(a, a.replace(wall_hits=bumped))
    moved = a.x.copy()
    moved[-1] = np.nextafter(moved[-1], np.inf)
    assert not same_state(a, a.replace(x=moved))


def test_gpu_bench_code_paths_run_on_the_host() -> None:
    from tournaments import bench_gpu

    config = bench_gpu.GpuBenchConfig.quick()
    result = bench_gpu.run(config, BenchConfig.quick(), bench_gpu.host_runner())
    rates = result["gpu_time_trial_car_steps_per_second_by_batch"]
    assert set(rates) == {str(n) for n in config.sizes}
    for cars, row in result["gpu_time_trials_by_batch"].items():
        assert row["cars"] == int(cars) and row["repeats"] >= 1
        for key in ("car_steps_per_second", "end_to_end_car_steps_per_second"):
            assert math.isfinite(row[key]) and row[key] > 0
        # The kernel's source on the host is the CPU core, bit for bit.
        assert row["checked_cars"] == min(int(cars), config.check_cars)
        assert row["progress_max_abs_difference"] == 0.0
        assert row["same_checkpoints_fraction"] == 1.0
    cpu = result["cpu_time_trial_car_steps_per_second_by_batch"]
    assert set(cpu) == {str(n) for n in config.cpu_sizes}
    assert all(v > 0 for v in cpu.values())
    assert all(v > 0 for v in
               result["cpu_time_trial_car_steps_per_second_by_batch_1_thread"].values())
    evals = result["cpu_evaluation_car_steps_per_second_by_drivers"]
    assert set(evals) == {str(n) for n in config.evaluation_drivers}
    assert all(v > 0 for v in evals.values())
    assert result["gpu_evaluations"] is None  # whole evaluations are timed on a device only
    assert "gpu_error" not in result


def test_a_failing_gpu_measurement_is_written_down_beside_the_cpu_figures(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A device whose kernel does not compile (no libNVVM, say) still leaves a file with
    the CPU figures and the error, and the exit status says it failed."""
    import dataclasses

    from tournaments import bench_gpu

    def no_compile(args, n_cars):
        raise RuntimeError("libNVVM cannot be found\nsecond line")

    broken = dataclasses.replace(bench_gpu.host_runner(), launch=no_compile)
    monkeypatch.setattr(bench_gpu.gpu, "available", lambda: True)
    monkeypatch.setattr(bench_gpu.gpu, "device_name", lambda: "a test device")
    monkeypatch.setattr(bench_gpu, "device_runner", lambda: broken)
    out = tmp_path / "gpu.json"
    assert bench_gpu.main([str(out), "--quick"]) == 1
    result = json.loads(out.read_text())
    assert result["gpu_error"] == "RuntimeError: libNVVM cannot be found"
    assert "libNVVM cannot be found\nsecond line" in result["gpu_traceback"]  # the whole say
    assert all(result[k] is None for k in bench_gpu.GPU_KEYS)
    assert all(v > 0 for v in result["cpu_time_trial_car_steps_per_second_by_batch"].values())


def test_the_headline_evaluation_runs_on_the_gpu_path(gpu_on_host: list[int]) -> None:
    """time_trial(device="cuda") sends the evaluation's trial through arena.gpu.drive (here
    its host twin, bit for bit the core): the same drivers, the same mean progress."""
    from tournaments.bench import time_trial

    calls = gpu_on_host
    config = BenchConfig.quick()
    on_gpu = time_trial(config, device="cuda")
    assert calls == [config.headline_batch] * config.headline_repeats
    assert on_gpu["mean_progress"] == time_trial(config)["mean_progress"]
    assert on_gpu["car_steps_per_second"] > 0


def test_gpu_bench_without_a_device_writes_cpu_figures(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from arena import gpu
    from tournaments import bench_gpu

    monkeypatch.setattr(gpu, "available", lambda: False)
    monkeypatch.setattr(gpu, "unavailable_reason", lambda: "no CUDA device: a test's reason")
    out = tmp_path / "gpu.json"
    assert bench_gpu.main([str(out), "--quick"]) == 0
    result = json.loads(out.read_text())
    assert result["cuda_available"] is False and result["cuda_device"] is None
    assert all(result[k] is None for k in bench_gpu.GPU_KEYS)
    assert result["note"] == "no CUDA device: a test's reason: CPU figures only"
    assert all(v > 0 for v in result["cpu_time_trial_car_steps_per_second_by_batch"].values())
    # On the GPU machine a missing device fails the run (its file written all the same).
    assert bench_gpu.main([str(tmp_path / "required.json"), "--quick", "--require-gpu"]) == 1
    assert json.loads((tmp_path / "required.json").read_text())["cuda_available"] is False


def test_a_batch_predicted_past_the_budget_is_skipped_and_said(monkeypatch) -> None:
    """A slow device leaves the figures of its smaller batches: the larger one, predicted past
    the budget by the rate before it, is skipped, and each part is saved as it ends."""
    import dataclasses

    from tournaments import bench_gpu

    config = dataclasses.replace(bench_gpu.GpuBenchConfig.quick(), sizes=(3, 1_000_000),
                                 budget_seconds=1.0)
    saved: list[dict] = []
    result = bench_gpu.run(config, BenchConfig.quick(), bench_gpu.host_runner(),
                           save=lambda r: saved.append(json.loads(json.dumps(r))))
    series = result["gpu_time_trials_by_batch"]
    assert series["1000000"]["cars"] == 1_000_000
    assert series["1000000"]["skipped"].endswith("s predicted, past the budget of 1 s")
    assert set(result["gpu_time_trial_car_steps_per_second_by_batch"]) == {"3"}
    assert saved[0]["gpu_time_trials_by_batch"] is None  # before anything was measured
    assert saved[1]["gpu_time_trials_by_batch"] == series and saved[-1] == result
