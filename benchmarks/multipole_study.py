"""Would quadrupole moments buy the tree a larger opening angle at the same error? (issue 18,
item 1: "multipole terms beyond the monopole if they buy a larger opening angle").

    NUMBA_NUM_THREADS=1 python benchmarks/multipole_study.py [RUN.h5] [--json OUT.json]

A study beside ringbox's tree, not ringbox's tree: a plain per-particle Barnes-Hut walk over a
quadtree in (x, y) (nodes split in four down to LEAF particles, as kernels/tree_build.py; node
size the largest of its x, y and z extents), opened when size / distance to the centre of
mass >= theta, on the last snapshot of a run (default: the carried Table 3 N 5054 run, a
tau 1.2 wake state). No periodic images: the field of the box's particles on those in its
central half, against the exact sum over the same particles, so the two expansions are
compared on the same geometry. For each theta, with the monopole alone and with the traceless
quadrupole added (about each node's centre of mass,
    a = -M d / r^3 + Q.d / r^5 - (5/2) (d.Q.d) d / r^7,  Q_ab = sum m (3 x_a x_b - |x|^2 delta_ab),
d from the centre of mass to the particle, G = 1): the per-particle relative error of the
acceleration (median, 99th percentile, maximum), the node and particle terms per particle, and
the walk's time (one thread, medians of REPEATS). The quadrupole formula is first checked
against the exact field of one distant clump (its error must fall as (size / distance)^2
faster than the monopole's).

ringbox's walk differs (groups of a leaf's particles share one list, its opening test is taken
from the group box's nearest point, the window-edge cuts), so the study answers the question
for the expansion, not the exact speed-up ringbox would see: a quadrupole node term costs more
than a monopole one, and the walk's pair terms (the opened leaves near each particle) do not
shrink with theta as the node terms do.

Expected cost: about a minute. Results: printed as a markdown table and, with --json, written
there; docs/performance/tree_accuracy.md ("Quadrupoles").
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numba as nb
import numpy as np

from ringbox import open_run

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_RUN = ROOT / "docs" / "carried" / "reproduction" / "table3-fastest" / "n5054.h5"
LEAF = 32
THETAS = (0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 1.0)
REPEATS = 3


def build(pos, leaf=LEAF):
    """A quadtree over (x, y): node arrays (first, count, child[4], size, mass, com[3], Q[6])
    and the particles in node order. Built in Python (a study: a few thousand nodes)."""
    order = np.arange(len(pos))
    nodes = []  # [first, count, c0, c1, c2, c3]

    def split(idx, first):
        me = len(nodes)
        nodes.append([first, len(idx), -1, -1, -1, -1])
        if len(idx) > leaf:
            p = pos[idx]
            lo, hi = p[:, :2].min(axis=0), p[:, :2].max(axis=0)
            mid = 0.5 * (lo + hi)
            quad = (p[:, 0] >= mid[0]).astype(int) * 2 + (p[:, 1] >= mid[1]).astype(int)
            start = first
            parts = []
            for q in range(4):
                sub = idx[quad == q]
                parts.append((q, sub, start))
                start += len(sub)
            idx_sorted = np.concatenate([s for _, s, _ in parts])
            order[first:first + len(idx)] = idx_sorted
            for q, sub, st in parts:
                if len(sub):
                    nodes[me][2 + q] = split(sub, st)
        else:
            order[first:first + len(idx)] = idx
        return me

    split(np.arange(len(pos)), 0)
    nd = np.array(nodes, dtype=np.int64)
    sp = pos[order]
    n_nodes = len(nd)
    size = np.empty(n_nodes)
    mass = np.empty(n_nodes)
    com = np.empty((n_nodes, 3))
    quad = np.zeros((n_nodes, 6))  # xx, xy, xz, yy, yz, zz
    for k in range(n_nodes):
        p = sp[nd[k, 0]:nd[k, 0] + nd[k, 1]]
        size[k] = (p.max(axis=0) - p.min(axis=0)).max()
        mass[k] = len(p)
        com[k] = p.mean(axis=0)
        d = p - com[k]
        r2 = (d * d).sum(axis=1)
        q = 3.0 * d[:, :, None] * d[:, None, :]
        q[:, 0, 0] -= r2
        q[:, 1, 1] -= r2
        q[:, 2, 2] -= r2
        q = q.sum(axis=0)
        quad[k] = q[0, 0], q[0, 1], q[0, 2], q[1, 1], q[1, 2], q[2, 2]
    return nd, sp, size, mass, com, quad


@nb.njit(inline="always", fastmath=True)
def _pull(x, y, z, p):
    """The field at (x, y, z) of a unit mass at p (nothing from itself)."""
    ex = x - p[0]
    ey = y - p[1]
    ez = z - p[2]
    e2 = ex * ex + ey * ey + ez * ez
    if e2 == 0.0:
        return 0.0, 0.0, 0.0
    einv = 1.0 / np.sqrt(e2)
    einv3 = einv * einv * einv
    return -ex * einv3, -ey * einv3, -ez * einv3


@nb.njit(cache=True, fastmath=True)
def _walk(targets, nd, sp, size, mass, com, quad, theta, use_quad, acc, counts):
    stack = np.empty(4096, dtype=np.int64)
    for t in range(targets.shape[0]):
        x, y, z = targets[t, 0], targets[t, 1], targets[t, 2]
        ax = ay = az = 0.0
        n_node = n_part = 0
        top = 0
        stack[0] = 0
        top = 1
        while top > 0:
            top -= 1
            k = stack[top]
            dx = x - com[k, 0]
            dy = y - com[k, 1]
            dz = z - com[k, 2]
            r2 = dx * dx + dy * dy + dz * dz
            leaf = nd[k, 2] < 0 and nd[k, 3] < 0 and nd[k, 4] < 0 and nd[k, 5] < 0
            if size[k] * size[k] < theta * theta * r2:
                rinv = 1.0 / np.sqrt(r2)
                rinv3 = rinv * rinv * rinv
                ax -= mass[k] * dx * rinv3
                ay -= mass[k] * dy * rinv3
                az -= mass[k] * dz * rinv3
                if use_quad:
                    q = quad[k]
                    qx = q[0] * dx + q[1] * dy + q[2] * dz
                    qy = q[1] * dx + q[3] * dy + q[4] * dz
                    qz = q[2] * dx + q[4] * dy + q[5] * dz
                    dqd = dx * qx + dy * qy + dz * qz
                    rinv5 = rinv3 * rinv * rinv
                    c = 2.5 * dqd * rinv5 * rinv * rinv
                    ax += qx * rinv5 - c * dx
                    ay += qy * rinv5 - c * dy
                    az += qz * rinv5 - c * dz
                n_node += 1
            elif leaf:
                for s in range(nd[k, 0], nd[k, 0] + nd[k, 1]):
                    px, py, pz = _pull(x, y, z, sp[s])
                    ax += px
                    ay += py
                    az += pz
                    n_part += 1
            else:
                for c in range(4):
                    ch = nd[k, 2 + c]
                    if ch >= 0:
                        stack[top] = ch
                        top += 1
        acc[t, 0] = ax
        acc[t, 1] = ay
        acc[t, 2] = az
        counts[t, 0] = n_node
        counts[t, 1] = n_part


@nb.njit(cache=True, fastmath=True)
def _direct(targets, sp, acc):
    for t in range(targets.shape[0]):
        x, y, z = targets[t, 0], targets[t, 1], targets[t, 2]
        ax = ay = az = 0.0
        for s in range(sp.shape[0]):
            px, py, pz = _pull(x, y, z, sp[s])
            ax += px
            ay += py
            az += pz
        acc[t, 0] = ax
        acc[t, 1] = ay
        acc[t, 2] = az


def check_formula() -> list[tuple[float, float, float]]:
    """(distance / size, monopole error, monopole + quadrupole error) for one elongated clump
    seen from ever farther: the quadrupole's error must fall faster."""
    rng = np.random.default_rng(3)
    clump = rng.normal(0.0, 1.0, (200, 3)) * np.array([3.0, 1.0, 0.3])
    out = []
    for dist in (10.0, 20.0, 40.0):
        target = np.array([[dist * 0.8, dist * 0.6, 0.5]])
        nd, sp, size, mass, com, quad = build(clump, leaf=len(clump))
        exact = np.zeros((1, 3))
        _direct(target, sp, exact)
        errs = []
        for use_quad in (False, True):
            acc, counts = np.zeros((1, 3)), np.zeros((1, 2), dtype=np.int64)
            _walk(target, nd, sp, size, mass, com, quad, 1e9, use_quad, acc, counts)
            errs.append(float(np.linalg.norm(acc - exact) / np.linalg.norm(exact)))
        out.append((dist / float(size[0]), *errs))
    return out


