#!/usr/bin/env bash
# Time-trial throughput for a GPU machine: installs nothing, takes minutes,
# writes JSON to $OUT/gpu_bench.json (or ./gpu_bench.json without $OUT).
#
# The batched core (arena/) is numpy and numba on the CPU and has no torch/CUDA path yet, so
# there is nothing to run on the GPU: the script says so, records whether torch sees a CUDA
# device, and measures the CPU time-trial series (racearena bench's batches, tiled from sampled
# trials: the compiled driver programs, and the step loop beside them) at 10^3 to 10^5 cars,
# with numba on its default threads and on one, so a GPU figure has its CPU baseline on the
# same machine once the core has a GPU path.
set -euo pipefail
cd "$(dirname "$0")/.."
PY="${PYTHON:-}"
if [[ -z "$PY" ]]; then
  if [[ -x .venv/bin/python ]]; then PY=.venv/bin/python; else PY=python3; fi
fi
mkdir -p "${OUT:-.}"
DEST="${OUT:-.}/gpu_bench.json"
echo "gpu_bench: the batched core runs on the CPU (numpy, numba); it has no torch/CUDA path" \
  "yet, so there are no GPU figures." >&2
echo "gpu_bench: measuring the CPU time-trial series instead -> $DEST" >&2
"$PY" - "$DEST" <<'PY'
import json
import sys
import time

import torch

import tracks
from tournaments.bench import BenchConfig, batch_series, machine_info, numba_threads, sample_trials

started = time.perf_counter()
config = BenchConfig()
sample = sample_trials([tracks.load("classic")], 100, 3, config, "paper")
sizes = (1_000, 10_000, 100_000)
series = batch_series(sample, sizes, config)
with numba_threads(1):
    series_1 = batch_series(sample, sizes, config)
result = {
    "note": "the batched core runs on the CPU (numpy, numba) and has no torch/CUDA path yet: "
    "CPU figures only",
    "cuda_available": torch.cuda.is_available(),
    "cuda_device": torch.cuda.get_device_name(0) if torch.cuda.is_available() else None,
    "machine": machine_info(),
    "cpu_time_trial_car_steps_per_second_by_batch": {
        k: v["car_steps_per_second"] for k, v in series.items()
    },
    "cpu_time_trials_by_batch": series,
    "cpu_time_trial_step_loop_car_steps_per_second_by_batch": {
        k: v["step_loop_car_steps_per_second"] for k, v in series.items()
    },
    "cpu_time_trial_car_steps_per_second_by_batch_1_thread": {
        k: v["car_steps_per_second"] for k, v in series_1.items()
    },
    "gpu_time_trial_car_steps_per_second_by_batch": None,
    "seconds": time.perf_counter() - started,
}
with open(sys.argv[1], "w", encoding="utf-8") as f:
    json.dump(result, f, indent=2)
    f.write("\n")
one = result["cpu_time_trial_car_steps_per_second_by_batch_1_thread"]
for k, v in result["cpu_time_trial_car_steps_per_second_by_batch"].items():
    print(f"cpu, {k:>7} cars: {v / 1e3:9.1f} k car-steps/s ({one[k] / 1e3:.1f} k on 1 numba thread)")
print(f"wrote {sys.argv[1]} in {result['seconds']:.0f} s")
PY
