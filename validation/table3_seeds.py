"""Issue 13, item 2: Table 3's N 2460 and 5054 rows over 4 seeds (validation/table3_seeds.toml).

    python validation/table3_seeds.py RUN_DIR [OUT.json]

(also for the halved-step runs of validation/table3_n2460_dt2000.toml: the rows whose four
seeds are in RUN_DIR)

Each run is summarised as ``ringbox reproduce table3`` does (``summary.summarize``: averages
from the MSER relaxation time, never before 5 t_K). Per row: the mean over the seeds of vx_rms
with its error (the spread of the seeds' means / sqrt(seeds)), beside the mean of the runs' own
errors of the mean (autocorrelation) and fluctuations; then the comparison with the paper's
Table 3 on the errors of the two means: the paper's error of the mean is not given, so it is
assumed to be its fluctuation times ringbox's ratio of error of the mean to fluctuation (the
rule of paper/reproduce.py). Results: docs/validation/table3_seeds.md.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np

from ringbox import open_run
from ringbox.paper.experiments import STRUCTURED_SETTLING_ORBITS, table
from ringbox.paper.reproduce import WITHIN_SIGMAS, compare, paper_error_of_mean
from ringbox.paper.summary import ensemble_summary, summarize

ROWS = (2460, 5054)
SEEDS = (1, 2, 3, 4)
KEYS = ("vx_rms", "vx_rms_err", "vx_rms_fluct", "Q", "lambda_ob", "lambda_cr", "t_min", "tau")


def _shown(x) -> str:
    return "—" if x is None else f"{x:.3g}"


def main(run_dir: Path, out: Path | None) -> dict:
    paper = {int(r["N"]): r for r in table("table3_vs_N")}
    res = {}
    # the rows whose seeds are all in RUN_DIR (validation/table3_n2460_dt2000.toml has one)
    for n in [n for n in ROWS if all((run_dir / f"n{n}_seed{s}.h5").exists() for s in SEEDS)]:
        runs, summaries = [], {}
        for seed in SEEDS:
            path = run_dir / f"n{n}_seed{seed}.h5"
            s = summaries[seed] = summarize(path, t_min_floor_orbits=STRUCTURED_SETTLING_ORBITS)
            deepest = float(open_run(path).timeseries.max_overlap.max())
            runs.append({k: s.get(k) for k in KEYS} | {"seed": seed, "max_overlap": deepest})
        # the row as `ringbox reproduce table3` makes it: the seeds' mean and spread, and the
        # paper's error of the mean assumed from one run's (paper/reproduce.py)
        ens = ensemble_summary(summaries)
        k = len(SEEDS)
        mean, err_seeds, fluct = ens["vx_rms"], ens["vx_rms_err"], ens["vx_rms_fluct"]
        err_runs = float(np.mean([r["vx_rms_err"] for r in runs]) / math.sqrt(k))
        p, p_fluct = paper[n]["vx_rms"], paper[n]["vx_err"]
        p_err = paper_error_of_mean(p_fluct, fluct, err_seeds * math.sqrt(k))
        combined = math.hypot(err_seeds, p_err)
        _, within = compare(mean, err_seeds, p, p_err, WITHIN_SIGMAS)
        _, within_fluct = compare(mean, fluct, p, p_fluct)
        res[n] = {"runs": runs, "vx_rms_mean": mean, "vx_rms_err_seeds": err_seeds,
                  "vx_rms_err_autocorrelation": err_runs, "vx_rms_fluct": fluct,
                  "paper": p, "paper_fluct": p_fluct, "paper_err_assumed": p_err,
                  "difference": mean - p, "combined_err": combined, "within": within,
                  "within_fluct": within_fluct}
        print(f"N {n}: vx_rms {mean:.2f} +- {err_seeds:.2f} (seeds; autocorrelation "
              f"{err_runs:.2f}), fluctuation {fluct:.2f}; paper {p} (+- {p_fluct}); "
              f"difference {mean - p:+.2f} = {(mean - p) / combined:+.1f} combined errors "
              f"(paper's assumed {p_err:.2f})")
        for r in runs:
            print(f"   seed {r['seed']}: " + ", ".join(
                f"{k} {_shown(r[k])}" for k in (*KEYS, "max_overlap") if k != "tau"))
    if out:
        out.write_text(json.dumps({str(k): v for k, v in res.items()}, indent=1,
                                  default=float) + "\n")
    return res


if __name__ == "__main__":
    main(Path(sys.argv[1]), Path(sys.argv[2]) if len(sys.argv) > 2 else None)
