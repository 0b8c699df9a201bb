"""A first run: a small patch of a dense planetary ring, from its start to equilibrium.

Physics. Equal icy spheres with r_h / 2 r_p = 0.82 (Daisaka & Ida 1999's Table 1) at optical
depth tau = 0.4, colliding with a coefficient of restitution epsilon = 0.5, with self-gravity,
in a shearing box 30 r_h on a side (N = 308; the paper's Table 1 box is 68.3 r_h with N 1600).
The particles start hot (Toomre Q >= 2); within about an orbit the inelastic collisions cool
them to a steady state in which the shear's heating balances the impacts' losses. The radial
velocity dispersion vx_rms (in r_h Omega) then fluctuates about its equilibrium, near the
paper's 2.906 +- 0.261 (the smaller box gives a noisier mean).

Numerics. The symplectic epicyclic integrator (SEI, 1000 fixed steps an orbit) with direct
gravity: several times cheaper per orbit than the paper's Hermite scheme (``integrator=
"hermite"``, RingConfig's default), and validated against it on this very case
(docs/validation/sei_table1.md).

Cost. About 10 s on 2 cores for the default 2 orbits, plus numba's compilation of the kernels
the first time (a minute or two; they are cached afterwards). ``--quick``: 0.5 orbit.

Command:

    python examples/first_run.py [--quick] [--out DIR]

It writes DIR/first_run.h5 (the run file), DIR/first_run-snapshot.png (the last state, face-on
and edge-on) and DIR/first_run-timeseries.png (vx_rms, vy_rms, vz_rms against time), and prints
the equilibrium dispersions.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from ringbox import RingConfig, Simulation, plots
from ringbox.analysis import equilibrium
from ringbox.core.units import T_ORBIT


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="0.5 orbit instead of 2")
    parser.add_argument("--out", type=Path, default=Path("."), help="output folder (default .)")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)

    cfg = RingConfig(tau=0.4, epsilon=0.5, rh_ratio=0.82, n=308, seed=1, integrator="sei")
    print(f"N = {cfg.n}, tau = {cfg.tau:.3f}, box {cfg.lx:.1f} x {cfg.ly:.1f} r_h, "
          f"r_p = {cfg.r_p:.3f} r_h")
    path = args.out / "first_run.h5"
    run = Simulation(cfg).run(orbits=0.5 if args.quick else 2.0, output=path,
                              snapshot_every=0.1, force=True)

    ts = run.timeseries
    print(f"{ts.n_rows} samples to t = {ts.t[-1] / T_ORBIT:.2f} orbits, "
          f"{int(ts.n_collisions.sum())} impacts, deepest overlap "
          f"{ts.max_overlap.max():.3f} of 2 r_p")
    result = {}
    for name in ("vx_rms", "vy_rms", "vz_rms"):
        eq = equilibrium(ts.t, ts[name])  # after the relaxation time (MSER)
        result[name] = eq.mean
        print(f"{name} = {eq.mean:.3f} +- {eq.err:.3f} r_h Omega (fluctuation {eq.fluct:.3f}, "
              f"from t = {eq.t_min / T_ORBIT:.2f} orbits)")

    for kind in ("snapshot", "timeseries"):
        figure = plots.FIGURES[kind](run)
        print("wrote", plots.save(figure, args.out / f"first_run-{kind}.png"))
    return result


if __name__ == "__main__":
    main()
