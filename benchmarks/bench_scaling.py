"""ringbox (SEI; direct gravity, and the tree when ringbox has one) against REBOUND, by N.

    NUMBA_NUM_THREADS=1 python benchmarks/bench_scaling.py [--n 1600,5052] [--steps 30]

Every case is Table 1's physics (tau 0.4, epsilon 0.5, rh_ratio 0.82) in a square box sized for
that N, started from ringbox's initial conditions (written to an .npz that the REBOUND harness,
benchmarks/rebound_sheet.py, reads in a SEPARATE process: ringbox never imports rebound). Both
codes use SEI with the same step (1e-3 orbit by default). Each code runs ``warmup`` steps
(compilation, tree allocation, the first collisions), then ``steps`` timed steps; seconds per
orbit are the timed seconds per step times the steps per orbit, so large N costs a fixed number
of steps, not an orbit. cpu/wall near 1 (or near the thread count) says the machine was not
shared during the timing; below, the wall times are inflated by other load. Start-up states
are not relaxed rings: fine for speed, not for physics.

The functions (``time_ringbox``, ``time_rebound``, ``scaling``, ``format_table``) are meant to be
called from ``ringbox bench`` too.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numba
import numpy as np

from ringbox.config import ConfigError, RingConfig
from ringbox.simulation import Simulation
from ringbox.units import T_ORBIT

HARNESS = Path(__file__).resolve().parent / "rebound_sheet.py"
PHYSICS = dict(tau=0.4, epsilon=0.5, rh_ratio=0.82, seed=1)


def case_config(n: int, dt_orbits: float, gravity: str = "direct") -> RingConfig:
    """Table 1's physics with n particles in the square box of tau = 0.4 (n and tau given: the
    box is derived)."""
    return RingConfig(n=n, **PHYSICS, integrator="sei", gravity=gravity,
                      dt_sei=dt_orbits * T_ORBIT)


def time_ringbox(cfg: RingConfig, steps: int, warmup: int, pos=None, vel=None) -> dict:
    """Wall seconds of ``steps`` SEI steps after ``warmup`` untimed ones."""
    sim = Simulation(cfg, pos=pos, vel=vel)
    for _ in range(warmup):
        sim.step(cfg.dt_sei)
    t0, c0 = time.perf_counter(), time.process_time()
    for _ in range(steps):
        sim.step(cfg.dt_sei)
    wall = time.perf_counter() - t0
    cpu = time.process_time() - c0
    per_orbit = T_ORBIT / cfg.dt_sei
    return {"code": f"ringbox-{cfg.gravity}", "n": cfg.n, "steps": steps, "wall_s": wall,
            "cpu_s": cpu,
            "s_per_orbit": wall / steps * per_orbit, "particle_steps_per_s": cfg.n * steps / wall}


def time_rebound(npz: Path, cfg: RingConfig, steps: int, warmup: int,
                 python=sys.executable) -> dict:
    """The REBOUND harness on the same start, in its own process; its JSON plus s_per_orbit
    scaled from the timed steps."""
    dt_orbits = cfg.dt_sei / T_ORBIT
    cmd = [python, str(HARNESS), "--initial", str(npz), "--lx", repr(cfg.lx), "--ly",
           repr(cfg.ly), "--epsilon", repr(cfg.epsilon), "--rh-ratio", repr(cfg.rh_ratio),
           "--dt", repr(dt_orbits), "--steps", str(steps), "--warmup-steps", str(warmup),
           "--sample-every", repr(steps * dt_orbits), "--no-overlap"]
    r = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if r.returncode != 0:
        return {"code": "rebound", "n": cfg.n, "error": r.stderr.strip().splitlines()[-1:]}
    out = json.loads(r.stdout.strip().splitlines()[-1])
    out.pop("samples", None)
    out["code"] = "rebound-tree"
    out["s_per_orbit"] = out["wall_s"] / out["steps"] / dt_orbits
    return out


def has_tree(cfg: RingConfig) -> bool:
    try:
        Simulation(cfg.replace(gravity="tree"))
    except (ConfigError, ImportError):
        return False
    return True


def scaling(ns, steps: int = 30, warmup: int = 10, dt_orbits: float = 1e-3,
            with_rebound: bool = True) -> list[dict]:
    rows = []
    with tempfile.TemporaryDirectory(prefix="ringbox_scaling_") as tmp:
        for n in ns:
            cfg = case_config(n, dt_orbits)
            start = Simulation(cfg)
            npz = Path(tmp) / f"start_{n}.npz"
            np.savez(npz, pos=start.pos, vel=start.vel)
            row = {"n": n, "lx": cfg.lx, "results": []}
            row["results"].append(time_ringbox(cfg, steps, warmup, start.pos, start.vel))
            if has_tree(cfg):
                row["results"].append(time_ringbox(cfg.replace(gravity="tree"), steps, warmup,
                                                   start.pos, start.vel))
            if with_rebound:
                row["results"].append(time_rebound(npz, cfg, steps, warmup))
            rows.append(row)
    return rows


def format_table(rows, steps: int, dt_orbits: float) -> str:
    lines = [f"SEI, dt = {dt_orbits:g} orbit; {steps} timed steps per case after warm-up, "
             f"s/orbit = s/step x {round(1 / dt_orbits)}; {numba.get_num_threads()} numba "
             "threads (REBOUND's wheel: 1 thread)",
             f"{'N':>7} {'box':>7} {'code':<14} {'s/orbit':>9} {'particle-steps/s':>17} "
             f"{'vs ringbox-direct':>18} {'cpu/wall':>9} {'cpu s/orbit':>12} {'cpu ratio':>10}"]
    for row in rows:
        base = next(r for r in row["results"] if r["code"] == "ringbox-direct")
        for r in row["results"]:
            if "error" in r:
                lines.append(f"{row['n']:>7} {row['lx']:>7.1f} {r['code']:<14} error: "
                             f"{r['error']}")
                continue
            ratio = r["s_per_orbit"] / base["s_per_orbit"]
            cpu_orbit = r["cpu_s"] / r["wall_s"] * r["s_per_orbit"]
            cpu_ratio = cpu_orbit / (base["cpu_s"] / base["wall_s"] * base["s_per_orbit"])
            lines.append(f"{row['n']:>7} {row['lx']:>7.1f} {r['code']:<14} "
                         f"{r['s_per_orbit']:>9.3g} {r['particle_steps_per_s']:>17.3g} "
                         f"{ratio:>17.2f}x {r['cpu_s'] / r['wall_s']:>9.2f} "
                         f"{cpu_orbit:>12.3g} {cpu_ratio:>9.2f}x")
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", default="1600,5052")
    ap.add_argument("--steps", type=int, default=30)
    ap.add_argument("--warmup", type=int, default=10)
    ap.add_argument("--dt", type=float, default=1e-3, help="[orbits]")
    ap.add_argument("--no-rebound", action="store_true")
    ap.add_argument("--json", type=Path, help="also write the rows here")
    args = ap.parse_args(argv)
    ns = [int(s) for s in args.n.split(",") if s]
    rows = scaling(ns, args.steps, args.warmup, args.dt, not args.no_rebound)
    print(format_table(rows, args.steps, args.dt))
    if args.json:
        args.json.write_text(json.dumps(rows, indent=2) + "\n")
    return rows


if __name__ == "__main__":
    main()