def study(path: Path) -> dict:
    snap = open_run(path).snapshot(-1)
    pos = np.ascontiguousarray(snap.pos, dtype=np.float64)
    lo, hi = pos[:, :2].min(axis=0), pos[:, :2].max(axis=0)
    mid, half = 0.5 * (lo + hi), 0.25 * (hi - lo)
    inner = np.all(np.abs(pos[:, :2] - mid) <= half, axis=1)
    targets = np.ascontiguousarray(pos[inner])
    nd, sp, size, mass, com, quad = build(pos)
    exact = np.zeros_like(targets)
    _direct(targets, sp, exact)
    norm = np.linalg.norm(exact, axis=1)
    rows = []
    for theta in THETAS:
        for use_quad in (False, True):
            acc = np.zeros_like(targets)
            counts = np.zeros((len(targets), 2), dtype=np.int64)
            _walk(targets, nd, sp, size, mass, com, quad, theta, use_quad, acc, counts)
            times = []
            for _ in range(REPEATS):
                t0 = time.perf_counter()
                _walk(targets, nd, sp, size, mass, com, quad, theta, use_quad, acc, counts)
                times.append(time.perf_counter() - t0)
            err = np.linalg.norm(acc - exact, axis=1) / norm
            rows.append({"theta": theta, "quadrupole": use_quad,
                         "err_median": float(np.median(err)),
                         "err_p99": float(np.percentile(err, 99)), "err_max": float(err.max()),
                         "node_terms": float(counts[:, 0].mean()),
                         "particle_terms": float(counts[:, 1].mean()),
                         "us_per_particle": 1e6 * float(np.median(times)) / len(targets)})
    return {"run": str(path), "n": len(pos), "targets": len(targets), "leaf": LEAF,
            "rows": rows}


