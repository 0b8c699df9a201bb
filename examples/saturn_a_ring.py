"""Saturn's A ring in physical units, with a size distribution.

Physics. A patch of the A ring at 130,000 km from Saturn as an observer describes it: porous
icy particles of 450 kg/m^3 with radii 0.5-5 m drawn from dN/dr ~ r^-2.9 (French & Nicholson
2000), a surface density of 400 kg/m^2, and Bridges et al. (1984)'s velocity-dependent
restitution (v_c = 0.0077 cm/s). ``PhysicalRing`` turns this into Hill units (r_h is the mutual
Hill radius of two of the largest particles, about 8.5 m here; 1/Omega about 2 hours) and
``RingConfig(**ring.config_inputs())`` is the run's config, which keeps the scale, so the
analysis can report in SI (``in_si``). The small particles are hotter than the large ones: the
number-weighted vx_rms exceeds the mass-weighted one, from which Toomre's Q is computed. This is
examples/saturn_a_ring.toml (``ringbox run examples/saturn_a_ring.toml``) in a box of 1 x 1
lambda_cr instead of 2 x 2, for 3 orbits instead of 10: the particles start hot and are still
cooling by then (measured, seed 1: vx_rms 5.0 mm/s by number, 3.0 by mass, Q 4.4 over the second
half, against Q 2.5 after the TOML file's 10 orbits).

Numerics. SEI at t_K / 4000, direct gravity: the fixed step must resolve the approach of the
0.5 m particles, whose contact distance is a tenth of the largest pair's (see the TOML file).

Cost. N about 310; about 45 s on 2 cores for the default 3 orbits (12 s an orbit), plus
numba's compilation of the size-distribution kernels on a first run; ``--quick``: a quarter
orbit, about 10 s. The averages are taken over the second half of the run.

Command:

    python examples/saturn_a_ring.py [--quick] [--out DIR]

It prints the ring and its units, the run's dispersions, Q and scale height in SI, and writes
DIR/a_ring.h5 and DIR/a_ring-snapshot.png (every particle at its true size, axes in metres).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from ringbox import RingConfig, Simulation, plots
from ringbox.core.physical import PhysicalRing
from ringbox.core.units import T_ORBIT
from ringbox.paper.summary import in_si, summarize


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="a quarter orbit instead of 3")
    parser.add_argument("--out", type=Path, default=Path("."), help="output folder (default .)")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)

    ring = PhysicalRing(planet="saturn", a=1.3e8, density=450.0, r_min=0.5, r_max=5.0,
                        size_index=2.9, sigma=400.0, lx_lambda_cr=1.0, restitution="bridges")
    print(ring.describe())
    cfg = RingConfig(**ring.config_inputs(), integrator="sei", dt_sei=T_ORBIT / 4000,
                     seed=1)
    path = args.out / "a_ring.h5"
    orbits = 0.25 if args.quick else 3.0
    run = Simulation(cfg).run(orbits=orbits, output=path, snapshot_every=0.05, force=True)

    # a run this short has no relaxed stretch for MSER to find: average its second half
    summary, unit = in_si(summarize(path, t_min_orbits=orbits / 2), cfg.scale)
    for key in ("n", "tau", "sigma", "r_min", "r_max", "vx_rms", "vx_rms_m", "z_rms", "z_rms_m",
                "Q", "lambda_cr", "collision_frequency"):
        value = summary[key]
        shown = "None" if value is None else f"{value:.4g}"
        print(f"{key:20s} {shown:>10s} {unit[key]}")

    fig = plots.FIGURES["snapshot"](run, units="si")
    print("wrote", plots.save(fig, args.out / "a_ring-snapshot.png"))
    return summary


if __name__ == "__main__":
    main()
