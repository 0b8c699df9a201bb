"""Accuracy and cost of the tree gravity (kernels/tree.py) against the direct sum.

    NUMBA_NUM_THREADS=1 python benchmarks/tree_accuracy.py accuracy [WAKE.h5]
    NUMBA_NUM_THREADS=1 python benchmarks/tree_accuracy.py leaf [WAKE.h5]
    NUMBA_NUM_THREADS=1 python benchmarks/tree_accuracy.py cost [N ...]
    NUMBA_NUM_THREADS=2 python benchmarks/tree_accuracy.py threads [N]
    NUMBA_NUM_THREADS=1 python benchmarks/tree_accuracy.py acc [N ...]
    NUMBA_NUM_THREADS=2 python benchmarks/tree_accuracy.py work [N ...]
    NUMBA_NUM_THREADS=2 python benchmarks/tree_accuracy.py multipole [WAKE.h5 ...]
    NUMBA_NUM_THREADS=2 python benchmarks/tree_accuracy.py multipole_cost [N ...]
    python benchmarks/tree_accuracy.py vxrms TREE.h5 [DIRECT.h5]

Results are printed as markdown rows and merged into docs/performance/tree_accuracy.json.

- accuracy: per-particle relative errors |a_tree - a_direct| / |a_direct| (and the jerk's), the
  median and the 99th percentile, against theta, on three states: "random" (the paper's initial
  conditions, Table 1 tau 0.4, N 1600), "wake" (the last snapshot of WAKE.h5, default the Fig. 4
  tau 1.2 run at N 2460) and "wake 3x3" (that snapshot tiled 3 x 3 with the shear offset,
  N 22140: a valid shearing-box state of the 3x larger box at the same time); with the cost of
  one evaluation on the tiled state, and the walk's work per particle.
- leaf: the same at the default theta against the leaf size, on "wake 3x3".
- cost: seconds per evaluation, tree (default theta) and direct, on the paper's initial
  conditions at tau 0.4 in a square box scaled to hold N (direct only up to 1e5; 1e6 would take
  about 20 minutes per evaluation), medians of a few evaluations; and the exponent of the
  tree's cost in N above 1e4.
- threads: the tree's speed-up from 1 to the configured threads.
- acc: the acceleration-only walk (SEI's kick, ``gravity_tree_acc``) against the walk with the
  jerk, the same with float32 lists (``gravity_tree_acc32``) and the stress walk
  (``stress_tree``), timed interleaved in one process (medians); the
  acceleration-only walk's largest difference from the full walk's acceleration, and its
  errors against the direct sum (median, 99th percentile, maximum; direct up to
  ACC_DIRECT_MAX_N), on the paper's initial conditions scaled to hold N.
- work: the walk's work per particle (``tree_stats``: nodes taken whole, nodes cut at the window
  edges, pair terms of opened leaves, nodes opened) on the bench's initial states at the
  paper's tau 1.2 (``bench.case_config``: Table 3's boxes, a square box scaled to hold other N).
- multipole: SEI's walk (``gravity_tree_acc32``, float32 lists, as tree32 runs it) with the
  monopole and with quadrupoles (``multipole="quadrupole"``) against theta (MULTIPOLE_THETAS),
  on the last snapshots of the carried Table 3 runs (tau 1.2 wakes, default N 5054, 21290 and
  42780): errors against the direct sum (median, 99th percentile, maximum), the walk's work
  per particle and its time (interleaved, medians), each relative to the monopole at the
  default theta; the quadrupole's theta that matches the monopole's error is read off these
  rows (docs/performance/tree_accuracy.md, "Quadrupoles in the walk").
- multipole_cost: the same two walks' time at the bench's initial states at tau 1.2
  (``bench.case_config``) for larger N, where no direct sum is affordable, at the monopole's
  default theta and the quadrupole's MULTIPOLE_THETA.
- vxrms: equilibrium vx_rms and vz_rms (analysis.equilibrium) of a tree run and a direct run of
  the same configuration over the same window of time, [T_MIN_ORBITS, the tree run's end], and
  each with MSER-5's own relaxation time inside that window (default DIRECT.h5: the Table 1
  tau 0.4 run).
"""

from __future__ import annotations

import json
import math
import sys
import time
from functools import partial
from pathlib import Path

import numba
import numpy as np

from ringbox.core import units
from ringbox.core.box import ShearingBox
from ringbox.core.config import RingConfig
from ringbox.core.initial import initial_conditions
from ringbox.core.kernels.gravity import gravity_direct
from ringbox.core.kernels.tree import (
    TREE_LEAF_SIZE,
    TREE_THETA,
    gravity_tree,
    gravity_tree_acc,
    gravity_tree_acc32,
    stress_tree,
    tree_stats,
)
from ringbox.core.runfile import open_run
from ringbox.tools.bench import median_time

