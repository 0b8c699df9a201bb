"""Gravity kernels: "before" (the checkout given, loaded as a second package), "uniform" (this
checkout, no masses), "masses" (lognormal over a factor 100), timed interleaved, medians."""
# ruff: noqa: B023  (the closures are called within the loop iteration that made them)
import argparse
import importlib.util
import math
import sys
import time

import numpy as np

from ringbox import RingConfig
from ringbox.core.initial import initial_conditions
from ringbox.core.kernels import gravity as new_g
from ringbox.core.kernels import tree as new_t


def load_as(name, src):
    spec = importlib.util.spec_from_file_location(
        name, f"{src}/ringbox/__init__.py", submodule_search_locations=[f"{src}/ringbox"])
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)


ap = argparse.ArgumentParser()
ap.add_argument("old_src")
ap.add_argument("ns", type=int, nargs="+")
ap.add_argument("--repeats", type=int, default=9)
ap.add_argument("--kernels", default="direct,acc,acc32,delta,tree")
a = ap.parse_args()
load_as("ringbox_old", a.old_src)
from ringbox_old.core.kernels import gravity as old_g  # noqa: E402
from ringbox_old.core.kernels import tree as old_t  # noqa: E402

for n in a.ns:
    lx = ly = 68.3 * math.sqrt(n / 1600)
    pos, vel, _, _ = initial_conditions(RingConfig(n=n, lx=lx, ly=ly, epsilon=0.5, rh_ratio=0.82))
    off, rng = 3.0, np.random.default_rng(1)
    m = np.clip(1.5 * np.exp(rng.normal(0, math.log(100) / 4, n)), 0.15, 15.0)
    acc, jerk = np.empty_like(pos), np.empty_like(pos)
    changed = np.sort(rng.choice(n, n // 20, replace=False)).astype(np.int64)
    old_pos, old_vel = pos[changed] - 0.01, vel[changed] + 0.01

    def calls(g, t, w, gm):
        return {"direct": lambda: g.gravity_direct(pos, vel, lx, ly, off, gm, acc, jerk, *w),
                "acc": lambda: g.gravity_direct_acc(pos, lx, ly, off, gm, acc, *w),
                "acc32": lambda: g.gravity_direct_acc32(pos, lx, ly, off, gm, acc, *w),
                "delta": lambda: g.gravity_delta(pos, vel, old_pos, old_vel, changed, lx, ly,
                                                 off, gm, acc, jerk, *w),
                "tree": lambda: t.gravity_tree(pos, vel, lx, ly, off, gm, acc, jerk, 0.5, 32,
                                               *w)}

    variants = {"before": calls(old_g, old_t, (), 1.5), "uniform": calls(new_g, new_t, (), 1.5),
                "masses": calls(new_g, new_t, (m,), 1.0)}
    names = list(variants)
    for kernel in a.kernels.split(","):
        for v in variants.values():
            v[kernel]()  # compile or load, warm
        times = {name: [] for name in names}
        for r in range(a.repeats):
            for name in names[r % 3:] + names[:r % 3]:
                t0 = time.perf_counter()
                variants[name][kernel]()
                times[name].append(time.perf_counter() - t0)
        md = {k: float(np.median(v)) for k, v in times.items()}
        print(f"N {n} {kernel:6s} before {md['before'] * 1e3:.2f} ms uniform "
              f"{md['uniform'] * 1e3:.2f} ms masses {md['masses'] * 1e3:.2f} ms uniform/before "
              f"{md['uniform'] / md['before']:.3f} masses/uniform "
              f"{md['masses'] / md['uniform']:.3f}", flush=True)
