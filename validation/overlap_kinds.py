"""What SEI's deep overlaps at tau 1.2 are (issue 13, item 4): each pair overlapping at a step's
end, by whether it overlapped at the step's start and whether it approaches.

    python validation/overlap_kinds.py [STEPS] [CHECKS]    # 200 steps, 1 check: about 1 minute

From the carried N 21290, tau 1.2 state at the default step (docs/carried/issue13/
step_dt1000.h5, 45 orbits). Prints the counts above 3, 5, 8 and 12% of a diameter and the 25
deepest with their normal speed and their approach over one step. Results:
docs/validation/collision_checks.md.
"""

from __future__ import annotations

import collections
import sys
from pathlib import Path

import numpy as np

from ringbox.core.kernels.collisions import find_pairs
from ringbox.core.kernels.images import nearest_image
from ringbox.core.runfile import open_run
from ringbox.core.simulation import Simulation
from ringbox.core.state import State

START = Path(__file__).resolve().parent.parent / "docs" / "carried" / "issue13" / "step_dt1000.h5"
SHOWN = 0.03  # the shallowest overlap classified, of a diameter


def main(n_steps: int, checks: int) -> None:
    run = open_run(START)
    state = State.from_checkpoint(run.checkpoint, source=str(START))
    cfg = run.ring_config().replace(collision_checks=checks)
    sim = Simulation.from_state(cfg, state)
    d, box, h = 2 * cfg.r_p, sim.box, cfg.dt_sei
    found = []
    for _ in range(n_steps):
        s = sim.state
        before, _ = find_pairs(s.pos, *box.kernel_args(s.t)[:3], d)
        old = set((before[:, 0] * cfg.n + before[:, 1]).tolist())
        # the step's free motion and kick without its collisions (SEI carries nothing over)
        x1, v1, _g, _jg = sim.integrator.advance(s, h, None)
        lx, ly, off = box.kernel_args(s.t + h)[:3]
        box.wrap(x1, v1, s.t + h)
        pairs, dist = find_pairs(x1, lx, ly, off, d)
        for m in np.nonzero(1 - dist / d > SHOWN)[0]:
            i, j = pairs[m]
            dx, dy, dvy, _k = nearest_image(x1[j, 0] - x1[i, 0], x1[j, 1] - x1[i, 1],
                                            v1[j, 1] - v1[i, 1], lx, ly, 1 / lx, 1 / ly, off)
            dz = x1[j, 2] - x1[i, 2]
            vn = ((v1[j, 0] - v1[i, 0]) * dx + dvy * dy + (v1[j, 2] - v1[i, 2]) * dz) / dist[m]
            kind = ("old" if int(i * cfg.n + j) in old else "new") + \
                ("-approaching" if vn < 0 else "-receding")
            found.append((1 - dist[m] / d, kind, vn, -vn * h / d))
        sim.step(h)  # the step itself, collisions included
    found.sort(key=lambda r: -r[0])
    for depth in (0.03, 0.05, 0.08, 0.12):
        print(f"deeper than {depth}:", dict(collections.Counter(r[1] for r in found
                                                                 if r[0] > depth)))
    for r in found[:25]:
        print(f"  {r[0]:.3f} {r[1]:16s} v_n {r[2]:6.2f}  |v_n| h / D {r[3]:.3f}")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 200,
         int(sys.argv[2]) if len(sys.argv) > 2 else 1)