WAKE = "/work/main/runs/validation/fig4/tau1.2_n2460.h5"
TABLE1_DIRECT = "/work/main/runs/validation/table1/tau0.4.h5"
T_MIN_ORBITS = 2.0
OUT = Path(__file__).resolve().parents[1] / "docs" / "performance" / "tree_accuracy.json"
THETAS = (0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 1.0)
LEAVES = (4, 8, 16, 32, 64, 128)
COST_NS = (1600, 5052, 21290, 42780, 100000, 1000000)
DIRECT_MAX_N = 100000
ACC_NS = (5052, 21290, 42780, 100000)
ACC_DIRECT_MAX_N = 50000  # the acc section's direct reference: about a minute at 42780
GM = units.G * units.MASS
CARRIED = (Path(__file__).resolve().parents[1] / "docs" / "carried" / "reproduction"
           / "table3-fastest")
MULTIPOLE_RUNS = tuple(str(CARRIED / f"n{n}.h5") for n in (5054, 21290, 42780))
MULTIPOLE_THETAS = (0.5, 0.6, 0.7, 0.8, 0.9)
MULTIPOLE_THETA = 0.7  # the quadrupole's theta for multipole_cost (read off the multipole rows)
MULTIPOLE_COST_NS = (100000, 1000000)


def paper_state(n):
    """The paper's initial conditions at tau 0.4 (Table 1's parameters) for N particles."""
    side = 68.3 * math.sqrt(n / 1600)
    cfg = RingConfig(n=n, lx=side, ly=side, epsilon=0.5, rh_ratio=0.82)
    pos, vel, _, _ = initial_conditions(cfg)
    return pos, vel, side, side, 0.0


def wake_state(path, tiles=1):
    run = open_run(path)
    snap = run.snapshot(-1)
    lx, ly = run.config["lx"], run.config["ly"]
    pos, vel = np.array(snap.pos), np.array(snap.vel)
    offset = ShearingBox(lx, ly).offset(snap.t)
    if tiles > 1:
        ps, vs = [], []
        for a in range(tiles):  # column a: the image at +a lx, y - a offset, vy - 1.5 a lx
            for b in range(tiles):
                p = pos.copy()
                v = vel.copy()
                p[:, 0] += a * lx
                p[:, 1] += -a * offset + b * ly
                v[:, 1] -= units.SHEAR * a * lx
                ps.append(p)
                vs.append(v)
        pos, vel = np.concatenate(ps), np.concatenate(vs)
        lx, ly = tiles * lx, tiles * ly
        pos[:, 0] -= (tiles - 1) * lx / (2 * tiles)
        pos[:, 1] -= (tiles - 1) * ly / (2 * tiles)
        box = ShearingBox(lx, ly)
        box.wrap(pos, vel, snap.t)
        offset = box.offset(snap.t)
    return np.ascontiguousarray(pos), np.ascontiguousarray(vel), lx, ly, offset


def field(kind, state, theta=TREE_THETA, leaf_size=TREE_LEAF_SIZE):
    pos, vel, lx, ly, offset = state
    acc, jerk = np.empty_like(pos), np.empty_like(pos)
    if kind == "direct":
        gravity_direct(pos, vel, lx, ly, offset, GM, acc, jerk)
    else:
        gravity_tree(pos, vel, lx, ly, offset, GM, acc, jerk, theta, leaf_size)
    return acc, jerk


def rel(a, b):
    e = np.linalg.norm(a - b, axis=1) / np.linalg.norm(b, axis=1)
    return float(np.median(e)), float(np.percentile(e, 99))


