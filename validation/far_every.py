"""SEI's multiple time steps (RingConfig.far_every, near_radius; issue 18) against the plain
step: how fast the far field changes, and what kicking with it every 8 steps does to vx_rms.

    ringbox sweep validation/far_every.toml --out runs/far_every --workers 2
    python validation/table3_seeds.py runs/far_every docs/validation/far_every_table3.json
    ringbox sweep validation/far_every_table1.toml --out runs/far_every_table1 --workers 2
    ringbox sweep validation/far_every_tree32.toml --out runs/far_every_tree32 --workers 2
    python validation/table3_seeds.py runs/far_every_tree32 docs/validation/far_every_tree32.json
    ringbox sweep validation/far_every_k.toml --out runs/far_every_k --workers 2
    ringbox sweep validation/far_every_tree32_more.toml --out runs/far_every_tree32_more --workers 2
    python validation/far_every.py      # docs/validation/far_every.md and .json

1. The far field's change: from a wake state (the last snapshot of the N 2460 far_every run,
   seed 1, tau 1.2), 16 plain SEI steps; at each, the far part (the full float64 field minus
   the near part) for near_radius 2, 3 and 4 r_h, its change since the first step, as a
   fraction of the rms full field, beside the near part's own change. A far kick every k
   steps holds the far part over k steps, so its change over k / 2 steps is the field the
   kick misses between its samples.
2. Table 3's N 2460 and 5054 rows (tau 1.2, 30 t_K, 4 seeds; validation/table3_seeds.py's
   summaries: averages from the relaxation, never before 5 t_K) with far_every = 8 against the
   plain step's runs of validation/table3_seeds.toml (docs/validation/table3_seeds.json), the
   same configs and seeds; and N 2460 with the far part from tree32 (validation/
   far_every_tree32.toml, docs/validation/far_every_tree32.json) against the same plain runs.
3. Table 1's tau 0.4 case (N 1600, 20 orbits, 4 seeds, MSER averages as Table 1), both in one
   sweep.
4. N 2460 against far_every 4, 8, 16 (validation/far_every_k.toml), and with tree32 over 8
   seeds (validation/far_every_tree32_more.toml adds seeds 5-8 of both).
Differences are of the seed means, with the error sqrt(e1^2 + e2^2) from the two seed spreads;
"within" is |difference| <= 2 errors.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from ringbox.analysis import equilibrium
from ringbox.core.box import ShearingBox
from ringbox.core.gravity import make_gravity
from ringbox.core.gravity.split import NearFarSplit
from ringbox.core.runfile import open_run
from ringbox.core.simulation import Simulation
from ringbox.core.units import T_ORBIT

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs" / "validation"
TABLE3_PLAIN = DOCS / "table3_seeds.json"
# (the label of a row's method, its far_every = 8 summaries by validation/table3_seeds.py)
# and the plain runs it is set against (the plain step's own summaries, same format)
TABLE3_SPLIT = (("direct32", DOCS / "far_every_table3.json", TABLE3_PLAIN),
                ("tree32", DOCS / "far_every_tree32.json", TABLE3_PLAIN),
                ("tree32, against plain tree32", DOCS / "far_every_tree32.json",
                 DOCS / "table3_tree32.json"))
TABLE1_RUNS = ROOT / "runs" / "far_every_table1"
K_RUNS = ROOT / "runs" / "far_every_k"  # validation/far_every_k.toml: N 2460, far_every 4, 16
K_ROW = "2460"
MORE_RUNS = ROOT / "runs" / "far_every_tree32_more"  # validation/far_every_tree32_more.toml
MORE_SEEDS = (5, 6, 7, 8)
WAKE_RUN = ROOT / "runs" / "far_every" / "n2460_seed1.h5"
RADII = (2.0, 3.0, 4.0)
CHANGE_STEPS = 16
SEEDS = (1, 2, 3, 4)


def field_change() -> dict:
    """The far and near parts' change over CHANGE_STEPS plain steps from the wake state."""
    run = open_run(WAKE_RUN)
    snap = run.snapshot(-1)
    cfg = run.ring_config().replace(far_every=1, gravity_precision="float64")
    sim = Simulation(cfg, snap.pos.copy(), snap.vel.copy(), t=snap.t)
    solver = make_gravity(cfg, ShearingBox(cfg.lx, cfg.ly))
    splits = {r: NearFarSplit(cfg.replace(far_every=8, near_radius=r), solver) for r in RADII}
    first, rows, fars = {}, [], {r: [] for r in RADII}
    for step in range(CHANGE_STEPS + 1):
        pos, vel, t = sim.state.pos, sim.state.vel, sim.state.t
        total = solver.acc(pos, vel, t)
        rms = float(np.sqrt(np.mean(np.sum(total**2, axis=1))))
        if step == 0:
            rms0 = rms
        row = {"step": step}
        for r, split in splits.items():
            near = split.near(pos, t)
            far = total - near
            fars[r].append(far)
            if step == 0:
                first[r] = (near, far)
            for name, now, then in (("far", far, first[r][1]), ("near", near, first[r][0])):
                row[f"{name}_{r:g}"] = float(np.sqrt(np.mean(np.sum((now - then)**2, axis=1)))
                                             / rms)
            row[f"far_rms_{r:g}"] = float(np.sqrt(np.mean(np.sum(far**2, axis=1))) / rms)
        rows.append(row)
        sim.step(cfg.dt_sei)
    # the kick's error: the far part at the cycle's middle against its time average over the
    # cycle (trapezoid over the k + 1 states), rms over particles, over the rms full field
    impulse = {}
    for r in RADII:
        f = np.array(fars[r])
        for k in (2, 4, 8, 16):
            mean = (f[1:k].sum(axis=0) + 0.5 * (f[0] + f[k])) / k
            impulse[f"{r:g}_{k}"] = float(np.sqrt(np.mean(np.sum((f[k // 2] - mean)**2, axis=1)))
                                          / rms0)
    return {"t_orbits": float(snap.t / T_ORBIT), "n": cfg.n, "rows": rows, "impulse": impulse}


def _seed_mean(values) -> tuple[float, float]:
    v = np.asarray(values, dtype=float)
    return float(v.mean()), float(v.std(ddof=1) / math.sqrt(len(v)))


def _difference(a: tuple, b: tuple) -> dict:
    diff, err = b[0] - a[0], math.hypot(a[1], b[1])
    return {"plain": a, "split": b, "difference": diff, "error": err,
            "within": abs(diff) <= 2 * err}


def table3() -> dict:
    """Each row of each far_every = 8 method against the plain direct32 step's same row."""
    out = {}
    for method, path, plain_path in TABLE3_SPLIT:
        if not (path.exists() and plain_path.exists()):
            continue
        split, plain = (json.loads(p.read_text()) for p in (path, plain_path))
        for n in [n for n in plain if n in split]:
            a = _seed_mean([r["vx_rms"] for r in plain[n]["runs"]])
            b = _seed_mean([r["vx_rms"] for r in split[n]["runs"]])
            out[f"{n} ({method})"] = _difference(a, b) | {
                "seeds_plain": [r["vx_rms"] for r in plain[n]["runs"]],
                "seeds_split": [r["vx_rms"] for r in split[n]["runs"]],
                "overlap_plain": max(r["max_overlap"] for r in plain[n]["runs"]),
                "overlap_split": max(r["max_overlap"] for r in split[n]["runs"]),
                "Q_plain": _seed_mean([r["Q"] for r in plain[n]["runs"]]),
                "Q_split": _seed_mean([r["Q"] for r in split[n]["runs"]])}
    return out


def k_series() -> dict:
    """Table 3's N 2460 row against far_every: 1 and 8 from the JSONs above, 4 and 16 from
    their runs, each summarised as validation/table3_seeds.py does."""
    from ringbox.paper.experiments import STRUCTURED_SETTLING_ORBITS
    from ringbox.paper.summary import summarize

    plain = json.loads(TABLE3_PLAIN.read_text())[K_ROW]["runs"]
    split = json.loads(TABLE3_SPLIT[0][1].read_text())[K_ROW]["runs"]
    values = {1: [r["vx_rms"] for r in plain], 8: [r["vx_rms"] for r in split]}
    for k in (4, 16):
        paths = [K_RUNS / f"far_every{k}_seed{seed}.h5" for seed in SEEDS]
        if all(p.exists() for p in paths):
            values[k] = [summarize(p, t_min_floor_orbits=STRUCTURED_SETTLING_ORBITS)["vx_rms"]
                         for p in paths]
    base = _seed_mean(values[1])
    return {k: _difference(base, _seed_mean(v)) | {"seeds": v} for k, v in sorted(values.items())}


def tree32_eight() -> dict:
    """N 2460 with tree32 over 8 seeds: seeds 1-4 from the JSONs of the first comparison, 5-8
    from their runs, plain step against far_every 8."""
    from ringbox.paper.experiments import STRUCTURED_SETTLING_ORBITS
    from ringbox.paper.summary import summarize

    first = {1: DOCS / "table3_tree32.json", 8: DOCS / "far_every_tree32.json"}
    values = {}
    for k, path in first.items():
        paths = [MORE_RUNS / f"far_every{k}_seed{seed}.h5" for seed in MORE_SEEDS]
        if not (path.exists() and all(p.exists() for p in paths)):
            return {}
        values[k] = ([r["vx_rms"] for r in json.loads(path.read_text())[K_ROW]["runs"]]
                     + [summarize(p, t_min_floor_orbits=STRUCTURED_SETTLING_ORBITS)["vx_rms"]
                        for p in paths])
    return _difference(_seed_mean(values[1]), _seed_mean(values[8])) | {
        "seeds_plain": values[1], "seeds_split": values[8]}


def table1() -> dict:
    found = {}
    for k in (1, 8):
        runs = []
        for seed in SEEDS:
            path = TABLE1_RUNS / f"far_every{k}_seed{seed}.h5"
            if not path.exists():
                return {}
            ts = open_run(path).timeseries
            ex = equilibrium(ts.t, ts.vx_rms, t_min=None)
            runs.append({"seed": seed, "vx_rms": float(ex.mean), "err": float(ex.err),
                         "fluct": float(ex.fluct), "orbits": float(ts.t[-1] / T_ORBIT),
                         "max_overlap": float(ts.max_overlap.max())})
        found[k] = runs
    a = _seed_mean([r["vx_rms"] for r in found[1]])
    b = _seed_mean([r["vx_rms"] for r in found[8]])
    return _difference(a, b) | {"runs": found}


def _k_reading(ks: dict) -> str:
    """What the far_every series says of a bias growing with k."""
    if len(ks) < 3:
        return ""
    shown = ", ".join(f"k {k} {100 * d['difference'] / d['plain'][0]:+.1f}% "
                      f"({d['difference'] / d['error']:+.1f} errors)"
                      for k, d in ks.items() if k != 1)
    return ("The tau 1.2 rows at k 8 all lie below the plain step, which together (they share "
            "the plain runs) hints at a drop of a few per cent; a drop from the far kick would "
            "grow with k, as the kick's error does, and on N 2460 it does not: " + shown + ".")


def _tree_reading(t8: dict) -> str:
    if not t8:
        return ""
    rel, err = (100 * t8[k] / t8["plain"][0] for k in ("difference", "error"))
    return (f" With tree32 over 8 seeds, though, far_every 8 lowers N 2460 by {-rel:.1f} +- "
            f"{err:.1f}% ({t8['difference'] / t8['error']:+.1f} errors): with the tree it is "
            "not validated. The far part is the tree's field less the exact near sum, so "
            "the tree's own error on near pairs, where it has one, goes into the far kick; "
            "why the tree and not the direct sum is not yet measured.")


def report(res: dict) -> str:
    ch = res["field_change"]
    lines = [
        "# SEI's multiple time steps against the plain step (validation/far_every.py)", "",
        "Made by `python validation/far_every.py` (after the two sweeps its docstring names). "
        "`far_every = k`: SEI kicks with the near self-gravity (pairs within `near_radius`, "
        "a C2 changeover from 1 at half of it to 0 at it) every step and with the far part "
        "(the solver's field minus the near part) once every k steps, at the middle of the k "
        "(integrators/sei.py). Runs: SEI at t_K/1000 with 4 collision checks and float32 "
        "direct gravity (the rows marked tree32: the tree with float32 lists), one numba "
        "thread each, two at a time on this 2-core machine.", "",
        "## How fast the far field changes", "",
        f"From the last snapshot of the N 2460 tau 1.2 run (seed 1, far_every 8, t = "
        f"{ch['t_orbits']:.0f} t_K), {CHANGE_STEPS} plain SEI steps: the rms change of each "
        "part since the first step, over the rms full field (float64 direct sum).", "",
        "| steps | " + " | ".join(f"far, r {r:g}" for r in RADII) + " | "
        + " | ".join(f"near, r {r:g}" for r in RADII) + " |",
        "|---|" + "---|" * (2 * len(RADII))]
    for row in ch["rows"]:
        if row["step"] in (1, 2, 4, 8, 16):
            lines.append(f"| {row['step']} | " + " | ".join(
                f"{row[f'far_{r:g}']:.2e}" for r in RADII) + " | " + " | ".join(
                f"{row[f'near_{r:g}']:.2e}" for r in RADII) + " |")
    rms = ", ".join(f"{ch['rows'][0][f'far_rms_{r:g}']:.2f} (r {r:g})" for r in RADII)
    lines += ["", f"The far part's own rms, as a fraction of the full field's: {rms}.", "",
              "The far kick's own error: the far part at the middle of k steps against its "
              "time average over them (trapezoid over the k + 1 states), rms over the "
              "particles, over the rms full field:", "",
              "| near_radius | k 2 | k 4 | k 8 | k 16 |", "|---|---|---|---|---|"]
    for r in RADII:
        lines.append(f"| {r:g} | " + " | ".join(f"{ch['impulse'][f'{r:g}_{k}']:.1e}"
                                               for k in (2, 4, 8, 16)) + " |")
    lines.append("")
    t3 = res["table3"]
    if t3:
        lines += ["## Table 3's first rows (tau 1.2, 30 t_K, 4 seeds)", "",
                  "The plain step is float32 direct gravity (validation/table3_seeds.toml) "
                  "but in the last row, the plain step with tree32 (validation/"
                  "table3_tree32_n2460.toml); far_every 8 with the far part from the solver "
                  "in brackets.", "",
                  "| N (far_every 8's solver) | plain vx_rms | far_every 8 | difference | "
                  "within 2 errors | Q plain | Q far_every 8 | deepest overlap plain | "
                  "far_every 8 |",
                  "|---|---|---|---|---|---|---|---|---|"]
        for n, d in t3.items():
            lines.append(
                f"| {n} | {d['plain'][0]:.3f} ± {d['plain'][1]:.3f} | {d['split'][0]:.3f} ± "
                f"{d['split'][1]:.3f} | {d['difference']:+.3f} ± {d['error']:.3f} | "
                f"{'yes' if d['within'] else 'NO'} | {d['Q_plain'][0]:.2f} | "
                f"{d['Q_split'][0]:.2f} | {d['overlap_plain']:.3f} | {d['overlap_split']:.3f} |")
        lines += [""] + [f"- N {n}, each seed's vx_rms: plain "
                         + ", ".join(f"{v:.3f}" for v in d["seeds_plain"]) + "; far_every 8 "
                         + ", ".join(f"{v:.3f}" for v in d["seeds_split"]) for n, d in t3.items()]
        lines.append("")
    t8 = res["tree32_eight"]
    if t8:
        lines += ["## Table 3's N 2460 row with tree32 over 8 seeds", "",
                  "Seeds 1-4 as above, 5-8 from validation/far_every_tree32_more.toml: plain "
                  f"step {t8['plain'][0]:.3f} ± {t8['plain'][1]:.3f}, far_every 8 "
                  f"{t8['split'][0]:.3f} ± {t8['split'][1]:.3f}: difference "
                  f"{t8['difference']:+.3f} ± {t8['error']:.3f} "
                  f"({t8['difference'] / t8['error']:+.1f} errors, "
                  f"{'within' if t8['within'] else 'OUTSIDE'} 2).", "",
                  "- plain: " + ", ".join(f"{v:.3f}" for v in t8["seeds_plain"]),
                  "- far_every 8: " + ", ".join(f"{v:.3f}" for v in t8["seeds_split"]), ""]
    ks = res["k_series"]
    if len(ks) > 2:
        lines += ["## Table 3's N 2460 row against far_every (direct32, 4 seeds, 30 t_K)", "",
                  "| far_every | vx_rms | difference from 1 | in errors |", "|---|---|---|---|"]
        for k, d in ks.items():
            lines.append(f"| {k} | {d['split'][0]:.3f} ± {d['split'][1]:.3f} | "
                         + ("—" if k == 1 else f"{d['difference']:+.3f} ± {d['error']:.3f}")
                         + " | " + ("—" if k == 1 else f"{d['difference'] / d['error']:+.1f}")
                         + " |")
        lines.append("")
    t1 = res["table1"]
    if t1:
        lines += ["## Table 1's tau 0.4 (N 1600, 20 orbits, 4 seeds, MSER averages)", "",
                  f"plain {t1['plain'][0]:.3f} ± {t1['plain'][1]:.3f}, far_every 8 "
                  f"{t1['split'][0]:.3f} ± {t1['split'][1]:.3f}: difference "
                  f"{t1['difference']:+.3f} ± {t1['error']:.3f} "
                  f"({'within' if t1['within'] else 'OUTSIDE'} 2 errors).", "",
                  "| far_every | seed | vx_rms | err | fluct | deepest overlap |",
                  "|---|---|---|---|---|---|"]
        for k, runs in t1["runs"].items():
            for r in runs:
                lines.append(f"| {k} | {r['seed']} | {r['vx_rms']:.3f} | {r['err']:.3f} | "
                             f"{r['fluct']:.3f} | {r['max_overlap']:.3f} |")
        lines.append("")
    rows = [(f"Table 3 N {n}", d) for n, d in t3.items()] + ([("Table 1 tau 0.4", t1)] if t1
                                                              else [])
    if rows:
        inside = all(d["within"] for _, d in rows)
        lines += ["## Reading", ""]
        lines += [("Every row is within 2 errors of the plain step's" if inside else
                   "Not every row is within 2 errors of the plain step's") + ": "
                  + "; ".join(f"{name} {100 * d['difference'] / d['plain'][0]:+.1f}% "
                              f"(2 errors: {200 * d['error'] / d['plain'][0]:.1f}%)"
                              for name, d in rows)
                  + ". That is what these seeds resolve: a change of vx_rms by a few per cent "
                  "would not show. " + _k_reading(res["k_series"]) + _tree_reading(
                      res["tree32_eight"]) + " The far kick's own error at k 8 and near_radius 3, "
                  f"{ch['impulse']['3_8']:.1e} of the rms field, is below the tree's median "
                  "force error at theta 0.5 (2.2e-3 on a wake state, docs/validation/"
                  "accuracy.md), which the same kind of comparison found to change nothing "
                  "measurable; it grows about linearly with k (the far part follows each "
                  "particle's path through the wakes, and collisions kink the paths), and "
                  "near_radius 4 buys little over 3 at twice the near sum's cost. RingConfig "
                  "keeps far_every = 1; far_every = 8 with near_radius 3 and float32 direct "
                  "gravity is the validated fast option the benchmarks time (`direct32+far8`, "
                  "docs/guide/performance.md).", ""]
    return "\n".join(lines)


def main() -> dict:
    res = {"field_change": field_change(), "table3": table3(), "table1": table1(),
           "k_series": k_series(), "tree32_eight": tree32_eight()}
    (DOCS / "far_every.json").write_text(json.dumps(res, indent=1, default=float) + "\n")
    (DOCS / "far_every.md").write_text(report(res))
    print(report(res))
    return res


if __name__ == "__main__":
    main()
