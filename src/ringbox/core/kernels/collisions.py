"""Inelastic hard-sphere collisions: cell-list detection across the shearing boundaries,
restitution (Eq. 7, by the law of ``collision_laws``) and overlap removal (Eqs. 8-9), for equal
spheres (``resolve_collisions``) or per-particle radii and masses (``resolve_collisions_sized``).

A pair collides when it overlaps (r <= r_i + r_j; 2 r_p for equal spheres) and approaches
(r . v < 0): its normal relative velocity becomes -epsilon times itself (epsilon from the
restitution law), the tangential part is kept, momentum is conserved, and both spheres move apart
along the line of centres. Each velocity changes by its partner's mass fraction of the impulse
(1 + epsilon) v_n and each centre moves by its partner's mass fraction of the overlap, so the
pair's centre of mass stays (equal masses: half each, the paper's Eqs. 7-9). Overlapping pairs
that recede are left alone.

Detection finds every overlapping pair once, from 2-D cells (x, y; the ring is thin, so z is not
binned) no smaller than the largest contact distance (a diameter; 2 max r with radii). Resolution
is serial, in a fixed order (pairs sorted by their first particle, then by cell order), each
collision using the velocities and positions that earlier collisions of the same step left: a
particle that touches two others in one step meets them one after the other. That order is
deterministic, so runs (and resumed runs) repeat bit for bit. ``sweeps`` > 1 goes over the
overlapping pairs again, which resolves chains that the first pass left approaching.

The pair maths is written once. Its two per-pair inputs come through the accessors ``contact``
(the contact distance) and ``shares`` (each one's part of the impulse and the overlap), typed on
what the entry point passes: the uniform path passes the diameter (a float) and no masses
(None), which fold to the constants of the equal-sphere kernel before radii existed (the
diameter; 0.5 and 0.5), so its operations, their order, its bits and its speed are that kernel's
(docs/validation/collisions_sized.md); the sized path passes the (N,) arrays. numba's cache
does not see a change in an inlined callee of another module: clear ``*.nbi``/``*.nbc`` after
editing images.py or restitution.py.
"""

import math

import numba as nb
import numpy as np
from numba import types
from numba.extending import overload

from .images import nearest_image
from .restitution import coefficient

# --- the per-pair inputs, typed on what the entry point passes -------------------------------


def contact(size, i, j):
    """The contact distance of i and j: ``size`` itself when it is a number (the uniform
    diameter, or find_pairs' reach), radius[i] + radius[j] when it is the (N,) radii."""


@overload(contact, inline="always")
def _contact(size, i, j):
    if isinstance(size, types.Number):
        return lambda size, i, j: size
    return lambda size, i, j: size[i] + size[j]


def shares(mass, i, j):
    """(i's share, j's share) of the impulse (1 + epsilon) v_n and of the overlap: each one's
    partner's mass fraction, m_j / (m_i + m_j) and m_i / (m_i + m_j); (0.5, 0.5) for mass None
    (equal spheres)."""


@overload(shares, inline="always")
def _shares(mass, i, j):
    if isinstance(mass, types.NoneType):
        return lambda mass, i, j: (0.5, 0.5)

    def impl(mass, i, j):
        total = mass[i] + mass[j]
        return mass[j] / total, mass[i] / total

    return impl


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
def _scan_particle(i, pos, lx, ly, offset, size, ncx, ncy, cell, start, order, pairs, dist,
                   m, cap):
    """Append the pairs (i, j > i) closer than their contact distance (``contact(size, i, j)``)
    to pairs/dist from row m; rows at or past cap are counted but not written. Returns the new
    m."""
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
                reach = contact(size, i, j)
                if r2 < reach * reach:
                    if m < cap:
                        pairs[m, 0] = i
                        pairs[m, 1] = j
                        dist[m] = math.sqrt(r2)
                    m += 1
    return m


@nb.njit(cache=True)
def find_pairs(pos, lx, ly, offset, reach):
    """All pairs (i < j) whose nearest images lie closer than ``reach`` (<= a cell width).

    Across x = -lx/2 the neighbouring column holds images shifted by +offset in y (and by
    -offset across x = +lx/2), so the y cells searched there are those around y_i -+ offset.
    Returns (pairs (m, 2), distances (m,)), sorted by i, then by cell order.
    """
    return _find_pairs(pos, lx, ly, offset, reach, reach)


@nb.njit(cache=True)
def find_pairs_sized(pos, lx, ly, offset, radius):
    """All pairs (i < j) whose nearest images overlap, r < radius[i] + radius[j]: find_pairs'
    search in cells no narrower than 2 max(radius), each pair kept against its own sum of radii.
    The box must be at least three such cells a side (ValueError otherwise). Returns (pairs (m,
    2), distances (m,)), sorted by i, then by cell order."""
    if radius.shape[0] != pos.shape[0]:
        raise ValueError("radius must have one entry per particle")
    if radius.shape[0] == 0:
        return np.empty((0, 2), dtype=np.int64), np.empty(0, dtype=np.float64)
    if not radius.min() > 0.0:
        raise ValueError("every radius must be positive")
    reach = 2.0 * radius.max()
    if not 3.0 * reach <= min(lx, ly):
        raise ValueError("the box must be at least three largest diameters on each side")
    return _find_pairs(pos, lx, ly, offset, reach, radius)


