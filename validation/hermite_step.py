"""Hermite's step criterion: Eq. 10 (the paper's) against Aarseth's (hermite_step="aarseth").

Two parts, both recorded in docs/validation/hermite_step.{md,json}:

1. **Accuracy per step, known answers.** The self-gravitating pair of tests/test_hermite.py
   (two particles a Hill radius apart on a Kepler orbit, pulled apart by the tide), run to
   t = 2 / Omega with each criterion at several coefficients; its error against a fixed-step
   reference of 3200 steps (4th order, converged to 1e-12) and its number of steps. And the
   free epicycles of tests/test_hermite.py to t = 32 / Omega (no gravity: the criterion alone
   sets the steps). These say how much accuracy each criterion buys per step.
2. **The ring.** Table 1's tau 0.4 case (N 1600, 68.3 r_h, epsilon 0.5, r_h/2r_p 0.82), the
   same initial state, run ORBITS orbits with each criterion at its default: steps per orbit
   (after the first orbit: the start-up state is hotter), the equilibrium vx_rms (mean after
   the MSER relaxation, error of the mean), the deepest overlap, wall seconds per orbit.

    NUMBA_NUM_THREADS=1 python validation/hermite_step.py [--orbits 20] [--seeds 1,2]
    python validation/hermite_step.py --report     # rebuild the report from the runs

Runs go to runs/hermite_step/ (kept; finished ones are read back, killed ones resumed).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

from ringbox.analysis import equilibrium
from ringbox.core.config import RingConfig
from ringbox.core.runfile import open_run
from ringbox.core.units import T_ORBIT
from ringbox.tools.sweep import run_task, status

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))  # the pair and the epicycles of the unit tests

RING = dict(n=1600, lx=68.3, ly=68.3, epsilon=0.5, rh_ratio=0.82, snapshot_every=1.0,
            checkpoint_every=0.5, integrator="hermite")
CRITERIA = {"eq10": dict(hermite_step="eq10"), "aarseth": dict(hermite_step="aarseth")}
PAIR_ALPHAS = (0.04, 0.02, 0.01, 0.005)
PAIR_ETAS = (0.08, 0.04, 0.02, 0.01, 0.005)
T_PAIR = 2.0
T_FREE = 32.0
MIN_EQ_ORBITS = 10.0  # a run stopped before this gives no equilibrium vx_rms
TARGET_ERROR = 1e-6  # the error at which the criteria's costs are compared


def _adaptive(sim, t_end):
    n = 0
    while sim.t < t_end * (1 - 1e-12):
        sim.step(min(sim.timestep(), t_end - sim.t))
        n += 1
    return n


def pair_study() -> list[dict]:
    from test_hermite import PAIR_BOX, pair_state

    from ringbox.core.simulation import Simulation

    pos, vel = pair_state()
    base = dict(n=2, lx=PAIR_BOX, ly=PAIR_BOX, collisions=False, dt_max=1.0)
    ref = Simulation(RingConfig(**base), pos=pos, vel=vel)
    for _ in range(3200):
        ref.step(T_PAIR / 3200)
    rows = []
    for crit, key, values in (("eq10", "alpha", PAIR_ALPHAS), ("aarseth", "eta_aarseth",
                                                               PAIR_ETAS)):
        for value in values:
            sim = Simulation(RingConfig(**base, hermite_step=crit, **{key: value}), pos=pos,
                             vel=vel)
            n = _adaptive(sim, T_PAIR)
            err = max(np.abs(sim.pos - ref.pos).max(), np.abs(sim.vel - ref.vel).max())
            rows.append({"case": "pair", "criterion": crit, key: value, "steps": n,
                         "error": float(err)})
    return rows


def free_study() -> list[dict]:
    from test_hermite import LX, LY, box_err, epicycle

    from ringbox.core.simulation import Simulation

    p0, v0 = epicycle(0.0, 0.0)
    p_end, v_end = epicycle(T_FREE, T_FREE)
    base = dict(n=len(p0), lx=LX, ly=LY, gravity="none", collisions=False, dt_max=1.0)
    rows = []
    for crit, key, values in (("eq10", "alpha", PAIR_ALPHAS), ("aarseth", "eta_aarseth",
                                                               PAIR_ETAS)):
        for value in values:
            sim = Simulation(RingConfig(**base, hermite_step=crit, **{key: value}), pos=p0,
                             vel=v0)
            n = _adaptive(sim, T_FREE)
            err = max(box_err(sim.pos, p_end), np.abs(sim.vel - v_end).max())
            rows.append({"case": "free epicycles", "criterion": crit, key: value, "steps": n,
                         "error": float(err)})
    return rows


def ring_path(crit: str, seed: int) -> Path:
    return ROOT / "runs" / "hermite_step" / f"tau0.4_{crit}_seed{seed}.h5"


def ring_inputs(crit: str, seed: int, orbits: float) -> dict:
    return dict(RING, **CRITERIA[crit], seed=seed, orbits=orbits)


def ring_runs(orbits: float, seeds) -> None:
    for seed in seeds:
        for crit in CRITERIA:
            path = ring_path(crit, seed)
            path.parent.mkdir(parents=True, exist_ok=True)
            t0 = time.perf_counter()
            out = run_task(str(path), ring_inputs(crit, seed, orbits))
            print(f"{path.name}: {out['status']} -> finished in {time.perf_counter() - t0:.0f} s",
                  flush=True)


def ring_row(crit: str, seed: int, orbits: float) -> dict | None:
    """The run's row; a run stopped early (killed) gives its steps an orbit and its overlaps so
    far, and its vx_rms only from MIN_EQ_ORBITS on."""
    path = ring_path(crit, seed)
    if not path.exists():
        return None
    status(path, RingConfig(**ring_inputs(crit, seed, orbits)))  # the asked config, or raise
    run = open_run(path)
    ts = run.timeseries
    t = ts.t / T_ORBIT
    late = t >= 1.0
    if late.sum() < 2:
        return None
    steps = np.diff(ts.n_steps[late]).sum() / (t[late][-1] - t[late][0])
    row = {"case": "Table 1 tau 0.4", "criterion": crit, "seed": seed, "orbits": orbits,
           "reached_orbits": float(t[-1]), "steps_per_orbit": float(steps),
           "deepest_overlap_after_1": float(ts.max_overlap[late].max()),
           "vx_rms": None, "vx_rms_err": None, "vx_rms_fluct": None, "t_min_orbits": None}
    if t[-1] >= MIN_EQ_ORBITS:
        eq = equilibrium(ts.t, ts.vx_rms)
        row.update(vx_rms=float(eq.mean), vx_rms_err=float(eq.err),
                   vx_rms_fluct=float(eq.fluct), t_min_orbits=float(eq.t_min / T_ORBIT))
    wall = path.with_suffix(".wall")
    seconds = sum(float(line.split()[-1]) for line in wall.read_text().split("\n") if line) \
        if wall.exists() else None
    row["wall_s_per_orbit"] = None if seconds is None else seconds / orbits
    return row


def _steps_for(rows: list[dict], error: float) -> str:
    """Steps at which the error would be ``error``: from the two rows that bracket it
    (log-log), else from the nearest row at the scheme's 4th order (said)."""
    pts = sorted((r["steps"], r["error"]) for r in rows)
    for (n0, e0), (n1, e1) in zip(pts, pts[1:], strict=False):
        if e1 <= error <= e0:
            f = math.log(error / e0) / math.log(e1 / e0)
            return f"{math.exp(math.log(n0) + f * math.log(n1 / n0)):.3g}"
    n, e = min(pts, key=lambda p: abs(math.log(p[1] / error)))
    return f"{n * (e / error) ** 0.25:.3g} (from {n} steps at order 4)"


