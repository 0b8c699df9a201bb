"""Inelastic hard-sphere collisions: cell-list detection across the shearing boundaries,
restitution (Eq. 7, by the law of ``collision_laws``) and overlap removal (Eqs. 8-9).

A pair collides when it overlaps (r <= 2 r_p) and approaches (r . v < 0): its normal relative
velocity becomes -epsilon times itself (epsilon from the restitution law), the tangential part
is kept, momentum is conserved, and both spheres move apart along the line of centres, half the
overlap each. Overlapping pairs that recede are left alone.

Detection finds every overlapping pair once, from 2-D cells (x, y; the ring is thin, so z is not
binned) no smaller than a diameter. Resolution is serial, in a fixed order (pairs sorted by
their first particle, then by cell order), each collision using the velocities and positions that
earlier collisions of the same step left: a particle that touches two others in one step meets
them one after the other. That order is deterministic, so runs (and resumed runs) repeat bit for
bit. ``sweeps`` > 1 goes over the overlapping pairs again, which resolves chains that the first
pass left approaching.
"""

import math

import numba as nb
import numpy as np

from .images import nearest_image
from .restitution import coefficient


@nb.njit(cache=True)
def _cell_grid(pos, lx, ly, cell_min):
    ncx = max(3, int(math.floor(lx / cell_min)))
    ncy = max(3, int(math.floor(ly / cell_min)))
    n = pos.shape[0]
    cell = np.empty(n, dtype=np.int64)
    for i in range(n):
        cx = int(math.floor((pos[i, 0] / lx + 0.5) * ncx))
        cy = int(math.floor((pos[i, 1] / ly + 0.5) * ncy))
        cx = min(max(cx, 0), ncx - 1)
        cy = min(max(cy, 0), ncy - 1)
        cell[i] = cx * ncy + cy
    count = np.zeros(ncx * ncy + 1, dtype=np.int64)
    for i in range(n):
        count[cell[i] + 1] += 1
    for c in range(ncx * ncy):
        count[c + 1] += count[c]
    start = count.copy()
    order = np.empty(n, dtype=np.int64)
    fill = count[:-1].copy()
    for i in range(n):
        order[fill[cell[i]]] = i
        fill[cell[i]] += 1
    return ncx, ncy, cell, start, order


# find_pairs splits the particles into this many consecutive ranges of i, scanned in parallel
# and concatenated in order: the result is the serial scan's, pair for pair, whatever the thread
# count. 64 ranges keep 2-16 threads busy; each range's buffer holds PAIRS_PER_PARTICLE pairs a
# particle (an overlapping pair within one diameter: a few at most), doubled on overflow.
FIND_CHUNKS = 64
PAIRS_PER_PARTICLE = 16


@nb.njit(inline="always")
def _scan_particle(i, pos, lx, ly, offset, reach2, ncx, ncy, cell, start, order, pairs, dist,
                   m, cap):
    """Append the pairs (i, j > i) closer than sqrt(reach2) to pairs/dist from row m; rows at
    or past cap are counted but not written. Returns the new m."""
    hy = 0.5 * ly
    cx = cell[i] // ncy
    for ddx in range(-1, 2):
        qx = cx + ddx
        yq = pos[i, 1]
        if qx < 0:
            qx += ncx
            yq -= offset
        elif qx >= ncx:
            qx -= ncx
            yq += offset
        yq -= ly * math.floor((yq + hy) / ly)
        cy = min(max(int(math.floor((yq / ly + 0.5) * ncy)), 0), ncy - 1)
        for ddy in range(-1, 2):
            qy = (cy + ddy) % ncy
            c = qx * ncy + qy
            for s in range(start[c], start[c + 1]):
                j = order[s]
                if j <= i:
                    continue
                dx, dy, _dvy, _k = nearest_image(pos[j, 0] - pos[i, 0],
                                                 pos[j, 1] - pos[i, 1], 0.0, lx, ly,
                                                 1.0 / lx, 1.0 / ly, offset)
                dz = pos[j, 2] - pos[i, 2]
                r2 = dx * dx + dy * dy + dz * dz
                if r2 < reach2:
                    if m < cap:
                        pairs[m, 0] = i
                        pairs[m, 1] = j
                        dist[m] = math.sqrt(r2)
                    m += 1
    return m


