"""Table 1, tau = 0.4, with integrator="sei" against the Hermite run and the paper.

    NUMBA_NUM_THREADS=1 python validation/sei_table1.py [--k 1000,2000] [--hermite PATH ...]
    python validation/sei_table1.py --report       # only rebuild docs/validation/sei_table1.md

The physics of validation/table1.py's row (N = 1600, 68.3 r_h box, epsilon 0.5, rh_ratio 0.82,
seed 1, 20 orbits), with SEI at dt_sei = t_K / k for each k, into runs/sei_table1/ (finished
runs are read back). Every run, SEI or Hermite, is summarised the same way: vx_rms and vz_rms
by ``ringbox.analysis.equilibrium`` (mean after the MSER relaxation time, fluctuation,
statistical error from the autocorrelation time), steps per orbit, the deepest overlap and the
wall time (the .wall file next to the run, when there is one). ``--rebound`` adds REBOUND runs
of benchmarks/rebound_sheet.py (its JSON line), summarised the same way.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from ringbox.analysis import equilibrium
from ringbox.core.config import RingConfig
from ringbox.core.runfile import open_run
from ringbox.core.simulation import Simulation
from ringbox.core.units import T_ORBIT
from ringbox.paper.reference import table

ROOT = Path(__file__).resolve().parent.parent
PARAMS = dict(n=1600, lx=68.3, ly=68.3, epsilon=0.5, rh_ratio=0.82, orbits=20.0,
              snapshot_every=1.0, checkpoint_every=0.5, integrator="sei")
HERMITE = [Path("/work/main/runs/validation/table1/tau0.4.h5"),
           Path("/work/main/runs/validation/table1/tau0.4_halved.h5")]


NOTES = """vx_rms, vz_rms: mean after the MSER relaxation time of vx, fluctuation (the paper's
error bar) and statistical error of the mean. Overlaps: deepest, fraction of 2 r_p, at every
step (REBOUND: at the samples, every 16 steps; it has no overlap removal). Wall seconds were
measured on a shared 2-core machine under different loads (one numba thread, REBOUND's one
thread): compare costs with benchmarks/bench_sei.py and bench_scaling.py (CPU seconds)."""


def run_path(outdir: Path, k: int | None, seed: int) -> Path:
    """k: SEI's steps per orbit; None: Hermite with its default step control."""
    name = f"tau0.4_sei_k{k}" if k else "tau0.4_hermite"
    return outdir / f"{name}{'' if seed == 1 else f'_seed{seed}'}.h5"


def run_one(k: int | None, seed: int, outdir: Path) -> Path:
    path = run_path(outdir, k, seed)
    if path.exists() and path.with_suffix(".wall").exists():
        return path
    cfg = RingConfig(**PARAMS, seed=seed, dt_sei=T_ORBIT / (k or 1000))
    if k is None:
        cfg = cfg.replace(integrator="hermite")
    t0 = time.perf_counter()
    Simulation(cfg).run(output=path, force=True)
    path.with_suffix(".wall").write_text(f"{time.perf_counter() - t0:.1f}\n")
    return path


def summarise(path: Path) -> dict:
    run = open_run(path)
    ts = run.timeseries
    cfg = run.config
    orbits = ts.t[-1] / T_ORBIT
    ex = equilibrium(ts.t, ts.vx_rms)
    ez = equilibrium(ts.t, ts.vz_rms, t_min=ex.t_min)
    wall = path.with_suffix(".wall")
    return {"run": str(path), "integrator": cfg["integrator"], "seed": cfg["seed"],
            "step": (f"dt_sei = t_K/{round(T_ORBIT / cfg['dt_sei'])}"
                     if cfg["integrator"] == "sei" else
                     f"alpha {cfg['alpha']}, eta_coll {cfg['eta_coll']}, dt_max {cfg['dt_max']}"),
            "orbits": float(orbits), "t_min_orbits": ex.t_min / T_ORBIT,
            "vx_rms": ex.mean, "vx_fluct": ex.fluct, "vx_err": ex.err,
            "vz_rms": ez.mean, "vz_fluct": ez.fluct,
            "steps_per_orbit": float(ts.n_steps[-1] / (ts.t[-1] / T_ORBIT)),
            "max_overlap": float(ts.max_overlap.max()),
            "max_overlap_after_1": float(ts.max_overlap[ts.t > T_ORBIT].max()),
            "wall_s": float(wall.read_text()) if wall.exists() else None}


