"""Accuracy of the fast options: float32 direct gravity and the tree, against float64 direct
gravity and against REBOUND, under SEI.

    python validation/accuracy.py [--rebound]  # runs (resumable), forces, the report
    python validation/accuracy.py --report     # only rebuild docs/validation/accuracy.md

RingConfig.gravity_precision = "float32" (kernels.gravity.gravity_direct_acc32) rounds the
positions to float32 and sums each row in float32; gravity = "tree" (kernels.tree) is the
Barnes-Hut tree at its default opening angle. Issue 5 asks for float64 "unless a study shows
the lower precision changes nothing measurable", for the tree's effect on vx_rms of a Table 1
run, and for speed "at matched accuracy" with REBOUND. Two measurements:

1. The force: the relative error |a - a64| / |a64| per particle (median, 99th percentile,
   largest) of float32 and of the tree against the float64 direct kernel, on a random state
   (Table 1's tau 0.4 start, N 1600), a uniform N 5052 state, and a wake state (the end of this
   study's own tau 1.2 float64 run).
2. Whole runs, one per method and seed, same everything else:
   - Table 1 tau 0.4 (N 1600, 68.3 r_h, epsilon 0.5, r_h/2r_p 0.82), 20 orbits, seeds 1-3;
   - Table 3's first row (N 2460, 60 x 60 r_h, tau 1.2, epsilon 0.4, r_h/2r_p 0.675),
     10 orbits, seeds 1-4.
   For each: vx_rms (mean after the MSER relaxation time, as Table 1; from 3 orbits at
   tau 1.2, as Table 3), its fluctuation, the deepest overlap and the mean of the per-sample
   deepest overlap after one orbit. The runs are chaotic, so two methods' runs from one start
   separate within an orbit or so: "nothing measurable" means the difference of the seed
   means is within its standard error from the seed-to-seed spreads.

The runs go through ringbox.tools.sweep into runs/accuracy/ (skipped when finished). ``--rebound``
adds, for seed 1 of each case, REBOUND from the very same initial state
(benchmarks/rebound_sheet.py: SEI, tree gravity, tree collisions, the same step), summarised
alike (its overlaps are found at the samples only): the accuracy that ringbox's speed is
compared at.
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from ringbox.analysis import equilibrium
from ringbox.core import units
from ringbox.core.box import ShearingBox
from ringbox.core.config import RingConfig
from ringbox.core.initial import initial_conditions
from ringbox.core.kernels.gravity import gravity_direct_acc, gravity_direct_acc32
from ringbox.core.kernels.tree import gravity_tree
from ringbox.core.runfile import open_run
from ringbox.core.simulation import Simulation
from ringbox.core.units import T_ORBIT
from ringbox.tools.sweep import Task, sweep, wall_seconds

ROOT = Path(__file__).resolve().parent.parent
OUT = ROOT / "runs" / "accuracy"
DOCS = ROOT / "docs" / "validation"
COMMON = dict(integrator="sei", snapshot_every=1.0, checkpoint_every=0.5)
CASES = {
    "table1_tau0.4": (dict(n=1600, lx=68.3, ly=68.3, epsilon=0.5, rh_ratio=0.82, orbits=20.0),
                      (1, 2, 3), None),
    "table3_n2460": (dict(n=2460, lx=60.0, ly=60.0, epsilon=0.4, rh_ratio=0.675, orbits=10.0),
                     (1, 2, 3, 4), 3.0),
}
METHODS = {"float64": dict(gravity="direct", gravity_precision="float64"),
           "float32": dict(gravity="direct", gravity_precision="float32"),
           "tree": dict(gravity="tree")}
REFERENCE = "float64"


def tasks() -> list[Task]:
    out = []
    for case, (inputs, seeds, _t_min) in CASES.items():
        for seed in seeds:
            for method, how in METHODS.items():
                name = f"{case}_seed{seed}_{method}"
                out.append(Task(name, OUT / f"{name}.h5",
                                dict(COMMON, **inputs, **how, seed=seed)))
    return out


def rebound_path(case: str) -> Path:
    return OUT / f"{case}_seed1_rebound.json"


def run_rebound(case: str) -> None:
    """REBOUND from seed 1's initial state of ``case`` (skipped when its JSON exists)."""
    out = rebound_path(case)
    if out.exists():
        return
    inputs = CASES[case][0]
    cfg = RingConfig(**dict(COMMON, **inputs, seed=1))
    pos, vel, _, _ = initial_conditions(cfg)
    OUT.mkdir(parents=True, exist_ok=True)
    start = OUT / f"{case}_seed1_start.npz"
    np.savez(start, pos=pos, vel=vel)
    cmd = [sys.executable, str(ROOT / "benchmarks" / "rebound_sheet.py"), "--n", str(cfg.n),
           "--lx", str(cfg.lx), "--ly", str(cfg.ly), "--epsilon", str(cfg.epsilon),
           "--rh-ratio", str(cfg.rh_ratio), "--dt", str(cfg.dt_sei / T_ORBIT),
           "--orbits", str(cfg.orbits), "--initial", str(start)]
    line = subprocess.run(cmd, check=True, capture_output=True, text=True).stdout
    tmp = out.with_suffix(".tmp")
    tmp.write_text(line)
    tmp.replace(out)


