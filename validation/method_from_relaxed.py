"""Does the paper's method (Hermite, float64 direct gravity) give another equilibrium than the
fastest one from the same relaxed state? (issue 13: Table 4's tau 0.3 row is 2.7% below the
paper with SEI, 1.674 +- 0.001 over 4 seeds against 1.72.)

    NUMBA_NUM_THREADS=1 python validation/method_from_relaxed.py [RUN.h5] [--orbits T] [--skip S]
        [--methods own,hermite,sei2000,...] [--name NAME]

From the checkpoint of RUN (default: the carried Table 4 tau 0.3 run, docs/carried/, relaxed at
15 t_K), the ring is continued T orbits (default 4) by each of ``--methods`` (default
own,hermite): RUN's own method (``own``), Hermite with float64 direct gravity (``hermite``),
and RUN's method with SEI's step t_K / K (``seiK``), everything else RUN's config. vx_rms and
vz_rms are averaged over the last T - S orbits (S default 1: the first orbit after the switch
is dropped), with the error of the mean from the autocorrelation (analysis.equilibrium). A
Hermite run from a start-up state costs hours at this N (its first orbits take steps of the
initial velocities); from a relaxed one it takes its equilibrium's steps (about 10000 an orbit
here: Eq. 10). Results: docs/validation/NAME.json and .md (NAME default method_from_relaxed).

Expected cost: about 2 minutes for SEI and 10-20 for Hermite on one core (N 5052, 4 t_K).
"""

from __future__ import annotations

import json
import math
import sys
import tempfile
import time
from pathlib import Path

from ringbox import open_run
from ringbox.analysis import equilibrium
from ringbox.core.config import RingConfig
from ringbox.core.simulation import Simulation
from ringbox.core.state import State
from ringbox.core.units import T_ORBIT

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_RUN = ROOT / "docs" / "carried" / "reproduction" / "table4-fastest" / "tau0.3.h5"
DOCS = ROOT / "docs" / "validation"
PAPER = {"method": "Hermite, float64 direct", "integrator": "hermite", "gravity": "direct",
         "gravity_precision": "float64"}


def method(key: str, cfg: RingConfig) -> tuple[str, dict]:
    """(label, config changes) of a --methods entry."""
    if key == "own":
        return f"its own ({cfg.integrator}, t_K/{round(T_ORBIT / cfg.dt_sei)})", {}
    if key == "hermite":
        return PAPER["method"], {k: v for k, v in PAPER.items() if k != "method"}
    if key.startswith("sei") and key[3:].isdigit():
        return f"SEI at t_K/{key[3:]}", {"integrator": "sei", "dt_sei": T_ORBIT / int(key[3:])}
    raise SystemExit(f"unknown method {key!r}: own, hermite or seiK (K steps an orbit)")


def continued(cfg: RingConfig, state: State, orbits: float, skip: float, path: Path) -> dict:
    t0 = state.t
    sim = Simulation(cfg, pos=state.pos, vel=state.vel, t=t0)
    start = time.perf_counter()
    sim.run(orbits=t0 / T_ORBIT + orbits, output=path, force=True)
    wall = time.perf_counter() - start
    ts = open_run(path).timeseries
    t_min = t0 + skip * T_ORBIT
    out = {"integrator": cfg.integrator, "gravity": cfg.gravity,
           "gravity_precision": cfg.gravity_precision, "from_orbits": t0 / T_ORBIT,
           "orbits": orbits, "averaged_from_orbits": t_min / T_ORBIT, "wall_s": wall,
           "steps_per_orbit": sim.state.n_steps / orbits}
    for q in ("vx_rms", "vz_rms"):
        eq = equilibrium(ts.t, getattr(ts, q), t_min)
        out[q] = eq.mean
        out[q + "_err"] = eq.err
        out[q + "_fluct"] = eq.fluct
    out["max_overlap"] = float(ts.max_overlap[ts.t > t0].max())
    return out


