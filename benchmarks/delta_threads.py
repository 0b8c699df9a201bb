"""The post-collision gravity update's cost per call against the thread count.

    NUMBA_NUM_THREADS=1 python benchmarks/delta_threads.py
    NUMBA_NUM_THREADS=2 python benchmarks/delta_threads.py

22 Hermite steps of ringbox bench's N 1600 case (Table 1, tau 0.4, initial state); prints the
particles each step's collisions changed and the wall time of each ``gravity_delta`` call
(about 3 N k pair terms: microseconds for k of a few). On a shared machine a parallel region
can wait for a core far longer than its work (docs/performance/bench.md).
"""

from __future__ import annotations

import time

import numba
import numpy as np

from ringbox.core import simulation as sim_module
from ringbox.tools import bench


def main(n: int = 1600, steps: int = 22) -> None:
    _, cfg = bench.case_config(n)
    sim = sim_module.Simulation(cfg)
    resolve = sim._boundaries_and_collisions
    changed, times = [], []

    def counted(*args):
        out = resolve(*args)
        changed.append(len(out[2]))
        return out

    delta = sim_module.gravity_delta

    def timed(*args):
        t0 = time.perf_counter()
        delta(*args)
        times.append(time.perf_counter() - t0)

    sim._boundaries_and_collisions = counted
    sim_module.gravity_delta = timed
    try:
        for _ in range(steps):
            bench._advance(sim)
    finally:
        sim_module.gravity_delta = delta
    ms = 1e3 * np.array(times[1:])  # the first call loads the kernel
    print(f"{numba.get_num_threads()} threads, N {n}: changed per step {changed}")
    print(f"gravity_delta ms per call: median {np.median(ms):.3g}, min {ms.min():.3g}, "
          f"max {ms.max():.3g} over {len(ms)} calls")


if __name__ == "__main__":
    main()