def jump_study(seed: int) -> dict | None:
    """Why the ring's a2, a3 go wrong: from the Eq. 10 run's last checkpoint, one Hermite step of
    h0 / k (h0 the criterion's step) for k = 1, 4, 16, 64 without collisions; the acceleration
    at its end minus the one at its start, less h j0, should vanish as h^2. What stays as h -> 0
    is a jump of the nearest-image force: a pair whose separation crosses half the box swaps
    the image that pulls, 2 G m / (L/2)^2 for one pair."""
    import shutil
    import tempfile

    from ringbox.core.integrators.hermite import _norm
    from ringbox.core.kernels.hill import derivatives
    from ringbox.core.simulation import Simulation
    from ringbox.core.units import MASS, G

    src = ring_path("eq10", seed)
    if not src.exists():
        return None
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "copy.h5"
        shutil.copy(src, path)
        sim = Simulation.resume(path)
        prep = sim.prepare()
        h0 = sim.timestep(prep)
        a0, j0 = prep
        out = {"h0": h0, "k": [], "max_excess": [], "n_above_1e-4": []}
        for k in (1, 4, 16, 64):
            h = h0 / k
            x1, v1, g1, jg1 = sim.integrator.advance(sim.state, h, prep, None)
            a1, _ = derivatives(x1, v1, g1, jg1)
            excess = _norm(a1 - a0 - h * j0)
            out["k"].append(k)
            out["max_excess"].append(float(excess.max()))
            out["n_above_1e-4"].append(int((excess > 1e-4).sum()))
        sim.writer.close()
    half = min(RING["lx"], RING["ly"]) / 2
    out["one_pair_flip"] = float(2 * G * MASS / half**2)
    aarseth = ring_path("aarseth", seed)
    if aarseth.exists():  # the carried a3 of the Aarseth run's checkpoint
        a3 = _norm(open_run(aarseth).checkpoint["a3"])
        out["aarseth_a3_max"], out["aarseth_a3_median"] = float(a3.max()), float(np.median(a3))
    return out


