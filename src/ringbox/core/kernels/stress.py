"""The gravitational part of the angular-momentum flux: the pair virial W of self-gravity.

    W_ab = sum over pairs i < j of (r_i - r_j*)_a F_ij,b = - sum_{i<j} G m_i m_j d_a d_b / |d|^3

with d = r_j* - r_i, r_j* the image of j nearest to i by the force kernels' own rule
(``images.nearest_image``), F_ij the force on i from j. Only the in-plane components
(xx, xy, yy) are returned, in that order; the pressure tensor's gravitational part is W / (lx ly),
which the caller forms. W is even in d, so every pair's term is the same seen from either side.

``stress_direct`` is the exact float64 sum, each pair once; ``stress_direct32`` the same sum in
float32 pair arithmetic (the direct32 solver's, beside its float32 kick); ``_stress_term`` is
the one pair formula, which the tree walk also uses for its monopoles and particles
(kernels/tree_walk.py).

Masses follow kernels/gravity.py: an optional last argument ``masses`` (N,), each pair
weighted by m_i m_j, with gm2 = G; without it (None) the weights are 1 and gm2 = G m^2 carries
the one mass. Note gm2, not the force kernels' gm = G m: the virial has two masses per pair.
"""

import math

import numba as nb
import numpy as np
from numba import types
from numba.extending import overload

from .gravity import _F32, _TINY, _TINY32, _columns, _columns32, _w_at, _w_float32, _w_mul, _w_tail
from .images import nearest_image_xy


@nb.njit(inline="always", fastmath=True)
def _stress_term(dx, dy, dz):
    """(dx dx, dx dy, dy dy) / |d|^3 for separation d = (dx, dy, dz), without G m_i m_j or the
    minus sign; zero for d = 0 (a particle with itself), by the force's pair-term guard
    (r2 floored at _TINY), so that it stays branch-free in a vectorised loop."""
    r2 = max(dx * dx + dy * dy + dz * dz, _TINY)
    # a factor, not a reassignment under an if: inlined into the walk's overloads, that form
    # trips numba's IR scope check (NumbaIRAssumptionWarning)
    rinv = (1.0 / math.sqrt(r2)) * (r2 != _TINY)
    rinv3 = rinv * rinv * rinv
    return dx * dx * rinv3, dx * dy * rinv3, dy * dy * rinv3


@nb.njit(inline="always", fastmath=True)
def _stress_term32(dx, dy, dz):
    """``_stress_term`` in float32 (the float32 force term's guard, kernels/gravity.py)."""
    r2 = max(dx * dx + dy * dy + dz * dz, _TINY32)
    rinv = _F32(1.0) / np.sqrt(r2)
    if r2 == _TINY32:
        rinv = _F32(0.0)
    rinv3 = rinv * rinv * rinv
    return dx * dx * rinv3, dx * dy * rinv3, dy * dy * rinv3


def _term(dx, dy, dz):
    """_stress_term or _stress_term32, by the precision of the separation."""


@overload(_term, inline="always")
def _ov_term(dx, dy, dz):
    if isinstance(dx, types.Float) and dx.bitwidth == 32:
        return lambda dx, dy, dz: _stress_term32(dx, dy, dz)
    return lambda dx, dy, dz: _stress_term(dx, dy, dz)


@nb.njit(fastmath=True, cache=True, boundscheck=False)
def _stress_row(xi, yi, zi, x, y, z, lx, ly, inv_lx, inv_ly, offset, w, zero):
    """Sum of w_j d d / |d|^3 over the particles (x, y, z) (w None: weights 1) seen from
    (xi, yi, zi), in the precision of its arguments (zero: 0 in it). Contiguous slices in a
    function of its own: the loop vectorises (measured at N 5000, one thread, float64: 1.1e9
    pairs/s, as gravity_direct_acc; an inlined loop from i + 1 over the whole arrays ran at
    4.7e8)."""
    sxx = sxy = syy = zero
    for j in range(x.shape[0]):
        dx, dy, _k = nearest_image_xy(x[j] - xi, y[j] - yi, lx, ly, inv_lx, inv_ly, offset)
        txx, txy, tyy = _term(dx, dy, z[j] - zi)
        wj = _w_at(w, j)
        sxx += _w_mul(wj, txx)
        sxy += _w_mul(wj, txy)
        syy += _w_mul(wj, tyy)
    return sxx, sxy, syy


