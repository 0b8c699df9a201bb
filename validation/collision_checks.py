"""Collision checks within an SEI step at tau 1.2 (issue 13, item 4): the deepest overlaps
and the cost against the number of checks a step (collision_checks) and the step (dt_sei).

    python validation/collision_checks.py [OUT.json]    # about 6 minutes on 2 cores

Every variant starts from the same relaxed state: the carried N 21290, tau 1.2 run at the
default step t_K / 1000 (docs/carried/issue13/step_dt1000.h5, its checkpoint at 45 orbits;
tree gravity, epsilon 0.4, r_h / 2 r_p 0.675; docs/validation/table3_n21290_30orbits.md) and
takes STEPS_ORBITS of an orbit of steps. The first SKIP_ORBITS are left out of the overlap
statistics: the start holds the overlaps that one check a step leaves. Per step: the deepest
overlap found (before it is resolved, as the timeseries' max_overlap), its wall time, and the
collision search's share. Then the cost at small N, where the gravity is cheap and the
collisions weigh most (SMALL: fresh initial conditions, SMALL_WARM steps, then SMALL_STEPS
timed; SEI with float32 direct gravity, the fastest method there). Results:
docs/validation/collision_checks.md.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np

from ringbox import RingConfig
from ringbox.core import contacts
from ringbox.core.box import peculiar
from ringbox.core.runfile import open_run
from ringbox.core.simulation import Simulation
from ringbox.core.state import State
from ringbox.core.units import T_ORBIT

ROOT = Path(__file__).resolve().parent.parent
START = ROOT / "docs" / "carried" / "issue13" / "step_dt1000.h5"
STEPS_ORBITS = 0.25
SKIP_ORBITS = 0.02
# (steps an orbit, checks a step)
VARIANTS = ((1000, 1), (1000, 2), (1000, 3), (1000, 4), (1000, 8), (2000, 1), (2000, 2),
            (500, 4), (500, 8))
# (N, tau): Table 3's first two rows and Table 1's tau 0.4 run
SMALL = ((2460, 1.2), (5054, 1.2), (1600, 0.4))
SMALL_CHECKS = (1, 2, 4, 8)
SMALL_WARM = 100
SMALL_STEPS = 300


def variant(k: int, checks: int) -> dict:
    run = open_run(START)
    state = State.from_checkpoint(run.checkpoint, source=str(START))
    cfg = run.ring_config().replace(dt_sei=T_ORBIT / k, collision_checks=checks)
    sim = Simulation.from_state(cfg, state)
    h = cfg.dt_sei
    n_steps = int(round(STEPS_ORBITS * k))
    skip = int(round(SKIP_ORBITS * k))
    deepest, wall, coll = [], [], []
    searches = [0]
    search = contacts.find_pairs

    def counted(*args):
        searches[0] += 1
        return search(*args)

    contacts.find_pairs = counted  # counts the candidate searches (checks > 1)
    for _ in range(n_steps):
        before = sim.timers.seconds["collisions"]
        t0 = time.perf_counter()
        _n, overlap = sim.step(h)
        wall.append(time.perf_counter() - t0)
        coll.append(sim.timers.seconds["collisions"] - before)
        deepest.append(overlap)
    contacts.find_pairs = search
    d = np.array(deepest[skip:])
    u = peculiar(sim.state.pos, sim.state.vel)
    per_orbit = float(np.median(wall)) * k
    return {"steps_per_orbit": k, "collision_checks": checks, "steps": n_steps,
            "deepest_median": float(np.median(d)), "deepest_p90": float(np.percentile(d, 90)),
            "deepest_max": float(d.max()), "step_s_median": float(np.median(wall)),
            "collisions_s_median": float(np.median(coll)), "s_per_orbit": per_orbit,
            "vx_rms_end": float(np.sqrt(np.mean(u[:, 0] ** 2))),
            "searches_per_step": searches[0] / n_steps if checks > 1 else 1.0}


def small(n: int, tau: float, checks: int) -> dict:
    kw = dict(n=n, tau=tau, integrator="sei", gravity="direct", gravity_precision="float32",
              collision_checks=checks, seed=1)
    if tau == 1.2:
        kw.update(epsilon=0.4, rh_ratio=0.675)
    sim = Simulation(RingConfig(**kw))
    h = sim.config.dt_sei
    for _ in range(SMALL_WARM):
        sim.step(h)
    sim.timers.reset()
    wall, deepest = [], []
    for _ in range(SMALL_STEPS):
        t0 = time.perf_counter()
        _n, overlap = sim.step(h)
        wall.append(time.perf_counter() - t0)
        deepest.append(overlap)
    return {"n": n, "tau": tau, "collision_checks": checks,
            "step_s_median": float(np.median(wall)),
            "collisions_s_mean": sim.timers.seconds["collisions"] / SMALL_STEPS,
            "deepest_median": float(np.median(deepest)), "deepest_max": float(max(deepest))}


def main(out=None) -> list[dict]:
    rows = []
    for k, c in VARIANTS:
        r = variant(k, c)
        rows.append(r)
        print(f"t_K/{k:<5d} checks {c}: deepest median {r['deepest_median']:.3f} p90 "
              f"{r['deepest_p90']:.3f} max {r['deepest_max']:.3f}; step "
              f"{1e3 * r['step_s_median']:.1f} ms (collisions {1e3 * r['collisions_s_median']:.1f})"
              f", {r['s_per_orbit']:.0f} s/orbit, {r['searches_per_step']:.2f} searches a step",
              flush=True)
    small_rows = []
    for n, tau in SMALL:
        for c in SMALL_CHECKS:
            r = small(n, tau, c)
            small_rows.append(r)
            print(f"N {n} tau {tau} checks {c}: step {1e3 * r['step_s_median']:.2f} ms "
                  f"(collisions {1e3 * r['collisions_s_mean']:.2f}); deepest median "
                  f"{r['deepest_median']:.3f} max {r['deepest_max']:.3f}", flush=True)
    if out:
        Path(out).write_text(json.dumps({"start": str(START.relative_to(ROOT)),
                                         "steps_orbits": STEPS_ORBITS,
                                         "skip_orbits": SKIP_ORBITS, "rows": rows,
                                         "small": small_rows}, indent=1) + "\n")
    return rows


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else None)