def report(rows: list[dict], orbits: float, seeds) -> None:
    out = ROOT / "docs" / "validation"
    jump = jump_study(seeds[0])
    (out / "hermite_step.json").write_text(json.dumps(
        {"command": " ".join(sys.argv), "ring": RING, "orbits": orbits, "rows": rows,
         "jump": jump}, indent=1) + "\n")
    lines = ["# Hermite's step: Eq. 10 against Aarseth's criterion", "",
             "Made by `python validation/hermite_step.py` (the module docstring says what it "
             "runs); the numbers are in `hermite_step.json`.", "",
             "## Accuracy per step (known answers)", "",
             "| case | criterion | coefficient | steps | error |", "|---|---|---|---|---|"]
    for r in rows:
        if r["case"] in ("pair", "free epicycles"):
            coef = f"alpha {r['alpha']:g}" if "alpha" in r else f"eta {r['eta_aarseth']:g}"
            lines.append(f"| {r['case']} | {r['criterion']} | {coef} | {r['steps']} | "
                         f"{r['error']:.3g} |")
    lines += ["", f"Steps for an error of {TARGET_ERROR:g} (log-log interpolation of the rows "
              "above; the Eq. 10 free epicycles spend theirs where the vertical motion takes "
              "|a| through zero, twice an orbit):", ""]
    for case in ("pair", "free epicycles"):
        for crit in CRITERIA:
            sel = [r for r in rows if r["case"] == case and r["criterion"] == crit]
            lines.append(f"- {case}, {crit}: {_steps_for(sel, TARGET_ERROR)}")
    ring = [r for r in rows if r["case"] == "Table 1 tau 0.4"]
    lines += ["", f"## The ring: Table 1's tau 0.4 case, {orbits:g} orbits, seeds "
              f"{', '.join(map(str, seeds))}", "",
              "| criterion | seed | orbits run | steps/orbit (after orbit 1) | vx_rms ± error of "
              "the mean (fluctuation) | averaged from (t_K) | deepest overlap after orbit 1 | "
              "wall s/orbit |", "|---|---|---|---|---|---|---|---|"]
    for r in ring:
        wall = "—" if r["wall_s_per_orbit"] is None else f"{r['wall_s_per_orbit']:.3g}"
        vx = "—" if r["vx_rms"] is None else (
            f"{r['vx_rms']:.3f} ± {r['vx_rms_err']:.3f} ({r['vx_rms_fluct']:.2f})")
        t_min = "—" if r["t_min_orbits"] is None else f"{r['t_min_orbits']:.2g}"
        lines.append(f"| {r['criterion']} | {r['seed']} | {r['reached_orbits']:.3g} | "
                     f"{r['steps_per_orbit']:.0f} | {vx} | {t_min} | "
                     f"{r['deepest_overlap_after_1']:.3f} | {wall} |")
    if jump is not None:
        lines += ["", "## Why Aarseth's criterion shortens the ring's steps", "",
                  "From the Eq. 10 run's last checkpoint, one Hermite step of h0 / k (h0 = "
                  f"{jump['h0']:.3g} / Omega, the criterion's) without collisions: the largest "
                  "|a(t + h) - a(t) - h j(t)| over the particles, which a smooth acceleration "
                  "makes O(h^2), and how many particles exceed 1e-4:", "",
                  "| k | largest excess | particles above 1e-4 |", "|---|---|---|"]
        for k, e, c in zip(jump["k"], jump["max_excess"], jump["n_above_1e-4"], strict=True):
            lines.append(f"| {k} | {e:.3g} | {c} |")
        lines += ["", "The excess does not vanish as the step does: the acceleration jumps. One "
                  "pair whose separation crosses half the box swaps the image that pulls it, a "
                  f"jump of 2 G m / (L/2)^2 = {jump['one_pair_flip']:.2g}; the nearest-image "
                  "force (the paper's method) is discontinuous in time. Eq. 10 uses a and its "
                  "jerk only and does not see it; Aarseth's a2, a3 are differences of a "
                  "divided by h^2 and h^3 and turn the jump into an a3 of "
                  f"{jump.get('aarseth_a3_max', math.nan):.2g} r_h Omega^5 at most (median "
                  f"{jump.get('aarseth_a3_median', math.nan):.2g}; the Aarseth run's "
                  "checkpoint) against |a| of order 1-10, so its steps are 3x shorter "
                  "than Eq. 10's, not longer. The criterion is right where the force is smooth "
                  "(the pair, the free epicycles above); for the ring it would need the "
                  "gravity's second derivative from a kernel (snap, with the image of each pair "
                  "held fixed through the step) instead of differences. Eq. 10 stays the "
                  "default."]
    (out / "hermite_step.md").write_text("\n".join(lines) + "\n")
    print(out / "hermite_step.md")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--orbits", type=float, default=20.0)
    ap.add_argument("--seeds", default="1")
    ap.add_argument("--report", action="store_true", help="only rebuild the report")
    ap.add_argument("--no-ring", action="store_true", help="only the known-answer part")
    args = ap.parse_args(argv)
    seeds = [int(s) for s in args.seeds.split(",")]
    if not args.report and not args.no_ring:
        ring_runs(args.orbits, seeds)
    rows = pair_study() + free_study()
    rows += [r for seed in seeds for crit in CRITERIA
             if (r := ring_row(crit, seed, args.orbits)) is not None]
    report(rows, args.orbits, seeds)


if __name__ == "__main__":
    main()
