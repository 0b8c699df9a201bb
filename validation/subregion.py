"""Issue 13: the paper's nine-subregion gravity window against ringbox's nearest image.

    python validation/subregion.py [OUT.json]

reads the runs of validation/table3_subregion.toml (runs/table3_subregion) and
validation/table4_subregion_tau0.3.toml (runs/table4_subregion/tau0.3.h5) and sets them beside
the nearest-image runs of the same configurations and seeds:
- Table 3's N 2460 and 5054 rows, 4 seeds each: the rows as validation/table3_seeds.py makes them
  (the seeds' mean and its error, the spread / sqrt(4)), against docs/validation/
  table3_seeds.json (float32 direct sum, nearest image); the difference with the two ensembles'
  errors combined; and N 10696 (validation/table3_subregion_large.toml), one seed, against
  docs/carried/reproduction/table3-fastest/n10696.h5, on the runs' autocorrelation errors;
- Table 4's tau 0.3 row, 4 seeds each: vx_rms, the local dispersion and the wavelengths as
  `ringbox reproduce table4` summarises them, against the same seeds' nearest-image runs
  (docs/carried/reproduction/table4-fastest/tau0.3*.h5) and the paper.
- Table 1's tau 0.4 and 0.6 rows (validation/table1_subregion.toml), 4 seeds of each window,
  vx_rms as `ringbox reproduce table1` summarises it (from the relaxation), against the paper;
- the force itself: on the last snapshot of each nearest-image run, the rms of the two
  windows' difference against the rms of the nearest-image gravity.
Results: docs/validation/table3_subregion.md.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "validation"))

import numpy as np  # noqa: E402
import table3_seeds  # noqa: E402

from ringbox import RingConfig, open_run  # noqa: E402
from ringbox.core.box import ShearingBox  # noqa: E402
from ringbox.core.gravity import GRAVITY_SOLVERS  # noqa: E402
from ringbox.core.units import T_ORBIT  # noqa: E402
from ringbox.paper.experiments import STRUCTURED_SETTLING_ORBITS, table  # noqa: E402
from ringbox.paper.summary import summarize  # noqa: E402

NEAREST_TABLE3 = ROOT / "docs" / "validation" / "table3_seeds.json"
NEAREST_TAU03 = ROOT / "docs" / "carried" / "reproduction" / "table4-fastest" / "tau0.3.h5"
TAU03_SEEDS = (1, 2, 3, 4)


def single_row(sub: Path, near: Path) -> dict:
    """A one-seed row of Table 3 from both windows: vx_rms from the relaxation (not before
    5 t_K), each with its autocorrelation error (one seed: the spread over seeds is not
    measured at this N)."""
    a, b = (summarize(p, t_min_floor_orbits=STRUCTURED_SETTLING_ORBITS) for p in (sub, near))
    n = int(open_run(sub).config["n"])
    paper = next(r for r in table("table3_vs_N") if int(r["N"]) == n)["vx_rms"]
    d, e = a["vx_rms"] - b["vx_rms"], math.hypot(a["vx_rms_err"], b["vx_rms_err"])
    print(f"N {n} (one seed): subregion {a['vx_rms']:.2f} +- {a['vx_rms_err']:.2f} (from "
          f"{a['t_min']:.1f} t_K), nearest image {b['vx_rms']:.2f} +- {b['vx_rms_err']:.2f}: "
          f"{d:+.2f} +- {e:.2f} (autocorrelation errors); paper {paper}")
    keys = ("vx_rms", "vx_rms_err", "vx_rms_fluct", "Q", "lambda_ob", "t_min")
    return {"subregion": {k: a.get(k) for k in keys}, "nearest": {k: b.get(k) for k in keys},
            "paper": paper, "difference": d, "difference_err": e}


def _over_seeds(summaries: dict, key: str) -> dict:
    """A quantity's mean over the seeds' summaries and its error, the seeds' spread (std,
    ddof 1, / sqrt(seeds): summary.ensemble_summary's rule, also for keys that carry no
    error of their own, as the wavelengths)."""
    seeds = [s[key] for s in summaries.values()]
    return {"mean": float(np.mean(seeds)), "seeds": seeds,
            "err": float(np.std(seeds, ddof=1) / math.sqrt(len(seeds)))}


TABLE1_ROWS = {1600: 0.4, 2400: 0.6}  # N: tau


def table1_rows(run_dir: Path) -> dict:
    """Table 1's rows from both windows' seeds: the seeds' mean of vx_rms and its error."""
    paper = {int(r["N"]): r for r in table("table1_vs_tau")}
    out = {}
    for n, tau in TABLE1_ROWS.items():
        row = {"tau": tau, "paper": paper[n]["vx_rms"], "paper_fluct": paper[n]["vx_err"]}
        for g in ("direct", "subregion"):
            summaries = {f"seed{k}": summarize(run_dir / f"n{n}_gravity{g}_seed{k}.h5")
                         for k in TAU03_SEEDS}
            row[g] = _over_seeds(summaries, "vx_rms") | {
                "fluct": float(np.mean([v["vx_rms_fluct"] for v in summaries.values()]))}
        d = row["subregion"]["mean"] - row["direct"]["mean"]
        e = math.hypot(row["subregion"]["err"], row["direct"]["err"])
        row["difference"] = {"value": d, "err": e}
        out[str(n)] = row
        print(f"Table 1 tau {tau}: subregion {row['subregion']['mean']:.3f} +- "
              f"{row['subregion']['err']:.3f}, nearest image {row['direct']['mean']:.3f} +- "
              f"{row['direct']['err']:.3f}: {d:+.3f} +- {e:.3f}; paper {row['paper']} "
              f"(+- {row['paper_fluct']})")
    return out


