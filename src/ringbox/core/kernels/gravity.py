"""Direct-summation self-gravity over nearest images, with the jerk (Hermite needs both), and
without it (``gravity_direct_acc``, for the SEI kick, which needs the acceleration only; and
``gravity_direct_acc32``, the same in float32 pair arithmetic).

Each particle feels every other particle once, through the image nearest to it. The paper's
nine-subregion method (Sec. 2.2) centres that window on the particle's subregion instead
(kernels/subregion.py, gravity = "subregion"). No softening: collisions keep particles apart.
The outer loop is a ``prange`` over particles i and each thread accumulates only row i, so the
sum is race-free and its order, hence its result, does not depend on the thread count.

Masses: every kernel takes an optional last argument ``masses`` (N,), and then sums
acc_i = gm sum_j m_j r_ij / r^3 (so gm = G); without it (None, the uniform case) every m_j is 1
and gm = G m carries the one mass. The weight enters through the helpers below (``_w_at``,
``_w_mul``, ...), which numba resolves by the argument's type when it compiles: for None they are
the identity, so the uniform specialisation is the very code (and bits, and speed) it was
without masses; for an array they multiply by m_j. One copy of the pair maths serves both.
"""

import math

import numba as nb
import numpy as np
from numba import types
from numba.extending import overload

from .images import SHEAR, nearest_image, nearest_image_xy

_TINY = 1e-300


def _uniform(w):
    """Whether a weights argument's numba type is the uniform case (None, passed or left
    out)."""
    return isinstance(w, (types.NoneType, types.Omitted))


def _count(w, base, extra):
    """base, or base + extra when the optional array w is given: the rows or columns of a
    buffer that holds w's part only when there is one (masses, stress)."""


@overload(_count, inline="always")
def _ov_count(w, base, extra):
    if _uniform(w):
        return lambda w, base, extra: base
    return lambda w, base, extra: base + extra


def _w_at(w, j):
    """w[j], or None when w is None (uniform: no weight)."""


def _w_mul(wj, v):
    """wj * v, or v itself when wj is None."""


def _w_val(wj):
    """wj, or 1.0 when wj is None (a count)."""


def _w_tail(w, i):
    """w[i + 1:], or None."""


def _w_gather(w, idx):
    """w[idx] gathered contiguously (float64), or None."""


def _w_float32(w):
    """w as a contiguous float32 array, or None."""


@overload(_w_at, inline="always")
def _ov_w_at(w, j):
    if _uniform(w):
        return lambda w, j: None
    return lambda w, j: w[j]


@overload(_w_mul, inline="always")
def _ov_w_mul(wj, v):
    if _uniform(wj):
        return lambda wj, v: v
    return lambda wj, v: wj * v


@overload(_w_val, inline="always")
def _ov_w_val(wj):
    if _uniform(wj):
        return lambda wj: 1.0
    return lambda wj: wj


@overload(_w_tail, inline="always")
def _ov_w_tail(w, i):
    if _uniform(w):
        return lambda w, i: None
    return lambda w, i: w[i + 1:]


@overload(_w_gather, inline="always")
def _ov_w_gather(w, idx):
    if _uniform(w):
        return lambda w, idx: None

    def gather(w, idx):
        out = np.empty(idx.shape[0])
        for c in range(idx.shape[0]):
            out[c] = w[idx[c]]
        return out

    return gather


@overload(_w_float32, inline="always")
def _ov_w_float32(w):
    if _uniform(w):
        return lambda w: None

    def to32(w):
        out = np.empty(w.shape[0], dtype=np.float32)
        for c in range(w.shape[0]):
            out[c] = w[c]
        return out

    return to32


@nb.njit(inline="always", fastmath=True)
def _pair_term(dx, dy, dz, dvx, dvy, dvz):
    """r / r^3 and its time derivative v / r^3 - 3 (r.v) r / r^5 for separation r = (dx, dy,
    dz) and relative velocity v (without G m); the one pair formula, also the tree's monopole
    term (kernels/tree.py)."""
    # the self pair (r2 = 0) contributes nothing; a guard instead of a branch keeps the loop
    # vectorised (measured: 1.0e9 pairs/s against 2.9e8 with two loops around j = i)
    r2 = max(dx * dx + dy * dy + dz * dz, _TINY)
    rinv = 1.0 / math.sqrt(r2)
    if r2 == _TINY:
        rinv = 0.0
    rinv2 = rinv * rinv
    rinv3 = rinv * rinv2
    rv3 = 3.0 * (dx * dvx + dy * dvy + dz * dvz) * rinv2
    return (dx * rinv3, dy * rinv3, dz * rinv3,
            (dvx - rv3 * dx) * rinv3, (dvy - rv3 * dy) * rinv3, (dvz - rv3 * dz) * rinv3)


