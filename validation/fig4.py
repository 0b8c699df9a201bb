"""Fig. 4 of Daisaka & Ida (1999): the unstructured (tau 0.3) and structured (tau 1.2) pair.

Physics: epsilon 0.4, r_h/(2 r_p) 0.675, N 5052, square boxes L = 170.5 r_h (tau 0.3) and
85.2 r_h (tau 1.2), direct self-gravity, Hermite, 15 orbits, snapshots every 0.1 orbit (for the
velocity distributions, neighbours and correlation analyses of issue 3). Runs (or resumes) into
runs/validation/fig4/:

    python validation/fig4.py              # both runs
    python validation/fig4.py --only 1.2   # one of them

Cost on the 2-core development machine: roughly an hour per run on one core each.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from ringbox.config import RingConfig
from ringbox.runfile import open_run
from ringbox.simulation import Simulation

ROOT = Path(__file__).resolve().parent.parent
RUNS = {
    0.3: dict(n=5052, lx=170.5, ly=170.5, epsilon=0.4, rh_ratio=0.675),
    1.2: dict(n=5052, lx=85.2, ly=85.2, epsilon=0.4, rh_ratio=0.675),
}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", type=float, default=None)
    ap.add_argument("--orbits", type=float, default=15.0)
    ap.add_argument("--out", default=str(ROOT / "runs" / "validation" / "fig4"))
    args = ap.parse_args()
    outdir = Path(args.out)
    outdir.mkdir(parents=True, exist_ok=True)
    for tau, params in RUNS.items():
        if args.only is not None and tau != args.only:
            continue
        path = outdir / f"tau{tau:.1f}.h5"
        if path.exists():
            if open_run(path).timeseries.t[-1] < args.orbits * 2 * np.pi * (1 - 1e-9):
                Simulation.resume(path).run(orbits=args.orbits, progress=True)
        else:
            cfg = RingConfig(**params, seed=1, orbits=args.orbits, snapshot_every=0.1,
                             checkpoint_every=0.25)
            Simulation(cfg).run(output=path, progress=True)
        print(f"tau {tau}: {path}")


if __name__ == "__main__":
    main()