def tau03(sub_dir: Path) -> dict:
    """Table 4's tau 0.3 row over 4 seeds from both windows, summarised as `ringbox reproduce
    table4` does (averages from the relaxation, never before 5 t_K; the seeds' spread)."""
    paper = next(r for r in table("table4_wavelengths") if r["tau"] == 0.3)
    papers = {"vx_rms": paper["vx_rms"], "local_vx_rms": paper["vx_local_rms"],
              "lambda_un": paper["lambda_un_total"], "lambda_un_local": paper["lambda_un_local"]}
    rows = {}
    for name, paths in (("subregion", [sub_dir / f"seed{k}.h5" for k in TAU03_SEEDS]),
                        ("nearest", [NEAREST_TAU03.with_name(
                            "tau0.3.h5" if k == 1 else f"tau0.3_seed{k}.h5")
                            for k in TAU03_SEEDS])):
        summaries = {p.stem: summarize(p, t_min_floor_orbits=STRUCTURED_SETTLING_ORBITS)
                     for p in paths}
        rows[name] = {k: _over_seeds(summaries, k) for k in papers}
    out = {"paper": papers, **rows, "difference": {}}
    for k, p in papers.items():
        a, b = rows["subregion"][k], rows["nearest"][k]
        d, e = a["mean"] - b["mean"], math.hypot(a["err"], b["err"])
        out["difference"][k] = {"value": d, "err": e}
        print(f"tau 0.3 {k}: subregion {a['mean']:.3f} +- {a['err']:.3f}, nearest image "
              f"{b['mean']:.3f} +- {b['err']:.3f}: {d:+.3f} +- {e:.3f} ({d / e:+.1f} errors); "
              f"paper {p}")
    return out


CARRIED = ROOT / "docs" / "carried" / "reproduction"
FORCE_STATES = {"N 2460, tau 1.2": CARRIED / "table3-fastest" / "n2460.h5",
                "N 5054, tau 1.2": CARRIED / "table3-fastest" / "n5054.h5",
                "N 5052, tau 0.3": NEAREST_TAU03}