@nb.njit(inline="always", fastmath=True)
def _pair(xi, yi, zi, vxi, vyi, vzi, xj, yj, zj, vxj, vyj, vzj, lx, ly, inv_lx, inv_ly, offset,
          shear_lx):
    dx, dy, dvy, _k = nearest_image(xj - xi, yj - yi, vyj - vyi, lx, ly, inv_lx, inv_ly,
                                     offset)
    return _pair_term(dx, dy, zj - zi, vxj - vxi, dvy, vzj - vzi)


@nb.njit(inline="always", fastmath=True)
def _sum_pairs(xi, yi, zi, vxi, vyi, vzi, x, y, z, vx, vy, vz, lx, ly, inv_lx, inv_ly, offset,
               shear_lx, w):
    """Sum of the pair terms of the particles in (x, ..., vz), each times its weight w[j]
    (None: 1), on a particle at (xi, ..., vzi); a particle at the very same place (itself)
    contributes nothing. Contiguous arrays, one branch-free loop: this is the vectorised inner
    loop of every kernel here."""
    ax = ay = az = jx = jy = jz = 0.0
    for j in range(x.shape[0]):
        px, py, pz, qx, qy, qz = _pair(xi, yi, zi, vxi, vyi, vzi, x[j], y[j], z[j], vx[j],
                                       vy[j], vz[j], lx, ly, inv_lx, inv_ly, offset, shear_lx)
        wj = _w_at(w, j)
        ax += _w_mul(wj, px)
        ay += _w_mul(wj, py)
        az += _w_mul(wj, pz)
        jx += _w_mul(wj, qx)
        jy += _w_mul(wj, qy)
        jz += _w_mul(wj, qz)
    return ax, ay, az, jx, jy, jz


@nb.njit(inline="always")
def _store(acc, jerk, i, gm, ax, ay, az, jx, jy, jz):
    acc[i, 0] = gm * ax
    acc[i, 1] = gm * ay
    acc[i, 2] = gm * az
    jerk[i, 0] = gm * jx
    jerk[i, 1] = gm * jy
    jerk[i, 2] = gm * jz


@nb.njit(inline="always")
def _columns(a):
    return a[:, 0].copy(), a[:, 1].copy(), a[:, 2].copy()


@nb.njit(cache=True)
def _columns32(a):
    """The columns of a (N, 3) as contiguous float32 arrays (each value rounded to nearest)."""
    n = a.shape[0]
    x = np.empty(n, dtype=np.float32)
    y = np.empty(n, dtype=np.float32)
    z = np.empty(n, dtype=np.float32)
    for i in range(n):
        x[i] = a[i, 0]
        y[i] = a[i, 1]
        z[i] = a[i, 2]
    return x, y, z


@nb.njit(parallel=True, fastmath=True, cache=True)
def gravity_direct(pos, vel, lx, ly, offset, gm, acc, jerk, masses=None):
    """acc[i], jerk[i] = sum over j != i of gm m_j r_ij / r^3 and its time derivative
    (overwrites); m_j = masses[j] (then gm = G), or 1 without masses (then gm = G m)."""
    x, y, z = _columns(pos)
    vx, vy, vz = _columns(vel)
    inv_lx, inv_ly, shear_lx = 1.0 / lx, 1.0 / ly, SHEAR * lx
    for i in nb.prange(x.shape[0]):
        ax, ay, az, jx, jy, jz = _sum_pairs(x[i], y[i], z[i], vx[i], vy[i], vz[i], x, y, z, vx,
                                            vy, vz, lx, ly, inv_lx, inv_ly, offset, shear_lx,
                                            masses)
        _store(acc, jerk, i, gm, ax, ay, az, jx, jy, jz)


