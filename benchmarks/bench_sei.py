"""SEI against Hermite, and the acceleration-only kernel against acc + jerk, at N = 1600 / 5052.

    NUMBA_NUM_THREADS=1 python benchmarks/bench_sei.py [--quick]

Per case (ringbox.tools.bench.CASES: the paper's initial conditions, a few steps in), the
median times of
- ``gravity_direct`` (acc + jerk, what Hermite needs) and ``gravity_direct_acc`` (acc only, the
  SEI kick), and their ratio;
- one full Hermite step (Eq. 10 step, predictor, corrector, boundaries, collisions, the gravity
  update) and one full SEI step (drift, kick, drift, boundaries, collisions), from the same
  state, and their ratio. Per orbit, multiply by the steps per orbit: SEI's is fixed
  (t_K / dt_sei), Hermite's is what its step control chooses (5350 on Table 1's tau 0.4 run).
Wall and process-CPU medians, interleaved so load elsewhere hits both alike.
"""

from __future__ import annotations

import sys
import time

import numba
import numpy as np

from ringbox.core import units
from ringbox.core.config import RingConfig
from ringbox.core.kernels.gravity import gravity_direct, gravity_direct_acc
from ringbox.core.simulation import Simulation
from ringbox.tools.bench import CASES, QUICK_NS


def _times(fn, repeats):
    wall, cpu = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        fn()
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return wall, cpu


def bench(n: int, repeats: int = 9, steps: int = 5) -> dict:
    _, params = CASES[n]
    herm = Simulation(RingConfig(**params))
    for _ in range(5):
        herm.step(herm.timestep())
    sei = Simulation(RingConfig(**params, integrator="sei"), pos=herm.pos, vel=herm.vel)
    sei.t = herm.t
    for _ in range(2):  # compile
        sei.step(sei.config.dt_sei)
    g, jg, a = (np.empty_like(herm.pos) for _ in range(3))
    box, gm = herm.box, units.G * units.MASS
    fns = {
        "acc_jerk": lambda: gravity_direct(herm.pos, herm.vel, box.lx, box.ly, 1.0, gm, g, jg),
        "acc_only": lambda: gravity_direct_acc(herm.pos, box.lx, box.ly, 1.0, gm, a),
        "hermite_step": lambda: [herm.step(herm.timestep()) for _ in range(steps)],
        "sei_step": lambda: [sei.step(sei.config.dt_sei) for _ in range(steps)],
    }
    per = {"hermite_step": steps, "sei_step": steps}
    wall = {k: [] for k in fns}
    cpu = {k: [] for k in fns}
    for _ in range(repeats):
        for k, fn in fns.items():
            w, c = _times(fn, 1)
            wall[k].append(w[0] / per.get(k, 1))
            cpu[k].append(c[0] / per.get(k, 1))
    out = {"n": n, "threads": numba.get_num_threads()}
    for k in fns:
        out[k + "_ms"] = 1e3 * float(np.median(wall[k]))
        out[k + "_cpu_ms"] = 1e3 * float(np.median(cpu[k]))
    out["kernel_ratio"] = out["acc_jerk_ms"] / out["acc_only_ms"]
    out["step_ratio"] = out["hermite_step_ms"] / out["sei_step_ms"]
    return out


def main(quick: bool = False):
    repeats, steps = (3, 3) if quick else (9, 5)
    print(f"{numba.get_num_threads()} numba threads; medians of {repeats}, wall (cpu) ms")
    print(f"{'N':>6} {'acc+jerk':>14} {'acc only':>14} {'ratio':>6} {'Hermite step':>16} "
          f"{'SEI step':>14} {'ratio':>6}")
    rows = []
    for n in QUICK_NS:  # CASES also holds Table 3's large N (ringbox bench --full)
        r = bench(n, repeats, steps)
        rows.append(r)
        cell = lambda k, r=r: f"{r[k + '_ms']:.2f} ({r[k + '_cpu_ms']:.2f})"  # noqa: E731
        print(f"{n:>6} {cell('acc_jerk'):>14} {cell('acc_only'):>14} {r['kernel_ratio']:>6.2f} "
              f"{cell('hermite_step'):>16} {cell('sei_step'):>14} {r['step_ratio']:>6.2f}")
    return rows


if __name__ == "__main__":
    main(quick="--quick" in sys.argv)
