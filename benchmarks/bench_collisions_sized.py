"""Speed of the collision kernel: the uniform entry point (resolve_collisions, as the simulation
calls it, with eps_sum), the per-particle one (resolve_collisions_sized, all radii and masses
equal) and, given the path of an older kernels/collisions.py, that kernel, in one process.

A thin random layer at optical depth TAU in a square box (about one collision a particle a call),
peculiar velocities of VEL_RMS r_h Omega. Each repeat resolves CALLS fresh copies of it with
each kernel in turn (interleaved, against the drifts of a busy machine); the median (and the
quartiles) over REPEATS repeats, ms a call, for N in NS:

    git worktree add /tmp/wt HEAD    # the code before the change
    python benchmarks/bench_collisions_sized.py \
        --before /tmp/wt/src/ringbox/core/kernels/collisions.py

docs/validation/collisions_sized.md holds the numbers.
"""

import argparse
import importlib.util
import json
import time

import numpy as np

from ringbox.core.box import ShearingBox
from ringbox.core.collision_laws import ConstantRestitution
from ringbox.core.kernels import collisions as K

NS = (2000, 5000)
TAU = 1.0  # dense: many overlapping pairs a call
R_P = 0.3  # r_h (rh_ratio ~ 0.83)
VEL_RMS = 2.0
REPEATS = 15
CALLS = 20
T = 0.37  # a time with a shear offset


def layer(n, seed=1):
    rng = np.random.default_rng(seed)
    side = np.sqrt(n * np.pi * R_P**2 / TAU)
    pos = np.column_stack([rng.uniform(-side / 2, side / 2, (n, 2)), rng.normal(0, R_P, n)])
    vel = rng.normal(0, VEL_RMS, (n, 3))
    vel[:, 1] -= 1.5 * pos[:, 0]
    return side, pos, vel


def load_before(path):
    """The older kernel module, its relative imports (images, restitution) from today's."""
    spec = importlib.util.spec_from_file_location("ringbox.core.kernels._before", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--before", help="path of the older kernels/collisions.py")
    ap.add_argument("--json", help="write the numbers here")
    args = ap.parse_args()
    law = ConstantRestitution(0.5).kernel_args()
    eps = np.zeros(1)
    out = {}
    for n in NS:
        side, pos, vel = layer(n)
        lx, ly, offset = ShearingBox(side, side).kernel_args(T)
        d = 2 * R_P
        radius = np.full(n, R_P)
        mass = np.full(n, 1.5)
        box = (lx, ly, offset)
        runs = {}  # name: (kernel, its arguments after pos and vel)
        if args.before:
            runs["before"] = (load_before(args.before).resolve_collisions, (*box, d, law, 1))
        runs["uniform"] = (K.resolve_collisions, (*box, d, law, 1, eps))
        runs["sized"] = (K.resolve_collisions_sized, (*box, radius, mass, law, 1, eps))
        results = {}
        for name, (fn, a) in runs.items():  # compile, and check that every kernel gives the
            p, v = pos.copy(), vel.copy()   # same bits (equal radii and masses: r + r = 2 r and
            results[name] = (fn(p, v, *a), p, v)  # m / (m + m) = 0.5 exactly)
        (n_coll, overlap, *_), p0, v0 = results["uniform"]
        for name, ((nc, ov, *_), p, v) in results.items():
            assert nc == n_coll and ov == overlap, name
            assert np.array_equal(p, p0) and np.array_equal(v, v0), name
        times = {name: [] for name in runs}
        for _ in range(REPEATS):
            for name, (fn, a) in runs.items():
                copies = [(pos.copy(), vel.copy()) for _ in range(CALLS)]
                t0 = time.perf_counter()
                for p, v in copies:
                    fn(p, v, *a)
                times[name].append((time.perf_counter() - t0) / CALLS * 1e3)
        row = {"collisions_per_call": int(n_coll)}
        for name, ts in times.items():
            q1, med, q3 = np.percentile(ts, [25, 50, 75])
            row[name] = {"median_ms": med, "q1_ms": q1, "q3_ms": q3}
            print(f"N {n}: {name:8s} {med:8.3f} ms a call (quartiles {q1:.3f}-{q3:.3f}), "
                  f"{row['collisions_per_call']} collisions a call", flush=True)
        for name in runs:
            if name != "uniform":
                ratio = row[name]["median_ms"] / row["uniform"]["median_ms"]
                print(f"N {n}: {name} / uniform = {ratio:.3f}")
        out[n] = row
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=1)


if __name__ == "__main__":
    main()
