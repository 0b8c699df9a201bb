"""Cost of the post-collision gravity update against a fresh direct sum, by fraction changed.

    python benchmarks/bench_delta.py [RUN.h5]

Uses the last snapshot of a run file (a relaxed, clumpy state) or, without one, Table 3 row 1's
initial conditions. Justifies simulation.DELTA_MAX_FRACTION.
"""

import sys

import numpy as np

from ringbox.core import units
from ringbox.core.config import RingConfig
from ringbox.core.initial import initial_conditions
from ringbox.core.kernels.gravity import gravity_delta, gravity_direct
from ringbox.core.runfile import open_run
from ringbox.tools.bench import median_time


def main():
    if len(sys.argv) > 1:
        run = open_run(sys.argv[1])
        snap = run.snapshot(-1)
        pos, vel = np.ascontiguousarray(snap.pos), np.ascontiguousarray(snap.vel)
        lx, ly = run.config["lx"], run.config["ly"]
    else:
        cfg = RingConfig(n=2460, lx=60, ly=60, epsilon=0.4, rh_ratio=0.675)
        pos, vel, _, _ = initial_conditions(cfg)
        lx, ly = cfg.lx, cfg.ly
    n = len(pos)
    g, jg = np.zeros_like(pos), np.zeros_like(pos)
    full = median_time(lambda: gravity_direct(pos, vel, lx, ly, 3.0, units.MASS, g, jg))
    print(f"N = {n}: fresh direct sum {1e3 * full:.2f} ms")
    print(f"{'k':>6} {'k/N':>6} {'update ms':>10} {'update / fresh':>15}")
    rng = np.random.default_rng(0)
    for frac in (0.005, 0.02, 0.05, 0.1, 0.25, 0.4, 0.6):
        k = max(1, int(frac * n))
        changed = np.sort(rng.choice(n, k, replace=False)).astype(np.int64)
        old_pos, old_vel = pos[changed] + 0.01, vel[changed] + 0.01
        args = (pos, vel, old_pos, old_vel, changed, lx, ly, 3.0, units.MASS, g, jg)
        t = median_time(lambda a=args: gravity_delta(*a))
        print(f"{k:>6} {k / n:>6.3f} {1e3 * t:>10.2f} {t / full:>15.2f}")


if __name__ == "__main__":
    main()