@nb.njit(parallel=True, fastmath=True, cache=True)
def gravity_delta(pos, vel, old_pos, old_vel, changed, lx, ly, offset, gm, acc, jerk,
                  masses=None):
    """Bring acc and jerk up to date after the particles listed in ``changed`` moved or changed
    velocity (collisions): rows of changed particles are recomputed in full; every other row
    swaps the old contribution of the changed particles for their new one. Cost about 3 N k
    pair terms for k changed particles, against N^2 for a fresh ``gravity_direct``.
    ``old_pos``/``old_vel`` hold the previous states of the changed particles, in order;
    ``gm`` and ``masses`` as for ``gravity_direct`` (collisions change no mass).
    """
    n = pos.shape[0]
    m = changed.shape[0]
    inv_lx, inv_ly, shear_lx = 1.0 / lx, 1.0 / ly, SHEAR * lx
    x, y, z = _columns(pos)
    vx, vy, vz = _columns(vel)
    # the changed particles, new and old, gathered contiguously so the inner loops vectorise
    new = np.empty((6, m))
    for c in range(m):
        for d in range(3):
            new[d, c] = pos[changed[c], d]
            new[3 + d, c] = vel[changed[c], d]
    xo, yo, zo = _columns(old_pos)
    vxo, vyo, vzo = _columns(old_vel)
    wc = _w_gather(masses, changed)  # the changed particles' weights, in order (None: 1)
    is_changed = np.zeros(n, dtype=np.bool_)
    for c in range(m):
        is_changed[changed[c]] = True
    for i in nb.prange(n):
        if is_changed[i]:
            ax, ay, az, jx, jy, jz = _sum_pairs(x[i], y[i], z[i], vx[i], vy[i], vz[i], x, y, z,
                                                vx, vy, vz, lx, ly, inv_lx, inv_ly, offset,
                                                shear_lx, masses)
            _store(acc, jerk, i, gm, ax, ay, az, jx, jy, jz)
            continue
        ax, ay, az, jx, jy, jz = _sum_pairs(x[i], y[i], z[i], vx[i], vy[i], vz[i], new[0],
                                            new[1], new[2], new[3], new[4], new[5], lx, ly,
                                            inv_lx, inv_ly, offset, shear_lx, wc)
        bx, by, bz, kx, ky, kz = _sum_pairs(x[i], y[i], z[i], vx[i], vy[i], vz[i], xo, yo, zo,
                                            vxo, vyo, vzo, lx, ly, inv_lx, inv_ly, offset,
                                            shear_lx, wc)
        acc[i, 0] += gm * (ax - bx)
        acc[i, 1] += gm * (ay - by)
        acc[i, 2] += gm * (az - bz)
        jerk[i, 0] += gm * (jx - kx)
        jerk[i, 1] += gm * (jy - ky)
        jerk[i, 2] += gm * (jz - kz)


@nb.njit(inline="always", fastmath=True)
def _pair_acc(xi, yi, zi, xj, yj, zj, lx, ly, inv_lx, inv_ly, offset):
    """The acceleration part of ``_pair`` (same nearest image, same self-pair guard)."""
    dx, dy, _dvy, _k = nearest_image(xj - xi, yj - yi, 0.0, lx, ly, inv_lx, inv_ly, offset)
    dz = zj - zi
    r2 = max(dx * dx + dy * dy + dz * dz, _TINY)
    rinv = 1.0 / math.sqrt(r2)
    if r2 == _TINY:
        rinv = 0.0
    rinv3 = rinv * rinv * rinv
    return dx * rinv3, dy * rinv3, dz * rinv3


@nb.njit(parallel=True, fastmath=True, cache=True)
def gravity_direct_acc(pos, lx, ly, offset, gm, acc, masses=None):
    """acc[i] = sum over j != i of gm m_j r_ij / r^3 (overwrites; gm and masses as for
    ``gravity_direct``): ``gravity_direct`` without the jerk, for integrators that need only
    the acceleration (SEI). Same race-free prange."""
    x, y, z = _columns(pos)
    inv_lx, inv_ly = 1.0 / lx, 1.0 / ly
    for i in nb.prange(x.shape[0]):
        xi, yi, zi = x[i], y[i], z[i]
        ax = ay = az = 0.0
        for j in range(x.shape[0]):
            px, py, pz = _pair_acc(xi, yi, zi, x[j], y[j], z[j], lx, ly, inv_lx, inv_ly, offset)
            wj = _w_at(masses, j)
            ax += _w_mul(wj, px)
            ay += _w_mul(wj, py)
            az += _w_mul(wj, pz)
        acc[i, 0] = gm * ax
        acc[i, 1] = gm * ay
        acc[i, 2] = gm * az


_F32 = np.float32
_TINY32 = np.float32(1e-30)  # the float32 self-pair guard (r2 of a real pair is >= (2 r_p)^2)


@nb.njit(inline="always", fastmath=True)
def _pair_acc32(xi, yi, zi, xj, yj, zj, lx, ly, inv_lx, inv_ly, offset):
    """``_pair_acc`` with every operand float32 (the one nearest-image rule, in float32)."""
    dx, dy, _k = nearest_image_xy(xj - xi, yj - yi, lx, ly, inv_lx, inv_ly, offset)
    return _pair_acc_term32(dx, dy, zj - zi)


@nb.njit(inline="always", fastmath=True)
def _pair_acc_term32(dx, dy, dz):
    """r / r^3 for a float32 separation already at its image (the tree's float32 list sums,
    kernels/tree_walk.py, take it too), zero for r = 0."""
    r2 = max(dx * dx + dy * dy + dz * dz, _TINY32)
    rinv = _F32(1.0) / np.sqrt(r2)
    if r2 == _TINY32:
        rinv = _F32(0.0)
    rinv3 = rinv * rinv * rinv
    return dx * rinv3, dy * rinv3, dz * rinv3


