"""Fig. 4 of Daisaka & Ida (1999): the unstructured (tau 0.3) and structured (tau 1.2) pair.

Physics: epsilon 0.4, r_h/(2 r_p) 0.675, N 5052, square boxes L = 170.5 r_h (tau 0.3) and
85.2 r_h (tau 1.2), direct self-gravity, Hermite, 15 orbits, snapshots every 0.1 orbit (for the
velocity distributions, neighbours and correlation analyses of issue 3). Runs (or resumes) into
runs/validation/fig4/:

    python validation/fig4.py              # both runs at the paper's N = 5052
    python validation/fig4.py --n 2460     # both at a smaller N, same tau (boxes scaled)
    python validation/fig4.py --only 1.2   # one of them

Cost on the 2-core development machine at N 2460: about 3 min (tau 0.3) and 8 min (tau 1.2)
with two threads; at N 5052 about four times that.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
from pathlib import Path

import numpy as np

from ringbox.config import RingConfig
from ringbox.runfile import open_run
from ringbox.simulation import Simulation
from ringbox.summary import summarize

ROOT = Path(__file__).resolve().parent.parent
RUNS = {
    0.3: dict(n=5052, lx=170.5, ly=170.5, epsilon=0.4, rh_ratio=0.675),
    1.2: dict(n=5052, lx=85.2, ly=85.2, epsilon=0.4, rh_ratio=0.675),
}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", type=float, default=None)
    ap.add_argument("--orbits", type=float, default=15.0)
    ap.add_argument("--n", type=int, default=5052, help="particles; the box keeps tau")
    ap.add_argument("--t-min", type=float, default=3.0,
                    help="start of the averages in the report [orbits]")
    ap.add_argument("--report", action="store_true", help="only rebuild the report")
    ap.add_argument("--out", default=str(ROOT / "runs" / "validation" / "fig4"))
    args = ap.parse_args()
    outdir = Path(args.out)
    outdir.mkdir(parents=True, exist_ok=True)
    if not args.report:
        run_all(args, outdir)
    report(args, outdir)


def run_all(args, outdir: Path) -> None:
    for tau, params in RUNS.items():
        if args.only is not None and tau != args.only:
            continue
        scale = (args.n / params["n"]) ** 0.5
        params = dict(params, n=args.n, lx=params["lx"] * scale, ly=params["ly"] * scale)
        path = outdir / f"tau{tau:.1f}_n{args.n}.h5"
        if path.exists():
            if open_run(path).timeseries.t[-1] < args.orbits * 2 * np.pi * (1 - 1e-9):
                Simulation.resume(path).run(orbits=args.orbits, progress=True)
        else:
            cfg = RingConfig(**params, seed=1, orbits=args.orbits, snapshot_every=0.1,
                             checkpoint_every=0.25)
            Simulation(cfg).run(output=path, progress=True)
        print(f"tau {tau}: {path}")


# what the paper says of the pair (Figs. 4, 6, 8c, 9, 11), as checks on the two summaries
def checks(s03: dict, s12: dict) -> list[tuple[str, bool, str]]:
    p12 = s12["spectrum_peak_period"]
    return [
        ("tau 1.2: spectral peak near 0.6 t_K (0.45-0.8)", p12 is not None and 0.45 < p12 < 0.8,
         f"{p12}"),
        ("tau 0.3: no significant spectral peak", s03["spectrum_peak_period"] is None,
         f"{s03['spectrum_peak_period']}"),
        ("tau 1.2: KS probability below 1e-6", s12["ks_probability"] < 1e-6,
         f"{s12['ks_probability']:.3g}"),
        ("tau 0.3: KS probability above 0.01", s03["ks_probability"] > 0.01,
         f"{s03['ks_probability']:.3g}"),
        ("tau 1.2: bulk vx dispersion dominates the local one",
         s12["bulk_vx_rms"] > s12["local_vx_rms"],
         f"bulk {s12['bulk_vx_rms']:.3f}, local {s12['local_vx_rms']:.3f}"),
        ("tau 0.3: bulk vx dispersion does not dominate", s03["bulk_vx_rms"] < s03["local_vx_rms"],
         f"bulk {s03['bulk_vx_rms']:.3f}, local {s03['local_vx_rms']:.3f}"),
        ("tau 0.3: no wakes, no lambda_ob (Table 4: -)", s03["lambda_ob"] is None,
         f"{s03['lambda_ob']} (crest in {s03['n_wake_snapshots']} of "
         f"{s03['n_snapshots_used']} snapshots)"),
    ]


def report(args, outdir: Path) -> None:
    """docs/analysis/fig4/: summaries, checks and every figure kind of both runs."""
    docs = ROOT / "docs" / "analysis" / "fig4"
    docs.mkdir(parents=True, exist_ok=True)
    summaries = {}
    for tau in RUNS:
        path = outdir / f"tau{tau:.1f}_n{args.n}.h5"
        summaries[tau] = summarize(path, t_min_orbits=args.t_min)
        # no movie here: GIFs of a whole run are megabytes (`ringbox plot --kind movie`)
        subprocess.run(["ringbox", "plot", str(path), "--kind", "all", "--t-min",
                        str(args.t_min)], check=True)
        for png in outdir.glob(f"{path.stem}-*"):
            shutil.move(str(png), docs / png.name)
    (docs / "summaries.json").write_text(json.dumps(
        {str(k): v for k, v in summaries.items()}, indent=2))
    rows = checks(summaries[0.3], summaries[1.2])
    keys = ["n", "tau", "lx", "t_end", "t_min", "vx_rms", "vx_rms_fluct", "Q",
            "spectrum_peak_period", "spectrum_candidate_period", "spectrum_significance",
            "spectrum_power_fraction", "ks_probability", "bulk_vx_rms", "local_vx_rms", "Q_local",
            "lambda_cr", "lambda_ob", "pitch_angle_deg", "n_wake_snapshots", "n_snapshots_used"]
    lines = [f"# Fig. 4 pair at N = {args.n}: unstructured (tau 0.3) and structured (tau 1.2)",
             "", f"Made by `python validation/fig4.py --n {args.n} --orbits {args.orbits:g}`"
             f" (averages from t = {args.t_min:g} orbits); epsilon 0.4, r_h/2r_p 0.675,"
             " boxes scaled from the paper's (L 170.5 and 85.2 r_h at N 5052) to keep tau.",
             "", "| quantity | tau 0.3 | tau 1.2 |", "|---|---|---|"]
    fmt = lambda v: "-" if v is None else (f"{v:.4g}" if isinstance(v, float) else str(v))  # noqa: E731
    lines += [f"| {k} | {fmt(summaries[0.3][k])} | {fmt(summaries[1.2][k])} |" for k in keys]
    lines += ["", "| check (the paper's statement) | holds | value |", "|---|---|---|"]
    lines += [f"| {name} | {'yes' if ok else 'NO'} | {value} |" for name, ok, value in rows]
    lines += ["", "Figures: " + ", ".join(f"[{p.name}]({p.name})" for p in sorted(docs.glob("*"))
                                           if p.suffix in (".png", ".gif"))]
    (docs / "README.md").write_text("\n".join(lines) + "\n")
    print((docs / "README.md").read_text())


if __name__ == "__main__":
    main()
