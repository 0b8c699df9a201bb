"""After collisions with gravity="tree": the O(N k) exact update (gravity_delta) against a fresh
tree evaluation, by the number k of changed particles.

    NUMBA_NUM_THREADS=2 python benchmarks/tree_delta.py [N ...]

States: the paper's initial conditions at tau 0.4 (epsilon 0.5, r_h/2r_p 0.82) in a square box
scaled to hold N. The update recomputes the k changed rows in full (k N pair terms) and swaps
the k old for the k new pair terms in every other row (2 N k): about 3 N k pair terms, whatever
the solver of the other rows, so its cost per k is a property of N only; a fresh tree costs
about c N. The update wins below a k that depends on the tree's cost per particle, not on k/N:
that k is simulation.TREE_DELTA_MAX_CHANGED. Medians of timings interleaved, fresh and update.
"""

import sys

import numpy as np

from ringbox.core import units
from ringbox.core.config import RingConfig
from ringbox.core.initial import initial_conditions
from ringbox.core.kernels.gravity import gravity_delta
from ringbox.core.kernels.tree import gravity_tree
from ringbox.tools.bench import median_time

KS = (10, 30, 100, 300, 1000, 3000)


def state(n):
    side = 68.3 * np.sqrt(n / 1600)
    cfg = RingConfig(n=n, lx=side, ly=side, epsilon=0.5, rh_ratio=0.82)
    pos, vel, _, _ = initial_conditions(cfg)
    return pos, vel, side


def main(ns):
    rng = np.random.default_rng(0)
    print(f"{'N':>6} {'k':>6} {'k/N':>7} {'fresh tree ms':>14} {'update ms':>10} "
          f"{'update/fresh':>13}")
    for n in ns:
        pos, vel, side = state(n)
        g, jg = np.zeros_like(pos), np.zeros_like(pos)

        def fresh(pos=pos, vel=vel, side=side, g=g, jg=jg):
            gravity_tree(pos, vel, side, side, 3.0, units.MASS, g, jg)

        fresh()
        for k in KS:
            if k > n // 2:
                break
            changed = np.sort(rng.choice(n, k, replace=False)).astype(np.int64)
            old_pos, old_vel = pos[changed] + 0.01, vel[changed] + 0.01
            args = (pos, vel, old_pos, old_vel, changed, side, side, 3.0, units.MASS, g, jg)
            gravity_delta(*args)
            tf, tu = [], []
            for _ in range(5):
                tf.append(median_time(fresh, 1))
                tu.append(median_time(lambda a=args: gravity_delta(*a), 1))
            tf, tu = float(np.median(tf)), float(np.median(tu))
            print(f"{n:>6} {k:>6} {k / n:>7.4f} {1e3 * tf:>14.2f} {1e3 * tu:>10.2f} "
                  f"{tu / tf:>13.3f}", flush=True)


if __name__ == "__main__":
    main([int(a) for a in sys.argv[1:]] or [1600, 5052, 21290])