# gravity_direct_acc32 takes each pair once (Newton's third law: half the pair terms, 1.3-1.7x
# faster than a full row sum, measured at N 1600-21290). The rows are cut into ranges of about
# equal pair counts, one accumulation buffer each, summed in a fixed order at the end: the
# number of ranges depends on N only (ACC32_PARTICLES_PER_RANGE particles a range, at most
# ACC32_MAX_RANGES), so the result does not depend on the thread count.
ACC32_PARTICLES_PER_RANGE = 256
ACC32_MAX_RANGES = 32


@nb.njit(fastmath=True, cache=True, boundscheck=False)
def _row32(xi, yi, zi, x, y, z, bx, by, bz, lx, ly, inv_lx, inv_ly, offset, wi, w):
    """Sum of the pair terms of (x, y, z) on i, each times its weight w[j], also subtracted
    from b (its partners' rows) times i's weight wi (None: weights 1): one branch-free loop
    that vectorises (contiguous slices, no aliasing with x)."""
    ax = ay = az = _F32(0.0)
    for j in range(x.shape[0]):
        px, py, pz = _pair_acc32(xi, yi, zi, x[j], y[j], z[j], lx, ly, inv_lx, inv_ly, offset)
        wj = _w_at(w, j)
        ax += _w_mul(wj, px)
        ay += _w_mul(wj, py)
        az += _w_mul(wj, pz)
        bx[j] -= _w_mul(wi, px)
        by[j] -= _w_mul(wi, py)
        bz[j] -= _w_mul(wi, pz)
    return ax, ay, az


@nb.njit(fastmath=True, cache=True)
def _range32(i0, i1, x, y, z, bx, by, bz, lx, ly, inv_lx, inv_ly, offset, w):
    for i in range(i0, i1):
        ax, ay, az = _row32(x[i], y[i], z[i], x[i + 1:], y[i + 1:], z[i + 1:], bx[i + 1:],
                            by[i + 1:], bz[i + 1:], lx, ly, inv_lx, inv_ly, offset, _w_at(w, i),
                            _w_tail(w, i))
        bx[i] += ax
        by[i] += ay
        bz[i] += az


@nb.njit(parallel=True, fastmath=True, cache=True)
def gravity_direct_acc32(pos, lx, ly, offset, gm, acc, masses=None):
    """``gravity_direct_acc`` in float32 pair arithmetic (RingConfig.gravity_precision =
    "float32"): positions, box and offset rounded to float32, sums in float32, the result
    stored in float64. Twice the SIMD width, a single-precision square root and each pair taken
    once: about 3x (N 1600) to 5x (N >= 5052) the float64 kernel. The pair (j, i) is the exact
    negative of (i, j) (the nearest-image rule is odd in the separation), so taking it once
    changes nothing but the order of the sums. Its error (about 1e-6 of |a|; positions carry
    2^-24 of the box) is measured in validation/accuracy.py. With masses (rounded to float32
    too), the pair adds m_j times its term to i and subtracts m_i times it from j."""
    n = pos.shape[0]
    x, y, z = _columns32(pos)
    w32 = _w_float32(masses)
    lx32, ly32, off32 = _F32(lx), _F32(ly), _F32(offset)
    inv_lx, inv_ly = _F32(1.0 / lx), _F32(1.0 / ly)
    n_ranges = max(1, min(ACC32_MAX_RANGES, n // ACC32_PARTICLES_PER_RANGE))
    # range r starts at the row before which r / n_ranges of the n (n - 1) / 2 pairs lie
    bounds = np.empty(n_ranges + 1, dtype=np.int64)
    half = n - 0.5
    for r in range(n_ranges + 1):
        before = 0.5 * n * (n - 1) * r / n_ranges
        bounds[r] = min(n, max(0, round(half - math.sqrt(max(half * half - 2.0 * before,
                                                                   0.0)))))
    bounds[0] = 0
    bounds[n_ranges] = n
    buf = np.zeros((n_ranges, 3, n), dtype=np.float32)
    for r in nb.prange(n_ranges):
        _range32(bounds[r], bounds[r + 1], x, y, z, buf[r, 0], buf[r, 1], buf[r, 2], lx32,
                 ly32, inv_lx, inv_ly, off32, w32)
    for i in nb.prange(n):
        sx = sy = sz = _F32(0.0)
        for r in range(n_ranges):
            sx += buf[r, 0, i]
            sy += buf[r, 1, i]
            sz += buf[r, 2, i]
        acc[i, 0] = gm * np.float64(sx)
        acc[i, 1] = gm * np.float64(sy)
        acc[i, 2] = gm * np.float64(sz)
