"""vx_rms of Table 3's runs averaged over windows of orbits, to ask whether the paper's values
could be those of another averaging window (the paper does not give its own).

    python validation/table3_windows.py [RUN_DIR]    # default runs/reproduction/table3-fastest

Per row (a seed ensemble averaged over its seeds, each window's mean taken per run first) and
window [a, b) in orbits: the mean of the vx_rms samples in it; markdown on stdout.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from ringbox import open_run
from ringbox.core.config import RingConfig
from ringbox.core.units import T_ORBIT
from ringbox.paper import experiments
from ringbox.tools.sweep import status

WINDOWS = ((1, 3), (3, 5), (3, 10), (5, 10), (10, 20), (20, 30), (5, 30))


def main(run_dir: Path) -> None:
    exp = experiments.get("table3", fastest=True)
    paper = {r.name: r.paper["vx_rms"].value for r in exp.runs}
    print("| row | seeds | " + " | ".join(f"{a}-{b}" for a, b in WINDOWS) + " | paper |")
    print("|---|---|" + "---|" * (len(WINDOWS) + 1))
    for r in exp.runs:
        files = [run_dir / f"{stem}.h5" for stem, _ in r.files()]
        done = [f for f, (_, inputs) in zip(files, r.files(), strict=True)
                if f.exists() and status(f, RingConfig(**inputs)) == "finished"]
        if len(done) < len(files):
            continue
        means = []
        for f in done:
            ts = open_run(f).timeseries
            t = ts.t / T_ORBIT
            means.append([float(ts.vx_rms[(t >= a) & (t < b)].mean()) for a, b in WINDOWS])
        row = np.mean(means, axis=0)
        print(f"| {r.name} | {len(done)} | " + " | ".join(f"{v:.2f}" for v in row)
              + f" | {paper[r.name]:g} |")


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path("runs/reproduction/table3-fastest"))
