"""A small parameter study: the velocity dispersion against optical depth (the paper's Table 1).

Physics. Daisaka & Ida (1999)'s Table 1 runs the same ring (epsilon = 0.5, r_h / 2 r_p = 0.82)
at optical depths tau = 0.1-0.6 in one box: the equilibrium radial dispersion vx_rms grows with
tau, slowly while collisions dominate (tau <= 0.3) and fast once self-gravity heats the ring
(Toomre's Q stays near 2, so vx_rms grows as the surface density). Here the box is 30 r_h
instead of 68.3 r_h (N = 77-308 instead of 400-1600) and each run lasts 3 orbits, averaged
after the first, against the paper's 20. The runs start cold (v_init = 1, no floor on the
initial Q), so each heats up to its equilibrium within an orbit rather than cooling from
RingConfig's hot start over several. Measured (seed 1): 1.92, 2.28, 2.28, 2.32 r_h Omega at
tau 0.1-0.4 against the paper's 2.09, 2.16, 2.44, 2.91: within 10% up to tau 0.3, 20% low at
0.4, where the small box (1.5 critical wavelengths) cannot hold the wakes that heat the paper's
ring (3.4). The paper's values and Salo (1995)'s come from ``ringbox.paper.reference``.

Numerics. SEI with direct gravity, one run after another in this process; for many runs at
once on all cores (or a cluster), resumable, see ``ringbox.tools.sweep`` and
``ringbox reproduce table1``.

Cost. About 30 s on 2 cores for the default 4 runs; ``--quick``: tau 0.1 and 0.4 for 1 orbit
each, about 10 s.

Command:

    python examples/parameter_study.py [--quick] [--out DIR]

It prints a table (tau, N, ringbox's vx_rms with its error, the paper's, Q) and writes
DIR/table1_small.png and one run file per tau, DIR/tau<tau>.h5.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from ringbox import RingConfig, Simulation, plots
from ringbox.analysis import equilibrium
from ringbox.core import units
from ringbox.paper.reference import table

BOX = 30.0  # r_h
EPSILON, RH_RATIO = 0.5, 0.82  # Table 1's


def run_one(tau: float, orbits: float, out: Path) -> dict:
    """One run of the study; returns its equilibrium vx_rms (after the first third) and Q."""
    # tau fixes N in a given box: tau = N pi r_p^2 / (lx ly)
    cfg = RingConfig(tau=tau, lx=BOX, ly=BOX, epsilon=EPSILON, rh_ratio=RH_RATIO, seed=1,
                     integrator="sei", v_init=1.0, q_init_min=0.0)
    run = Simulation(cfg).run(orbits=orbits, output=out / f"tau{tau:g}.h5", force=True)
    ts = run.timeseries
    eq = equilibrium(ts.t, ts.vx_rms, t_min=orbits / 3 * units.T_ORBIT)
    sigma = units.surface_density(cfg.n, cfg.lx, cfg.ly)
    return {"tau": tau, "n": cfg.n, "vx_rms": eq.mean, "vx_err": eq.err,
            "Q": units.toomre_q(eq.mean, sigma)}


def main(argv=None) -> list[dict]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="2 runs of 1 orbit")
    parser.add_argument("--out", type=Path, default=Path("."), help="output folder (default .)")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)

    taus, orbits = ((0.1, 0.4), 1.0) if args.quick else ((0.1, 0.2, 0.3, 0.4), 3.0)
    paper = {row["tau"]: row for row in table("table1_vs_tau")}
    rows = [run_one(tau, orbits, args.out) for tau in taus]

    print(f"{'tau':>5s} {'N':>5s} {'vx_rms':>15s} {'paper':>15s} {'Q':>6s}")
    for r in rows:
        p = paper[r["tau"]]
        print(f"{r['tau']:5.2f} {r['n']:5d} {r['vx_rms']:7.3f} +- {r['vx_err']:5.3f} "
              f"{p['vx_rms']:7.3f} +- {p['vx_err']:5.3f} {r['Q']:6.2f}")

    x = [r["tau"] for r in rows]
    fig = plots.draw_comparison(
        [("Daisaka & Ida 1999", x, [paper[t]["vx_rms"] for t in x],
          [paper[t]["vx_err"] for t in x]),
         ("Salo 1995", x, [paper[t]["salo1995_vx_rms"] for t in x],
          [paper[t]["salo1995_err"] for t in x]),
         (f"ringbox, {BOX:g} r_h box, {orbits:g} orbits", x, [r["vx_rms"] for r in rows],
          [r["vx_err"] for r in rows])],
        xlabel=r"$\tau$", ylabel=r"$\langle v_x^2\rangle^{1/2}\ [r_h\Omega]$",
        title="Table 1 in a small box")
    print("wrote", plots.save(fig, args.out / "table1_small.png"))
    return rows


if __name__ == "__main__":
    main()