def force_difference(path: Path) -> dict:
    """The two windows' gravity on a run's last snapshot (float64 sums of its stored state)."""
    run = open_run(path)
    snap, c = run.snapshot(-1), run.config
    box = ShearingBox(c["lx"], c["ly"])
    cfg = RingConfig(n=c["n"], lx=c["lx"], ly=c["ly"], epsilon=c["epsilon"],
                     rh_ratio=c["rh_ratio"])
    pos, vel = snap.pos.astype(np.float64), snap.vel.astype(np.float64)
    near = GRAVITY_SOLVERS["direct"](cfg, box).acc(pos, vel, snap.t)
    d = GRAVITY_SOLVERS["subregion"](cfg, box).acc(pos, vel, snap.t) - near
    per = np.linalg.norm(d, axis=1) / np.linalg.norm(near, axis=1)
    return {"t_orbits": snap.t / T_ORBIT, "rms_nearest": float(np.sqrt((near**2).sum(1).mean())),
            "rms_difference": float(np.sqrt((d**2).sum(1).mean())),
            "median_relative": float(np.median(per)),
            "net_difference_per_particle": d.mean(axis=0).tolist()}


def main(out: Path | None) -> dict:
    res: dict = {"table3": {}, "tau0.3": None, "forces": {}}
    for name, path in FORCE_STATES.items():
        f = res["forces"][name] = force_difference(path)
        print(f"{name} at {f['t_orbits']:.0f} t_K: rms |g| {f['rms_nearest']:.3f}, rms of the "
              f"difference {f['rms_difference']:.3f}, median relative {f['median_relative']:.3f}")
    sub = table3_seeds.main(ROOT / "runs" / "table3_subregion", None)
    near = json.loads(NEAREST_TABLE3.read_text())
    for n, row in sub.items():
        ref = near[str(n)]
        diff = row["vx_rms_mean"] - ref["vx_rms_mean"]
        err = math.hypot(row["vx_rms_err_seeds"], ref["vx_rms_err_seeds"])
        res["table3"][str(n)] = {"subregion": row, "nearest": {
            k: ref[k] for k in ("vx_rms_mean", "vx_rms_err_seeds", "vx_rms_fluct")}
            | {"seeds": [r["vx_rms"] for r in ref["runs"]]},
            "difference": diff, "difference_err": err}
        print(f"N {n}: subregion {row['vx_rms_mean']:.2f} +- {row['vx_rms_err_seeds']:.2f}, "
              f"nearest image {ref['vx_rms_mean']:.2f} +- {ref['vx_rms_err_seeds']:.2f}: "
              f"{diff:+.2f} +- {err:.2f} ({diff / err:+.1f} errors); paper {row['paper']}")
    large = ROOT / "runs" / "table3_subregion_large" / "n10696.h5"
    if large.exists():
        res["table3"]["10696"] = single_row(large, CARRIED / "table3-fastest" / "n10696.h5")
    # N 21290 with SEI's far part every 8 steps (validation/table3_subregion_n21290_far8.toml)
    # against the plain nearest-image run: two changes at once, far_every's own -2 +- 2%
    # (docs/validation/far_every.md) beside the window's
    far8 = ROOT / "runs" / "table3_subregion_far8" / "n21290.h5"
    if far8.exists():
        res["table3"]["21290 (far_every 8)"] = single_row(
            far8, CARRIED / "table3-fastest" / "n21290.h5")
    sub_dir = ROOT / "runs" / "table4_subregion"
    if all((sub_dir / f"seed{k}.h5").exists() for k in TAU03_SEEDS):
        res["tau0.3"] = tau03(sub_dir)
    t1_dir = ROOT / "runs" / "table1_subregion"
    if t1_dir.exists():
        res["table1"] = table1_rows(t1_dir)
    if out:
        out.write_text(json.dumps(res, indent=1, default=float) + "\n")
    return res


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else None)
