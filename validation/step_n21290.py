"""Issue 13, item 4: SEI's step at tau 1.2, from one relaxed state.

    python validation/step_n21290.py K [ORBITS] [CHECKS]   # continue at dt = t_K / K

The state is the carried N 21290, tau 1.2 run's checkpoint at 30 orbits (t_K/2000, tree;
docs/validation/table3_n21290_30orbits.md). Each step K continues it in
runs/issue13/step_dt{K}.h5 (resumed if it exists, or from its carried pack
docs/carried/issue13/step_dt{K}.h5 copied there on a new machine) to 30 + ORBITS orbits
(default 15), with CHECKS collision checks a step (default 1, the runs made before
collision_checks existed; another number writes step_dt{K}_c{CHECKS}.h5); pack it with
``ringbox pack`` to carry it. About 2.6 minutes an orbit at K = 1000 on 2 cores.
"""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

from ringbox.core.runfile import open_run
from ringbox.core.simulation import Simulation
from ringbox.core.state import State
from ringbox.core.units import T_ORBIT

ROOT = Path(__file__).resolve().parent.parent
RELAXED = ROOT / "docs" / "carried" / "issue13" / "relax_n21290_tau1.2.h5"


def main() -> None:
    k = int(sys.argv[1])
    orbits = float(sys.argv[2]) if len(sys.argv) > 2 else 15.0
    checks = int(sys.argv[3]) if len(sys.argv) > 3 else 1
    name = f"step_dt{k}.h5" if checks == 1 else f"step_dt{k}_c{checks}.h5"
    out = ROOT / "runs" / "issue13" / name
    out.parent.mkdir(parents=True, exist_ok=True)
    carried = RELAXED.parent / out.name
    if not out.exists() and carried.exists():
        shutil.copyfile(carried, out)
    if out.exists():
        sim = Simulation.resume(out)
    else:
        run = open_run(RELAXED)
        state = State.from_checkpoint(run.checkpoint, source=str(RELAXED))
        cfg = run.ring_config().replace(dt_sei=T_ORBIT / k, checkpoint_every=0.25,
                                        collision_checks=checks)
        sim = Simulation.from_state(cfg, state)
        sim.run(state.t / T_ORBIT, output=out)  # the file, from the relaxed state
    sim.run(30.0 + orbits, progress=True)


if __name__ == "__main__":
    main()
