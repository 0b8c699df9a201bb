"""Why collision counts depend on the step: repeats of the same pair.

    NUMBA_NUM_THREADS=1 python validation/collision_repeats.py RUN.h5 [--snapshot 10] [--k ...]

From a snapshot of a run (a relaxed ring), 0.1 orbit of SEI at dt_sei = t_K / k for each k,
counting every collision (resolve_collisions' count, as the run file's n_collisions) and the
distinct pairs among them (the overlapping, approaching pairs after each step). The step is
Simulation's SEI step, taken apart only to look at the pairs before they are resolved.
"""

from __future__ import annotations

import argparse

import numpy as np

from ringbox.core.config import RingConfig
from ringbox.core.kernels.collisions import find_pairs
from ringbox.core.runfile import open_run
from ringbox.core.simulation import Simulation
from ringbox.core.units import T_ORBIT


def count(run, snapshot: int, k: int, orbits: float = 0.1) -> dict:
    snap = run.snapshot(snapshot)
    cfg = RingConfig.from_dict(run.config).replace(integrator="sei", dt_sei=T_ORBIT / k)
    sim = Simulation(cfg, pos=snap.pos, vel=snap.vel, t=snap.t)
    seen, total = set(), 0
    for _ in range(round(orbits * k)):
        h, t1 = cfg.dt_sei, sim.t + cfg.dt_sei
        x1, v1, _, _ = sim.integrator.advance(sim.state, h, None)
        sim.box.wrap(x1, v1, t1)
        pairs, _ = find_pairs(x1, cfg.lx, cfg.ly, sim.box.offset(t1), 2 * cfg.r_p)
        dr, dv, _ = sim.box.displacement(x1[pairs[:, 0]], x1[pairs[:, 1]], v1[pairs[:, 0]],
                                         v1[pairs[:, 1]], t1)
        hits = pairs[np.einsum("ij,ij->i", dr, dv) < 0]
        seen.update(map(tuple, hits))
        # the rest of the step, exactly as Simulation does it; its count is the run's one (it
        # can differ from len(hits) by a few: pairs are resolved one after the other, and an
        # earlier resolution changes a later pair's approach)
        n_coll, *_ = sim._boundaries_and_collisions(x1, v1, t1)
        total += n_coll
        sim.state.pos, sim.state.vel, sim.state.t = x1, v1, t1
    per = cfg.n * orbits
    return {"k": k, "collisions": total, "distinct_pairs": len(seen),
            "collisions_per_particle_orbit": total / per,
            "distinct_per_particle_orbit": len(seen) / per,
            "repeat_fraction": 1 - len(seen) / total if total else 0.0}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run")
    ap.add_argument("--snapshot", type=int, default=10)
    ap.add_argument("--k", default="1000,4000")
    args = ap.parse_args()
    run = open_run(args.run)
    for k in (int(s) for s in args.k.split(",")):
        r = count(run, args.snapshot, k)
        print(f"k = {k}: {r['collisions']} collisions in 0.1 orbit "
              f"({r['collisions_per_particle_orbit']:.1f} per particle per orbit), "
              f"{r['distinct_pairs']} distinct pairs ({r['distinct_per_particle_orbit']:.1f}); "
              f"repeats {r['repeat_fraction']:.0%}")


if __name__ == "__main__":
    main()