@nb.njit(cache=True)
def _put_row(i, x, y, z, lx, ly, inv_lx, inv_ly, offset, w, rows, zero):
    """rows[i] = w_i sum over j > i of w_j d d / |d|^3 (w None: weights 1), stored in float64.
    Not inlined into the prange: inlined there, the masses' tail slice (_w_tail) overwrites the
    loop index, which numba's parfor pass refuses."""
    sxx, sxy, syy = _stress_row(x[i], y[i], z[i], x[i + 1:], y[i + 1:], z[i + 1:], lx, ly,
                                inv_lx, inv_ly, offset, _w_tail(w, i), zero)
    wi = _w_at(w, i)
    rows[i, 0] = np.float64(_w_mul(wi, sxx))
    rows[i, 1] = np.float64(_w_mul(wi, sxy))
    rows[i, 2] = np.float64(_w_mul(wi, syy))


@nb.njit(parallel=True, cache=True)
def _stress_sum(x, y, z, lx, ly, inv_lx, inv_ly, offset, w, zero):
    """sum_{i<j} w_i w_j d d / |d|^3 over nearest images, each pair once from the lower index,
    each row in the precision of x, y, z (zero: 0 in it), the rows added in float64 in index
    order: the result does not depend on the thread count. Rows i and n - 1 - i make one
    task, so that every task holds about n pairs (the triangle would load the first thread)."""
    n = x.shape[0]
    rows = np.zeros((n, 3))
    for t in nb.prange((n + 1) // 2):
        _put_row(t, x, y, z, lx, ly, inv_lx, inv_ly, offset, w, rows, zero)
        if n - 1 - t != t:
            _put_row(n - 1 - t, x, y, z, lx, ly, inv_lx, inv_ly, offset, w, rows, zero)
    return sum_rows(rows)


@nb.njit(cache=True)
def stress_direct(pos, lx, ly, offset, gm2, masses=None):
    """[W_xx, W_xy, W_yy] = - gm2 sum_{i<j} m_i m_j d_a d_b / |d|^3 over nearest images,
    exactly (float64, no approximation); m = masses (then gm2 = G), or 1 without masses (then
    gm2 = G m^2). Positions as for gravity_direct (within half a box of the box).

    Each pair once, from the lower index (the rule is odd in the separation, the term even, so
    nothing is lost); the same bits on any thread count (``_stress_sum``)."""
    x, y, z = _columns(pos)
    return -gm2 * _stress_sum(x, y, z, lx, ly, 1.0 / lx, 1.0 / ly, offset, masses, 0.0)


@nb.njit(cache=True)
def stress_direct32(pos, lx, ly, offset, gm2, masses=None):
    """``stress_direct`` in float32 pair arithmetic, as gravity_direct_acc32 is the float32
    acceleration: positions, box, offset and masses rounded to float32, each row summed in
    float32, the rows added in float64 in index order (so no dependence on the thread count).
    2.7-2.8x faster than stress_direct (N 2460-21290, 2 threads); its error, at most 4e-7 of
    the largest component of W on Table 3's wakes, is that of the positions' rounding (float64
    row sums give the same): docs/validation/gravity_stress.md."""
    x, y, z = _columns32(pos)
    return -gm2 * _stress_sum(x, y, z, _F32(lx), _F32(ly), _F32(1.0 / lx), _F32(1.0 / ly),
                              _F32(offset), _w_float32(masses), _F32(0.0))


@nb.njit(cache=True)
def sum_rows(rows):
    """rows (N, 3) added in index order, one by one: compiled without fastmath, so that the
    order (and the result) is fixed whatever the build or the thread count that filled rows."""
    out = np.zeros(3)
    for i in range(rows.shape[0]):
        out[0] += rows[i, 0]
        out[1] += rows[i, 1]
        out[2] += rows[i, 2]
    return out