def summarise_rebound(case: str, t_min_orbits: float | None) -> dict | None:
    path = rebound_path(case)
    if not path.exists():
        return None
    d = json.loads(path.read_text().strip().splitlines()[-1])
    t = np.asarray(d["samples"]["t"]) * T_ORBIT
    ex = equilibrium(t, np.asarray(d["samples"]["vx_rms"]),
                     t_min=None if t_min_orbits is None else t_min_orbits * T_ORBIT)
    return {"run": path.name, "seed": 1, "method": f"REBOUND {d['version']} (tree)",
            "orbits": float(d["orbits"]), "t_min_orbits": float(ex.t_min / T_ORBIT),
            "vx_rms": float(ex.mean), "vx_fluct": float(ex.fluct), "vx_err": float(ex.err),
            "max_overlap": float(d["max_overlap"]), "mean_max_overlap": None,
            "wall_s": float(d["wall_s"]), "s_per_orbit": float(d["s_per_orbit"])}


def summarise(task: Task, t_min_orbits: float | None) -> dict:
    ts = open_run(task.path).timeseries
    t_min = None if t_min_orbits is None else t_min_orbits * T_ORBIT
    ex = equilibrium(ts.t, ts.vx_rms, t_min=t_min)
    after = ts.t > T_ORBIT
    wall = wall_seconds(task.path)
    return {"run": task.name, "seed": task.inputs["seed"],
            "method": task.name.rsplit("_", 1)[1],
            "orbits": float(ts.t[-1] / T_ORBIT), "t_min_orbits": float(ex.t_min / T_ORBIT),
            "vx_rms": float(ex.mean), "vx_fluct": float(ex.fluct), "vx_err": float(ex.err),
            "max_overlap": float(ts.max_overlap.max()),
            "mean_max_overlap": float(ts.max_overlap[after].mean()),
            "wall_s": wall, "s_per_orbit": None if wall is None else wall / (ts.t[-1] / T_ORBIT)}


def _errors(a, ref) -> dict:
    e = np.linalg.norm(a - ref, axis=1) / np.linalg.norm(ref, axis=1)
    return {"median": float(np.median(e)), "p99": float(np.percentile(e, 99)),
            "max": float(e.max())}