def main(argv) -> None:
    orbits = float(argv[argv.index("--orbits") + 1]) if "--orbits" in argv else 4.0
    skip = float(argv[argv.index("--skip") + 1]) if "--skip" in argv else 1.0
    methods = (argv[argv.index("--methods") + 1] if "--methods" in argv
               else "own,hermite").split(",")
    name = argv[argv.index("--name") + 1] if "--name" in argv else "method_from_relaxed"
    args = [a for i, a in enumerate(argv)
            if not a.startswith("--") and (i == 0 or not argv[i - 1].startswith("--"))]
    path = Path(args[0]) if args else DEFAULT_RUN
    run = open_run(path)
    cfg = run.ring_config()
    state = State.from_checkpoint(run.checkpoint, source=str(path))
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for label, changes in (method(m, cfg) for m in methods):
            row = continued(cfg.replace(**changes), state, orbits, skip, Path(tmp) / "c.h5")
            row["method"] = label
            rows.append(row)
            print(f"{label}: vx_rms {row['vx_rms']:.4f} +- {row['vx_rms_err']:.4f}, vz_rms "
                  f"{row['vz_rms']:.4f} +- {row['vz_rms_err']:.4f}, {row['steps_per_orbit']:.0f} "
                  f"steps/orbit, {row['wall_s']:.0f} s", flush=True)
    a = rows[0]
    diffs = [(r["method"], r["vx_rms"] - a["vx_rms"], math.hypot(a["vx_rms_err"],
                                                                 r["vx_rms_err"]))
             for r in rows[1:]]
    result = {"run": str(path.relative_to(ROOT)) if path.is_relative_to(ROOT) else str(path),
              "config": {k: cfg.to_dict()[k] for k in ("n", "tau", "epsilon", "rh_ratio", "lx",
                                                       "ly", "integrator", "gravity",
                                                       "gravity_precision", "dt_sei",
                                                       "collision_checks")},
              "rows": rows, "vx_differences": diffs}
    (DOCS / f"{name}.json").write_text(json.dumps(result, indent=1) + "\n")
    lines = ["# Methods continued from one relaxed state "
             "(validation/method_from_relaxed.py)", "",
             f"Made by `NUMBA_NUM_THREADS=1 python validation/method_from_relaxed.py "
             f"{' '.join(argv)}`.", "",
             f"From the checkpoint of `{result['run']}` at {a['from_orbits']:.2f} t_K "
             f"(N {cfg.n}, tau {cfg.tau:.4g}, epsilon {cfg.epsilon}, r_h/2r_p {cfg.rh_ratio}, "
             f"{cfg.lx:g} x {cfg.ly:g} r_h), {orbits:g} t_K each, averaged from "
             f"{a['averaged_from_orbits']:.2f} t_K (error of the mean: autocorrelation).", "",
             "| method | integrator | gravity | vx_rms | vz_rms | fluctuation (vx) | steps/orbit "
             "| deepest overlap | wall s |", "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        g = r["gravity"] + ("32" if r["gravity_precision"] == "float32" else "")
        lines.append(f"| {r['method']} | {r['integrator']} | {g} | {r['vx_rms']:.4f} ± "
                     f"{r['vx_rms_err']:.4f} | {r['vz_rms']:.4f} ± {r['vz_rms_err']:.4f} | "
                     f"{r['vx_rms_fluct']:.4f} | {r['steps_per_orbit']:.0f} | "
                     f"{r['max_overlap']:.3f} | {r['wall_s']:.0f} |")
    lines.append("")
    lines += [f"{label} - {a['method']}: {d:+.4f} ± {e:.4f} in vx_rms "
              f"({'within' if abs(d) <= 2 * e else 'OUTSIDE'} 2 combined errors)."
              for label, d, e in diffs]
    (DOCS / f"{name}.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main(sys.argv[1:])
