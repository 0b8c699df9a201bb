"""The near part of the self-gravity, for SEI's split of the force into a near and a far part
(gravity/split.py): each pair's nearest-image force times a changeover weight K(r) that is 1
inside r_in, 0 beyond r_out and a quintic between (C2: the far part, (1 - K) times the force,
then changes smoothly as pairs come and go, which a kick taken every few steps needs).

The pairs are found in the collision search's cells (collisions._cell_grid, no narrower than
r_out) and summed row by row, each particle's own row in the cell order: every pair is taken
twice, once from each side, so no two threads write one row and the bits do not depend on the
thread count.
"""

import math

import numba as nb
import numpy as np

from .collisions import _cell_grid, cell_run, column_cell
from .images import nearest_image_xy

# near_acc splits the cell order into this many ranges, one thread's work each (as the
# collision search, collisions.FIND_CHUNKS)
NEAR_CHUNKS = 64
_TINY = 1e-30  # below any pair's r^2 (the particle itself), and 1 / _TINY^1.5 is finite


@nb.njit(inline="always", fastmath=True)
def _fall(u):
    """1 - (10 u^3 - 15 u^4 + 6 u^5): 1 at u = 0, 0 at u = 1, flat to second order at both."""
    return 1.0 - u * u * u * (10.0 + u * (-15.0 + 6.0 * u))


@nb.njit(inline="always")
def changeover(r, r_in, r_out):
    """K(r): 1 for r <= r_in, 0 for r >= r_out, 1 - (10 y^3 - 15 y^4 + 6 y^5) between, y =
    (r - r_in) / (r_out - r_in): value and first two derivatives continuous."""
    if r <= r_in:
        return 1.0
    if r >= r_out:
        return 0.0
    return _fall((r - r_in) / (r_out - r_in))


@nb.njit(inline="always", fastmath=True)
def _near_run(x, y, z, w, s0, s1, xi, yi, zi, lx, ly, inv_lx, inv_ly, offset, r_in, r_out):
    """The near terms of the places s0 .. s1 - 1 of the cell order on a particle at (xi, yi,
    zi): one branch-free loop over contiguous columns (changeover's K with y clamped, K = 0
    beyond r_out and for the particle itself), which LLVM vectorises: 2.7x the speed of the
    same sum with branches over the rows of an (N, 3) array (N 5052, one thread)."""
    inv_width = 1.0 / (r_out - r_in)
    r_out2 = r_out * r_out
    ax = ay = az = 0.0
    for s in range(s0, s1):
        dx, dy, _k = nearest_image_xy(x[s] - xi, y[s] - yi, lx, ly, inv_lx, inv_ly, offset)
        dz = z[s] - zi
        r2 = dx * dx + dy * dy + dz * dz
        rinv = 1.0 / math.sqrt(max(r2, _TINY))
        u = min(max((r2 * rinv - r_in) * inv_width, 0.0), 1.0)
        k = _fall(u)
        if r2 >= r_out2 or r2 == 0.0:
            k = 0.0
        f = w[s] * k * rinv * rinv * rinv
        ax += f * dx
        ay += f * dy
        az += f * dz
    return ax, ay, az


@nb.njit(parallel=True, fastmath=True, cache=True)
def near_acc(pos, lx, ly, offset, r_in, r_out, w, acc):
    """acc (N, 3), overwritten: on each particle i the sum over the particles j whose nearest
    image lies closer than r_out (at most a third of the box's shorter side, so that the 3 x 3
    cells hold them all) of K(r) w_j d / r^3, d = r_j* - r_i, w the sources' G m (N,)."""
    ncx, ncy, start, order, sorted_pos, cell = _cell_grid(pos, lx, ly, r_out)
    n = pos.shape[0]
    x = np.empty(n)
    y = np.empty(n)
    z = np.empty(n)
    ws = np.empty(n)
    for s in range(n):
        x[s] = sorted_pos[s, 0]
        y[s] = sorted_pos[s, 1]
        z[s] = sorted_pos[s, 2]
        ws[s] = w[order[s]]
    inv_lx = 1.0 / lx
    inv_ly = 1.0 / ly
    n_chunks = max(1, min(NEAR_CHUNKS, n))
    for c in nb.prange(n_chunks):
        for q in range(c * n // n_chunks, (c + 1) * n // n_chunks):
            cx = cell[q] // ncy
            ax = ay = az = 0.0
            for ddx in range(-1, 2):
                c0, cy = column_cell(cx, ddx, y[q], ncx, ncy, ly, offset)
                for ddy in range(-1, 2):
                    s0, s1 = cell_run(c0, cy, ddy, ncy, start)
                    bx, by, bz = _near_run(x, y, z, ws, s0, s1, x[q], y[q], z[q], lx, ly,
                                           inv_lx, inv_ly, offset, r_in, r_out)
                    ax += bx
                    ay += by
                    az += bz
            i = order[q]
            acc[i, 0] = ax
            acc[i, 1] = ay
            acc[i, 2] = az


__all__ = ["changeover", "near_acc"]
