"""Which reading of Eq. (12) the paper used: is particle i one of its own 10 nearest?

Eq. 12 defines the bulk velocity of particle i as "the mean velocity averaged from the 10 nearest
particles around particle i", v_b,i = (1/10) sum_j v_j, and the local velocity v_l,i = v_i -
v_b,i. Three readings, all measured here on the same snapshots:

- ``self``: i is one of the 10 (i and its 9 nearest others; ``include_self=True``, k = 10);
- ``others``: the 10 nearest other particles (``include_self=False``, k = 10, ringbox's reading
  before issue 13);
- ``self+10``: i and its 10 nearest others, a mean over 11 (``include_self=True``, k = 11; it
  contradicts Eq. 12's 1/10 and is shown only as a bracket).

For uncorrelated velocities of dispersion s these give local dispersions s sqrt(1 - 1/10),
s sqrt(1 + 1/10) and s sqrt(10/11), so the ratio local / total, which Table 4 gives (1.42 / 1.72
= 0.83 at tau 0.3), tells them apart once the real run's neighbour correlations are measured.
The ``planar`` variants find neighbours by x-y distance instead of 3-D (a check that the choice
of distance does not decide it).

Per run file: for every snapshot after ``--t-min`` orbits, the peculiar vx_rms, the bulk and local
vx dispersions of each reading (``analysis.bulk_local_dispersions``), the ratio local / total and
the closure of Eq. 13, (bulk^2 + local^2) / total^2; each averaged over the snapshots by
``analysis.equilibrium`` (mean, fluctuation, error of the mean from the autocorrelation time),
with lambda_un_local = 2 v_l^2 / (G Sigma) of the mean (``units.lambda_un``). Prints Markdown
tables, with the Table 4 row of the run's tau (paper_values.json) beside them.

    python validation/eq12.py --make /tmp/eq12       # make the runs (~15 min of one core)
    python validation/eq12.py /tmp/eq12/tau0.3_n2526.h5 /tmp/eq12/tau0.3_n1263.h5 [--json F]

``--make DIR`` runs the missing files of ``RUNS`` with ``ringbox run`` (NUMBA_NUM_THREADS=1
recommended) and then measures them.
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
from pathlib import Path

import numpy as np

from ringbox.analysis import bulk_local_dispersions, equilibrium
from ringbox.analysis.neighbours import K_NEAREST
from ringbox.core import units
from ringbox.core.box import peculiar
from ringbox.core.runfile import open_run
from ringbox.paper.experiments import STRUCTURED
from ringbox.paper.reference import paper_values, table
from ringbox.paper.summary import sigma_of

T_MIN = 3.0  # orbits: the tau 0.3 ring has relaxed by then (Fig. 4; the fig4 reports' start)
# name: (include_self, k, planar)
READINGS = {
    "self": (True, K_NEAREST, False),
    "others": (False, K_NEAREST, False),
    "self+10": (True, K_NEAREST + 1, False),
    "self, planar": (True, K_NEAREST, True),
    "others, planar": (False, K_NEAREST, True),
}
# Table 4's tau 0.3 run (N 5052, L 170.5 r_h) with N and the box area scaled down (tau kept, at
# a half and a quarter) and 12 and 10 orbits instead of 15, and its tau 0.6 run (N 4890, L 118.6)
# at a quarter, 8 orbits: together ~16 minutes of one core (Hermite, direct gravity: 57, 11 and
# 21 s/orbit of CPU time here); snapshots every 0.1 orbit for the averages.
RUNS = {
    "tau0.3_n2526": dict(n=2526, lx=120.56, orbits=12.0),
    "tau0.3_n1263": dict(n=1263, lx=85.25, orbits=10.0),
    "tau0.6_n1223": dict(n=1223, lx=59.31, orbits=8.0),
}
SNAPSHOT_EVERY = 0.1  # orbits
CHECKPOINT_EVERY = 0.5  # orbits


def make(directory: Path) -> list[Path]:
    """Run the missing files of RUNS (``ringbox run``, the same flags as written in eq12.md)."""
    directory.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, r in RUNS.items():
        path = directory / f"{name}.h5"
        if not path.exists():
            cmd = ["ringbox", "run", "--n", str(r["n"]), "--lx", f"{r['lx']}", "--ly",
                   f"{r['lx']}", "--epsilon", f"{STRUCTURED['epsilon']}", "--rh-ratio",
                   f"{STRUCTURED['rh_ratio']}", "--seed", f"{STRUCTURED['seed']}", "--orbits",
                   f"{r['orbits']}", "--snapshot-every", f"{SNAPSHOT_EVERY}",
                   "--checkpoint-every", f"{CHECKPOINT_EVERY}", "-o", str(path)]
            print(" ".join(cmd), flush=True)
            subprocess.run(cmd, check=True)
        paths.append(path)
    return paths


def _eq(t, x, t_min) -> dict:
    e = equilibrium(t, x, t_min)
    return {"mean": e.mean, "fluct": e.fluct, "err": e.err, "n": e.n, "tau_int": e.tau_int}


def measure(path: Path, t_min_orbits: float) -> dict:
    run = open_run(path)
    cfg = run.config
    lx, ly = cfg["lx"], cfg["ly"]
    sigma = sigma_of(cfg, run.particles)
    t_min = t_min_orbits * units.T_ORBIT
    idx = [i for i, t in enumerate(run.snapshot_times) if t >= t_min]
    if len(idx) < 2:
        raise SystemExit(f"{path}: fewer than 2 snapshots after {t_min_orbits} orbits")
    times = np.array([run.snapshot_times[i] for i in idx])
    total = np.empty(len(idx))
    series = {name: {"bulk": np.empty(len(idx)), "local": np.empty(len(idx))} for name in READINGS}
    for j, i in enumerate(idx):
        snap = run.snapshot(i)
        u = peculiar(snap.pos, snap.vel)
        total[j] = np.sqrt(np.mean(u[:, 0] ** 2))
        for name, (include_self, k, planar) in READINGS.items():
            d = bulk_local_dispersions(snap.pos, u, lx, ly, snap.t, k, peculiar=True,
                                       planar=planar, include_self=include_self)
            series[name]["bulk"][j] = d["vx_bulk_rms"]
            series[name]["local"][j] = d["vx_local_rms"]
    ts = run.timeseries
    out = {"file": str(path), "n": cfg["n"], "tau": cfg["tau"], "lx": lx, "ly": ly,
           "orbits": float(ts.t[-1] / units.T_ORBIT), "t_min_orbits": t_min_orbits,
           "n_snapshots": len(idx), "sigma": sigma,
           # Table 4's vx_rms is the timeseries' (every 0.016 orbit), as in ringbox analyze
           "vx_rms_timeseries": _eq(ts.t, ts.vx_rms, t_min),
           "vx_rms": _eq(times, total, t_min), "readings": {}}
    for name, s in series.items():
        local, bulk = s["local"], s["bulk"]
        r = {"local": _eq(times, local, t_min), "bulk": _eq(times, bulk, t_min),
             "ratio": _eq(times, local / total, t_min),
             "closure": _eq(times, (bulk**2 + local**2) / total**2, t_min)}
        r["lambda_un_local"] = float(units.lambda_un(r["local"]["mean"], sigma))
        out["readings"][name] = r
    return out


def _row4(tau: float) -> dict | None:
    rows = [r for r in table("table4_wavelengths") if abs(r["tau"] - tau) < 0.05]
    return rows[0] if rows else None


def _pm(e: dict) -> str:
    return f"{e['mean']:.3f} ± {e['err']:.3f} ({e['fluct']:.3f})"


def report(results: list[dict]) -> str:
    lines = ["Means over the snapshots after t_min: mean ± error of the mean (fluctuation, the "
             "standard deviation of the series, which is what the paper's ± is).", ""]
    for m in results:
        row = _row4(m["tau"])
        lines += [f"### {Path(m['file']).name}: N {m['n']}, tau {m['tau']:.4g}, box "
                  f"{m['lx']:.4g} x {m['ly']:.4g} r_h, {m['orbits']:.3g} orbits, "
                  f"{m['n_snapshots']} snapshots from {m['t_min_orbits']:g} orbits", ""]
        vx = m["vx_rms_timeseries"]
        p_vx = f"{row['vx_rms']} ± {row['vx_err']}" if row else "—"
        lines += [f"vx_rms (timeseries) {_pm(vx)}; of the snapshots {_pm(m['vx_rms'])}; "
                  f"Table 4: {p_vx}.", ""]
        head = ("| reading | local vx | Table 4 | (local - paper) / err | local / total | "
                "Table 4 | bulk vx | Eq. 13 closure | lambda_un_local | Table 4 |")
        lines += [head, "|" + "---|" * (head.count("|") - 1)]
        for name, r in m["readings"].items():
            loc = r["local"]
            if row:
                p_loc = row["vx_local_rms"]
                p_loc_s = f"{p_loc} ± {row['vx_local_err']}" if row["vx_local_err"] else \
                    f"{p_loc}"
                z = f"{(loc['mean'] - p_loc) / loc['err']:+.1f}"
                p_ratio = f"{p_loc / row['vx_rms']:.3f}"
                p_lam = f"{row['lambda_un_local']}"
            else:
                p_loc_s = z = p_ratio = p_lam = "—"
            lines.append(f"| {name} | {_pm(loc)} | {p_loc_s} | {z} | {_pm(r['ratio'])} | "
                         f"{p_ratio} | {_pm(r['bulk'])} | {r['closure']['mean']:.3f} | "
                         f"{r['lambda_un_local']:.2f} | {p_lam} |")
        lines.append("")
    lines += ["### Table 4, every row: the paper's local / total against uncorrelated motion",
              "", "| tau | vx_rms | local vx | local / total | uncorrelated: self | others | "
              "self+10 |", "|---|---|---|---|---|---|---|"]
    k = K_NEAREST
    for row in table("table4_wavelengths"):
        lines.append(f"| {row['tau']} | {row['vx_rms']} | {row['vx_local_rms']} | "
                     f"{row['vx_local_rms'] / row['vx_rms']:.3f} | {math.sqrt(1 - 1 / k):.3f} | "
                     f"{math.sqrt(1 + 1 / k):.3f} | {math.sqrt(k / (k + 1)):.3f} |")
    lines += ["", f"Paper: {paper_values()['source']}."]
    return "\n".join(lines)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="*", help="run files (.h5)")
    ap.add_argument("--make", metavar="DIR", help="run the missing RUNS into DIR, then measure")
    ap.add_argument("--t-min", type=float, default=T_MIN, help="orbits")
    ap.add_argument("--json", help="write the measurements to this file")
    args = ap.parse_args()
    paths = [Path(p) for p in args.runs]
    if args.make:
        paths += make(Path(args.make))
    if not paths:
        ap.error("give run files or --make DIR")
    results = [measure(p, args.t_min) for p in paths]
    print(report(results))
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=2) + "\n")


if __name__ == "__main__":
    main()
