#!/usr/bin/env bash
# The GPU solvers (gravity = "gpu": gpu, gpu32) checked and timed on a real CUDA GPU, for a
# one-GPU machine with this repository checked out (docs/guide/gpu.md, "Measuring it on a GPU").
#
#   bash benchmarks/gpu_device_check.sh          # from the repository root
#
# (through the project's device tool: command "bash benchmarks/gpu_device_check.sh",
# timeout_s 560; it sets $OUT, whose files come back). Exit status 1 where a phase failed, was
# cut off or found no time left (summary.txt says which), else 0.
#
# Cost: about 8 minutes of the machine (GPU_CHECK_BUDGET_S, default 480 s, bounds the phases
# below together; each is cut off by `timeout` when its share is spent, and what it wrote so
# far stays), plus an install where the environment lacks ringbox. Give the command 560 s.
# The first phase also pays numba's compilation of the kernels (1.5 CPU minutes on the 2-core
# development machine, with an empty cache; numba caches them on disk for the later phases):
# on a fresh machine it is the longest part after N 1e6.
#
# In order, most telling first, each logged to "$OUT" (default ./gpu_check_out):
#   00_env.txt                 the machine: nvidia-smi, numba.cuda's view of the GPU, versions
#   01_pytest.log, .xml        tests/test_gpu_gravity.py with RINGBOX_GPU_TESTS=device (its
#                              checks run on the GPU, not the simulator) and the shared solver
#                              contracts (test_architecture, test_gravity_masses,
#                              test_stress_gravity), which build gpu and gpu32 where a GPU is
#   02_gpu_kernel_timing.*     the acc kernels alone at N 42780 and 1e6, float64 and float32,
#                              with and without the transfers (benchmarks/gpu_kernel_timing.py)
#   03_bench_5052_42780.*      ringbox bench: every method (CPU and GPU) and REBOUND, 3 steps
#   04_bench_1000000.*         the same at N 1e6, 1 timed step (the CPU direct sums skipped,
#                              as bench skips them above DIRECT_MAX_PAIRS)
#   05_bench_200000.*          the same at N 2e5
#   summary.txt                each phase's exit status and seconds
# N 1e6 comes before 2e5: issue 17's goals are at N 42780 (an SEI step under 5 ms) and 1e6
# (under 0.5 s), so a budget that runs out should cut 2e5.

set -u -o pipefail

OUT="${OUT:-./gpu_check_out}"
mkdir -p "$OUT"
OUT="$(cd "$OUT" && pwd)"  # absolute: the phases run from the repository root
cd "$(dirname "${BASH_SOURCE[0]}")/.."

BUDGET_S="${GPU_CHECK_BUDGET_S:-480}"
DEADLINE=$((SECONDS + BUDGET_S))
MIN_PHASE_S=20  # below this a phase could not even load its kernels
SUMMARY="$OUT/summary.txt"
: > "$SUMMARY"
# the real GPU, never numba's simulator (tests/test_gpu_gravity.py sets it itself otherwise)
unset NUMBA_ENABLE_CUDASIM
export RINGBOX_GPU_TESTS=device
PY="$(command -v python || command -v python3)"

# phase NAME CAP_S COMMAND...: COMMAND under min(CAP_S, the budget left), to $OUT/NAME.log
phase() {
    local name=$1 cap=$2
    shift 2
    local left=$((DEADLINE - SECONDS))
    if ((left < 0)); then left=0; fi
    if ((cap > left)); then cap=$left; fi
    if ((cap < MIN_PHASE_S)); then
        echo "$name: skipped, ${left} s of the budget left" | tee -a "$SUMMARY"
        return
    fi
    echo "== $name (at most $cap s): $*"
    local t0=$SECONDS
    # SIGINT first, so that Python unwinds and REBOUND's child goes with the process group
    timeout --signal=INT --kill-after=15 "$cap" "$@" 2>&1 | tee "$OUT/$name.log"
    local rc=${PIPESTATUS[0]}
    local why=""
    if ((rc == 124 || rc == 137)); then why=" (cut off at $cap s)"; fi
    echo "$name: exit $rc$why, $((SECONDS - t0)) s" | tee -a "$SUMMARY"
}

if ! "$PY" -c "import ringbox" 2>/dev/null; then
    echo "ringbox is not importable: pip install -e '.[test,bench]'"
    # no network fails fast here (no retries), and the run goes on with what is installed
    "$PY" -m pip install -q --retries 0 --timeout 10 -e '.[test,bench]' \
        || "$PY" -m pip install -q --no-deps --no-build-isolation -e . \
        || echo "pip install failed (no network?): continuing with PYTHONPATH=src"
    "$PY" -c "import ringbox" 2>/dev/null || export PYTHONPATH="$PWD/src${PYTHONPATH:+:$PYTHONPATH}"
fi

{
    date -u
    echo "budget: $BUDGET_S s; commit: $(git rev-parse HEAD 2>/dev/null || echo 'no git here')"
    nvidia-smi || echo "nvidia-smi: not found or failed"
    "$PY" -c "from numba import cuda; print(cuda.is_available(), cuda.detect())" \
        || echo "numba.cuda: no GPU found"
    # the kernels compile through NVVM (a CUDA toolkit): without it no gpu row can run
    "$PY" -c "from numba.cuda.cudadrv import nvvm; print('NVVM found:', nvvm.is_available())" \
        || echo "NVVM: could not ask"
    "$PY" -c "import sys, numpy, numba; print(sys.version); print('numpy', numpy.__version__, 'numba', numba.__version__)"
    "$PY" -c "import rebound; print('rebound', rebound.__version__)" \
        || echo "rebound: not installed (the REBOUND column is skipped)"
    nproc
} 2>&1 | tee "$OUT/00_env.txt"

phase 01_pytest 200 "$PY" -m pytest -q -rs -p no:cacheprovider --junitxml="$OUT/01_pytest.xml" \
    tests/test_gpu_gravity.py tests/test_architecture.py tests/test_gravity_masses.py \
    tests/test_stress_gravity.py
phase 02_gpu_kernel_timing 60 "$PY" benchmarks/gpu_kernel_timing.py --n 42780,1000000 \
    --repeats 5 --json "$OUT/02_gpu_kernel_timing.json"
phase 03_bench_5052_42780 120 "$PY" -m ringbox bench --quick --n 5052,42780 --steps 3 \
    --json "$OUT/03_bench_5052_42780.json"
# what is left but a minute, which 2e5 keeps
phase 04_bench_1000000 $((DEADLINE - SECONDS - 60)) "$PY" -m ringbox bench --quick \
    --n 1000000 --steps 1 --json "$OUT/04_bench_1000000.json"
phase 05_bench_200000 120 "$PY" -m ringbox bench --quick --n 200000 --steps 1 \
    --json "$OUT/05_bench_200000.json"

# the numbers that matter, at the end of the output (which may be all that is read of it)
echo
echo "== summary ($OUT)"
cat "$SUMMARY"
grep -h -A8 "^acc only" "$OUT/02_gpu_kernel_timing.log" 2>/dev/null
grep -h "^gpu_kernel_timing" "$OUT/02_gpu_kernel_timing.log" 2>/dev/null
for f in "$OUT"/0[345]_bench_*.log; do
    [ -e "$f" ] || continue
    grep -h -E "^ *[0-9]+ .* (ringbox|rebound) |^Note:" "$f"
done
tail -n 3 "$OUT/01_pytest.log" 2>/dev/null
# failed: a phase that exited nonzero, was cut off or had no time left (summary.txt says which)
! grep -q -E ": exit [1-9]|: skipped" "$SUMMARY"
