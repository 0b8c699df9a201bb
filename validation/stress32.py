"""The direct32 solver's pair virial W in float32 against the float64 sum (issue 18, item 3).

    NUMBA_NUM_THREADS=2 python validation/stress32.py [RUN.h5 ...]

``stress_direct32`` (kernels/stress.py) against ``stress_direct`` on the wake states of runs
(default: the carried Table 3 runs at N 2460, 5054 and 21290, docs/carried/): for each run's
last SNAPSHOTS snapshots, W = [W_xx, W_xy, W_yy] both ways, equal masses and random unequal
ones (0.5-2); the error of each component relative to the largest |W| component (what the
viscosity's pressure tensor carries) and to the component itself (W_xy can be a small part of
W: at N 2460 about 1%); and the cost of one evaluation both ways, medians of REPEATS
interleaved calls on the last snapshot. Results: docs/validation/stress32.json, printed as
markdown rows for docs/validation/gravity_stress.md.

Expected cost: under a minute.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numba
import numpy as np

from ringbox import open_run
from ringbox.core import units
from ringbox.core.box import ShearingBox
from ringbox.core.kernels.stress import stress_direct, stress_direct32

ROOT = Path(__file__).resolve().parent.parent
CARRIED = ROOT / "docs" / "carried" / "reproduction" / "table3-fastest"
RUNS = [CARRIED / f"{name}.h5" for name in ("n2460", "n5054", "n21290")]
OUT = ROOT / "docs" / "validation" / "stress32.json"
SNAPSHOTS = 3
REPEATS = 5


def compare(path: Path) -> dict:
    run = open_run(path)
    cfg = run.config
    box = ShearingBox(cfg["lx"], cfg["ly"])
    worst_of_max, worst_own = np.zeros(3), np.zeros(3)
    for k in range(-min(SNAPSHOTS, run.n_snapshots), 0):
        snap = run.snapshot(k)
        args = box.kernel_args(snap.t)
        masses = np.random.default_rng(1).uniform(0.5, 2.0, len(snap.pos))
        for gm2, m in ((units.G * units.MASS**2, None), (units.G, masses)):
            w64 = stress_direct(snap.pos, *args, gm2, m)
            w32 = stress_direct32(snap.pos, *args, gm2, m)
            err = np.abs(w32 - w64)
            worst_of_max = np.maximum(worst_of_max, err / np.max(np.abs(w64)))
            worst_own = np.maximum(worst_own, err / np.abs(w64))
    times = {"float64": [], "float32": []}
    for _ in range(REPEATS):
        for name, f in (("float64", stress_direct), ("float32", stress_direct32)):
            t0 = time.perf_counter()
            f(snap.pos, *args, units.G * units.MASS**2)
            times[name].append(time.perf_counter() - t0)
    t64, t32 = (float(np.median(times[k])) for k in ("float64", "float32"))
    return {"run": str(path.relative_to(ROOT)) if path.is_relative_to(ROOT) else str(path),
            "n": len(snap.pos), "snapshots": min(SNAPSHOTS, run.n_snapshots),
            "w_last": [float(x) for x in w64],
            "error_of_max_component": [float(x) for x in worst_of_max],
            "error_of_own_component": [float(x) for x in worst_own],
            "seconds_float64": t64, "seconds_float32": t32, "speedup": t64 / t32,
            "threads": numba.get_num_threads()}


def main(argv) -> None:
    paths = [Path(a).resolve() for a in argv] or RUNS
    rows = [compare(p) for p in paths if p.exists()]
    print("| N | snapshots | largest error / max abs W (xx, xy, yy) | largest error / own "
          "component | float64 ms | float32 ms | speed-up |")
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        fmt = ", ".join(f"{x:.1g}" for x in r["error_of_max_component"])
        own = ", ".join(f"{x:.1g}" for x in r["error_of_own_component"])
        print(f"| {r['n']} | {r['snapshots']} | {fmt} | {own} | "
              f"{1e3 * r['seconds_float64']:.1f} | {1e3 * r['seconds_float32']:.1f} | "
              f"{r['speedup']:.2f} |")
    OUT.write_text(json.dumps(rows, indent=2) + "\n")


if __name__ == "__main__":
    main(sys.argv[1:])
