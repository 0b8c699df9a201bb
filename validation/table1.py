"""Table 1 of Daisaka & Ida (1999): equilibrium radial velocity dispersion against tau.

Physics: epsilon = 0.5, r_h/(2 r_p) = 0.82, square box L = 68.3 r_h, N = 400 tau / 0.1 (the
paper's N), direct self-gravity, Hermite. Each row is run (or resumed) into
runs/validation/table1/, then vx_rms(t) is averaged after the relaxation time chosen by
ringbox.analysis.relaxation_time (flat series), and compared with paper_values.json.

    python validation/table1.py            # everything: rows 0.1-0.4, the step-size study
                                           # (rows 0.1, 0.4 with alpha, eta_coll, dt_max
                                           # halved), then docs/validation/table1.{md,json,png}
    python validation/table1.py --rows 0.4 --halve-rows ""   # one row, no study
    python validation/table1.py --report   # only rebuild the report from the run files

Cost on the 2-core development machine: about 15-20 s per orbit at N = 1600, less below
(see docs/validation/table1.md for the measured wall times). Rows already finished are read
back, killed ones resumed from their checkpoints.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from ringbox.analysis import equilibrium
from ringbox.config import RingConfig
from ringbox.reference import table
from ringbox.runfile import open_run
from ringbox.simulation import Simulation

ROOT = Path(__file__).resolve().parent.parent
ORBITS = {0.1: 40.0, 0.2: 30.0, 0.3: 25.0, 0.4: 20.0, 0.5: 20.0, 0.6: 20.0}


def paper_rows():
    return {r["tau"]: r for r in table("table1_vs_tau")}


def run_row(tau: float, n: int, orbits: float, halve: bool, outdir: Path):
    params = dict(n=n, lx=68.3, ly=68.3, epsilon=0.5, rh_ratio=0.82, seed=1, orbits=orbits,
                  snapshot_every=1.0, checkpoint_every=0.5)
    cfg = RingConfig(**params)
    if halve:
        cfg = cfg.replace(alpha=cfg.alpha / 2, eta_coll=cfg.eta_coll / 2, dt_max=cfg.dt_max / 2)
    path = outdir / f"tau{tau:.1f}{'_halved' if halve else ''}.h5"
    t0 = time.perf_counter()
    if path.exists():
        run = open_run(path)
        if run.timeseries.t[-1] >= orbits * 2 * np.pi * (1 - 1e-12):
            return path, None
        Simulation.resume(path).run(orbits=orbits, progress=True)
    else:
        Simulation(cfg).run(output=path, progress=True)
    return path, time.perf_counter() - t0


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rows", default="0.1,0.2,0.3,0.4")
    ap.add_argument("--orbits", type=float, default=None)
    ap.add_argument("--halve-rows", default="0.1,0.4",
                    help="rows also run with alpha, eta_coll and dt_max halved")
    ap.add_argument("--out", default=str(ROOT / "runs" / "validation" / "table1"))
    ap.add_argument("--report", action="store_true",
                    help="run nothing: rebuild docs/validation/table1.md from the run files")
    args = ap.parse_args()
    outdir = Path(args.out)
    outdir.mkdir(parents=True, exist_ok=True)
    if args.report:
        return report(outdir)
    paper = paper_rows()
    rows = [(float(s), False) for s in args.rows.split(",") if s]
    rows += [(float(s), True) for s in args.halve_rows.split(",") if s]
    for tau, halve in rows:
        row = paper[tau]
        orbits = args.orbits or ORBITS[tau]
        path, wall = run_row(tau, int(row["N"]), orbits, halve, outdir)
        result = measure(path, row, wall)
        print(f"tau {tau}{' halved' if halve else ''}: vx_rms {result['vx_rms']:.3f} +- "
              f"{result['vx_fluct']:.3f} (err {result['vx_err']:.3f}, from "
              f"{result['t_min_orbits']:.1f} orbits); paper {row['vx_rms']} +- "
              f"{row['vx_err']}; ratio {result['ratio']:.3f}; max overlap "
              f"{result['max_overlap']:.3%}")
    report(outdir)


def measure(path: Path, row: dict, wall: float | None = None) -> dict:
    """The equilibrium of one run file against its paper row; also written beside it."""
    run = open_run(path)
    tau = row["tau"]
    ts = run.timeseries
    eq = equilibrium(ts.t, ts.vx_rms)
    eqz = equilibrium(ts.t, ts.vz_rms, t_min=eq.t_min)
    steps_per_orbit = ts.n_steps[-1] / (ts.t[-1] / (2 * np.pi))
    halved = path.stem.endswith("_halved")
    orbits = run.config["orbits"]
    result = {"tau": tau, "n": int(row["N"]), "orbits": orbits, "halved": halved,
              "config": run.config, "t_min_orbits": eq.t_min / (2 * np.pi),
              "vx_rms": eq.mean, "vx_fluct": eq.fluct, "vx_err": eq.err,
              "vz_rms": eqz.mean, "vz_fluct": eqz.fluct,
              "paper_vx_rms": row["vx_rms"], "paper_vx_err": row["vx_err"],
              "ratio": eq.mean / row["vx_rms"],
              "max_overlap": float(ts.max_overlap.max()),
              "steps_per_orbit": float(steps_per_orbit),
              "run_file": str(path.relative_to(ROOT)) if path.is_relative_to(ROOT)
              else str(path)}
    wall_file = path.with_suffix(".wall")  # wall seconds spent on this run, all calls added
    if wall:
        spent = float(wall_file.read_text()) if wall_file.exists() else 0.0
        wall_file.write_text(f"{spent + wall:.1f}\n")
    result["wall_s"] = float(wall_file.read_text()) if wall_file.exists() else None
    path.with_suffix(".json").write_text(json.dumps(result, indent=2))
    return result


def report(outdir: Path) -> None:
    """docs/validation/table1.{md,json,png} from every run file in outdir."""
    paper = paper_rows()
    results = []
    for path in sorted(outdir.glob("tau*.h5")):
        tau = float(path.stem[3:6])
        results.append(measure(path, paper[tau]))
    docs = ROOT / "docs" / "validation"
    docs.mkdir(parents=True, exist_ok=True)
    for r in results:
        r.pop("config")
    (docs / "table1.json").write_text(json.dumps(results, indent=2))
    lines = [
        "# Table 1: equilibrium vx_rms against tau (epsilon 0.5, r_h/2r_p 0.82, L 68.3 r_h)",
        "",
        "Made by `python validation/table1.py` (the runs; `--halve` for the step-size study)",
        "and `python validation/table1.py --report` (this page). The mean is taken after the",
        "relaxation time that MSER-5 picks (`ringbox.analysis.relaxation_time`); +- is the",
        "fluctuation (standard deviation), as the paper's error bars; `err` is the statistical",
        "error of the mean from the autocorrelation time. Seed 1, direct gravity, Hermite.",
        "",
        "| tau | N | numerics | orbits | averaged from (orbits) | vx_rms | err | paper |"
        " ratio | within 10% | vz_rms | deepest overlap | steps/orbit | wall (s) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in results:
        lines.append(
            f"| {r['tau']} | {r['n']} | {'halved' if r['halved'] else 'default'} | "
            f"{r['orbits']:g} | {r['t_min_orbits']:.1f} | {r['vx_rms']:.3f} +- "
            f"{r['vx_fluct']:.3f} | {r['vx_err']:.3f} | {r['paper_vx_rms']} +- "
            f"{r['paper_vx_err']} | {r['ratio']:.3f} | "
            f"{'yes' if abs(r['ratio'] - 1) <= 0.1 else 'NO'} | {r['vz_rms']:.3f} | "
            f"{r['max_overlap']:.2%} | {r['steps_per_orbit']:.0f} | "
            f"{r['wall_s'] if r['wall_s'] is not None else '-'} |")
    lines += [
        "",
        "Wall times are of the runs as made: mostly one numba thread each, two runs at once,",
        "beside other work on the 2-core machine (`.wall` beside each run file); the speed of a",
        "quiet machine is in the README's performance section.",
        "",
        "## Step-size study",
        "",
        "The same rows with `alpha`, `eta_coll` and `dt_max` all halved (twice the steps). The",
        "defaults pass when the change of the mean is below the fluctuation of the series.",
        "",
        "| tau | default | halved | change | fluctuation | change / stat. error | passes |",
        "|---|---|---|---|---|---|---|",
    ]
    by_key = {(r["tau"], r["halved"]): r for r in results}
    for tau in sorted({r["tau"] for r in results}):
        if (tau, True) in by_key and (tau, False) in by_key:
            d, h = by_key[(tau, False)], by_key[(tau, True)]
            change = h["vx_rms"] - d["vx_rms"]
            stat = float(np.hypot(d["vx_err"], h["vx_err"]))
            lines.append(f"| {tau} | {d['vx_rms']:.3f} | {h['vx_rms']:.3f} | {change:+.3f} | "
                         f"{d['vx_fluct']:.3f} | {change / stat:+.1f} | "
                         f"{'yes' if abs(change) < d['vx_fluct'] else 'NO'} |")
    (docs / "table1.md").write_text("\n".join(lines) + "\n")
    plot_series(outdir, results, docs / "table1.png")
    print((docs / "table1.md").read_text())


def plot_series(outdir: Path, results: list[dict], path: Path) -> None:
    """vx_rms(t) of every row, the averaged part marked, the paper's value as a band."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(8, 5), layout="constrained")
    ax = fig.add_subplot()
    taus = sorted({r["tau"] for r in results})
    for r in results:
        ts = open_run(outdir / Path(r["run_file"]).name).timeseries
        color = f"C{taus.index(r['tau'])}"
        t = ts.t / (2 * np.pi)
        ax.plot(t, ts.vx_rms, color=color, lw=0.6, ls="--" if r["halved"] else "-",
                label=f"tau {r['tau']}" + (" (halved steps)" if r["halved"] else ""))
        if not r["halved"]:
            ax.axhspan(r["paper_vx_rms"] - r["paper_vx_err"], r["paper_vx_rms"] +
                       r["paper_vx_err"], color=color, alpha=0.15)
        ax.axvline(r["t_min_orbits"], color=color, lw=0.5, ls=":")
    ax.set_xlabel("t / t_K")
    ax.set_ylabel("vx_rms / (r_h Omega)")
    ax.set_title("Table 1 runs: vx_rms(t); bands: paper +- error; dotted: start of average")
    ax.legend(fontsize=8)
    fig.savefig(path, dpi=130)


if __name__ == "__main__":
    main()
