"""ringbox against REBOUND on REBOUND's own Saturn's-rings shearing sheet: a size distribution.

    python validation/rebound_rings.py            # run what is missing (both codes), then report
    python validation/rebound_rings.py --report   # only rebuild docs/validation/rebound_rings.md

The ring (REBOUND's shearing-sheet example, validation/rebound_rings_peer.py has its source):
Omega = 1.3143527e-4 1/s (Saturn at a = 1.3e8 m), surface density 400 kg/m^2, particle
density 400 kg/m^3, radii dN/dr ~ r^-3 from 1 to 4 m, a 200 x 200 m box. Two cases, each for
SEEDS seeds: "bridges", REBOUND's example as published (Bridges et al. 1984, eps = (v/v_c)^-0.234
capped at 1, v_c = 0.0077 cm/s), and "constant" (eps = 0.5).

Each code starts from its own initial conditions and runs its own method: REBOUND its example's
(SEI at 1e-3 orbit, tree gravity with softening 0.1 m, tree collisions, bouncing spheres that stay
overlapped until they part, a minimum collision velocity); ringbox the ring given in SI through
its physical front end (``PhysicalRing``), SEI with direct gravity (no softening) at DT_SEI_K steps
an orbit, hard spheres with overlap removal. Both are measured the same way at the same cadence
from their states (``state_stats``): number- and mass-weighted rms peculiar velocities, the
number- and mass-weighted rms height z (the scale height), and the impacts per particle per
orbit between samples. Each quantity's value for a run is its mean over t >= T_MIN orbits; a
code's value is the mean over its seeds, with the standard error of that mean (the spread of the
seeds / sqrt(seeds)); the per-run error from the autocorrelation time is reported beside it.
Run files go to runs/rebound_rings/ (not committed; finished ones are read back, unfinished
ringbox runs resume from their checkpoints); the results to docs/validation/rebound_rings.json
and .md.

Cost on the 2-core machine (one process per code at a time): see the report's wall seconds.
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

from ringbox.analysis.dispersion import autocorrelation_time
from ringbox.core.box import peculiar
from ringbox.core.config import RingConfig
from ringbox.core.physical import PhysicalRing
from ringbox.core.runfile import open_run
from ringbox.core.simulation import Simulation
from ringbox.core.units import T_ORBIT, PhysicalScale

ROOT = Path(__file__).resolve().parent.parent
OUT = ROOT / "runs" / "rebound_rings"
PEER = ROOT / "validation" / "rebound_rings_peer.py"
DOC = ROOT / "docs" / "validation" / "rebound_rings"

OMEGA = 0.00013143527  # 1/s, REBOUND's example
RING = dict(planet="saturn", omega=OMEGA, density=400.0, r_min=1.0, r_max=4.0, size_index=3.0,
            sigma=400.0, lx=200.0, ly=200.0)
CASES = {"bridges": dict(restitution="bridges"),
         "constant": dict(restitution="constant", epsilon=0.5)}
SEEDS = (1, 2, 3)
ORBITS = 10.0
T_MIN = 5.0  # orbits: both codes have settled by then (the report's time series show it)
SAMPLE_EVERY = 0.05  # orbits, both codes
# ringbox's SEI step: its default t_K / 1000 lets the 1 m particles (r_min = r_max / 4, whose
# contact distance bounds the approach per step) overlap by up to 0.45 of a contact distance in
# the first orbit, the runaway warning's depth; t_K / 2000 halves that (overlaps scale with the
# step, docs/validation/sei_dt.md).
DT_SEI_K = 2000
# ringbox again, for the bridges case, with one of REBOUND's choices each: its step (t_K / 1000)
# and its gravity (a tree of opening angle sqrt(0.5), REBOUND's opening_angle2 = 0.5): how much
# of a difference each makes
VARIANTS = {"dt1000": dict(dt_sei=T_ORBIT / 1000),
            "dt4000": dict(dt_sei=T_ORBIT / 4000),
            "tree": dict(gravity="tree", tree_theta=math.sqrt(0.5))}
# and REBOUND at ringbox's step (t_K / 2000), its only change to problem.c
REBOUND_VARIANTS = {"dt2000": 1.0 / DT_SEI_K}
VARIANT_CASES = ("bridges",)
QUANTITIES = ("vx_rms", "vy_rms", "vz_rms", "vx_rms_m", "vy_rms_m", "vz_rms_m", "z_rms",
              "z_rms_m", "collision_frequency")
UNITS = {"collision_frequency": "1/t_K", "z_rms": "m", "z_rms_m": "m"}  # the rest mm/s


def ringbox_config(case: str, seed: int, variant: str = "") -> RingConfig:
    ring = PhysicalRing(**RING, **CASES[case])
    params = dict(integrator="sei", gravity="direct", dt_sei=T_ORBIT / DT_SEI_K, orbits=ORBITS,
                  snapshot_every=SAMPLE_EVERY, checkpoint_every=1.0)
    params.update(VARIANTS.get(variant, {}))
    return RingConfig(**ring.config_inputs(), seed=seed, **params)


def state_stats(pos, vel, mass) -> dict:
    """The sample both codes are measured by: rms peculiar velocities and heights, number- and
    mass-weighted (Hill or SI: whatever units pos and vel are in, with Omega = 1 for the shear
    when in Hill units; REBOUND's script applies its own Omega)."""
    u = peculiar(pos, vel)
    w = mass / mass.sum()
    out = {}
    for k, axis in enumerate("xyz"):
        out[f"v{axis}_rms"] = float(np.sqrt(np.mean(u[:, k] ** 2)))
        out[f"v{axis}_rms_m"] = float(np.sqrt(w @ u[:, k] ** 2))
    out["z_rms"] = float(np.sqrt(np.mean(pos[:, 2] ** 2)))
    out["z_rms_m"] = float(np.sqrt(w @ pos[:, 2] ** 2))
    return out


def run_ringbox(case: str, seed: int, variant: str = "") -> Path:
    path = OUT / f"ringbox_{case}{variant}_seed{seed}.h5"
    wall = path.with_suffix(".wall")
    if wall.exists():
        return path
    t0 = time.perf_counter()
    if path.exists() and open_run(path).checkpoint:
        Simulation.resume(path).run()
    else:
        Simulation(ringbox_config(case, seed, variant)).run(output=path, force=True)
    wall.write_text(f"{time.perf_counter() - t0:.1f}\n")
    return path


def run_rebound(case: str, seed: int, variant: str = "") -> Path:
    path = OUT / f"rebound_{case}{variant}_seed{seed}.json"
    if path.exists():
        return path
    dt = ["--dt-orbits", repr(REBOUND_VARIANTS[variant])] if variant else []
    law = ["--law", "bridges"] if case == "bridges" else ["--law", "constant", "--epsilon",
                                                          str(CASES[case]["epsilon"])]
    subprocess.run([sys.executable, str(PEER), "--seed", str(seed), "--orbits", str(ORBITS),
                    "--sample-every", str(SAMPLE_EVERY), *law, *dt, "--out", str(path)],
                   check=True)
    return path


def ringbox_series(path: Path) -> dict:
    """The run's samples in SI (mm/s, m; t in orbits): its snapshots, measured by state_stats,
    and the impacts per particle per orbit between them (from the timeseries' counts)."""
    run = open_run(path)
    scale = PhysicalScale.from_dict(run.config["scale"])
    rows = []
    for i in range(run.n_snapshots):
        s = run.snapshot(i)
        rows.append({"t": s.t / T_ORBIT, **state_stats(s.pos, s.vel, s.mass)})
    series = {k: np.array([r[k] for r in rows]) for k in rows[0]}
    for k in series:
        if k.startswith("v"):
            series[k] = series[k] * scale.velocity_unit * 1e3
        elif k.startswith("z"):
            series[k] = series[k] * scale.r_h
    ts = run.timeseries
    n = int(run.config["n"])
    counts = np.cumsum(ts.n_collisions)
    at = np.searchsorted(ts.t, series["t"] * T_ORBIT - 1e-9, side="left")
    at = np.minimum(at, len(counts) - 1)
    freq = np.full(len(series["t"]), np.nan)
    freq[1:] = np.diff(counts[at]) / (n * np.diff(series["t"]))
    series["collision_frequency"] = freq
    series["n"] = n
    series["tau"] = float(np.pi * np.sum((run.particles["radius"] * scale.r_h) ** 2)
                          / (RING["lx"] * RING["ly"]))
    return series


def rebound_series(path: Path) -> dict:
    d = json.loads(path.read_text())
    t_orbit = 2 * math.pi / d["setup"].get("OMEGA", OMEGA)
    series = {"t": np.asarray(d["t"]) / t_orbit}
    for k in QUANTITIES[:-1]:
        series[k] = np.asarray(d[k]) * (1e3 if k.startswith("v") else 1.0)
    n = len(d["radius"])
    coll = np.asarray(d["collisions"], dtype=float)
    freq = np.full(len(series["t"]), np.nan)
    freq[1:] = coll[1:] / (n * np.diff(series["t"])) if len(coll) == len(series["t"]) else \
        coll[: len(series["t"]) - 1] / (n * np.diff(series["t"]))
    series["collision_frequency"] = freq
    series["n"] = n
    series["wall_s"] = d.get("wall_s")
    series["tau"] = float(np.pi * np.sum(np.asarray(d["radius"]) ** 2)
                          / (RING["lx"] * RING["ly"]))
    return series


def run_means(series: dict) -> dict:
    """Each quantity's mean over t >= T_MIN, with its error from the autocorrelation time."""
    sel = series["t"] >= T_MIN - 1e-9
    out = {}
    for k in QUANTITIES:
        x = series[k][sel]
        x = x[np.isfinite(x)]
        tau = autocorrelation_time(x)
        out[k] = {"mean": float(x.mean()), "err": float(x.std() * math.sqrt(tau / len(x)))}
    return out


def combine(runs: list[dict]) -> dict:
    """Per quantity: the mean over seeds, the standard error of that mean (seed spread /
    sqrt(seeds)) and the root-mean-square per-run autocorrelation error / sqrt(seeds)."""
    out = {}
    for k in QUANTITIES:
        means = np.array([r[k]["mean"] for r in runs])
        errs = np.array([r[k]["err"] for r in runs])
        m = len(means)
        out[k] = {"mean": float(means.mean()),
                  "seed_err": float(means.std(ddof=1) / math.sqrt(m)) if m > 1 else math.nan,
                  "acf_err": float(np.sqrt(np.mean(errs**2)) / math.sqrt(m)),
                  "per_seed": [float(v) for v in means]}
    return out


def report() -> dict:
    result = {"parameters": {"ring": RING, "cases": CASES, "seeds": list(SEEDS),
                             "orbits": ORBITS, "t_min_orbits": T_MIN,
                             "sample_every_orbits": SAMPLE_EVERY,
                             "ringbox": {"integrator": "sei", "gravity": "direct",
                                         "dt_sei": f"t_K / {DT_SEI_K}"}},
              "cases": {}}
    for case in CASES:
        entry = {}
        codes = [("ringbox", ringbox_series, "ringbox_{c}_seed{s}.h5"),
                 ("rebound", rebound_series, "rebound_{c}_seed{s}.json")]
        if case in VARIANT_CASES:
            codes[1:1] = [(f"ringbox_{v}", ringbox_series, f"ringbox_{{c}}{v}_seed{{s}}.h5")
                          for v in VARIANTS]
            codes += [(f"rebound_{v}", rebound_series, f"rebound_{{c}}{v}_seed{{s}}.json")
                      for v in REBOUND_VARIANTS]
        for code, series_of, name in codes:
            paths = [OUT / name.format(c=case, s=s) for s in SEEDS]
            done = [p for p in paths if p.exists() and (code.startswith("rebound")
                                                        or p.with_suffix(".wall").exists())]
            if not done:
                continue
            series = [series_of(p) for p in done]
            walls = [float(p.with_suffix(".wall").read_text()) if code.startswith("ringbox")
                     else s["wall_s"] for p, s in zip(done, series, strict=True)]
            entry[code] = {"seeds": len(done), "n": [int(s["n"]) for s in series],
                           "tau": [round(s["tau"], 4) for s in series],
                           "wall_s": [round(w, 1) for w in walls],
                           **combine([run_means(s) for s in series])}
        result["cases"][case] = entry
    DOC.parent.mkdir(parents=True, exist_ok=True)
    DOC.with_suffix(".json").write_text(json.dumps(result, indent=1) + "\n")
    DOC.with_suffix(".md").write_text(markdown(result))
    return result


READING = """## Reading

The errors are the spread of 3 seeds over sqrt(3): with 2 degrees of freedom each is itself
uncertain by about half, so differences of 2-3 such errors are not significant on their own.

- **The in-plane dispersions agree** (number- and mass-weighted vx, vy) within 1.5 combined
  seed errors in both cases, at every ringbox step and with either gravity, and so does the
  mass-weighted vx that sets Toomre's Q. Both codes find the size distribution's signature: the
  small particles are hotter (mass-weighted vx about 0.8 of the number-weighted) and spread
  thicker (mass-weighted z_rms about 0.7 of the number-weighted).
- **ringbox's step**: t_K / 1000, 2000 and 4000 give vx_rms 1.71, 1.81, 1.72 and z_rms 5.90, 6.13,
  5.97 m (bridges): no trend with the step beyond the seeds' scatter, so the default t_K / 2000
  result is the high one of three equivalent answers. REBOUND's two steps agree with each other
  too (its collision count aside).
- **The vertical dispersion and the scale height disagree by a few per cent**: ringbox's vz_rms
  is 1-4 % and its z_rms 3-7 % above REBOUND's, at every ringbox step, with REBOUND's tree
  gravity (opening angle sqrt(0.5)) too, in both cases (bridges z_rms +1 to +6.5 errors over the
  four ringbox variants, constant
  +2). The remaining differences of method are not isolated here: REBOUND's bouncing spheres stay
  overlapped until they part (no overlap removal) with a minimum collision velocity, and its
  gravity is softened by 0.1 m; ringbox removes each overlap along the line of centres (the
  paper's Eqs. 8-9), which moves particles in z in a layer a few particles thick.
- **Collision frequencies are not the same observable** in the two codes: REBOUND counts every
  step on which an overlapping pair approaches, so a lasting contact counts again and again (16
  per particle per orbit at its step, 18 at half of it), while ringbox's overlap removal ends the
  contact at once (12.4-13.5 at its three steps); with eps = 0.5 REBOUND's overlapped pairs make
  its count 1.6 times ringbox's.
- **Cost**: at the same step (t_K / 1000) ringbox (direct, exact gravity, one thread) took
  27-29 s for 10 orbits and REBOUND (tree gravity, one thread) 118-165 s on the same shared
  2-core machine (wall seconds under different loads: a rough ratio, 4-6x).
"""


def markdown(result: dict) -> str:
    lines = ["# ringbox and REBOUND on REBOUND's Saturn's-rings sheet", "",
             "Made by `python validation/rebound_rings.py` (its docstring: the setup, the "
             "methods, how each number is measured); the numbers are in `rebound_rings.json`.",
             "", f"Each value: mean over seeds of each run's mean over t >= {T_MIN:g} orbits "
             f"(runs of {ORBITS:g} orbits, samples every {SAMPLE_EVERY:g} orbit), +- the "
             "standard error over the seeds; [the per-run autocorrelation error / sqrt(seeds)]."
             " Velocities in mm/s, heights in m, collision frequency in impacts per particle "
             "per orbit. diff/err: (ringbox - REBOUND) / the combined seed errors.", ""]
    for case, entry in result["cases"].items():
        if not {"ringbox", "rebound"} <= set(entry):
            lines += [f"## {case}", "", "(not run yet)", ""]
            continue
        codes = list(entry)
        lines += [f"## {case}", ""]
        for c in codes:
            e = entry[c]
            lines.append(f"- {c}: {e['seeds']} seeds, N {e['n']}, tau {e['tau']}, wall "
                         f"{e['wall_s']} s")
        head = " | ".join(codes)
        ours = [c for c in codes if c.startswith("ringbox")]
        lines += ["", f"| quantity | {head} | ({' ; '.join(ours)}) - rebound, in errors |",
                  "|---" * (len(codes) + 2) + "|"]
        for k in QUANTITIES:
            cells = [f"{entry[c][k]['mean']:.4g} +- {entry[c][k]['seed_err']:.2g} "
                     f"[{entry[c][k]['acf_err']:.2g}]" for c in codes]
            b = entry["rebound"][k]
            zs = []
            for c in ours:
                a = entry[c][k]
                err = math.hypot(a["seed_err"], b["seed_err"])
                zs.append(f"{(a['mean'] - b['mean']) / err:+.1f}" if err > 0 else "nan")
            lines.append(f"| {k} | {' | '.join(cells)} | {' ; '.join(zs)} |")
        lines.append("")
    lines.append(READING)
    return "\n".join(lines) + "\n"


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--report", action="store_true", help="only rebuild the report")
    p.add_argument("--code", choices=("ringbox", "rebound", "both"), default="both")
    args = p.parse_args(argv)
    if not args.report:
        OUT.mkdir(parents=True, exist_ok=True)
        for case in CASES:
            for seed in SEEDS:
                if args.code in ("rebound", "both"):
                    run_rebound(case, seed)
                if args.code in ("ringbox", "both"):
                    run_ringbox(case, seed)
        for case in VARIANT_CASES:
            for seed in SEEDS:
                for variant in VARIANTS if args.code in ("ringbox", "both") else ():
                    run_ringbox(case, seed, variant)
                for variant in REBOUND_VARIANTS if args.code in ("rebound", "both") else ():
                    run_rebound(case, seed, variant)
    print(markdown(report()))


if __name__ == "__main__":
    main()