def main(argv) -> None:
    out = None
    if "--json" in argv:
        k = argv.index("--json")
        out = Path(argv[k + 1])
        argv = argv[:k] + argv[k + 2:]
    path = Path(argv[0]) if argv else DEFAULT_RUN
    checks = check_formula()
    print("formula check (distance / size: monopole error, with quadrupole):")
    for ratio, e1, e2 in checks:
        print(f"  {ratio:.1f}: {e1:.2e}, {e2:.2e}")
    result = study(path) | {"formula_check": checks}
    print(f"\nN {result['n']}, {result['targets']} targets (the central half), leaf {LEAF}")
    print("| theta | expansion | err median | err p99 | err max | node terms | particle terms "
          "| us / particle |")
    print("|---|---|---|---|---|---|---|---|")
    for r in result["rows"]:
        print(f"| {r['theta']} | {'mono + quad' if r['quadrupole'] else 'monopole'} | "
              f"{r['err_median']:.2e} | {r['err_p99']:.2e} | {r['err_max']:.2e} | "
              f"{r['node_terms']:.0f} | {r['particle_terms']:.0f} | "
              f"{r['us_per_particle']:.2f} |")
    if out:
        out.write_text(json.dumps(result, indent=1) + "\n")


if __name__ == "__main__":
    main(sys.argv[1:])
