"""The crest contrast that tells wakes from faint structure (analysis.MIN_WAKE_CONTRAST).

For every snapshot after ``--t-min`` orbits of each run file given, the first crest of the
autocorrelation's radial cross section that passes the noise test of
``analysis.wake_wavelength`` (contrast test off), and its height above the trough between it
and the central ridge. Prints the distribution per run and the fraction of snapshots whose
crest reaches MIN_WAKE_CONTRAST.

    python validation/wake_contrast.py runs/validation/fig4/tau0.3_n2460.h5 \\
        runs/validation/fig4/tau1.2_n2460.h5 runs/validation/table1/tau0.3.h5 \\
        runs/validation/table1/tau0.4.h5
"""

import argparse

import numpy as np

from ringbox.analysis import autocorrelation_map, wake_wavelength
from ringbox.analysis.correlation import MIN_WAKE_CONTRAST, crest_contrast, radial_profile
from ringbox.core import units
from ringbox.core.runfile import open_run


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+")
    ap.add_argument("--t-min", type=float, default=3.0, help="orbits")
    args = ap.parse_args()
    print(f"MIN_WAKE_CONTRAST = {MIN_WAKE_CONTRAST}")
    for path in args.runs:
        run = open_run(path)
        lx, ly = run.config["lx"], run.config["ly"]
        contrasts = []
        n_snap = 0
        for i, t in enumerate(run.snapshot_times):
            if t < args.t_min * units.T_ORBIT:
                continue
            n_snap += 1
            snap = run.snapshot(i)
            r_e, s_e, corr = autocorrelation_map(snap.pos, lx, ly, snap.t)
            lam, _ = wake_wavelength(r_e, s_e, corr, min_contrast=0.0)
            if lam is not None:
                r, profile, _ = radial_profile(r_e, s_e, corr)
                contrasts.append(crest_contrast(profile, int(np.argmin(np.abs(r - lam)))))
        c = np.array(contrasts)
        q = np.quantile(c, [0.1, 0.5, 0.9]) if len(c) else [np.nan] * 3
        print(f"{path}: {n_snap} snapshots, {len(c)} with a noise-significant crest; contrast "
              f"p10 {q[0]:.3f} median {q[1]:.3f} p90 {q[2]:.3f} max "
              f"{c.max() if len(c) else np.nan:.3f}; reaching {MIN_WAKE_CONTRAST}: "
              f"{np.mean(c >= MIN_WAKE_CONTRAST) if len(c) else 0:.2f} of those")


if __name__ == "__main__":
    main()
