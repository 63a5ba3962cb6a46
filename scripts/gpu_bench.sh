#!/usr/bin/env bash
# Time trials on a CUDA device beside the same on its CPU. It takes a few minutes on one
# H100, installs nothing, and writes JSON to $OUT/gpu_bench.json (./gpu_bench.json without
# $OUT), and everything it prints to gpu_bench.log beside it.
#
# 1. The device check: tests/arena/test_gpu.py, the GPU's trial against the CPU core's (cars on
#    classic and twisty) beside the kernel's own source run on the host against the core.
# 2. The measurement: python -m tournaments.bench_gpu, the GPU at 10^4 to 10^6 cars and the
#    CPU's compiled trials at 10^4 and 10^5 cars, on racearena bench's sampled cars. Its JSON
#    is rewritten as each part ends, so a run stopped at its time limit keeps what it measured.
#
# It needs the project's dependencies importable, numba with its CUDA target among them;
# where some are missing (a GPU machine's image may lack shapely, gymnasium and pettingzoo),
# put them on PYTHONPATH first (docs/performance.md, "A GPU"): it stops at once, naming them,
# rather than failing later. QUICK=1 runs both parts at tiny sizes and, for a machine without
# a device, passes without one; otherwise no usable device is a failure. PART_SECONDS (default
# 270) bounds each part.
set -uo pipefail
cd "$(dirname "$0")/.."
PY="${PYTHON:-}"
if [[ -z "$PY" ]]; then
  if [[ -x .venv/bin/python ]]; then PY=.venv/bin/python; else PY=python3; fi
fi
export PYTHONPATH="$PWD${PYTHONPATH:+:$PYTHONPATH}" PYTHONUNBUFFERED=1
mkdir -p "${OUT:-.}"
DEST="${OUT:-.}/gpu_bench.json"
exec > >(tee "${OUT:-.}/gpu_bench.log") 2>&1
QUICK_FLAG=() REQUIRE=(--require-gpu)
if [[ "${QUICK:-0}" == 1 ]]; then QUICK_FLAG=(--quick) REQUIRE=(); fi
LIMIT="${PART_SECONDS:-270}"
"$PY" - <<'PY' || { echo "gpu_bench: missing packages (see above); nothing measured"; exit 2; }
import importlib.metadata as md
import importlib.util
import sys
missing = [m for m in ("numpy", "numba", "scipy", "yaml", "shapely", "gymnasium", "pettingzoo",
                       "PIL", "pytest") if importlib.util.find_spec(m) is None]
if missing:
    print("gpu_bench: not importable here: " + ", ".join(missing), file=sys.stderr)
    sys.exit(1)
def version(name):
    try:
        return md.version(name)
    except md.PackageNotFoundError:
        return None
print(f"gpu_bench: python {sys.version.split()[0]}, numba {version('numba')}, "
      f"numba-cuda {version('numba-cuda')}")
PY
status=0
echo "gpu_bench: the device check"
timeout "$LIMIT" "$PY" -m pytest -q -p no:cacheprovider tests/arena/test_gpu.py \
  || { status=1; echo "gpu_bench: the device check FAILED"; }
echo "gpu_bench: measuring -> $DEST"
timeout "$LIMIT" "$PY" -m tournaments.bench_gpu "$DEST" "${QUICK_FLAG[@]}" "${REQUIRE[@]}" \
  || status=1
exit "$status"
