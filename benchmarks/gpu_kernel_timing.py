"""The GPU gravity kernels alone: ``acc`` (SEI's kick) in float64 (gpu) and float32 (gpu32).

    python benchmarks/gpu_kernel_timing.py [--n 42780,1000000] [--repeats 5] [--json out.json]

The states are ``ringbox bench``'s (``bench.case_config``: Table 3's 240 x 260 box at N 42780;
tau 1.2 in a box scaled to N otherwise), at t = 1 (a nonzero shear offset). For each N and
precision: one untimed call (it compiles the kernel), then the median of ``repeats`` calls of

- the solver's ``acc`` (positions host -> device, the launch, the field device -> host): what
  an SEI step pays for its kick, since the state stays on the host (docs/guide/gpu.md);
- the same launch on arrays already on the device, synchronised: the kernel alone.

Issue 17's goals are printed beside them: the SEI step under 5 ms at N 42780 and under 0.5 s
at N 1e6. The kick is a lower bound of the step (the drift and the collisions run on the host
besides), so a kernel time above its goal already misses it. Where numba.cuda finds no GPU, or
runs its simulator (whose times are Python's), this says so in one line and exits 0.
benchmarks/gpu_device_check.sh runs it.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from ringbox.core.box import ShearingBox
from ringbox.core.gravity import GRAVITY_SOLVERS
from ringbox.core.initial import initial_conditions
from ringbox.tools import bench

GOALS_S = {42780: 5e-3, 1_000_000: 0.5}  # issue 17: the SEI step's wall seconds at that N
METHODS = (("sei", "gpu"), ("sei", "gpu32"))
T = 1.0


def time_method(name: str, pos, vel, cfg, repeats: int) -> dict:
    from numba import cuda

    cls = GRAVITY_SOLVERS[name]
    solver = cls(cfg.replace(**bench.method_inputs("sei", name)), ShearingBox(cfg.lx, cfg.ly))
    n = len(pos)
    d_pos = cuda.to_device(np.ascontiguousarray(pos))
    d_acc = cuda.device_array((n, 3), dtype=np.float64)

    def kernel():
        # the very launch ``acc`` makes (its kernel, masses, box as rounded for it), without
        # the transfers around it
        solver._launch(solver._acc, n, d_pos, solver._w_acc, *solver._acc_box(T), solver.gm,
                       d_acc)
        cuda.synchronize()

    solver.acc(pos, vel, T)  # compiles the kernel, allocates on the device
    kernel()
    with_transfers = bench.median_time(lambda: solver.acc(pos, vel, T), repeats)
    alone = bench.median_time(kernel, repeats)
    return {"n": n, "gravity": name, "precision": cls.precision, "repeats": repeats,
            "with_transfers_s": with_transfers, "kernel_s": alone,
            "pairs_per_s": n * (n - 1) / alone, "goal_sei_step_s": GOALS_S.get(n)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", default="42780,1000000")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--json", type=Path, help="also write the rows here")
    args = ap.parse_args(argv)
    methods, notes = bench.measurable(METHODS)
    if not methods:
        print(f"gpu_kernel_timing: nothing timed: {notes[0]}")
        return 0
    print(f"gpu_kernel_timing: {notes[0]}")
    print(f"acc only, one untimed call, then medians of {args.repeats}")
    print(f"{'N':>8} {'gravity':<6} {'with transfers ms':>17} {'kernel ms':>10} "
          f"{'pairs/s':>9} {'goal (SEI step) ms':>18}")
    rows = []
    for n in (int(x) for x in args.n.split(",") if x.strip()):
        _, cfg = bench.case_config(n, integrator="sei")
        pos, vel, _, _ = initial_conditions(cfg)
        for _, name in methods:
            r = time_method(name, pos, vel, cfg, args.repeats)
            rows.append(r)
            goal = "-" if r["goal_sei_step_s"] is None else f"{1e3 * r['goal_sei_step_s']:.4g}"
            print(f"{n:>8} {name:<6} {1e3 * r['with_transfers_s']:>17.4g} "
                  f"{1e3 * r['kernel_s']:>10.4g} {r['pairs_per_s']:>9.3g} {goal:>18}",
                  flush=True)
    if args.json:
        args.json.write_text(json.dumps({"machine": bench.machine_line(), "notes": notes,
                                         "rows": rows}, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
