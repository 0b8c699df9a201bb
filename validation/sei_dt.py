"""The step of integrator="sei" (RingConfig.dt_sei): a convergence and accuracy study.

Table 1's tau = 0.4 case (N = 1600, 68.3 r_h box, epsilon 0.5, rh_ratio 0.82, seed 1) run with
SEI at dt = t_K / k for several k, the same initial conditions each time. Per step it reports:
- the early relaxation vx_rms(t), t < 0.5 orbit, against the finest step (largest |difference|:
  this part of the run is nearly deterministic for N = 1600, so it shows the step error until
  the trajectories' chaotic divergence sets the floor);
- the equilibrium vx_rms and vz_rms (ringbox.analysis.equilibrium: mean after the MSER
  relaxation time, fluctuation, statistical error);
- the deepest overlap (fraction of 2 r_p), over the run and after its first orbit (the start
  is hotter);
- collisions per particle per orbit (a count that grows as the step shrinks, for Hermite as for
  SEI: a lasting contact is resolved again at every step it closes);
- wall seconds per orbit (NUMBA_NUM_THREADS=1 recommended; the machine is shared).

    NUMBA_NUM_THREADS=1 python validation/sei_dt.py [--orbits 6] [--k 250,500,1000,2000,4000]
    python validation/sei_dt.py --report    # only rebuild docs/validation/sei_dt.{md,json}

Runs go to runs/sei_dt/ (kept; finished ones are read back).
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

ROOT = Path(__file__).resolve().parent.parent
PARAMS = dict(n=1600, lx=68.3, ly=68.3, epsilon=0.5, rh_ratio=0.82, seed=1, snapshot_every=1.0,
              checkpoint_every=0.5, integrator="sei")
EARLY = 0.5  # orbits: the nearly deterministic start compared against the finest step


READING = """Same start, dt_sei = t_K / k. "max dvx early": largest |vx_rms(t) - vx_rms of the
finest step| over the first 0.5 orbit. vx_rms, vz_rms: means after the MSER relaxation time of
vx (ringbox.analysis.equilibrium), with the fluctuation and the statistical error of the mean.
Overlaps: deepest, as a fraction of 2 r_p, over the run and after its first (hottest) orbit.
Collisions per particle per orbit grow as the step shrinks, for Hermite as well (53.6 at 5350
steps an orbit, 78.4 at 10600 on the 20-orbit Table 1 runs), so the count is not a
step-independent observable: the same pairs collide again and again (validation/
collision_repeats.py, from orbit 10 of the 20-orbit SEI run: 4507 collisions in 0.1 orbit at
k = 1000, 6779 at k = 4000, but 2152 and 2163 distinct pairs). Wall times are on
a shared 2-core machine, one numba thread: the finest rows ran under more load."""


def run_one(k: int, orbits: float, outdir: Path) -> Path:
    path = outdir / f"k{k}.h5"
    wall_path = path.with_suffix(".wall")
    if path.exists() and wall_path.exists():
        return path
    cfg = RingConfig(**PARAMS, orbits=orbits, dt_sei=T_ORBIT / k)
    t0 = time.perf_counter()
    Simulation(cfg).run(output=path, force=True)
    wall_path.write_text(f"{time.perf_counter() - t0:.2f}\n")
    return path


def summarise(path: Path, ref_early) -> dict:
    run = open_run(path)
    ts = run.timeseries
    orbits = ts.t[-1] / T_ORBIT
    ex = equilibrium(ts.t, ts.vx_rms)
    ez = equilibrium(ts.t, ts.vz_rms, t_min=ex.t_min)
    early = ts.t <= EARLY * T_ORBIT
    return {
        "k": round(T_ORBIT / run.config["dt_sei"]), "dt": run.config["dt_sei"],
        "early_dvx_max": float(np.abs(ts.vx_rms[early] - ref_early[: early.sum()]).max()),
        "vx_rms": ex.mean, "vx_fluct": ex.fluct, "vx_err": ex.err,
        "t_min_orbits": ex.t_min / T_ORBIT, "vz_rms": ez.mean, "vz_fluct": ez.fluct,
        "max_overlap": float(ts.max_overlap.max()),
        "max_overlap_after_1": float(ts.max_overlap[ts.t > T_ORBIT].max()),
        "collisions_per_particle_orbit": float(ts.n_collisions.sum() / orbits / run.config["n"]),
        "wall_s_per_orbit": float(path.with_suffix(".wall").read_text()) / orbits,
        "orbits": float(orbits),
    }


def report(outdir: Path, ks) -> list[dict]:
    paths = [outdir / f"k{k}.h5" for k in ks]
    finest = open_run(paths[-1]).timeseries
    ref_early = finest.vx_rms[finest.t <= EARLY * T_ORBIT]
    rows = [summarise(p, ref_early) for p in paths]
    head = ("| steps/orbit | dt [1/Omega] | max dvx early | vx_rms | fluct | err | vz_rms | "
            "max overlap | after 1 orbit | coll/particle/orbit | wall s/orbit |")
    lines = [f"# SEI step study (validation/sei_dt.py), Table 1 tau 0.4, {rows[0]['orbits']:.0f} "
             "orbits each", "", READING, "", head, "|" + "---|" * (head.count("|") - 1)]
    for r in rows:
        lines.append(f"| {r['k']} | {r['dt']:.5f} | {r['early_dvx_max']:.3f} | "
                     f"{r['vx_rms']:.3f} | {r['vx_fluct']:.3f} | {r['vx_err']:.3f} | "
                     f"{r['vz_rms']:.3f} | {r['max_overlap']:.3f} | "
                     f"{r['max_overlap_after_1']:.3f} | "
                     f"{r['collisions_per_particle_orbit']:.1f} | {r['wall_s_per_orbit']:.1f} |")
    docs = ROOT / "docs" / "validation"
    docs.mkdir(parents=True, exist_ok=True)
    (docs / "sei_dt.md").write_text("\n".join(lines) + "\n")
    (docs / "sei_dt.json").write_text(json.dumps(rows, indent=2) + "\n")
    print("\n".join(lines))
    return rows


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--orbits", type=float, default=6.0)
    ap.add_argument("--k", default="250,500,1000,2000,4000", help="steps per orbit, finest last")
    ap.add_argument("--out", default=str(ROOT / "runs" / "sei_dt"))
    ap.add_argument("--report", action="store_true")
    args = ap.parse_args()
    ks = [int(s) for s in args.k.split(",")]
    outdir = Path(args.out)
    outdir.mkdir(parents=True, exist_ok=True)
    if not args.report:
        for k in ks:
            run_one(k, args.orbits, outdir)
            print(f"k = {k} done", flush=True)
    report(outdir, ks)


if __name__ == "__main__":
    main()