@nb.njit(parallel=True, cache=True)
def _find_pairs(pos, lx, ly, offset, cell_min, size):
    """The pairs (i < j) closer than contact(size, i, j), from cells no narrower than cell_min
    (which must be at least every contact distance)."""
    ncx, ncy, cell, start, order = _cell_grid(pos, lx, ly, cell_min)
    n = pos.shape[0]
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
                m = _scan_particle(i, pos, lx, ly, offset, size, ncx, ncy, cell, start,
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
def _max_overlap(pairs, dist, size):
    """The deepest overlap among the pairs found, as a fraction of the pair's contact distance
    (the diameter for equal spheres, r_i + r_j with radii)."""
    deepest = 0.0
    for p in range(dist.shape[0]):
        ov = 1.0 - dist[p] / contact(size, pairs[p, 0], pairs[p, 1])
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
def _bounce(pos, vel, i, j, nx, ny, nz, vn, epsilon, overlap, share_i, share_j):
    """Eqs. 7-9: i takes share_i of the normal impulse (1 + epsilon) vn and moves share_i of the
    overlap back along the line of centres, j share_j the other way (the shares are the partner's
    mass fractions: 0.5 each for equal masses)."""
    dvi = share_i * (1.0 + epsilon) * vn
    dvj = share_j * (1.0 + epsilon) * vn
    vel[i, 0] += dvi * nx
    vel[i, 1] += dvi * ny
    vel[i, 2] += dvi * nz
    vel[j, 0] -= dvj * nx
    vel[j, 1] -= dvj * ny
    vel[j, 2] -= dvj * nz
    back_i = share_i * overlap
    back_j = share_j * overlap
    pos[i, 0] -= back_i * nx
    pos[i, 1] -= back_i * ny
    pos[i, 2] -= back_i * nz
    pos[j, 0] += back_j * nx
    pos[j, 1] += back_j * ny
    pos[j, 2] += back_j * nz


@nb.njit(inline="always")
def _contact_time(dx, dy, dz, dvx, dvy, dvz, touch):
    """How long ago a pair at separation (dx, dy, dz) < touch, approaching at (dvx, dvy, dvz),
    touched, its relative motion taken as straight: the root tau >= 0 of
    |r - v tau| = touch, (b + sqrt(b^2 - a c)) / a with a = v.v, b = r.v < 0, c = r.r - touch^2."""
    a = dvx * dvx + dvy * dvy + dvz * dvz
    b = dx * dvx + dy * dvy + dz * dvz
    c = dx * dx + dy * dy + dz * dz - touch * touch
    return (b + math.sqrt(b * b - a * c)) / a


@nb.njit(inline="always")
def _bounce_at_contact(pos, vel, i, j, dx, dy, dz, dvx, dvy, dvz, tau, touch, epsilon_law,
                       share_i, share_j):
    """Resolve a pair at the moment it touched, tau ago: the normal and the normal speed are
    those at contact, the impulse Eq. 7's, and each particle then moves on for tau with its new
    velocity (its position changes by its velocity change times tau), so the pair ends as far
    apart as a bounce at contact takes it, its centre of mass where it was. Returns epsilon."""
    cx = dx - dvx * tau
    cy = dy - dvy * tau
    cz = dz - dvz * tau
    nx = cx / touch
    ny = cy / touch
    nz = cz / touch
    vn = dvx * nx + dvy * ny + dvz * nz
    epsilon = coefficient(epsilon_law, vn)
    # Eq. 7's impulse, and as "overlap" the separation it has opened since contact (negative:
    # the pair is moved apart by its velocity change times tau, each by its share)
    _bounce(pos, vel, i, j, nx, ny, nz, vn, epsilon, -(1.0 + epsilon) * vn * tau, share_i,
            share_j)
    return epsilon


@nb.njit(inline="always")
def _resolve(pos, vel, lx, ly, offset, pairs, dist, size, mass, law, sweeps, backtrack):
    """Resolve the pairs found, in order: (n_collisions, max_overlap, the sum of the epsilons
    applied, changed, old_pos, old_vel) (the entry points' docstrings). ``backtrack`` > 0 (the
    step just taken) resolves a pair that touched within it at its contact time
    (``_bounce_at_contact``), and max_overlap is then the deepest overlap the resolution leaves:
    of the pairs that recede, and of those already overlapping a step ago, which Eqs. 8-9 part;
    0 keeps Eqs. 8-9 for every pair and max_overlap the deepest found."""
    n = pos.shape[0]
    max_overlap = _max_overlap(pairs, dist, size) if backtrack == 0.0 else 0.0
    slot = np.full(n, -1, dtype=np.int64)
    changed = np.empty(2 * pairs.shape[0], dtype=np.int64)
    old_pos = np.empty((2 * pairs.shape[0], 3))
    old_vel = np.empty((2 * pairs.shape[0], 3))
    n_changed = 0
    n_coll = 0
    eps_total = 0.0
    for sweep in range(sweeps):
        for p in range(pairs.shape[0]):
            i = pairs[p, 0]
            j = pairs[p, 1]
            dx, dy, dvy, _k = nearest_image(pos[j, 0] - pos[i, 0], pos[j, 1] - pos[i, 1],
                                            vel[j, 1] - vel[i, 1], lx, ly, 1.0 / lx, 1.0 / ly,
                                            offset)
            dz = pos[j, 2] - pos[i, 2]
            r = math.sqrt(dx * dx + dy * dy + dz * dz)
            touch = contact(size, i, j)
            if r > touch or r == 0.0:
                continue
            dvx = vel[j, 0] - vel[i, 0]
            dvz = vel[j, 2] - vel[i, 2]
            nx = dx / r
            ny = dy / r
            nz = dz / r
            vn = dvx * nx + dvy * ny + dvz * nz
            if vn >= 0.0:
                if backtrack > 0.0 and sweep == 0:
                    max_overlap = max(max_overlap, 1.0 - r / touch)
                continue
            n_changed = _remember(i, pos, vel, slot, changed, old_pos, old_vel, n_changed)
            n_changed = _remember(j, pos, vel, slot, changed, old_pos, old_vel, n_changed)
            share_i, share_j = shares(mass, i, j)
            if backtrack > 0.0:
                tau = _contact_time(dx, dy, dz, dvx, dvy, dvz, touch)
                if tau <= backtrack:
                    eps_total += _bounce_at_contact(pos, vel, i, j, dx, dy, dz, dvx, dvy, dvz,
                                                    tau, touch, law, share_i, share_j)
                    n_coll += 1
                    continue
                max_overlap = max(max_overlap, 1.0 - r / touch)  # overlapping a step ago
            epsilon = coefficient(law, vn)
            _bounce(pos, vel, i, j, nx, ny, nz, vn, epsilon, touch - r, share_i, share_j)
            eps_total += epsilon
            n_coll += 1
    return (n_coll, max_overlap, eps_total, changed[:n_changed].copy(),
            old_pos[:n_changed].copy(), old_vel[:n_changed].copy())


@nb.njit(cache=True)
def resolve_collisions(pos, vel, lx, ly, offset, diameter, law, sweeps, eps_sum=None,
                       backtrack=0.0):
    """Detect and resolve collisions of equal spheres in place; ``law`` is a restitution law
    packed for the kernel (``collision_laws.RestitutionLaw.kernel_args``).

    Returns (n_collisions, max_overlap (fraction of the diameter, over all overlapping pairs
    found, approaching or not, before any correction), changed (indices of the particles whose
    state changed, in order of first change), old_pos, old_vel (their states before)).
    ``eps_sum``, a float64 array of one element if given, receives the sum of the epsilons
    applied (their mean is that over n_collisions). ``backtrack`` > 0, the step just taken,
    resolves each pair that touched within it at its contact time instead of by Eqs. 8-9
    (``_resolve``; max_overlap is then the deepest the resolution leaves).
    """
    pairs, dist = find_pairs(pos, lx, ly, offset, diameter)
    n_coll, max_overlap, eps_total, changed, old_pos, old_vel = _resolve(
        pos, vel, lx, ly, offset, pairs, dist, diameter, None, law, sweeps, backtrack)
    if eps_sum is not None:
        eps_sum[0] = eps_total
    return n_coll, max_overlap, changed, old_pos, old_vel


@nb.njit(cache=True)
def resolve_collisions_sized(pos, vel, lx, ly, offset, radius, mass, law, sweeps,
                             eps_sum=None, backtrack=0.0):
    """``resolve_collisions`` for spheres of radii ``radius`` (N,) and masses ``mass`` (N,): a
    pair touches at radius[i] + radius[j], the impulse and the overlap are shared by the
    partners' mass fractions, and max_overlap is a fraction of each pair's radius[i] +
    radius[j]. Returns the same tuple (and fills ``eps_sum`` the same way). The box must be at
    least three largest diameters on each side (ValueError otherwise)."""
    if mass.shape[0] != pos.shape[0]:
        raise ValueError("mass must have one entry per particle")
    pairs, dist = find_pairs_sized(pos, lx, ly, offset, radius)
    n_coll, max_overlap, eps_total, changed, old_pos, old_vel = _resolve(
        pos, vel, lx, ly, offset, pairs, dist, radius, mass, law, sweeps, backtrack)
    if eps_sum is not None:
        eps_sum[0] = eps_total
    return n_coll, max_overlap, changed, old_pos, old_vel
