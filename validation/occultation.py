"""Issue 15: the wakes seen as Cassini's occultations see the A ring, and a ring without wakes.

    python validation/occultation.py            # ~10 min on 2 cores (the tau 0.3 run: ~2 min)

1. The wake run: the carried N 21290, tau 1.2 run (docs/carried/issue13/relax_n21290_tau1.2.h5:
   r_h/2r_p 0.675, epsilon 0.4, tree, SEI, 30 orbits; the largest wake run made here), its
   snapshots after 5 orbits, seen over the elevations of the Cassini occultations
   (``paper.observe.DEFAULT_ELEVATIONS``) and the whole circle of azimuths in steps of 5 deg.
2. A ring without wakes: Fig. 4's tau 0.3 run (N 2460, its box scaled from the paper's
   170.5 r_h; SEI with float32 direct gravity, 10 orbits, made in runs/issue15/ if absent), the
   same fan, from 3 orbits.
3. Controls for the asymmetry at B = 10 deg, 24 azimuths, every second snapshot after 2-3
   orbits: the tau 0.3 run without self-gravity (made in runs/issue15/ if absent: 6 orbits,
   ~3 min), and each run's snapshots with x and y redrawn at random (the same N and heights:
   no structure at all).
4. The ray count (``occultation.DEFAULT_RAYS``): T of one wake snapshot at B 10 deg for 1e4 ...
   1e6 rays against the spread over the snapshots; and the time of 1e6 rays through a
   42,780-particle snapshot (the wake snapshot doubled in y: the same sheet, twice the box).

Writes docs/validation/occultation.json and the figures beside it; the report is
docs/validation/occultation.md.
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import numpy as np

from ringbox import RingConfig, Simulation
from ringbox.analysis import occultation as oc
from ringbox.core.box import ShearingBox
from ringbox.core.runfile import open_run
from ringbox.paper import experiments
from ringbox.paper.observe import DEFAULT_ELEVATIONS, observe_run, snapshot_radius

ROOT = Path(__file__).resolve().parent.parent
WAKES = ROOT / "docs" / "carried" / "issue13" / "relax_n21290_tau1.2.h5"
NO_WAKES = ROOT / "runs" / "issue15" / "fig4_tau0.3_n2460.h5"
NO_GRAVITY = ROOT / "runs" / "issue15" / "fig4_tau0.3_n2460_nograv.h5"
OUT = ROOT / "docs" / "validation"
AZIMUTHS = tuple(float(a) for a in range(0, 360, 5))


def make_run(path: Path, **changes) -> None:
    spec = next(r for r in experiments.fig4().runs if r.params["tau"] == 0.3)
    cfg = RingConfig(**dict(spec.inputs, integrator="sei", **changes))
    path.parent.mkdir(parents=True, exist_ok=True)
    Simulation(cfg).run(cfg.orbits, output=path, progress=True)


def m2_control(path: Path, t_min_orbits: float, b: float = 10.0) -> dict:
    """The m = 2 term of T(phi) at B = b over every second snapshot after t_min: its mean
    components with their errors (the spread over the snapshots), for the run and for the same
    snapshots with x, y redrawn uniformly (seeded)."""
    run = open_run(path)
    box = ShearingBox(run.config["lx"], run.config["ly"])
    az = np.arange(0.0, 360.0, 15.0)
    idx = [i for i, t in enumerate(run.snapshot_times) if t >= t_min_orbits * 2 * math.pi][::2]
    rng = np.random.default_rng(0)
    z = {"run": [], "random_xy": []}
    for i in idx:
        s = run.snapshot(i)
        r = snapshot_radius(run, s)
        shuffled = s.pos.copy()
        shuffled[:, 0] = rng.uniform(-box.lx / 2, box.lx / 2, len(s.pos))
        shuffled[:, 1] = rng.uniform(-box.ly / 2, box.ly / 2, len(s.pos))
        for key, pos in (("run", s.pos), ("random_xy", shuffled)):
            T = oc.transmission_map(pos, r, box, s.t, [b], az, n_rays=100_000, seed=i)[0]
            a = oc.asymmetry(az, T, b)
            z[key].append((a["m2_cos"], a["m2_sin"]))
    out = {"run": str(path.relative_to(ROOT)), "elevation": b, "n_snapshots": len(idx)}
    for key, rows in z.items():
        m = np.mean(rows, axis=0)
        e = np.std(rows, axis=0, ddof=1) / math.sqrt(len(rows))
        out[key] = {"m2": float(np.hypot(*m)), "phi_min": float(
            0.5 * math.degrees(math.atan2(m[1], m[0])) % 180.0),
            "significance": float(np.hypot(*m) / math.sqrt(0.5 * (e ** 2).sum()))}
    return out


def ray_study() -> dict:
    run = open_run(WAKES)
    box = ShearingBox(run.config["lx"], run.config["ly"])
    snaps = [run.snapshot(i) for i in range(run.n_snapshots)
             if run.snapshot_times[i] >= 5 * 2 * math.pi]
    s = snaps[-1]
    r = snapshot_radius(run, s)
    rows = []
    for n in (10_000, 30_000, 100_000, 300_000, 1_000_000):
        T, err = oc.transmission(s.pos, r, box, s.t, 10.0, 0.0, n_rays=n, seed=n)
        rows.append({"n_rays": n, "T": T, "sampling_err": err})
    spread = [oc.transmission(q.pos, r, box, q.t, 10.0, 0.0)[0] for q in snaps]
    # the same sheet in a box twice as long in y: 2 N particles
    doubled = np.concatenate([s.pos, s.pos + [0.0, box.ly, 0.0]])
    big = ShearingBox(box.lx, 2 * box.ly)
    doubled[:, 1] = big.wrap_y(doubled[:, 1])
    oc.transmission(doubled, r, big, s.t, 10.0, 30.0, n_rays=1000)  # compiled
    times = {}
    for b in (90.0, 10.0, 3.45):
        t0 = time.perf_counter()
        T2, _ = oc.transmission(doubled, r, big, s.t, b, 30.0, n_rays=1_000_000)
        times[str(b)] = time.perf_counter() - t0
        T1, _ = oc.transmission(s.pos, r, box, s.t, b, 30.0, n_rays=1_000_000)
        times[f"{b}_T_doubled_minus_T"] = T2 - T1
    return {"snapshot_t_orbits": s.t / (2 * math.pi), "rays": rows,
            "snapshot_spread_std": float(np.std(spread, ddof=1)), "snapshot_T": spread,
            "n_doubled": len(doubled), "seconds_1e6_rays_doubled": times}


def main() -> None:
    if not NO_WAKES.exists():
        make_run(NO_WAKES, gravity="direct", gravity_precision="float32")
    if not NO_GRAVITY.exists():
        make_run(NO_GRAVITY, gravity="none", orbits=6.0)
    results = {}
    for name, path, t_min in (("wakes", WAKES, 5.0), ("no_wakes", NO_WAKES, 3.0)):
        t0 = time.perf_counter()
        obs = observe_run(path, elevations=DEFAULT_ELEVATIONS, azimuths=AZIMUTHS,
                          t_min_orbits=t_min, progress=lambda i, n, name=name: print(
                              f"{name} {i}/{n}"))
        obs["seconds"] = time.perf_counter() - t0
        obs["run"] = str(Path(path).relative_to(ROOT))
        results[name] = obs
        for row in obs["asymmetry"]:
            print(name, row.get("elevation"), row.get("phi_min"), row.get("phi_min_err"),
                  row.get("amplitude"), row.get("m2_significance"))
        print(name, "wake model", obs["wake_model"], "pitch", obs["pitch_angle_deg"])
    results["m2_controls"] = [m2_control(WAKES, 5.0), m2_control(NO_WAKES, 3.0),
                              m2_control(NO_GRAVITY, 2.0)]
    print(json.dumps(results["m2_controls"], indent=1))
    results["ray_study"] = ray_study()
    print(json.dumps(results["ray_study"], indent=1))
    (OUT / "occultation.json").write_text(json.dumps(results, indent=1) + "\n")
    try:
        from ringbox import plots

        for name, path in (("wakes", WAKES), ("no_wakes", NO_WAKES)):
            run = open_run(path)
            plots.save(plots.figure_observation(run, results[name]),
                       OUT / f"occultation_{name}.png")
            plots.save(plots.figure_occultation_profile(run),
                       OUT / f"occultation_{name}_profile.png")
    except AttributeError as e:  # figures not there yet
        print("no figures:", e)


if __name__ == "__main__":
    main()
