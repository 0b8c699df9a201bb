"""Does summing the tree's interaction lists in float32 (``tree32``) change a run? (issue 18)

    python validation/tree32.py                 # the runs (resumable), then the report
    python validation/tree32.py --report        # only the report
    python validation/tree32.py --workers 1     # one run at a time (default: one per core)

Whole runs with the tree at theta 0.5 under SEI, float64 lists (``gravity_precision =
"float64"``) against float32 lists (``"float32"``), the same seeds, everything else as
docs/validation/accuracy.md's Table 1 case: N 1600 in 68.3 x 68.3 r_h (tau 0.4), epsilon
0.5, r_h/2r_p 0.82, 20 t_K, seeds 1-6. For each run: vx_rms after the MSER relaxation time
(analysis.equilibrium, as Table 1), its error of the mean and fluctuation, and the deepest
overlap. The runs are chaotic, so the two precisions' runs from one start part within an
orbit: "nothing measurable" means the difference of the seed means lies within its standard
error from the seed-to-seed spreads. Results: docs/validation/tree32.json and tree32.md.

Expected cost: 12 runs of about 5 minutes on a free core (ringbox.tools.sweep, one worker per
core).
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np

from ringbox import open_run
from ringbox.analysis import equilibrium
from ringbox.core.units import T_ORBIT
from ringbox.tools.sweep import Task, sweep, wall_seconds

ROOT = Path(__file__).resolve().parent.parent
OUT = ROOT / "runs" / "tree32"
DOCS = ROOT / "docs" / "validation"
CASE = dict(n=1600, lx=68.3, ly=68.3, epsilon=0.5, rh_ratio=0.82, orbits=20.0,
            integrator="sei", gravity="tree", snapshot_every=1.0, checkpoint_every=0.5)
SEEDS = (1, 2, 3, 4, 5, 6)
PRECISIONS = ("float64", "float32")


def tasks() -> list[Task]:
    return [Task(f"seed{s}_{p}", OUT / f"seed{s}_{p}.h5",
                 dict(CASE, gravity_precision=p, seed=s))
            for s in SEEDS for p in PRECISIONS]


def summarise(task: Task) -> dict:
    ts = open_run(task.path).timeseries
    ex = equilibrium(ts.t, ts.vx_rms)
    wall = wall_seconds(task.path)
    return {"run": task.name, "seed": task.inputs["seed"],
            "precision": task.inputs["gravity_precision"],
            "orbits": float(ts.t[-1] / T_ORBIT), "t_min_orbits": float(ex.t_min / T_ORBIT),
            "vx_rms": float(ex.mean), "vx_err": float(ex.err), "vx_fluct": float(ex.fluct),
            "max_overlap": float(ts.max_overlap.max()),
            "s_per_orbit": None if wall is None else wall / (ts.t[-1] / T_ORBIT)}


def report() -> str:
    rows = [r for r in (summarise(t) for t in tasks() if t.path.exists())
            if r["orbits"] >= CASE["orbits"] * (1 - 1e-9)]  # finished runs only
    by = {p: [r for r in rows if r["precision"] == p] for p in PRECISIONS}
    lines = ["# Float32 tree lists (`tree32`) in whole runs (validation/tree32.py)", "",
             "Table 1's tau 0.4 case (N 1600, 68.3 x 68.3 r_h, epsilon 0.5, r_h/2r_p 0.82), "
             "SEI at t_K/1000 with 4 collision checks, the tree at theta 0.5, 20 t_K, seeds "
             f"{', '.join(map(str, SEEDS))}; vx_rms after MSER's relaxation time.", "",
             "| run | precision | vx_rms | err (autocorr.) | fluctuation | from (t_K) | "
             "deepest overlap | s/orbit |", "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        cost = "" if r["s_per_orbit"] is None else f"{r['s_per_orbit']:.1f}"
        lines.append(f"| {r['run']} | {r['precision']} | {r['vx_rms']:.3f} | "
                     f"{r['vx_err']:.3f} | {r['vx_fluct']:.3f} | {r['t_min_orbits']:.2f} | "
                     f"{r['max_overlap']:.3f} | {cost} |")
    means = {p: [r["vx_rms"] for r in by[p]] for p in PRECISIONS}
    result = {"rows": rows}
    if all(len(v) >= 2 for v in means.values()):
        m = {p: float(np.mean(v)) for p, v in means.items()}
        se = {p: float(np.std(v, ddof=1) / math.sqrt(len(v))) for p, v in means.items()}
        diff, err = m["float32"] - m["float64"], math.hypot(se["float32"], se["float64"])
        result.update(means=m, errors=se, difference=diff, difference_err=err)
        lines += ["", f"Seed means: float64 {m['float64']:.3f} ± {se['float64']:.3f}, float32 "
                  f"{m['float32']:.3f} ± {se['float32']:.3f} (standard errors from the seed "
                  f"spreads); float32 - float64 = {diff:+.3f} ± {err:.3f} "
                  f"({'within' if abs(diff) <= 2 * err else 'OUTSIDE'} 2 standard errors)."]
    (DOCS / "tree32.json").write_text(json.dumps(result, indent=1) + "\n")
    text = "\n".join(lines) + "\n"
    (DOCS / "tree32.md").write_text(text)
    return text


def main(argv) -> None:
    if "--report" not in argv:
        OUT.mkdir(parents=True, exist_ok=True)
        workers = int(argv[argv.index("--workers") + 1]) if "--workers" in argv else None
        sweep(tasks(), n_workers=workers, progress="tree32")
    print(report())


if __name__ == "__main__":
    main(sys.argv[1:])
