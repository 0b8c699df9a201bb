"""ringbox SEI (direct, tree) against REBOUND by N: a thin wrapper of ``ringbox.tools.bench``.

    NUMBA_NUM_THREADS=1 python benchmarks/bench_scaling.py [--n 1600,5052] [--steps 30]
    python benchmarks/bench_scaling.py --n 21290,42780,100000,200000 --steps 8 --gravity tree \
        --no-rebound --repeats 3      # the cost-per-orbit exponent above 1e4, more steps a N

The cases, the timing (warm-up steps, then timed steps scaled by the steps per orbit) and the
REBOUND harness (benchmarks/rebound_sheet.py, a separate process) are ``ringbox.tools.bench``'s;
``ringbox bench`` runs the same with Hermite rows too. Since that move each N runs at the
paper's parameters for that N (``bench.case_config``); docs/benchmarks/scaling.md was measured
before it (commit 8f0dc09), with Table 1's tau 0.4 physics in a box scaled to N.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from ringbox.tools import bench


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", default="1600,5052")
    ap.add_argument("--steps", type=int, default=30)
    ap.add_argument("--warmup", type=int, default=bench.WARMUP_STEPS)
    ap.add_argument("--no-rebound", action="store_true")
    ap.add_argument("--gravity", default="direct,tree", help="SEI gravity methods (COMBOS names)")
    ap.add_argument("--repeats", type=int, default=1, help="interleaved rounds, median kept")
    ap.add_argument("--json", type=Path, help="also write the rows here")
    args = ap.parse_args(argv)
    ns = [int(s) for s in args.n.split(",") if s]
    combos = tuple(("sei", g) for g in args.gravity.split(",") if g)
    result = bench.scaling_table(ns, args.steps, args.warmup, not args.no_rebound,
                                 combos=combos, repeats=args.repeats)
    print(f"{bench.machine_line()}\n{bench.format_scaling(result)}")
    if args.json:
        args.json.write_text(json.dumps(result, indent=2) + "\n")
    return result


if __name__ == "__main__":
    main()