@nb.njit(parallel=True, cache=True)
def find_pairs(pos, lx, ly, offset, reach):
    """All pairs (i < j) whose nearest images lie closer than ``reach`` (<= a cell width).

    Across x = -lx/2 the neighbouring column holds images shifted by +offset in y (and by
    -offset across x = +lx/2), so the y cells searched there are those around y_i -+ offset.
    Returns (pairs (m, 2), distances (m,)), sorted by i, then by cell order.
    """
    ncx, ncy, cell, start, order = _cell_grid(pos, lx, ly, reach)
    n = pos.shape[0]
    reach2 = reach * reach
    n_chunks = max(1, min(FIND_CHUNKS, n))
    per = PAIRS_PER_PARTICLE
    while True:
        cap = per * ((n + n_chunks - 1) // n_chunks) + 16  # rows of one range's buffer
        pairs = np.empty((n_chunks * cap, 2), dtype=np.int64)
        dist = np.empty(n_chunks * cap, dtype=np.float64)
        counts = np.zeros(n_chunks, dtype=np.int64)
        for c in nb.prange(n_chunks):
            i0 = c * n // n_chunks
            i1 = (c + 1) * n // n_chunks
            base = c * cap
            m = 0
            for i in range(i0, i1):
                m = _scan_particle(i, pos, lx, ly, offset, reach2, ncx, ncy, cell, start,
                                   order, pairs[base:], dist[base:], m, cap)
            counts[c] = m
        if counts.max() <= cap:
            break
        per *= 2
    total = counts.sum()
    out_pairs = np.empty((total, 2), dtype=np.int64)
    out_dist = np.empty(total, dtype=np.float64)
    k = 0
    for c in range(n_chunks):
        base = c * cap
        for m in range(counts[c]):
            out_pairs[k, 0] = pairs[base + m, 0]
            out_pairs[k, 1] = pairs[base + m, 1]
            out_dist[k] = dist[base + m]
            k += 1
    return out_pairs, out_dist


@nb.njit(inline="always")
def _max_overlap(dist, diameter):
    """The deepest overlap among the pairs found, as a fraction of the diameter."""
    deepest = 0.0
    for p in range(dist.shape[0]):
        ov = 1.0 - dist[p] / diameter
        if ov > deepest:
            deepest = ov
    return deepest


@nb.njit(inline="always")
def _remember(q, pos, vel, slot, changed, old_pos, old_vel, n_changed):
    """Record particle q's state before its first change of this call; returns n_changed."""
    if slot[q] < 0:
        slot[q] = n_changed
        changed[n_changed] = q
        for d in range(3):
            old_pos[n_changed, d] = pos[q, d]
            old_vel[n_changed, d] = vel[q, d]
        n_changed += 1
    return n_changed


@nb.njit(inline="always")
def _bounce(pos, vel, i, j, nx, ny, nz, vn, epsilon, overlap):
    """Eqs. 7-9 for equal masses: each takes half of the normal impulse (1 + epsilon) vn, and
    each moves half the overlap along the line of centres."""
    dvn = 0.5 * (1.0 + epsilon) * vn
    vel[i, 0] += dvn * nx
    vel[i, 1] += dvn * ny
    vel[i, 2] += dvn * nz
    vel[j, 0] -= dvn * nx
    vel[j, 1] -= dvn * ny
    vel[j, 2] -= dvn * nz
    half = 0.5 * overlap
    pos[i, 0] -= half * nx
    pos[i, 1] -= half * ny
    pos[i, 2] -= half * nz
    pos[j, 0] += half * nx
    pos[j, 1] += half * ny
    pos[j, 2] += half * nz


@nb.njit(cache=True)
def resolve_collisions(pos, vel, lx, ly, offset, diameter, law, sweeps):
    """Detect and resolve collisions in place; ``law`` is a restitution law packed for the
    kernel (``collision_laws.RestitutionLaw.kernel_args``).

    Returns (n_collisions, max_overlap (fraction of the diameter, over all overlapping pairs
    found, approaching or not, before any correction), changed (indices of the particles whose
    state changed, in order of first change), old_pos, old_vel (their states before)).
    """
    pairs, dist = find_pairs(pos, lx, ly, offset, diameter)
    n = pos.shape[0]
    max_overlap = _max_overlap(dist, diameter)
    slot = np.full(n, -1, dtype=np.int64)
    changed = np.empty(2 * pairs.shape[0], dtype=np.int64)
    old_pos = np.empty((2 * pairs.shape[0], 3))
    old_vel = np.empty((2 * pairs.shape[0], 3))
    n_changed = 0
    n_coll = 0
    for _sweep in range(sweeps):
        for p in range(pairs.shape[0]):
            i = pairs[p, 0]
            j = pairs[p, 1]
            dx, dy, dvy, _k = nearest_image(pos[j, 0] - pos[i, 0], pos[j, 1] - pos[i, 1],
                                            vel[j, 1] - vel[i, 1], lx, ly, 1.0 / lx, 1.0 / ly,
                                            offset)
            dz = pos[j, 2] - pos[i, 2]
            r = math.sqrt(dx * dx + dy * dy + dz * dz)
            if r > diameter or r == 0.0:
                continue
            dvx = vel[j, 0] - vel[i, 0]
            dvz = vel[j, 2] - vel[i, 2]
            nx = dx / r
            ny = dy / r
            nz = dz / r
            vn = dvx * nx + dvy * ny + dvz * nz
            if vn >= 0.0:
                continue
            n_changed = _remember(i, pos, vel, slot, changed, old_pos, old_vel, n_changed)
            n_changed = _remember(j, pos, vel, slot, changed, old_pos, old_vel, n_changed)
            _bounce(pos, vel, i, j, nx, ny, nz, vn, coefficient(law, vn), diameter - r)
            n_coll += 1
    return (n_coll, max_overlap, changed[:n_changed].copy(), old_pos[:n_changed].copy(),
            old_vel[:n_changed].copy())
