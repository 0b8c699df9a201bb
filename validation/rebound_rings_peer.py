"""REBOUND's own Saturn's-rings shearing sheet, run as REBOUND publishes it: the issue 12 peer.

A standalone script, run as a separate process; nothing in ringbox imports it or rebound.

    python validation/rebound_rings_peer.py --seed 1 --orbits 20 --out /tmp/peer_s1.json
    python validation/rebound_rings_peer.py --law constant --epsilon 0.5 --seed 2 --out ...

Source of the setup. REBOUND's C example examples/shearing_sheet/problem.c (hannorein/rebound,
commit 6c44115fd80404ff6e89df0eb8511b12d3ffa931; the file last changed in 130114c5, "REBOUND 5.0
changes", same physics as its 4.0.0 version). The run uses REBOUND 5.2.2 (pip, library githash
c34134716cd484ed9cdb9f7d54ef8d859bdf547d, a commit the mirrored history lacks; that history's
src/rebound.c:42 still says 5.0.0); the version is recorded in "setup". Line by line:

    problem.c:26   opening_angle2 = 0.5          tree gravity opening angle squared
    problem.c:27   integrator "sei"
    problem.c:28   boundary shear
    problem.c:29   gravity tree
    problem.c:30   collision tree
    problem.c:31   collision_resolve hardsphere
    problem.c:32   OMEGA = 0.00013143527 1/s     (a ~ 130000 km)
    problem.c:33   G = 6.67428e-11 (SI)
    problem.c:34   softening = 0.1 m
    problem.c:35   dt = 1e-3 * 2 pi / OMEGA s    (1e-3 orbit)
    problem.c:40   surface density 400 kg/m^2
    problem.c:41   particle density 400 kg/m^3
    problem.c:42-44 radii: power law slope -3 between 1 m and 4 m
    problem.c:45   root_size = 100 m (its argv[1] may change it; not here)
    problem.c:50-51 N_root_x = N_root_y = 2; N_root_z is REBOUND's default 1, so the box is
                   200 m x 200 m x 100 m (z is periodic in REBOUND's shear boundary,
                   src/boundary.c:105)
    problem.c:52-54 N_ghost_x = N_ghost_y = 2, N_ghost_z = 0
    problem.c:64   coefficient of restitution: Bridges et al., problem.c:96-103:
                   eps = 0.32 (|v| 100)^-0.234, clipped to [0, 1], v the normal speed in m/s
    problem.c:67   minimum_collision_velocity = r_min OMEGA 0.001 (a small fraction of the shear
                   across a particle: spheres meeting at zero speed would sink into each other)
    problem.c:71-90 particles added until their mass reaches Sigma lx ly (the loop ends on the
                   first particle that reaches it), each drawn in this order from REBOUND's
                   generator (sim.rand_seed): x, y uniform in the box, z = reb_random_normal(r,
                   1.) (the argument is a variance, src/tools.c:83-100: z has sigma 1 m), radius =
                   reb_random_powerlaw(r, 1, 4, -3) (src/tools.c:77-81), m = rho 4/3 pi r^3,
                   vx = vz = 0, vy = -1.5 x OMEGA (no velocity relative to the shear).

The same draws are made here by calling reb_random_uniform, reb_random_normal and
reb_random_powerlaw of the installed library on the simulation (ctypes), so a seed gives the
particles problem.c would give with that rand_seed (its own seed is the time and pid, tools.c:58).
The installed generator is checked against glibc rand_r / INT_MAX (tools.c:73) in the test.

REBOUND's notebook ipython_examples/SaturnsRings.ipynb is the same model with other numbers:
softening 0.2 m (cell 13, counting from 0), one 200 m root box (so z is periodic over 200 m,
cell 15), the default opening_angle2 0.25, no minimum_collision_velocity, numpy's generator
and z ~ normal(0, 1 m), Bridges law as a Python function (cell 21). The C example is the one
used here (its tree and softening settings are stated explicitly, and a C restitution law is
what the notebook itself recommends).

--law constant replaces only the restitution law by a constant epsilon (the issue's
constant-epsilon size-distribution case); everything else is the same.

Restitution law: compiled with gcc at start-up into a shared library whose function address
REBOUND calls (src/collision.c:622-623, once per collision that passes the overlap and
approach tests in reb_collision_resolve_hardsphere). Each call bumps a static counter in C, read
through ctypes: the collisions resolved in each sample interval. REBOUND's own
collisions_log_n, incremented in the same function, is recorded beside it ("collisions_log").

Samples (every --sample-every orbits, t = 0 included), SI units (m, s, m/s, kg):
  t [s]; N; number-weighted rms peculiar velocities vx_rms, vy_rms, vz_rms = sqrt(mean u^2)
  with u = v - (0, -1.5 OMEGA x, 0); mass-weighted ones *_m = sqrt(sum m u^2 / sum m); the rms z
  about the mid-plane z = 0, number- (z_rms) and mass-weighted (z_rms_m), and the mass-weighted
  mean z (z_mean_m: drift of the mid-plane); collisions[k] and collisions_log[k]: collisions in
  (t[k-1], t[k]] (collisions[0] = 0: nothing precedes t = 0); wall[k]: integration wall seconds
  up to t[k] (sampling excluded). radius and mass: per particle, in the order added, once.
"""