def force_errors() -> list[dict]:
    gm = units.G * units.MASS
    states = []
    cfg = RingConfig(**CASES["table1_tau0.4"][0], seed=1)
    states.append(("random start, Table 1 tau 0.4", Simulation(cfg).pos, cfg.lx, cfg.ly, 0.0))
    rng = np.random.default_rng(5)
    lx = ly = 85.0
    pos = np.column_stack([rng.uniform(-lx / 2, lx / 2, 5052), rng.uniform(-ly / 2, ly / 2, 5052),
                           rng.normal(0.0, 1.0, 5052)])
    states.append(("uniform random, N 5052, 85 x 85", pos, lx, ly, 0.0))
    wake = OUT / "table3_n2460_seed1_float64.h5"
    if wake.exists():
        run = open_run(wake)
        snap = run.snapshot(run.n_snapshots - 1)
        c = run.config
        states.append((f"wake, end of table3_n2460 seed 1 (t = {snap.t / T_ORBIT:.0f} orbits)",
                       snap.pos, float(c["lx"]), float(c["ly"]), float(snap.t)))
    rows = []
    for label, pos, lx, ly, t in states:
        pos = np.ascontiguousarray(pos, dtype=np.float64)
        offset = ShearingBox(lx, ly).offset(t)
        a64, a32 = np.empty_like(pos), np.empty_like(pos)
        gravity_direct_acc(pos, lx, ly, offset, gm, a64)
        gravity_direct_acc32(pos, lx, ly, offset, gm, a32)
        at, jt = np.empty_like(pos), np.empty_like(pos)
        gravity_tree(pos, np.zeros_like(pos), lx, ly, offset, gm, at, jt,
                     RingConfig().tree_theta)
        rows.append({"state": label, "n": len(pos), "float32": _errors(a32, a64),
                     "tree": _errors(at, a64),
                     "speedup": _speedup(pos, lx, ly, offset, gm)})
    return rows


def _speedup(pos, lx, ly, offset, gm, repeats=9) -> float:
    """Median time of the float64 kernel over that of the float32 one, interleaved."""
    out = np.empty_like(pos)
    times = {0: [], 1: []}
    for _ in range(repeats):
        for k, kernel in enumerate((gravity_direct_acc, gravity_direct_acc32)):
            t0 = time.perf_counter()
            kernel(pos, lx, ly, offset, gm, out)
            times[k].append(time.perf_counter() - t0)
    return float(np.median(times[0]) / np.median(times[1]))


def _spread(values) -> float:
    return float(np.std(values, ddof=1)) if len(values) > 1 else float("nan")


