"""Speed benchmarks: ``ringbox bench``.

Two figures per N, measured in the same process so their ratio is meaningful:
- the direct gravity kernel alone (acc + jerk over nearest images), as pair interactions per
  second (N (N - 1) per call);
- the full step (timestep, Hermite predictor and corrector with the kernel, boundaries,
  collisions, the gravity update of collided particles), as particle-steps per second.
The ratio full step / kernel says what everything but gravity costs. Medians of repeated
timings: these machines are noisy. The states are the paper's initial conditions for that N,
advanced a few steps (warm caches, collisions happening), not relaxed rings.
"""

from __future__ import annotations

import platform
import time

import numba
import numpy as np

from . import units
from .config import RingConfig
from .kernels.gravity import gravity_direct
from .simulation import Simulation

# (label, config) at the paper's parameters for that N
CASES = {
    1600: ("Table 1, tau 0.4", dict(n=1600, lx=68.3, ly=68.3, epsilon=0.5, rh_ratio=0.82)),
    5052: ("Fig. 4, tau 1.2", dict(n=5052, lx=85.2, ly=85.2, epsilon=0.4, rh_ratio=0.675)),
}


def median_time(fn, repeats: int = 7) -> float:
    """Median wall time of ``repeats`` calls of fn."""
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def bench_case(n: int, repeats: int = 7, steps: int = 20) -> dict:
    label, params = CASES[n]
    sim = Simulation(RingConfig(**params))
    for _ in range(5):  # compile, and let the first collisions happen
        sim.step(sim.timestep())
    g = np.empty_like(sim.pos)
    jg = np.empty_like(sim.pos)
    box = sim.box

    def kernel():
        gravity_direct(sim.pos, sim.vel, box.lx, box.ly, box.offset(sim.t), units.MASS, g, jg)

    def full_steps():
        for _ in range(steps):
            sim.step(sim.timestep())

    # interleaved, so a burst of load elsewhere hits both figures alike
    kernel_times, step_times = [], []
    for _ in range(repeats):
        kernel_times.append(median_time(kernel, 1))
        step_times.append(median_time(full_steps, 1) / steps)
    t_kernel = float(np.median(kernel_times))
    t_step = float(np.median(step_times))
    return {"n": n, "case": label, "kernel_s": t_kernel, "pairs_per_s": n * (n - 1) / t_kernel,
            "step_s": t_step, "particle_steps_per_s": n / t_step,
            "step_over_kernel": t_step / t_kernel}


def main(quick: bool = False) -> list[dict]:
    repeats, steps = (3, 5) if quick else (9, 10)
    print(f"ringbox bench: {platform.processor() or platform.machine()}, "
          f"{numba.get_num_threads()} numba threads, float64, medians of {repeats}")
    header = (f"{'N':>6}  {'case':<18} {'kernel ms':>10} {'pairs/s':>10} {'step ms':>9} "
              f"{'particle-steps/s':>17} {'step/kernel':>11}")
    print(header)
    rows = []
    for n in CASES:
        r = bench_case(n, repeats, steps)
        rows.append(r)
        print(f"{r['n']:>6}  {r['case']:<18} {1e3 * r['kernel_s']:>10.2f} "
              f"{r['pairs_per_s']:>10.3g} {1e3 * r['step_s']:>9.2f} "
              f"{r['particle_steps_per_s']:>17.3g} {r['step_over_kernel']:>11.2f}")
    return rows