from __future__ import annotations

import argparse
import ctypes
import json
import math
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from ringbox.core.config import ConfigError

# --- REBOUND's setup, examples/shearing_sheet/problem.c (line numbers in the docstring) ---------
OMEGA = 0.00013143527  # 1/s: problem.c:32, Keplerian frequency at a ~ 130000 km
G_SI = 6.67428e-11  # m^3 / (kg s^2): problem.c:33, REBOUND's value of G in SI
SOFTENING = 0.1  # m: problem.c:34, smooths the tree's force below a tenth of the smallest radius
DT_ORBITS = 1e-3  # orbits: problem.c:35, the SEI step
OPENING_ANGLE2 = 0.5  # problem.c:26, tree opening angle squared (REBOUND's default is 0.25)
SURFACE_DENSITY = 400.0  # kg/m^2: problem.c:40
PARTICLE_DENSITY = 400.0  # kg/m^3: problem.c:41, porous ice
RADIUS_MIN = 1.0  # m: problem.c:42
RADIUS_MAX = 4.0  # m: problem.c:43
RADIUS_SLOPE = -3.0  # problem.c:44, dN/dr ~ r^-3
ROOT_SIZE = 100.0  # m: problem.c:45, side of a cubic root box
N_ROOT = (2, 2, 1)  # problem.c:50-51, N_root_z left at REBOUND's default
N_GHOST = (2, 2, 0)  # problem.c:52-54, two rings of sheared neighbours, none in z (a thin ring)
Z_VARIANCE = 1.0  # m^2: problem.c:77, reb_random_normal(r, 1.) takes a variance (tools.c:83)
SHEAR = 1.5  # problem.c:79, vy = -1.5 OMEGA x: Keplerian shear q = 3/2
MIN_COLLISION_FACTOR = 0.001  # problem.c:67, minimum_collision_velocity = r_min OMEGA 0.001
BRIDGES_EPS0 = 0.32  # problem.c:99, Bridges et al. (1984) frost-covered ice at 1 cm/s
BRIDGES_INV_SPEED = 100.0  # s/m: problem.c:99, 1 / (1 cm/s), the law's speed unit
BRIDGES_EXPONENT = 0.234  # problem.c:99
EPS_FLOOR, EPS_CEIL = 0.0, 1.0  # problem.c:100-101, the clip of the law
T_ORBIT = 2.0 * math.pi / OMEGA  # s: one orbit
SEED_MAX = 2**32 - 1  # sim.rand_seed is a C unsigned int
DT_MULTIPLE_TOL = 1e-9  # relative: --sample-every and --orbits must be whole steps to this
UNITS = "SI: m, s, m/s, kg"

# Written from the constants above (repr keeps every digit), so C and the docstring agree.
_COR_C = f"""
#include <math.h>
static unsigned long long n_calls = 0;
static double eps_constant = 0.5;
void set_epsilon(double e) {{ eps_constant = e; }}
unsigned long long calls(void) {{ return n_calls; }}
/* problem.c:96-103; the counter is the only addition */
double cor_bridges(const void* r, double v) {{
    (void)r;
    n_calls++;
    double eps = {BRIDGES_EPS0!r}*pow(fabs(v)*{BRIDGES_INV_SPEED!r}, -{BRIDGES_EXPONENT!r});
    if (eps > {EPS_CEIL!r}) eps = {EPS_CEIL!r};
    if (eps < {EPS_FLOOR!r}) eps = {EPS_FLOOR!r};
    return eps;
}}
double cor_constant(const void* r, double v) {{
    (void)r; (void)v;
    n_calls++;
    return eps_constant;
}}
"""