def summarise_rebound(path: Path) -> dict:
    """A benchmarks/rebound_sheet.py JSON line (same start, same physics), summarised alike;
    its overlaps are sampled, not taken at every step."""
    d = json.loads(path.read_text().strip().splitlines()[-1])
    s = d["samples"]
    t = np.asarray(s["t"]) * T_ORBIT
    ex = equilibrium(t, np.asarray(s["vx_rms"]))
    ez = equilibrium(t, np.asarray(s["vz_rms"]), t_min=ex.t_min)
    return {"run": str(path), "integrator": f"REBOUND {d['version']} sei, tree", "seed": 1,
            "step": f"dt = t_K/{round(1 / d['dt_orbits'])}", "orbits": d["orbits"],
            "t_min_orbits": ex.t_min / T_ORBIT, "vx_rms": ex.mean, "vx_fluct": ex.fluct,
            "vx_err": ex.err, "vz_rms": ez.mean, "vz_fluct": ez.fluct,
            "steps_per_orbit": d["steps"] / d["orbits"],
            "max_overlap": d["max_overlap"], "max_overlap_after_1": None,
            "wall_s": d["wall_s"], "cpu_s": d["cpu_s"]}


def report(paths, rebound=()) -> list[dict]:
    paper = next(r for r in table("table1_vs_tau") if r["tau"] == 0.4)
    rows = [summarise(p) for p in paths if p.exists()]
    rows += [summarise_rebound(p) for p in rebound if p.exists()]
    head = ("| integrator | seed | step | orbits | vx_rms | fluct | err | from [orbits] | "
            "vz_rms | steps/orbit | max overlap | after 1 orbit | wall s |")
    lines = ["# Table 1, tau 0.4: SEI against Hermite (validation/sei_table1.py)", "",
             f"Paper: vx_rms = {paper['vx_rms']} +- {paper['vx_err']}.", "", NOTES, "", head,
             "|" + "---|" * (head.count("|") - 1)]
    for r in rows:
        wall = f"{r['wall_s']:.0f}" if r["wall_s"] is not None else "-"
        after = r["max_overlap_after_1"]
        after = f"{after:.3f}" if after is not None else "-"
        lines.append(f"| {r['integrator']} | {r['seed']} | {r['step']} | {r['orbits']:.1f} | "
                     f"{r['vx_rms']:.3f} | "
                     f"{r['vx_fluct']:.3f} | {r['vx_err']:.3f} | {r['t_min_orbits']:.2f} | "
                     f"{r['vz_rms']:.3f} | {r['steps_per_orbit']:.0f} | "
                     f"{r['max_overlap']:.3f} | {after} | {wall} |")
    docs = ROOT / "docs" / "validation"
    docs.mkdir(parents=True, exist_ok=True)
    (docs / "sei_table1.md").write_text("\n".join(lines) + "\n")
    (docs / "sei_table1.json").write_text(json.dumps(rows, indent=2) + "\n")
    print("\n".join(lines))
    return rows


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--k", default="1000,2000", help="SEI steps per orbit")
    ap.add_argument("--seeds", default="1", help="seeds of the SEI runs at the first k")
    ap.add_argument("--hermite-seeds", default="",
                    help="seeds of Hermite runs to make here (seed 1: the --hermite runs)")
    ap.add_argument("--hermite", nargs="*", type=Path, default=HERMITE)
    ap.add_argument("--out", default=str(ROOT / "runs" / "sei_table1"))
    ap.add_argument("--rebound", nargs="*", type=Path, default=[],
                    help="benchmarks/rebound_sheet.py outputs (JSON) to report alongside")
    ap.add_argument("--report", action="store_true")
    args = ap.parse_args()
    outdir = Path(args.out)
    outdir.mkdir(parents=True, exist_ok=True)
    ks = [int(s) for s in args.k.split(",") if s]
    seeds = [int(s) for s in args.seeds.split(",") if s]
    hseeds = [int(s) for s in args.hermite_seeds.split(",") if s]
    runs = [(k, 1) for k in ks] + [(ks[0], s) for s in seeds if s != 1]
    runs += [(None, s) for s in hseeds]
    if not args.report:
        for k, seed in runs:
            run_one(k, seed, outdir)
    paths = [*args.hermite, *(run_path(outdir, k, s) for k, s in runs)]
    # every run made earlier is reported too
    paths += sorted(p for p in outdir.glob("tau0.4_*.h5") if p not in paths)
    report(paths, args.rebound)


if __name__ == "__main__":
    main()
