"""The paper's analysis of one run: Daisaka & Ida (1999)'s quantities and figures.

Physics. At Table 3's parameters (tau = 1.2, epsilon = 0.4, r_h / 2 r_p = 0.675) self-gravity
makes the ring unstable: Toomre's Q falls below 2 and gravitational wakes, trailing density
crests a critical wavelength lambda_cr apart, form within a few orbits. The paper measures them
by the equilibrium dispersions and Q (Tables 1-3), the spectrum of vx_rms(t) (a regular
oscillation of period about 0.6 t_K, Fig. 6), the Gaussianity of the velocities (KS test,
Figs. 8-9), the split of the velocities into bulk and local parts over the 10 nearest
particles (Eq. 12, Figs. 10-12) and the wakes' spacing and pitch from the autocorrelation of
the particle positions (Eqs. 14-19, Figs. 13-14). ``ringbox.paper.summary.summarize`` computes
them all (it is ``ringbox analyze``); ``ringbox.plots.FIGURES`` draws each figure.

Without a run file, this script makes a small one (N 400 in a 24 r_h box, 2 orbits): the box is
smaller than lambda_cr (about 41 r_h), so wakes barely fit and most wake quantities come out
None, with the reason in ``notes``. Give it a real run (``ringbox run``: N 2460, 10 orbits,
about 8 minutes; or a carried one, docs/carried/issue13/step_dt1000.h5, N 21290 with wakes) to
see them.

Cost. With no argument: about 20 s on 2 cores for the run (SEI, direct gravity) and 5 s for the
analysis and the figures; ``--quick``: N 200 for 1 orbit. On a given run file the analysis
takes seconds (4 s for the carried N 21290 file).

Command:

    python examples/paper_analysis.py [RUN.h5] [--quick] [--out DIR]

It prints the quantities with their units and writes DIR/<run>-<kind>.png for each figure kind
the run allows.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from ringbox import RingConfig, Simulation, open_run, plots
from ringbox.paper.summary import QUANTITIES, summarize


def make_run(path: Path, quick: bool) -> float:
    """A small run at Table 3's parameters (the paper's Fig. 4 tau 1.2 case); returns its
    length in orbits."""
    cfg = RingConfig(tau=1.2, epsilon=0.4, rh_ratio=0.675, n=200 if quick else 400, seed=1,
                     integrator="sei")
    orbits = 1.0 if quick else 2.0
    print(f"making {path}: N = {cfg.n}, box {cfg.lx:.1f} x {cfg.ly:.1f} r_h, {orbits:g} orbits")
    Simulation(cfg).run(orbits=orbits, output=path, snapshot_every=0.05, force=True)
    return orbits


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", nargs="?", type=Path, help="a run file (default: make one)")
    parser.add_argument("--quick", action="store_true", help="a smaller, shorter run")
    parser.add_argument("--out", type=Path, default=Path("."), help="output folder (default .)")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    if args.run is not None:
        path, t_min = args.run, None  # the relaxation time (MSER) starts the averages
    else:
        # a run this short has no relaxed stretch for MSER to find: average its second half
        path = args.out / "paper_analysis.h5"
        t_min = make_run(path, args.quick) / 2

    summary = summarize(path, t_min_orbits=t_min)
    for key, unit, meaning in QUANTITIES:
        value = summary[key]
        if value is None:
            why = summary["notes"].get(key)
            if why:
                print(f"{key:26s} None: {why}")
            continue
        shown = f"{value:.4g}" if isinstance(value, float) else str(value)
        print(f"{key:26s} {shown:>12s} {unit:14s} {meaning}")

    run = open_run(path)
    for kind, figure in plots.FIGURES.items():
        try:
            fig = figure(run)
        except plots.CannotPlot as why:  # e.g. too short a series for a spectrum
            print(f"no {kind} figure: {why}")
            continue
        print("wrote", plots.save(fig, args.out / f"{path.stem}-{kind}.png"))
    return summary


if __name__ == "__main__":
    main()
