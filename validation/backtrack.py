"""Impacts at their contact time (collision_backtrack) against Eqs. 8-9 at tau 1.2 (issue 13,
item 4): the deepest overlaps the step leaves, vx_rms, the collisions and the cost.

    NUMBA_NUM_THREADS=1 python validation/backtrack.py      # about 2 minutes; writes /tmp/bt_*.h5

Table 3's N 2460 row at tau 1.2 exactly (epsilon 0.4, r_h/2r_p 0.675, seed 1), SEI at the default
t_K / 1000 with direct gravity, 3 orbits from the same start, once with each resolution. Then
the end state of each is searched for the pairs still overlapping. Results: docs/validation/
backtrack.md.
"""

from __future__ import annotations

import json
import sys
import time

import numpy as np

from ringbox import RingConfig, Simulation, open_run
from ringbox.core.box import ShearingBox
from ringbox.core.kernels.collisions import find_pairs

ORBITS = 3.0


def main(out_json=None) -> dict:
    res = {}
    for bt in (False, True):
        cfg = RingConfig(n=2460, tau=1.2, epsilon=0.4, rh_ratio=0.675, seed=1,
                         integrator="sei", gravity="direct", orbits=ORBITS,
                         collision_backtrack=bt, snapshot_every=1.0, checkpoint_every=1.0)
        path = f"/tmp/bt_{bt}.h5"
        t0 = time.perf_counter()
        sim = Simulation(cfg)
        sim.run(output=path, force=True)
        wall = time.perf_counter() - t0
        run = open_run(path)
        ts = run.timeseries
        late = ts.t > 2 * np.pi
        ck = run.checkpoint
        box = ShearingBox(cfg.lx, cfg.ly)
        pairs, dist = find_pairs(ck["pos"], *box.kernel_args(ck["t"]), 2 * cfg.r_p)
        left = 1 - dist / (2 * cfg.r_p)
        res["backtrack" if bt else "eqs8-9"] = dict(
            wall_s=round(wall, 1), deepest=float(ts.max_overlap.max()),
            deepest_after_orbit1=float(ts.max_overlap[late].max()),
            vx_rms_orbits_2_3=float(ts.vx_rms[ts.t > 4 * np.pi].mean()),
            collisions_per_particle_per_orbit=float(ts.n_collisions[late].sum()
                                                    / cfg.n / (ORBITS - 1)),
            end_state_pairs_overlapping=len(pairs), end_state_deepest=float(left.max()),
            seconds=sim.timers.seconds)
        print(res, flush=True)
    if out_json:
        with open(out_json, "w") as f:
            json.dump(res, f, indent=1)
    return res


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else None)