LAWS = ("bridges", "constant")


class Restitution:
    """The compiled restitution laws: the functions REBOUND calls, and their call counter."""

    def __init__(self, lib: ctypes.CDLL):
        self._lib = lib  # kept alive: REBOUND holds pointers into it
        for name in ("cor_bridges", "cor_constant"):
            fn = getattr(lib, name)
            fn.restype = ctypes.c_double
            fn.argtypes = [ctypes.c_void_p, ctypes.c_double]
        lib.calls.restype = ctypes.c_ulonglong
        lib.calls.argtypes = []
        lib.set_epsilon.argtypes = [ctypes.c_double]

    def bridges(self, v: float) -> float:
        """The C Bridges law at normal speed v [m/s] (counts as one call)."""
        return self._lib.cor_bridges(None, v)

    def constant(self, v: float) -> float:
        """The C constant law (counts as one call)."""
        return self._lib.cor_constant(None, v)

    def set_epsilon(self, epsilon: float) -> None:
        self._lib.set_epsilon(epsilon)

    def calls(self) -> int:
        """Calls of either law since the library was loaded."""
        return int(self._lib.calls())

    def address(self, law: str) -> int:
        return ctypes.cast(getattr(self._lib, f"cor_{law}"), ctypes.c_void_p).value


_RESTITUTION: Restitution | None = None
_KEEP = []  # function pointer objects handed to simulations


def compile_restitution() -> Restitution:
    """Compile the laws once per process; ConfigError when gcc cannot."""
    global _RESTITUTION
    if _RESTITUTION is not None:
        return _RESTITUTION
    with tempfile.TemporaryDirectory(prefix="rebound_rings_cor_") as tmp:
        src, so = Path(tmp) / "cor.c", Path(tmp) / "cor.so"
        src.write_text(_COR_C)
        try:
            subprocess.run(["gcc", "-O2", "-shared", "-fPIC", "-o", str(so), str(src), "-lm"],
                           check=True, capture_output=True)
        except (OSError, subprocess.CalledProcessError) as e:
            raise ConfigError(f"compiling the restitution law with gcc failed: {e}.") from e
        lib = ctypes.CDLL(str(so))  # loaded before the directory goes: the mapping stays
    _RESTITUTION = Restitution(lib)
    return _RESTITUTION


def _rebound_rng():
    """REBOUND's generator functions through a private handle (restypes of our own)."""
    from rebound import clibrebound

    lib = ctypes.CDLL(clibrebound._name)
    for name, nargs in (("reb_random_uniform", 2), ("reb_random_normal", 1),
                        ("reb_random_powerlaw", 3)):
        fn = getattr(lib, name)
        fn.restype = ctypes.c_double
        fn.argtypes = [ctypes.c_void_p] + [ctypes.c_double] * nargs
    return lib


def add_ring_particles(sim) -> float:
    """problem.c:71-90: add particles until their mass reaches Sigma lx ly; returns that target."""
    lib = _rebound_rng()
    sp = ctypes.addressof(sim)
    lx, ly = ROOT_SIZE * N_ROOT[0], ROOT_SIZE * N_ROOT[1]
    target = SURFACE_DENSITY * lx * ly
    mass = 0.0
    while mass < target:
        x = lib.reb_random_uniform(sp, -lx / 2.0, lx / 2.0)  # the order of problem.c's draws
        y = lib.reb_random_uniform(sp, -ly / 2.0, ly / 2.0)
        z = lib.reb_random_normal(sp, Z_VARIANCE)
        radius = lib.reb_random_powerlaw(sp, RADIUS_MIN, RADIUS_MAX, RADIUS_SLOPE)
        m = PARTICLE_DENSITY * 4.0 / 3.0 * math.pi * radius * radius * radius
        sim.add(m=m, r=radius, x=x, y=y, z=z, vx=0.0, vy=-SHEAR * x * OMEGA, vz=0.0)
        mass += m
    return target