def report(forces: list[dict]) -> str:
    all_tasks = {t.name: t for t in tasks()}
    lines = ["# Accuracy of float32 direct gravity and of the tree, against float64 and REBOUND "
             "(validation/accuracy.py)", "",
             "Integrator SEI (dt = t_K / 1000) throughout. float32: `gravity_precision = "
             "\"float32\"` with direct gravity; tree: `gravity = \"tree\"`, theta 0.5. "
             "Command: `python validation/accuracy.py --rebound`; runs in runs/accuracy/. "
             "REBOUND rows: the same initial state as seed 1, SEI at the same step, tree "
             "gravity and collisions (benchmarks/rebound_sheet.py); its overlaps are found at "
             "the samples only (every 16 steps), ringbox's at every step. s/orbit: wall "
             "seconds on this shared machine, one thread each, under different loads: not a "
             "benchmark (that is `ringbox bench`).", "",
             "## Force error against the float64 direct kernel", "",
             "| state | N | float32: median | 99th pct | largest | tree theta 0.5: median | "
             "99th pct | largest | float64 time / float32 time |", "|" + "---|" * 9]
    for r in forces:
        f, t = r["float32"], r["tree"]
        lines.append(f"| {r['state']} | {r['n']} | {f['median']:.2g} | {f['p99']:.2g} | "
                     f"{f['max']:.2g} | {t['median']:.2g} | {t['p99']:.2g} | {t['max']:.2g} | "
                     f"{r['speedup']:.2f} |")
    lines += ["", "The speed ratio is of the direct kernel alone, float64 over float32, single "
              "evaluations timed interleaved (median of 9) on this machine as it was loaded.",
              "", "## Whole runs", ""]
    summary_rows = []
    for case, (_inputs, seeds, t_min) in CASES.items():
        start = "MSER relaxation time" if t_min is None else f"from {t_min:g} orbits"
        lines += [f"### {case} (averages: {start})", "",
                  "| seed | method | orbits | vx_rms | fluct | err | from [orbits] | "
                  "deepest overlap | mean deepest after 1 orbit | s/orbit |",
                  "|" + "---|" * 10]
        by = {}
        for method in METHODS:
            for seed in seeds:
                task = all_tasks[f"{case}_seed{seed}_{method}"]
                if not task.path.exists():
                    continue
                s = summarise(task, t_min)
                by[(seed, method)] = s
                summary_rows.append(dict(s, case=case))
                spo = "—" if s["s_per_orbit"] is None else f"{s['s_per_orbit']:.3g}"
                lines.append(f"| {seed} | {method} | {s['orbits']:.1f} | {s['vx_rms']:.3f} | "
                             f"{s['vx_fluct']:.3f} | {s['vx_err']:.3f} | "
                             f"{s['t_min_orbits']:.2f} | {s['max_overlap']:.3f} | "
                             f"{s['mean_max_overlap']:.4f} | {spo} |")
        rb = summarise_rebound(case, t_min)
        if rb is not None:
            summary_rows.append(dict(rb, case=case))
            lines.append(f"| 1 | {rb['method']} | {rb['orbits']:.1f} | {rb['vx_rms']:.3f} | "
                         f"{rb['vx_fluct']:.3f} | {rb['vx_err']:.3f} | "
                         f"{rb['t_min_orbits']:.2f} | {rb['max_overlap']:.3f} (samples) | — | "
                         f"{rb['s_per_orbit']:.3g} |")
        lines.append("")
        ref = [by[(s, REFERENCE)] for s in seeds if (s, REFERENCE) in by]
        if not ref:
            continue
        v_ref = [r["vx_rms"] for r in ref]
        lines.append(f"- {REFERENCE}: vx_rms over the seeds {np.mean(v_ref):.3f} (seed-to-seed "
                     f"std {_spread(v_ref):.3f}, mean fluctuation "
                     f"{np.mean([r['vx_fluct'] for r in ref]):.3f}); mean deepest overlap "
                     f"{np.mean([r['mean_max_overlap'] for r in ref]):.4f}.")
        for method in METHODS:
            if method == REFERENCE:
                continue
            got = [by[(s, method)] for s in seeds if (s, method) in by]
            if not got:
                continue
            v = [r["vx_rms"] for r in got]
            se = math.sqrt(_spread(v_ref) ** 2 / len(v_ref) + _spread(v) ** 2 / len(v))
            lines.append(f"- {method}: vx_rms {np.mean(v):.3f} (std {_spread(v):.3f}): "
                         f"{method} - {REFERENCE} = {np.mean(v) - np.mean(v_ref):+.3f} +- "
                         f"{se:.3f} (standard error from the two spreads, {len(got)} and "
                         f"{len(ref)} seeds); mean deepest overlap "
                         f"{np.mean([r['mean_max_overlap'] for r in got]):.4f}.")
        lines.append("")
    text = "\n".join(lines) + "\n"
    DOCS.mkdir(parents=True, exist_ok=True)
    (DOCS / "accuracy.md").write_text(text)
    (DOCS / "accuracy.json").write_text(json.dumps({"forces": forces, "runs": summary_rows},
                                                   indent=2) + "\n")
    return text


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--report", action="store_true", help="run nothing; rebuild the report")
    ap.add_argument("--workers", type=int, default=None)
    ap.add_argument("--rebound", action="store_true",
                    help="also REBOUND from seed 1's start of each case")
    args = ap.parse_args()
    if not args.report:
        sweep(tasks(), n_workers=args.workers)
        if args.rebound:
            for case in CASES:
                run_rebound(case)
    print(report(force_errors()))


if __name__ == "__main__":
    main()
