"""The group-walk tree (kernels/tree.py) against the per-particle walk it replaced, timed in
the same process, interleaved (medians), with the direct sum and both trees' errors.

    git show 6183083:src/ringbox/kernels/tree.py > src/ringbox/kernels/_tree_old.py
    NUMBA_NUM_THREADS=1 python benchmarks/tree_old_vs_new.py 1600 5052 21290 100000

(_tree_old.py is a scratch copy of the old kernel, not part of the package: delete it after.)
States: the paper's initial conditions at tau 0.4 (tree_accuracy.paper_state), theta 0.5, leaf
32; the direct sum up to N 25000.
"""

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from tree_accuracy import GM, paper_state  # noqa: E402

from ringbox.core.kernels import _tree_old as old  # noqa: E402
from ringbox.core.kernels import tree as new  # noqa: E402
from ringbox.core.kernels.gravity import gravity_direct  # noqa: E402

DIRECT_MAX_N = 25000


def once(f, *args):
    t = time.perf_counter()
    f(*args)
    return time.perf_counter() - t


def rel(a, b):
    return np.linalg.norm(a - b, axis=1) / np.linalg.norm(b, axis=1)


def main(ns):
    for n in ns:
        pos, vel, lx, ly, off = paper_state(n)
        ao, jo, an, jn, ad, jd = (np.empty_like(pos) for _ in range(6))
        old.gravity_tree(pos, vel, lx, ly, off, GM, ao, jo)  # compile / warm
        new.gravity_tree(pos, vel, lx, ly, off, GM, an, jn)
        to, tn, td = [], [], []
        for r in range(5 if n < 50000 else 3):
            to.append(once(old.gravity_tree, pos, vel, lx, ly, off, GM, ao, jo))
            tn.append(once(new.gravity_tree, pos, vel, lx, ly, off, GM, an, jn))
            if n <= DIRECT_MAX_N and r < 3:
                td.append(once(gravity_direct, pos, vel, lx, ly, off, GM, ad, jd))
        mo, mn = np.median(to), np.median(tn)
        line = f"N {n}: old {mo:.4g} s new {mn:.4g} s old/new {mo / mn:.2f}"
        if td:
            md = np.median(td)
            eo, en = rel(ao, ad), rel(an, ad)
            line += (f" direct {md:.4g} s direct/new {md / mn:.2f} | acc err median/p99 old "
                     f"{np.median(eo):.2e}/{np.percentile(eo, 99):.2e} new "
                     f"{np.median(en):.2e}/{np.percentile(en, 99):.2e}")
        st = new.tree_stats(pos, vel, lx, ly, off)
        line += (f" | new work whole {st[:, 0].mean():.0f} split {st[:, 1].mean():.0f} "
                 f"leaf {st[:, 2].mean():.0f}")
        print(line, flush=True)


if __name__ == "__main__":
    main([int(a) for a in sys.argv[1:]])
