"""REBOUND's shearing sheet with ringbox's physical setup: the peer for cross-checks and speed.

A standalone script, run as a separate process (``python benchmarks/rebound_sheet.py ...``);
nothing in the ringbox package imports it or rebound (``pip install ringbox[bench]``). It prints
ONE JSON line (see ``main``).

Setup (docs/design.md sections 1 and 6), in Hill units: Omega = 1, G = 1, m = 1.5, so that
r_h = (2 G m / (3 Omega^2))^(1/3) = 1 (checked at start-up); particle radius
r_p = 1 / (2 rh_ratio). REBOUND 5.2: ``sim.OMEGA``; the box is N_root_x x N_root_y cubic root
boxes of side root_size (so lx / ly must be a ratio of small integers); boundary "shear",
integrator "sei" (fixed step), gravity "tree" (opening angle 0.5, monopole, no softening),
which sums the box and its 8 sheared neighbours (N_ghost_x = N_ghost_y = 1, N_ghost_z = 0);
collision "tree", collision_resolve "hardsphere" with a constant coefficient of restitution
given as a C function (compiled with gcc at start-up, its address handed to REBOUND through
ctypes; a Python callback would be called once per collision). z is periodic in REBOUND, so
the box is N_root_z root boxes tall (default: at least 40 r_h), far thicker than the ring.
REBOUND has no overlap removal: colliding spheres bounce, and stay overlapped until they part.

Initial conditions: ``--initial state.npz`` (arrays ``pos``, ``vel``: positions and full
rotating-frame velocities, as ringbox stores them; the best comparison: the same start), or
random (positions uniform without overlap in a slab, peculiar velocities uniform in
[-v_init, v_init]; not ringbox's Q-raising rule).

Measurements: wall (and process CPU) seconds of the integration only (sampling excluded; on a
shared machine CPU seconds are the steadier figure for this one-thread code), steps, simulated
orbits, seconds per orbit, particle-steps per second; rms peculiar velocities sampled every
``--sample-every`` orbits; collisions (REBOUND's log count); the deepest overlap as a fraction of
2 r_p, found at the sample times only (REBOUND offers no per-step hook here that would not slow
it down), over every pair and the shearing images.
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

T_ORBIT = 2.0 * math.pi
SHEAR = 1.5
GM = 1.5  # G m in Hill units (G = 1, m = 1.5)
OPENING_ANGLE = 0.5  # REBOUND's tree: the value docs/design.md section 6 measured with
MIN_HEIGHT = 40.0  # r_h: smallest periodic z extent of REBOUND's box
MAX_ROOT_BOXES = 64  # per side: lx / ly must be a ratio of integers up to this

_COR_C = """
static double eps = 0.5;
void set_eps(double e) { eps = e; }
double cor(const void* r, double v) { (void)r; (void)v; return eps; }
"""


_KEEP = []  # ctypes objects whose C pointers REBOUND holds


class SetupError(ValueError):
    pass


def constant_restitution(epsilon: float):
    """A C function returning epsilon, as (library, address); None if gcc is missing."""
    tmp = Path(tempfile.mkdtemp(prefix="rebound_cor_"))
    src, lib_path = tmp / "cor.c", tmp / "cor.so"
    src.write_text(_COR_C)
    try:
        subprocess.run(["gcc", "-O2", "-shared", "-fPIC", "-o", str(lib_path), str(src)],
                       check=True, capture_output=True)
    except (OSError, subprocess.CalledProcessError):
        return None
    lib = ctypes.CDLL(str(lib_path))
    lib.set_eps.argtypes = [ctypes.c_double]
    lib.set_eps(epsilon)
    return lib, ctypes.cast(lib.cor, ctypes.c_void_p).value


def root_boxes(lx: float, ly: float) -> tuple[float, int, int]:
    """(root_size, N_root_x, N_root_y) with N_root_x root_size = lx and N_root_y root_size = ly
    (to 1e-9), the fewest boxes."""
    for total in range(2, 2 * MAX_ROOT_BOXES + 1):
        for nx in range(1, total):
            ny = total - nx
            if abs(lx / nx - ly / ny) <= 1e-9 * lx / nx:
                return lx / nx, nx, ny
    raise SetupError(f"lx / ly = {lx / ly:.6g} is not a ratio of integers up to "
                     f"{MAX_ROOT_BOXES}: REBOUND's root boxes are cubes.")


def random_state(n, lx, ly, r_p, slab, v_init, seed):
    """Uniform positions without overlap in a slab |z| < slab/2, peculiar velocities uniform
    in [-v_init, v_init] per component; full velocities returned."""
    rng = np.random.default_rng(seed)
    pos = np.empty((n, 3))
    k = 0
    tries = 0
    while k < n:
        tries += 1
        if tries > 200 * n:
            raise SetupError("could not place the particles without overlap; raise --slab")
        p = rng.uniform([-lx / 2, -ly / 2, -slab / 2], [lx / 2, ly / 2, slab / 2])
        if k:
            d = pos[:k] - p
            d[:, 0] -= lx * np.rint(d[:, 0] / lx)  # ignores the shear shift: conservative
            d[:, 1] -= ly * np.rint(d[:, 1] / ly)  # enough (a start-up gap is not physics)
            if np.min(np.einsum("ij,ij->i", d, d)) < (2 * r_p) ** 2:
                continue
        pos[k] = p
        k += 1
    vel = rng.uniform(-v_init, v_init, (n, 3))
    vel[:, 1] -= SHEAR * pos[:, 0]
    return pos, vel


def deepest_overlap(pos, lx, ly, t, diameter) -> float:
    """Largest 1 - r / diameter over overlapping pairs, shearing images included."""
    from scipy.spatial import cKDTree

    offset = math.fmod(SHEAR * lx * t, ly)
    pts = [pos]
    for sign in (1, -1):  # images of the particles near the radial faces
        near = pos[sign * pos[:, 0] > lx / 2 - diameter]
        if len(near):
            img = near.copy()
            img[:, 0] -= sign * lx
            img[:, 1] += sign * offset
            pts.append(img)
    allp = np.concatenate(pts)
    allp[:, 1] = (allp[:, 1] + ly / 2) % ly - ly / 2
    # y periodicity by padding; the tree sees a plain 3-D point set
    pads = [allp]
    for sign in (1, -1):
        near = allp[sign * allp[:, 1] > ly / 2 - diameter]
        if len(near):
            img = near.copy()
            img[:, 1] -= sign * ly
            pads.append(img)
    allp = np.concatenate(pads)
    pairs = cKDTree(allp).query_pairs(diameter, output_type="ndarray")
    if len(pairs) == 0:
        return 0.0
    d = np.linalg.norm(allp[pairs[:, 0]] - allp[pairs[:, 1]], axis=1)
    d = d[d > 0]
    return float(max(0.0, 1.0 - d.min() / diameter)) if len(d) else 0.0


def build(args, pos, vel):
    import rebound

    root, nx, ny = root_boxes(args.lx, args.ly)
    nz = max(1, math.ceil(MIN_HEIGHT / root))
    sim = rebound.Simulation()
    sim.G = 1.0
    sim.OMEGA = 1.0
    m = GM / sim.G
    r_hill = (2 * sim.G * m / (3 * sim.OMEGA**2)) ** (1 / 3)
    if abs(r_hill - 1.0) > 1e-12:
        raise SetupError(f"Hill radius {r_hill} != 1: units are off")
    sim.integrator = "sei"
    sim.dt = args.dt * T_ORBIT
    sim.boundary = "shear"
    sim.gravity = args.gravity
    sim.opening_angle2 = OPENING_ANGLE**2
    sim.softening = 0.0
    sim.collision = "tree"
    sim.collision_resolve = "hardsphere"
    sim.minimum_collision_velocity = args.min_collision_velocity
    sim.root_size = root
    sim.N_root_x, sim.N_root_y, sim.N_root_z = nx, ny, nz
    sim.N_ghost_x, sim.N_ghost_y, sim.N_ghost_z = 1, 1, 0
    cor = constant_restitution(args.epsilon)
    if cor is not None:
        lib, addr = cor
        ftype = dict(type(sim)._fields_)["_coefficient_of_restitution"]
        fptr = ftype(addr)
        _KEEP.append((lib, fptr))  # alive as long as the process: REBOUND holds the pointer
        sim._coefficient_of_restitution = fptr
    else:
        eps = args.epsilon
        sim.coefficient_of_restitution = lambda r, v: eps  # slow: a Python call per collision
    r_p = 1.0 / (2.0 * args.rh_ratio)
    for p, v in zip(pos, vel, strict=True):
        sim.add(m=m, r=r_p, x=p[0], y=p[1], z=p[2], vx=v[0], vy=v[1], vz=v[2])
    return sim, {"root_size": root, "N_root": [nx, ny, nz], "cor": "C" if cor else "python"}


def state(sim, n):
    xyz = np.zeros((n, 3))
    v = np.zeros((n, 3))
    sim.serialize_particle_data(xyz=xyz, vxvyvz=v)
    return xyz, v


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=1600)
    ap.add_argument("--lx", type=float, default=68.3)
    ap.add_argument("--ly", type=float, default=68.3)
    ap.add_argument("--epsilon", type=float, default=0.5)
    ap.add_argument("--rh-ratio", type=float, default=0.82)
    ap.add_argument("--dt", type=float, default=1e-3, help="step [orbits]")
    ap.add_argument("--orbits", type=float, default=None, help="simulated time [orbits]")
    ap.add_argument("--steps", type=int, default=None, help="or a number of steps")
    ap.add_argument("--sample-every", type=float, default=0.016, help="[orbits]")
    ap.add_argument("--initial", type=Path, help=".npz with pos, vel (full velocities)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--slab", type=float, default=20.0, help="random start: slab [r_p]")
    ap.add_argument("--v-init", type=float, default=5.0)
    ap.add_argument("--gravity", default="tree", choices=["tree", "basic", "none"])
    ap.add_argument("--min-collision-velocity", type=float, default=0.0)
    ap.add_argument("--warmup-steps", type=int, default=0,
                    help="steps run (and not timed) before the measurement")
    ap.add_argument("--no-overlap", action="store_true", help="skip the overlap search")
    args = ap.parse_args(argv)
    r_p = 1.0 / (2.0 * args.rh_ratio)
    if args.initial is not None:
        data = np.load(args.initial)
        pos, vel = np.asarray(data["pos"], float), np.asarray(data["vel"], float)
        args.n = len(pos)
    else:
        pos, vel = random_state(args.n, args.lx, args.ly, r_p, args.slab * r_p, args.v_init,
                                args.seed)
    if (args.orbits is None) == (args.steps is None):
        raise SetupError("give one of --orbits and --steps")
    steps_total = args.steps if args.steps is not None else round(args.orbits / args.dt)
    per_sample = max(1, round(args.sample_every / args.dt))
    sim, setup = build(args, pos, vel)
    if args.warmup_steps:
        sim.steps(args.warmup_steps)
    t0_sim, log0 = sim.t, sim.collisions_log_n
    samples = {"t": [], "vx_rms": [], "vy_rms": [], "vz_rms": []}
    max_overlap = 0.0
    wall = cpu = 0.0
    done = 0

    def sample():
        nonlocal max_overlap
        x, v = state(sim, args.n)
        u = v.copy()
        u[:, 1] += SHEAR * x[:, 0]
        rms = np.sqrt(np.mean(u * u, axis=0))
        samples["t"].append(sim.t / T_ORBIT)
        for key, value in zip(("vx_rms", "vy_rms", "vz_rms"), rms, strict=True):
            samples[key].append(float(value))
        if not args.no_overlap:
            max_overlap = max(max_overlap, deepest_overlap(x, args.lx, args.ly, sim.t, 2 * r_p))

    sample()
    while done < steps_total:
        k = min(per_sample, steps_total - done)
        t0, c0 = time.perf_counter(), time.process_time()
        sim.steps(k)
        wall += time.perf_counter() - t0
        cpu += time.process_time() - c0
        done += k
        sample()
    orbits = (sim.t - t0_sim) / T_ORBIT
    out = {
        "code": "rebound", "version": __import__("rebound").__version__, "n": args.n,
        "lx": args.lx, "ly": args.ly, "epsilon": args.epsilon, "rh_ratio": args.rh_ratio,
        "dt_orbits": args.dt, "gravity": args.gravity, "opening_angle": OPENING_ANGLE,
        "setup": setup, "initial": str(args.initial) if args.initial else "random",
        "wall_s": wall, "cpu_s": cpu, "steps": done, "orbits": orbits,
        "s_per_orbit": wall / orbits if orbits else None,
        "particle_steps_per_s": args.n * done / wall if wall else None,
        "collisions": int(sim.collisions_log_n - log0),
        "max_overlap": None if args.no_overlap else max_overlap,
        "overlap_sampled_every_steps": per_sample,
        "samples": samples,
    }
    print(json.dumps(out))
    return out


if __name__ == "__main__":
    try:
        main()
    except SetupError as e:
        print(f"rebound_sheet: error: {e}", file=sys.stderr)
        sys.exit(2)