def build(law: str, epsilon: float, seed: int, dt_orbits: float = DT_ORBITS):
    """The simulation of problem.c with the chosen restitution law (and SEI step, problem.c's
    by default); (sim, restitution, setup)."""
    import rebound

    if law not in LAWS:
        raise ConfigError(f"law must be one of {', '.join(LAWS)}, not {law!r}.")
    if not (EPS_FLOOR <= epsilon <= EPS_CEIL):
        raise ConfigError(f"epsilon must lie in [0, 1], not {epsilon!r}.")
    if not (0 <= seed <= SEED_MAX):
        raise ConfigError(f"seed must lie in [0, {SEED_MAX}] (a C unsigned int), not {seed!r}.")
    cor = compile_restitution()
    cor.set_epsilon(epsilon)
    sim = rebound.Simulation()
    sim.opening_angle2 = OPENING_ANGLE2
    sim.integrator = "sei"
    sim.boundary = "shear"
    sim.gravity = "tree"
    sim.collision = "tree"
    sim.collision_resolve = "hardsphere"
    sim.OMEGA = OMEGA
    sim.G = G_SI
    sim.softening = SOFTENING
    sim.dt = dt_orbits * 2.0 * math.pi / OMEGA
    sim.root_size = ROOT_SIZE
    sim.N_root_x, sim.N_root_y, sim.N_root_z = N_ROOT
    sim.N_ghost_x, sim.N_ghost_y, sim.N_ghost_z = N_GHOST
    sim.minimum_collision_velocity = RADIUS_MIN * OMEGA * MIN_COLLISION_FACTOR
    ftype = dict(type(sim)._fields_)["_coefficient_of_restitution"]
    fptr = ftype(cor.address(law))
    sim._coefficient_of_restitution = fptr
    _KEEP.append(fptr)  # REBOUND holds the raw pointer: the ctypes object must outlive it
    sim.rand_seed = seed
    target = add_ring_particles(sim)
    lib = ctypes.CDLL(rebound.clibrebound._name)
    githash = ctypes.c_char_p.in_dll(lib, "reb_githash_str").value.decode()
    setup = {
        "source": "hannorein/rebound examples/shearing_sheet/problem.c (commit 6c44115f)",
        "units": UNITS, "rebound_version": rebound.__version__, "rebound_githash": githash,
        "OMEGA": OMEGA, "G": G_SI, "softening": SOFTENING, "dt": sim.dt, "dt_orbits": dt_orbits,
        "T_orbit": T_ORBIT, "integrator": "sei", "boundary": "shear", "gravity": "tree",
        "opening_angle2": OPENING_ANGLE2, "collision": "tree", "collision_resolve": "hardsphere",
        "surface_density": SURFACE_DENSITY, "particle_density": PARTICLE_DENSITY,
        "radius_min": RADIUS_MIN, "radius_max": RADIUS_MAX, "radius_slope": RADIUS_SLOPE,
        "root_size": ROOT_SIZE, "N_root": list(N_ROOT), "N_ghost": list(N_GHOST),
        "box": [ROOT_SIZE * n for n in N_ROOT], "z_variance": Z_VARIANCE,
        "velocities": "vx = vz = 0, vy = -1.5 OMEGA x", "shear": SHEAR,
        "minimum_collision_velocity": sim.minimum_collision_velocity,
        "law": law, "epsilon": epsilon if law == "constant" else None,
        "bridges": {"eps0": BRIDGES_EPS0, "inv_speed": BRIDGES_INV_SPEED,
                    "exponent": BRIDGES_EXPONENT, "clip": [EPS_FLOOR, EPS_CEIL]},
        "restitution": "C (gcc), counted per call", "seed": seed, "rng": "REBOUND rand_r",
        "total_mass_target": target, "N": sim.N,
        "z_rms_about": "z = 0", "collisions_convention": "collisions[k] in (t[k-1], t[k]]",
    }
    return sim, cor, setup


def _moments(sim, n) -> dict:
    """Number- and mass-weighted rms peculiar velocities and heights of the current state."""
    xyz = np.zeros((n, 3))
    u = np.zeros((n, 3))
    m = np.zeros(n)
    sim.serialize_particle_data(xyz=xyz, vxvyvz=u, m=m)  # m each time: no trust in the order
    u[:, 1] += SHEAR * OMEGA * xyz[:, 0]  # peculiar: the shear flow taken out
    w = m / m.sum()
    out = {}
    for i, c in enumerate("xyz"):
        out[f"v{c}_rms"] = float(np.sqrt(np.mean(u[:, i] ** 2)))
        out[f"v{c}_rms_m"] = float(np.sqrt(w @ u[:, i] ** 2))
    z = xyz[:, 2]
    out["z_rms"] = float(np.sqrt(np.mean(z * z)))
    out["z_rms_m"] = float(np.sqrt(w @ (z * z)))
    out["z_mean_m"] = float(w @ z)
    return out


