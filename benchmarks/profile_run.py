"""Where a whole ``ringbox run`` spends its time beyond its steps (issue 18, item 3).

For each N: the paper's parameters for that N (``bench.case_config``) with the fastest
validated method (``experiments.fastest_method``: SEI, float32 direct below N 30000, the tree
above), at the default cadences (samples every 0.016 t_K, snapshots every 1, checkpoints every
0.5). Measured in one process, interleaved, medians of ``--repeats``:
- the run: ``Simulation.run`` over ``--orbits`` continued from an untimed start
  (``bench.time_run``: set-up, compilation and the file's creation cancel), as a user pays it;
- the steps alone: the same number of steps by ``bench.time_ringbox`` (no samples, no files);
and their ratio (the issue's goal: at most 1.2), the run's timer categories, and a cProfile of
one more run (the top functions by own time) to name what lies outside the step. With
``--rebound``, also REBOUND's steps on the same initial state (``bench.time_rebound``: the
harness in its own process, the same number of steps, interleaved with the others), and the
whole-run ratio REBOUND / ringbox: REBOUND's harness writes nothing while it steps, so its
steps alone are what its whole run costs at least, and the ratio is at most what a user sees.

    NUMBA_NUM_THREADS=2 python benchmarks/profile_run.py 1600 5052 --orbits 0.2
    NUMBA_NUM_THREADS=1 python benchmarks/profile_run.py 1600 \
        --json docs/performance/profile_run.json
    NUMBA_NUM_THREADS=1 python benchmarks/profile_run.py 42780 --orbits 0.03 --repeats 1 \
        --json docs/performance/profile_run.json
    python benchmarks/profile_run.py 1600 5052 --rebound      # whole runs against REBOUND
    python benchmarks/profile_run.py 1600 5052 --rebound --method direct32+far8 \
        --json docs/performance/profile_run_far8.json      # SEI's multiple time steps

Expected cost: about 3 x (run + steps) per N, 1-2 min at N 1600 with 0.2 t_K.
"""

from __future__ import annotations

import argparse
import cProfile
import io
import json
import pstats
import sys
import tempfile
from pathlib import Path

import numba
import numpy as np

from ringbox.core import units
from ringbox.core.initial import initial_conditions
from ringbox.paper.experiments import fastest_method
from ringbox.tools import bench


def method_for(n: int, method: str | None) -> dict:
    """RingConfig's method keys: ``--method`` (a bench COMBOS gravity name under SEI, such as
    direct32+far8), else the fastest validated method of the reproductions at n."""
    return bench.method_inputs("sei", method) if method else fastest_method(n)


def config_for(n: int, orbits: float, method: str | None = None):
    _, cfg = bench.case_config(n)
    return cfg.replace(orbits=orbits, **method_for(n, method))


def top_functions(cfg, path: Path, limit: int = 15) -> str:
    """cProfile of one run like time_run's, its top ``limit`` functions by own time."""
    from ringbox.core.simulation import Simulation

    sim = Simulation(cfg)
    sim.run(orbits=bench.TRANSPORT_WARM_ORBITS, output=path, force=True)
    prof = cProfile.Profile()
    prof.enable()
    sim.run(orbits=bench.TRANSPORT_WARM_ORBITS + cfg.orbits)
    prof.disable()
    out = io.StringIO()
    pstats.Stats(prof, stream=out).sort_stats("tottime").print_stats(limit)
    return out.getvalue()


def measure(n: int, orbits: float, repeats: int, with_profile: bool,
            rebound: bool = False, method: str | None = None) -> dict:
    cfg = config_for(n, orbits, method)
    steps = max(1, round(orbits * units.T_ORBIT / cfg.dt_sei))
    runs, alone, cats, peer = [], [], [], []
    if rebound and bench.rebound_available():
        print(f"  {bench.rebound_available()}", file=sys.stderr)
        rebound = False
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "run.h5"
        npz = Path(tmp) / "start.npz"
        if rebound:
            pos, vel, _, _ = initial_conditions(cfg)
            np.savez(npz, pos=pos, vel=vel)
        bench.time_run(cfg, path)  # compile and warm the file system once
        for _ in range(repeats):
            per_orbit, seconds = bench.time_run(cfg, path)
            runs.append(per_orbit)
            cats.append(seconds)
            alone.append(bench.time_ringbox(cfg, steps, bench.WARMUP_STEPS)["s_per_orbit"])
            line = f"  N {n}: run {per_orbit:.3g} s/orbit, steps alone {alone[-1]:.3g}"
            if rebound:
                r = bench.time_rebound(npz, cfg, steps, bench.WARMUP_STEPS)
                if "error" in r:
                    raise SystemExit(f"REBOUND failed at N {n}: {r['error']}")
                peer.append(r["s_per_orbit"])
                line += f", REBOUND {peer[-1]:.3g}"
            print(line, file=sys.stderr, flush=True)
        text = top_functions(cfg, path) if with_profile else ""
    run, step = float(np.median(runs)), float(np.median(alone))
    categories = {k: float(np.median([c.get(k, 0.0) for c in cats])) for k in cats[0]}
    out = {"n": n, "method": method_for(n, method), "orbits": orbits, "steps": steps,
           "repeats": repeats, "threads": numba.get_num_threads(),
           "run_s_per_orbit": run, "steps_s_per_orbit": step, "run_over_steps": run / step,
           "runs": runs, "steps_alone": alone, "categories_s_per_orbit": categories,
           "profile": text}
    if peer:
        out |= {"rebound_s_per_orbit": float(np.median(peer)), "rebound_runs": peer,
                "rebound_over_run": float(np.median(peer)) / run}
    return out


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("ns", nargs="+", type=int)
    ap.add_argument("--orbits", type=float, default=0.2)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--no-profile", action="store_true")
    ap.add_argument("--rebound", action="store_true",
                    help="also REBOUND's steps on the same start, and the whole-run ratio")
    ap.add_argument("--method", help="a bench method under SEI (direct32, tree32+far8, ...) "
                    "instead of the reproductions' fastest validated one")
    ap.add_argument("--json", type=Path)
    args = ap.parse_args(argv)
    rows = [measure(n, args.orbits, args.repeats, not args.no_profile, args.rebound,
                    args.method) for n in args.ns]
    for r in rows:
        far = r["method"].get("far_every", 1)
        print(f"N {r['n']} ({r['method']['integrator']} {r['method']['gravity']}"
              f"{'32' if r['method'].get('gravity_precision') == 'float32' else ''}"
              f"{bench.FAR_MARK + str(far) if far > 1 else ''}, "
              f"{r['threads']} threads): run {r['run_s_per_orbit']:.3g} s/orbit, steps alone "
              f"{r['steps_s_per_orbit']:.3g}, run / steps {r['run_over_steps']:.2f}"
              + (f"; REBOUND {r['rebound_s_per_orbit']:.3g} s/orbit, REBOUND / run "
                 f"{r['rebound_over_run']:.2f}" if "rebound_over_run" in r else ""))
        print("  categories (s/orbit): " + ", ".join(
            f"{k} {v:.3g}" for k, v in r["categories_s_per_orbit"].items() if v))
        if r["profile"]:
            print(r["profile"])
    if args.json:  # merged by N with what the file holds
        old = json.loads(args.json.read_text())["rows"] if args.json.exists() else []
        rows = sorted([r for r in old if r["n"] not in args.ns] + rows, key=lambda r: r["n"])
        args.json.write_text(json.dumps({"machine": bench.machine_line(), "rows": rows},
                                        indent=1) + "\n")


if __name__ == "__main__":
    main()
