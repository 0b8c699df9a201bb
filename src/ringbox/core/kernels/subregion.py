"""The paper's own gravity window (Sec. 2.2, Fig. 1): the box is cut into 3 x 3 subregions and
a particle feels every other particle through the image inside the box-sized window centred on
its *subregion's* centre, not on itself.

The nearest-image rule of kernels/gravity.py is the limit of that method with one subregion per
particle. The two differ for pairs more than a third of a box apart (the paper: "it happens
that force from closer particle is neglected but that from more distant particle is counted");
the off-centre window also adds a mean pull toward the subregion's centre, of order G Sigma.
Kept to measure whether that difference moves Table 3 (docs/validation/table3_subregion.md).
"""

import math

import numba as nb
import numpy as np

from .gravity import (
    _F32,
    _columns,
    _columns32,
    _pair_acc_term32,
    _pair_term,
    _store,
    _w_at,
    _w_float32,
    _w_mul,
)
from .images import nearest_image, nearest_image_xy

SUBREGIONS = 3  # per side (the paper's Fig. 1: nine subregions)


@nb.njit(inline="always")
def subregion_centre(u, length):
    """The centre of the subregion of [-length/2, length/2) that holds u."""
    width = length / SUBREGIONS
    k = min(max(math.floor((u + 0.5 * length) / width), 0), SUBREGIONS - 1)
    return -0.5 * length + (k + 0.5) * width


@nb.njit(parallel=True, fastmath=True, cache=True)
def gravity_subregion(pos, vel, lx, ly, offset, gm, acc, jerk, masses=None):
    """acc[i], jerk[i] as ``gravity.gravity_direct`` gives them, each j taken through its image
    in the box-sized window centred on the centre of i's subregion (overwrites)."""
    x, y, z = _columns(pos)
    vx, vy, vz = _columns(vel)
    inv_lx, inv_ly = 1.0 / lx, 1.0 / ly
    n = x.shape[0]
    for i in nb.prange(n):
        cx = subregion_centre(x[i], lx)
        cy = subregion_centre(y[i], ly)
        # j's place seen from the window's centre, then from i: (xj - c) + (c - xi); for j = i
        # the two halves are exact negatives, so the self term is exactly zero, as in _pair_term
        sx = cx - x[i]
        sy = cy - y[i]
        ax = ay = az = jx = jy = jz = 0.0
        for j in range(n):
            dx, dy, dvy, _k = nearest_image(x[j] - cx, y[j] - cy, vy[j] - vy[i], lx, ly, inv_lx,
                                            inv_ly, offset)
            px, py, pz, qx, qy, qz = _pair_term(dx + sx, dy + sy, z[j] - z[i], vx[j] - vx[i],
                                                dvy, vz[j] - vz[i])
            wj = _w_at(masses, j)
            ax += _w_mul(wj, px)
            ay += _w_mul(wj, py)
            az += _w_mul(wj, pz)
            jx += _w_mul(wj, qx)
            jy += _w_mul(wj, qy)
            jz += _w_mul(wj, qz)
        _store(acc, jerk, i, gm, ax, ay, az, jx, jy, jz)


@nb.njit(parallel=True, fastmath=True, cache=True)
def gravity_subregion_acc32(pos, lx, ly, offset, gm, acc, masses=None):
    """The acceleration of ``gravity_subregion`` in float32 pair arithmetic, as
    ``gravity.gravity_direct_acc32`` is that of the nearest image (overwrites). Each row is
    summed in full: the pair's two terms are not opposite here (their windows differ), so the
    pair-once saving of the nearest-image kernel does not apply."""
    x, y, z = _columns32(pos)
    w32 = _w_float32(masses)
    lx32, ly32, off32 = _F32(lx), _F32(ly), _F32(offset)
    inv_lx, inv_ly = _F32(1.0 / lx), _F32(1.0 / ly)
    n = x.shape[0]
    for i in nb.prange(n):
        cx = _F32(subregion_centre(np.float64(x[i]), lx))
        cy = _F32(subregion_centre(np.float64(y[i]), ly))
        sx = cx - x[i]
        sy = cy - y[i]
        zi = z[i]
        ax = ay = az = _F32(0.0)
        for j in range(n):
            dx, dy, _k = nearest_image_xy(x[j] - cx, y[j] - cy, lx32, ly32, inv_lx, inv_ly,
                                          off32)
            px, py, pz = _pair_acc_term32(dx + sx, dy + sy, z[j] - zi)
            wj = _w_at(w32, j)
            ax += _w_mul(wj, px)
            ay += _w_mul(wj, py)
            az += _w_mul(wj, pz)
        acc[i, 0] = gm * np.float64(ax)
        acc[i, 1] = gm * np.float64(ay)
        acc[i, 2] = gm * np.float64(az)