def _whole_steps(name: str, orbits: float, dt_orbits: float = DT_ORBITS) -> int:
    steps = round(orbits / dt_orbits)
    if steps < 1 or abs(steps * dt_orbits - orbits) > DT_MULTIPLE_TOL * max(orbits, dt_orbits):
        raise ConfigError(f"{name} must be a positive whole number of {dt_orbits} orbit steps, "
                          f"not {orbits!r}.")
    return steps


def run(law="bridges", epsilon=0.5, seed=1, orbits=20.0, sample_every=0.05,
        dt_orbits=DT_ORBITS) -> dict:
    """Integrate problem.c's sheet for `orbits`, sampling every `sample_every` orbits (SEI step
    ``dt_orbits``, problem.c's 1e-3 orbit by default)."""
    if not (isinstance(dt_orbits, float | int) and 0 < dt_orbits <= 0.1):
        raise ConfigError(f"dt_orbits must be in (0, 0.1], not {dt_orbits!r}.")
    steps_total = _whole_steps("orbits", orbits, dt_orbits)
    per_sample = _whole_steps("sample_every", sample_every, dt_orbits)
    sim, cor, setup = build(law, epsilon, seed, dt_orbits)
    setup.update(orbits=orbits, sample_every=sample_every, steps_per_sample=per_sample)
    n = sim.N
    radius, mass = np.zeros(n), np.zeros(n)
    sim.serialize_particle_data(r=radius, m=mass)
    keys = ("vx_rms", "vy_rms", "vz_rms", "vx_rms_m", "vy_rms_m", "vz_rms_m", "z_rms",
            "z_rms_m", "z_mean_m")
    out = {"setup": setup, "radius": radius.tolist(), "mass": mass.tolist(), "t": [], "N": [],
           **{k: [] for k in keys}, "collisions": [], "collisions_log": [], "wall": []}
    wall = cpu = 0.0
    calls0, log0 = cor.calls(), sim.collisions_log_n

    def sample():
        nonlocal calls0, log0
        n_now = sim.N
        out["t"].append(sim.t)
        out["N"].append(n_now)
        for k, val in _moments(sim, n_now).items():
            out[k].append(val)
        calls, log = cor.calls(), sim.collisions_log_n
        out["collisions"].append(calls - calls0)
        out["collisions_log"].append(int(log - log0))
        calls0, log0 = calls, log
        out["wall"].append(wall)

    sample()
    done = 0
    while done < steps_total:
        k = min(per_sample, steps_total - done)
        t0, c0 = time.perf_counter(), time.process_time()
        sim.steps(k)
        wall += time.perf_counter() - t0
        cpu += time.process_time() - c0
        done += k
        sample()
    simulated = sim.t / T_ORBIT
    out.update(wall_s=wall, cpu_s=cpu, steps=done, orbits=simulated,
               s_per_orbit=wall / simulated)
    return out


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=1, help="REBOUND's sim.rand_seed for the ICs")
    ap.add_argument("--orbits", type=float, default=20.0)
    ap.add_argument("--sample-every", type=float, default=0.05, help="[orbits]")
    ap.add_argument("--law", choices=LAWS, default="bridges")
    ap.add_argument("--epsilon", type=float, default=0.5, help="for --law constant")
    ap.add_argument("--dt-orbits", type=float, default=DT_ORBITS,
                    help="SEI step [orbits] (problem.c's 1e-3)")
    ap.add_argument("--out", type=Path, help="JSON file (default: stdout)")
    args = ap.parse_args(argv)
    out = run(args.law, args.epsilon, args.seed, args.orbits, args.sample_every, args.dt_orbits)
    text = json.dumps(out)
    if args.out is None:
        print(text)
    else:
        args.out.write_text(text)
        print(f"rebound_rings_peer: N {out['setup']['N']}, {out['orbits']:.4g} orbits, "
              f"{out['s_per_orbit']:.3g} wall s/orbit -> {args.out}", file=sys.stderr)
    return out


if __name__ == "__main__":
    try:
        main()
    except ConfigError as e:
        print(f"rebound_rings_peer: error: {e}", file=sys.stderr)
        sys.exit(2)
