#!/usr/bin/env bash
# Time trials on a CUDA device beside the same on its CPU. It takes a few minutes on one
# H100, installs nothing, and writes JSON to $OUT/gpu_bench.json (./gpu_bench.json without
# $OUT).
#
# 1. The device check: tests/arena/test_gpu.py, the GPU's trial against the CPU core's (cars on
#    classic and twisty) beside the kernel's own source run on the host against the core.
# 2. The measurement: python -m tournaments.bench_gpu, the GPU at 10^4 to 10^6 cars and the
#    CPU's compiled trials at 10^4 and 10^5 cars, on racearena bench's sampled cars.
#
# It needs the project's dependencies importable, numba with its CUDA target among them;
# where some are missing, put them on PYTHONPATH first (docs/performance.md, "A GPU").
# QUICK=1 runs both parts at tiny sizes.
set -uo pipefail
cd "$(dirname "$0")/.."
PY="${PYTHON:-}"
if [[ -z "$PY" ]]; then
  if [[ -x .venv/bin/python ]]; then PY=.venv/bin/python; else PY=python3; fi
fi
export PYTHONPATH="$PWD${PYTHONPATH:+:$PYTHONPATH}" PYTHONUNBUFFERED=1
mkdir -p "${OUT:-.}"
DEST="${OUT:-.}/gpu_bench.json"
status=0
echo "gpu_bench: the device check" >&2
"$PY" -m pytest -q -p no:cacheprovider tests/arena/test_gpu.py \
  || { status=1; echo "gpu_bench: the device check FAILED" >&2; }
echo "gpu_bench: measuring -> $DEST" >&2
"$PY" -m tournaments.bench_gpu "$DEST" ${QUICK:+--quick} || status=1
exit "$status"
