"""The float32 direct kernel's limits on this machine (issue 18, item 2): register blocking and
the thread split, measured, not adopted.

    NUMBA_NUM_THREADS=1 python benchmarks/direct32_limits.py blocking [N]
    NUMBA_NUM_THREADS=2 python benchmarks/direct32_limits.py threads

- blocking: kernels/gravity.py's pair-once range (``_range32``: one row i against j > i, its
  partners' sums updated in the same loop) against the same loop taking 2 and 4 rows per pass
  over j (each x[j] loaded once for 2 or 4 pair terms, and b[j] updated once), on uniform
  random positions in an 85.2 r_h box (N 5052 by default), one thread, medians of 7
  interleaved calls
  and their largest difference from the shipped range (float32 rounding of
  another order of the sums).
- threads: ``gravity_direct_acc32`` at 1 and 2 threads (numba.set_num_threads, interleaved,
  medians of 15) on the bench's initial states at N 1600 and 5052.

Expected cost: under a minute each. Results: docs/guide/performance.md, "What limits the ratios".
"""

import sys
import time

import numba
import numba as nb
import numpy as np

from ringbox.core.kernels.gravity import _F32, _pair_acc32, _range32, gravity_direct_acc32


@nb.njit(fastmath=True, cache=True, boundscheck=False)
def _row32x4(
    x0, y0, z0, x1, y1, z1, x2, y2, z2, x3, y3, z3, x, y, z, bx, by, bz, lx, ly, inv_lx, inv_ly, off
):
    a0x = a0y = a0z = a1x = a1y = a1z = a2x = a2y = a2z = a3x = a3y = a3z = _F32(0.0)
    for j in range(x.shape[0]):
        xj = x[j]
        yj = y[j]
        zj = z[j]
        p0x, p0y, p0z = _pair_acc32(x0, y0, z0, xj, yj, zj, lx, ly, inv_lx, inv_ly, off)
        p1x, p1y, p1z = _pair_acc32(x1, y1, z1, xj, yj, zj, lx, ly, inv_lx, inv_ly, off)
        p2x, p2y, p2z = _pair_acc32(x2, y2, z2, xj, yj, zj, lx, ly, inv_lx, inv_ly, off)
        p3x, p3y, p3z = _pair_acc32(x3, y3, z3, xj, yj, zj, lx, ly, inv_lx, inv_ly, off)
        a0x += p0x
        a0y += p0y
        a0z += p0z
        a1x += p1x
        a1y += p1y
        a1z += p1z
        a2x += p2x
        a2y += p2y
        a2z += p2z
        a3x += p3x
        a3y += p3y
        a3z += p3z
        bx[j] -= (p0x + p1x) + (p2x + p3x)
        by[j] -= (p0y + p1y) + (p2y + p3y)
        bz[j] -= (p0z + p1z) + (p2z + p3z)
    return a0x, a0y, a0z, a1x, a1y, a1z, a2x, a2y, a2z, a3x, a3y, a3z


@nb.njit(fastmath=True, cache=True, boundscheck=False)
def _row32x2(x0, y0, z0, x1, y1, z1, x, y, z, bx, by, bz, lx, ly, inv_lx, inv_ly, off):
    a0x = a0y = a0z = a1x = a1y = a1z = _F32(0.0)
    for j in range(x.shape[0]):
        xj = x[j]
        yj = y[j]
        zj = z[j]
        p0x, p0y, p0z = _pair_acc32(x0, y0, z0, xj, yj, zj, lx, ly, inv_lx, inv_ly, off)
        p1x, p1y, p1z = _pair_acc32(x1, y1, z1, xj, yj, zj, lx, ly, inv_lx, inv_ly, off)
        a0x += p0x
        a0y += p0y
        a0z += p0z
        a1x += p1x
        a1y += p1y
        a1z += p1z
        bx[j] -= p0x + p1x
        by[j] -= p0y + p1y
        bz[j] -= p0z + p1z
    return a0x, a0y, a0z, a1x, a1y, a1z


@nb.njit(inline="always", fastmath=True)
def _one_pair(a, b, x, y, z, bx, by, bz, lx, ly, inv_lx, inv_ly, off):
    """The pair (a, b) added to a's sums and taken from b's."""
    px, py, pz = _pair_acc32(x[a], y[a], z[a], x[b], y[b], z[b], lx, ly, inv_lx, inv_ly, off)
    bx[a] += px
    by[a] += py
    bz[a] += pz
    bx[b] -= px
    by[b] -= py
    bz[b] -= pz