def accuracy_rows(states, thetas, leaves, timed):
    rows = []
    print("| state | N | theta | leaf | acc median | acc p99 | jerk median | jerk p99 | "
          "tree s | direct s | nodes whole | nodes split | leaf terms |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for name, state in states.items():
        acc, jerk = field("direct", state)
        t_direct = median_time(lambda s=state: field("direct", s), 3) if name == timed else None
        for theta in thetas:
            for leaf in leaves:
                acc_t, jerk_t = field("tree", state, theta, leaf)
                am, ap = rel(acc_t, acc)
                jm, jp = rel(jerk_t, jerk)
                t_tree = None
                if name == timed:
                    t_tree = median_time(lambda s=state, th=theta, lf=leaf:
                                         field("tree", s, th, lf), 3)
                st = tree_stats(*state, theta, leaf).mean(axis=0)
                row = dict(state=name, n=len(state[0]), theta=theta, leaf=leaf, acc_median=am,
                           acc_p99=ap, jerk_median=jm, jerk_p99=jp, tree_s=t_tree,
                           direct_s=t_direct, whole=float(st[0]), split=float(st[1]),
                           leaf_terms=float(st[2]))
                rows.append(row)
                ts = "" if t_tree is None else f"{t_tree:.3g}"
                td = "" if t_direct is None else f"{t_direct:.3g}"
                print(f"| {name} | {row['n']} | {theta} | {leaf} | {am:.2e} | {ap:.2e} | "
                      f"{jm:.2e} | {jp:.2e} | {ts} | {td} | {st[0]:.0f} | {st[1]:.0f} | "
                      f"{st[2]:.0f} |", flush=True)
    return rows


def cost_rows(ns, repeats=3):
    rows = []
    print("| N | tree s | direct s | direct / tree | tree us per particle |")
    print("|---|---|---|---|---|")
    for n in ns:
        state = paper_state(n)
        field("tree", state)  # compile / warm
        tt = median_time(lambda s=state: field("tree", s), repeats)
        td = None
        if n <= DIRECT_MAX_N:
            field("direct", state) if n < 20000 else None
            td = median_time(lambda s=state: field("direct", s), repeats if n < 50000 else 1)
        rows.append(dict(n=n, tree_s=tt, direct_s=td))
        tds = "" if td is None else f"{td:.3g}"
        ratio = "" if td is None else f"{td / tt:.1f}"
        print(f"| {n} | {tt:.3g} | {tds} | {ratio} | {1e6 * tt / n:.1f} |", flush=True)
    big = [r for r in rows if r["n"] > 10000]
    if len(big) >= 2:
        x = np.log([r["n"] for r in big])
        y = np.log([r["tree_s"] for r in big])
        slope = float(np.polyfit(x, y, 1)[0])
        nlogn = np.log([r["tree_s"] / (r["n"] * math.log(r["n"])) for r in big])
        print(f"tree cost ~ N^{slope:.3f} for N in {[r['n'] for r in big]}; "
              f"t / (N ln N) ranges over a factor {math.exp(np.ptp(nlogn)):.2f}")
        rows.append(dict(fit_exponent=slope, fit_ns=[r["n"] for r in big]))
    return rows


def acc_rows(ns, repeats=7):
    rows = []
    print("| N | acc + jerk s | acc s | ratio | acc float32 lists s | ratio to acc | "
          "float32 - float64 median / max | stress s | max diff / max a | err median | "
          "err p99 | err max |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for n in ns:
        pos, vel, lx, ly, off = paper_state(n)
        full, jerk, only = np.empty_like(pos), np.empty_like(pos), np.empty_like(pos)
        only32 = np.empty_like(pos)
        gravity_tree(pos, vel, lx, ly, off, GM, full, jerk)
        gravity_tree_acc(pos, vel, lx, ly, off, GM, only)
        gravity_tree_acc32(pos, vel, lx, ly, off, GM, only32)
        with_jerk = partial(gravity_tree, pos, vel, lx, ly, off, GM, full, jerk)
        acc_only = partial(gravity_tree_acc, pos, vel, lx, ly, off, GM, only)
        acc32 = partial(gravity_tree_acc32, pos, vel, lx, ly, off, GM, only32)
        stress = partial(stress_tree, pos, vel, lx, ly, off, GM)
        stress()
        tf, ta, t32, ts = [], [], [], []
        for _ in range(repeats):  # interleaved: a burst of load hits all alike
            tf.append(median_time(with_jerk, 1))
            ta.append(median_time(acc_only, 1))
            t32.append(median_time(acc32, 1))
            ts.append(median_time(stress, 1))
        e32 = np.linalg.norm(only32 - only, axis=1) / np.linalg.norm(only, axis=1)
        row = dict(n=n, full_s=float(np.median(tf)), acc_s=float(np.median(ta)),
                   acc32_s=float(np.median(t32)), stress_s=float(np.median(ts)),
                   max_diff=float(np.abs(only - full).max() / np.abs(full).max()),
                   f32_median=float(np.median(e32)), f32_max=float(e32.max()))
        row["ratio"] = row["full_s"] / row["acc_s"]
        errs = ["", "", ""]
        if n <= ACC_DIRECT_MAX_N:
            ref = np.empty_like(pos)
            gravity_direct(pos, vel, lx, ly, off, GM, ref, np.empty_like(pos))
            e = np.linalg.norm(only - ref, axis=1) / np.linalg.norm(ref, axis=1)
            row.update(err_median=float(np.median(e)), err_p99=float(np.percentile(e, 99)),
                       err_max=float(e.max()))
            errs = [f"{row['err_median']:.2e}", f"{row['err_p99']:.2e}",
                    f"{row['err_max']:.2e}"]
        rows.append(row)
        print(f"| {n} | {row['full_s']:.4g} | {row['acc_s']:.4g} | {row['ratio']:.2f} | "
              f"{row['acc32_s']:.4g} | {row['acc_s'] / row['acc32_s']:.2f} | "
              f"{row['f32_median']:.1e} / {row['f32_max']:.1e} | {row['stress_s']:.4g} | "
              f"{row['max_diff']:.1e} | {' | '.join(errs)} |", flush=True)
    return rows


def threads_rows(n):
    state = paper_state(n)
    threads = numba.get_num_threads()
    out = {}
    for t in (1, threads):
        numba.set_num_threads(t)
        field("tree", state)
        out[t] = median_time(lambda s=state: field("tree", s), 5)
    numba.set_num_threads(threads)
    print(f"N = {n}: tree 1 thread {out[1]:.3g} s, {threads} threads {out[threads]:.3g} s, "
          f"speed-up {out[1] / out[threads]:.2f}")
    return [dict(n=n, threads=threads, t1=out[1], tn=out[threads])]


def vxrms_rows(tree_path, direct_path):
    from ringbox.analysis import equilibrium

    tree_run, direct_run = open_run(tree_path), open_run(direct_path)
    t_end = tree_run.timeseries["t"][-1]
    rows = []
    print("| run | window (orbits) | t_min (orbits) | vx_rms | fluct | err | vz_rms |")
    print("|---|---|---|---|---|---|---|")
    for name, run in (("tree", tree_run), ("direct", direct_run)):
        ts = run.timeseries
        keep = ts["t"] <= t_end * (1 + 1e-12)
        t = ts["t"][keep]
        for t_min in (T_MIN_ORBITS * units.T_ORBIT, None):
            eq = equilibrium(t, ts["vx_rms"][keep], t_min)
            eqz = equilibrium(t, ts["vz_rms"][keep], eq.t_min)
            row = dict(run=name, gravity=run.config["gravity"],
                       theta=run.config.get("tree_theta"), t_end_orbits=t_end / units.T_ORBIT,
                       t_min_orbits=eq.t_min / units.T_ORBIT, vx_rms=eq.mean, fluct=eq.fluct,
                       err=eq.err, vz_rms=eqz.mean)
            rows.append(row)
            print(f"| {name} | {row['t_min_orbits']:.2f}-{row['t_end_orbits']:.2f} | "
                  f"{row['t_min_orbits']:.2f}{'' if t_min else ' (MSER-5)'} | "
                  f"{eq.mean:.3f} | {eq.fluct:.3f} | {eq.err:.3f} | {eqz.mean:.3f} |")
    return rows


def save(section, rows):
    data = json.loads(OUT.read_text()) if OUT.exists() else {}
    data[section] = dict(rows=rows, threads=numba.get_num_threads(),
                         date=time.strftime("%Y-%m-%d %H:%M"))
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(json.dumps(data, indent=1))


WORK_NS = (12500, 100000, 1000000)


def work_rows(ns):
    from ringbox.tools.bench import case_config

    rows = []
    print("| N | box | nodes whole | nodes cut | pair terms | nodes opened |")
    print("|---|---|---|---|---|---|")
    for n in ns:
        _, cfg = case_config(n)
        pos, vel, _, _ = initial_conditions(cfg)
        stats = tree_stats(pos, vel, cfg.lx, cfg.ly, 0.0, cfg.tree_theta)
        m = stats.mean(axis=0)
        assert np.all(stats[:, 4] == n)  # every particle counted once by every member
        row = dict(n=n, lx=cfg.lx, ly=cfg.ly, whole=float(m[0]), cut=float(m[1]),
                   pair_terms=float(m[2]), opened=float(m[3]))
        rows.append(row)
        print(f"| {n} | {cfg.lx:.0f} x {cfg.ly:.0f} | {m[0]:.0f} | {m[1]:.1f} | {m[2]:.0f} | "
              f"{m[3]:.0f} |", flush=True)
    return rows


def _acc32(state, theta, multipole):
    pos, vel, lx, ly, off = state
    out = np.empty_like(pos)
    gravity_tree_acc32(pos, vel, lx, ly, off, GM, out, theta, multipole=multipole)
    return out


def _acc32_medians(state, cases, repeats):
    """{(multipole, theta): median seconds of _acc32} over repeats, the cases interleaved (a
    burst of load hits all alike), after one untimed call each (compile, warm)."""
    times = {c: [] for c in cases}
    for m, th in cases:
        _acc32(state, th, m)
    for _ in range(repeats):
        for m, th in cases:
            times[(m, th)].append(median_time(partial(_acc32, state, th, m), 1))
    return {c: float(np.median(v)) for c, v in times.items()}


def multipole_rows(paths, repeats=5):
    rows = []
    print("| state | N | multipole | theta | err median | err p99 | err max | pair terms | "
          "nodes whole | s | time / monopole at 0.5 |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    cases = [(m, th) for th in MULTIPOLE_THETAS for m in ("monopole", "quadrupole")]
    for path in paths:
        state = wake_state(path)
        pos, vel, lx, ly, off = state
        ref = np.empty_like(pos)
        gravity_direct(pos, vel, lx, ly, off, GM, ref, np.empty_like(pos))
        times = _acc32_medians(state, cases, repeats)
        base = times[("monopole", TREE_THETA)]
        for m, th in cases:
            e = np.linalg.norm(_acc32(state, th, m) - ref, axis=1) / np.linalg.norm(ref, axis=1)
            st = tree_stats(pos, vel, lx, ly, off, th, multipole=m).mean(axis=0)
            ts = times[(m, th)]
            row = dict(state=Path(path).stem, n=len(pos), multipole=m, theta=th,
                       err_median=float(np.median(e)), err_p99=float(np.percentile(e, 99)),
                       err_max=float(e.max()), pair_terms=float(st[2]), whole=float(st[0]),
                       time_s=ts, time_ratio=ts / base)
            rows.append(row)
            print(f"| {row['state']} | {row['n']} | {m} | {th} | {row['err_median']:.2e} | "
                  f"{row['err_p99']:.2e} | {row['err_max']:.2e} | {st[2]:.0f} | {st[0]:.0f} | "
                  f"{ts:.4g} | {ts / base:.2f} |", flush=True)
    return rows


def multipole_cost_rows(ns, repeats=3):
    from ringbox.tools.bench import case_config

    rows = []
    cases = (("monopole", TREE_THETA), ("quadrupole", MULTIPOLE_THETA))
    print("| N | monopole theta 0.5 s | quadrupole theta " f"{MULTIPOLE_THETA} s | ratio |")
    print("|---|---|---|---|")
    for n in ns:
        _, cfg = case_config(n)
        pos, vel, _, _ = initial_conditions(cfg)
        state = (pos, vel, cfg.lx, cfg.ly, 0.0)
        times = _acc32_medians(state, cases, repeats)
        tm, tq = (times[c] for c in cases)
        rows.append(dict(n=n, monopole_s=tm, quadrupole_s=tq, quadrupole_theta=MULTIPOLE_THETA,
                         ratio=tm / tq))
        print(f"| {n} | {tm:.4g} | {tq:.4g} | {tm / tq:.2f} |", flush=True)
    return rows


def main(argv):
    section = argv[0] if argv else "accuracy"
    if section in ("accuracy", "leaf"):
        wake = argv[1] if len(argv) > 1 else WAKE
        states = {"random": paper_state(1600), "wake": wake_state(wake),
                  "wake 3x3": wake_state(wake, 3)}
        if section == "accuracy":
            rows = accuracy_rows(states, THETAS, (TREE_LEAF_SIZE,), timed="wake 3x3")
        else:
            rows = accuracy_rows({"wake 3x3": states["wake 3x3"]}, (TREE_THETA,), LEAVES,
                                 timed="wake 3x3")
    elif section == "cost":
        rows = cost_rows([int(a) for a in argv[1:]] or COST_NS)
    elif section == "vxrms":
        rows = vxrms_rows(argv[1], argv[2] if len(argv) > 2 else TABLE1_DIRECT)
    elif section == "acc":
        rows = acc_rows([int(a) for a in argv[1:]] or ACC_NS)
    elif section == "work":
        rows = work_rows([int(a) for a in argv[1:]] or WORK_NS)
    elif section == "multipole":
        rows = multipole_rows(argv[1:] or MULTIPOLE_RUNS)
    elif section == "multipole_cost":
        rows = multipole_cost_rows([int(a) for a in argv[1:]] or MULTIPOLE_COST_NS)
    elif section == "threads":
        rows = threads_rows(int(argv[1]) if len(argv) > 1 else 100000)
    else:
        raise SystemExit(f"unknown section {section!r}: accuracy, leaf, cost, threads, acc, "
                         "work, multipole, multipole_cost or vxrms")
    save(section, rows)


if __name__ == "__main__":
    main(sys.argv[1:])