@nb.njit(fastmath=True, cache=True)
def range4(i0, i1, x, y, z, bx, by, bz, lx, ly, inv_lx, inv_ly, off):
    i = i0
    while i + 4 <= i1:
        # pairs inside the block
        for a in range(i, i + 4):
            for b in range(a + 1, i + 4):
                _one_pair(a, b, x, y, z, bx, by, bz, lx, ly, inv_lx, inv_ly, off)
        s = i + 4
        r = _row32x4(
            x[i],
            y[i],
            z[i],
            x[i + 1],
            y[i + 1],
            z[i + 1],
            x[i + 2],
            y[i + 2],
            z[i + 2],
            x[i + 3],
            y[i + 3],
            z[i + 3],
            x[s:],
            y[s:],
            z[s:],
            bx[s:],
            by[s:],
            bz[s:],
            lx,
            ly,
            inv_lx,
            inv_ly,
            off,
        )
        for q in range(4):
            bx[i + q] += r[3 * q]
            by[i + q] += r[3 * q + 1]
            bz[i + q] += r[3 * q + 2]
        i += 4
    for a in range(i, i1):  # the rows left over, one by one
        for b in range(a + 1, x.shape[0]):
            _one_pair(a, b, x, y, z, bx, by, bz, lx, ly, inv_lx, inv_ly, off)


@nb.njit(fastmath=True, cache=True)
def range2(i0, i1, x, y, z, bx, by, bz, lx, ly, inv_lx, inv_ly, off):
    i = i0
    while i + 2 <= i1:
        _one_pair(i, i + 1, x, y, z, bx, by, bz, lx, ly, inv_lx, inv_ly, off)
        s = i + 2
        r = _row32x2(
            x[i],
            y[i],
            z[i],
            x[i + 1],
            y[i + 1],
            z[i + 1],
            x[s:],
            y[s:],
            z[s:],
            bx[s:],
            by[s:],
            bz[s:],
            lx,
            ly,
            inv_lx,
            inv_ly,
            off,
        )
        for q in range(2):
            bx[i + q] += r[3 * q]
            by[i + q] += r[3 * q + 1]
            bz[i + q] += r[3 * q + 2]
        i += 2
    for a in range(i, i1):  # the rows left over, one by one
        for b in range(a + 1, x.shape[0]):
            _one_pair(a, b, x, y, z, bx, by, bz, lx, ly, inv_lx, inv_ly, off)


def blocking(n: int = 5052) -> None:
    box = 85.2
    rng = np.random.default_rng(1)
    x = (rng.random(n) * box - box / 2).astype(np.float32)
    y = (rng.random(n) * box - box / 2).astype(np.float32)
    z = rng.normal(size=n).astype(np.float32)
    f = np.float32
    args = (f(box), f(box), f(1 / box), f(1 / box), f(3.7))

    def run(kind):
        b = np.zeros((3, n), np.float32)
        if kind == "1 row (shipped)":
            _range32(0, n, x, y, z, b[0], b[1], b[2], *args, None)
        elif kind == "4 rows":
            range4(0, n, x, y, z, b[0], b[1], b[2], *args)
        else:
            range2(0, n, x, y, z, b[0], b[1], b[2], *args)
        return b

    kinds = ("1 row (shipped)", "2 rows", "4 rows")
    ref = run(kinds[0])
    diff = {k: float(np.abs(run(k) - ref).max() / np.abs(ref).max()) for k in kinds}
    times = {k: [] for k in kinds}
    for _ in range(7):
        for k in kinds:
            t0 = time.perf_counter()
            run(k)
            times[k].append(time.perf_counter() - t0)
    print(f"N {n}, {numba.get_num_threads()} thread(s)")
    for k in kinds:
        m = float(np.median(times[k]))
        print(
            f"  {k}: {m * 1e3:.2f} ms, {n * (n - 1) / 2 / m:.3g} pairs/s, "
            f"largest difference {diff[k]:.2g} of the largest sum"
        )


def threads() -> None:
    from ringbox.core.box import ShearingBox
    from ringbox.core.initial import initial_conditions
    from ringbox.tools import bench

    for n in (1600, 5052):
        _, cfg = bench.case_config(n)
        pos, _, _, _ = initial_conditions(cfg)
        box = ShearingBox(cfg.lx, cfg.ly)
        acc = np.zeros_like(pos)
        gravity_direct_acc32(pos, box.lx, box.ly, box.offset(0.3), 1.5, acc)
        res = {1: [], 2: []}
        for _ in range(15):
            for t in (1, 2):
                numba.set_num_threads(t)
                t0 = time.perf_counter()
                gravity_direct_acc32(pos, box.lx, box.ly, box.offset(0.3), 1.5, acc)
                res[t].append(time.perf_counter() - t0)
        m1, m2 = np.median(res[1]), np.median(res[2])
        print(
            f"N {n}: 1 thread {m1 * 1e3:.3f} ms, 2 threads {m2 * 1e3:.3f} ms, speed-up "
            f"{m1 / m2:.2f}; {n * (n - 1) / 2 / m2:.3g} pairs/s on 2 threads"
        )


if __name__ == "__main__":
    what = sys.argv[1] if len(sys.argv) > 1 else "blocking"
    if what == "threads":
        threads()
    else:
        blocking(int(sys.argv[2]) if len(sys.argv) > 2 else 5052)
