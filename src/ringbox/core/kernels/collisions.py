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

Tallies. The entry points take an optional ``tally``, a float64 array of N_TALLY entries, and
add (+=) to it this call's sums over the impacts it resolves, so that a caller may keep one array
over many steps; each sum is formed over the call first and then added. In Hill units (G = Omega
= 1; masses units.MASS for equal spheres, ``mass`` with radii), for an impact of i with j's image
j*, n the unit vector from i to j*, v_n = (v_j* - v_i) . n < 0, J the impulse on i, mu = m_i m_j
/ (m_i + m_j), u = v + (0, SHEAR x, 0) the peculiar velocity:

- TALLY_EPS: the epsilons applied (their mean is this over n_collisions);
- TALLY_FLUX_XX, _XY, _YY: (r_i - r_j*)_a J_b, r_j* - r_i the separation the normal is taken
  from (before the overlap is removed; at contact on the backtrack path). J is along -n, so the
  tensor is symmetric and its trace positive; summed over a time T and divided by lx ly T it is
  the collisional part of the (vertically integrated) pressure tensor P_ab;
- TALLY_DISSIPATED: (1 - epsilon^2) mu v_n^2 / 2, the kinetic energy the impulse removes (>= 0);
- TALLY_OVERLAP_WORK: the change in E = sum of m |u|^2 / 2 + m Omega^2 z^2 / 2 over the pair that
  the position moves make: Eqs. 8-9's shifts at the velocities after the impulse; on the
  backtrack path the reconstruction's two legs, from the end-of-step positions back to contact
  at the old velocities and from contact forward at the new ones.

Then for each impact, exactly (to rounding), Delta E over the pair = -TALLY_DISSIPATED + SHEAR
TALLY_FLUX_XY + TALLY_OVERLAP_WORK. The impulse J = mu (1 + epsilon) v_n n at fixed positions
changes E by J . (u_i - u_j) + |J|^2 / (2 mu), where u_j - u_i = (v_j* - v_i) + SHEAR x_ij e_y
(u is the same for every image): the v_j* - v_i part and |J|^2 / (2 mu) give -(1 + epsilon) mu
v_n^2 + (1 + epsilon)^2 mu v_n^2 / 2 = -(1 - epsilon^2) mu v_n^2 / 2, and the shear part SHEAR
(-x_ij J_y) = SHEAR FLUX_XY, x_ij the radial separation at which the impulse acts. Moving
positions at fixed velocities changes only the SHEAR x in u_y and the z^2 term: that is
OVERLAP_WORK. On the backtrack path the impulse acts at contact, x_ij = c_x, while the pair sits
at d_x: taking the net move (d -> d + delta_v tau) at the new velocities alone would leave SHEAR
J_y (c_x - d_x) unaccounted for, which is why OVERLAP_WORK there includes the leg back to contact
at the old velocities (it equals the net move's work plus that term). A tally of length 1 is
taken as the old ``eps_sum`` and receives TALLY_EPS alone; other lengths raise ValueError. tally
None (or left out) compiles none of this: the kernel is the one without tallies, bit for bit.
"""

import math

import numba as nb
import numpy as np
from numba import types
from numba.extending import overload

from ..units import MASS, SHEAR
from .images import nearest_image
from .restitution import coefficient

# resolve_collisions is a cached serial kernel that calls a parallel one (_find_pairs); loaded
# from the cache it does not start numba's threading layer, and the first parallel region then
# crashes the process (numba issue #8578, open at numba 0.68; seen here as intermittent
# segfaults of the first collision test). Starting the layer when this module is imported is
# the workaround the issue suggests; the call is private, so a numba without it only loses it.
try:
    from numba.np.ufunc.parallel import _launch_threads

    _launch_threads()
except (ImportError, AttributeError):  # pragma: no cover - depends on numba's internals
    pass

# positions in the tally array (the module docstring defines each sum)
TALLY_EPS = 0
TALLY_FLUX_XX = 1
TALLY_FLUX_XY = 2
TALLY_FLUX_YY = 3
TALLY_DISSIPATED = 4
TALLY_OVERLAP_WORK = 5
N_TALLY = 6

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


def masses(mass, i, j):
    """(m_i, m_j): units.MASS each for mass None (equal spheres), else mass[i], mass[j]."""


@overload(masses, inline="always")
def _masses(mass, i, j):
    if isinstance(mass, types.NoneType):
        return lambda mass, i, j: (MASS, MASS)
    return lambda mass, i, j: (mass[i], mass[j])


# --- the tallies: each a no-op when the entry point was given no tally array ----------------


def _no_tally(tally):
    return isinstance(tally, types.NoneType) or (isinstance(tally, types.Omitted)
                                                 and tally.value is None)


def open_tally(tally):
    """This call's sums (N_TALLY zeros), None without a tally; ValueError for a tally whose
    length is neither N_TALLY nor 1."""


@overload(open_tally, inline="always")
def _open_tally(tally):
    if _no_tally(tally):
        return lambda tally: None

    def impl(tally):
        if tally.shape[0] != N_TALLY and tally.shape[0] != 1:
            raise ValueError("tally must have N_TALLY entries (or 1: the sum of the epsilons)")
        return np.zeros(N_TALLY)

    return impl


def close_tally(tally, acc):
    """Add this call's sums to the caller's tally (its first entry only if it has one)."""


@overload(close_tally, inline="always")
def _close_tally(tally, acc):
    if _no_tally(tally):
        return lambda tally, acc: None

    def impl(tally, acc):
        for k in range(tally.shape[0]):
            tally[k] += acc[k]

    return impl


@nb.njit(inline="always")
def _shift_work(m, ddx, ddz, vy, x, z):
    """The change of m |u|^2 / 2 + m z^2 / 2 when a particle at (x, z) with velocity y
    component vy moves by (ddx, ddz) at fixed velocity (u_y = vy + SHEAR x; Omega = 1)."""
    sdx = SHEAR * ddx
    return m * (sdx * (vy + SHEAR * x) + 0.5 * sdx * sdx + z * ddz + 0.5 * ddz * ddz)


def tally_impact(acc, pos, vel, i, j, mass, share_i, share_j, sx, sy, nx, ny, nz, vn,
                 epsilon, overlap, lead_x):
    """Add one impact to the sums ``acc``, from the state before ``_bounce`` is given the same
    (n, vn, epsilon, overlap, shares): (sx, sy) the separation r_j* - r_i of the flux, lead_x
    the radial distance c_x - d_x from where the pair is to where it touched (0 for Eqs. 8-9;
    the module docstring says why the backtrack path's work needs it)."""


@overload(tally_impact, inline="always")
def _tally_impact(acc, pos, vel, i, j, mass, share_i, share_j, sx, sy, nx, ny, nz, vn,
                  epsilon, overlap, lead_x):
    if isinstance(acc, types.NoneType):
        return (lambda acc, pos, vel, i, j, mass, share_i, share_j, sx, sy, nx, ny, nz, vn,
                epsilon, overlap, lead_x: None)

    def impl(acc, pos, vel, i, j, mass, share_i, share_j, sx, sy, nx, ny, nz, vn, epsilon,
             overlap, lead_x):
        m_i, m_j = masses(mass, i, j)
        # the velocity changes and shifts exactly as _bounce will compute them
        dvi = share_i * (1.0 + epsilon) * vn
        dvj = share_j * (1.0 + epsilon) * vn
        jx = m_i * dvi * nx
        jy = m_i * dvi * ny
        acc[TALLY_EPS] += epsilon
        acc[TALLY_FLUX_XX] -= sx * jx
        acc[TALLY_FLUX_XY] -= sx * jy
        acc[TALLY_FLUX_YY] -= sy * jy
        acc[TALLY_DISSIPATED] += (1.0 - epsilon * epsilon) * 0.5 * (m_i * share_i) * vn * vn
        back_i = share_i * overlap
        back_j = share_j * overlap
        work = _shift_work(m_i, -(back_i * nx), -(back_i * nz), vel[i, 1] + dvi * ny,
                           pos[i, 0], pos[i, 2])
        work += _shift_work(m_j, back_j * nx, back_j * nz, vel[j, 1] - dvj * ny, pos[j, 0],
                            pos[j, 2])
        acc[TALLY_OVERLAP_WORK] += work + SHEAR * jy * lead_x

    return impl


def in_order(size, order):
    """``size`` as the scan reads it, by positions of the cell order: a number (the diameter or
    a reach) as it is, the (N,) radii gathered into the cell order."""


@overload(in_order, inline="always")
def _in_order(size, order):
    if isinstance(size, types.Number):
        return lambda size, order: size

    def impl(size, order):
        out = np.empty(order.shape[0])
        for s in range(order.shape[0]):
            out[s] = size[order[s]]
        return out

    return impl


@nb.njit(cache=True)
def _cell_grid(pos, lx, ly, cell_min):
    """The 2-D cells (ncx, ncy) no narrower than cell_min, and the particles in cell order:
    (ncx, ncy, start (each cell's first place in the order), order (the particles, cell by
    cell, each cell's in index order), sorted (their positions, (N, 3), in that order), cell
    (each place's cell))."""
    ncx = max(3, int(math.floor(lx / cell_min)))
    ncy = max(3, int(math.floor(ly / cell_min)))
    n = pos.shape[0]
    cell_of = np.empty(n, dtype=np.int64)
    for i in range(n):
        cx = int(math.floor((pos[i, 0] / lx + 0.5) * ncx))
        cy = int(math.floor((pos[i, 1] / ly + 0.5) * ncy))
        cx = min(max(cx, 0), ncx - 1)
        cy = min(max(cy, 0), ncy - 1)
        cell_of[i] = cx * ncy + cy
    count = np.zeros(ncx * ncy + 1, dtype=np.int64)
    for i in range(n):
        count[cell_of[i] + 1] += 1
    for c in range(ncx * ncy):
        count[c + 1] += count[c]
    start = count.copy()
    order = np.empty(n, dtype=np.int64)
    fill = count[:-1].copy()
    for i in range(n):
        order[fill[cell_of[i]]] = i
        fill[cell_of[i]] += 1
    sorted_pos = np.empty((n, 3))
    cell = np.empty(n, dtype=np.int64)
    for s in range(n):
        i = order[s]
        sorted_pos[s, 0] = pos[i, 0]
        sorted_pos[s, 1] = pos[i, 1]
        sorted_pos[s, 2] = pos[i, 2]
        cell[s] = cell_of[i]
    return ncx, ncy, start, order, sorted_pos, cell


# find_pairs splits the cell order into this many consecutive ranges, scanned in parallel and
# concatenated in order, then sorted by i (stable): the result is the serial scan's, pair for
# pair, whatever the thread count. 64 ranges keep 2-16 threads busy; each range's buffer holds
# PAIRS_PER_PARTICLE pairs a particle (an overlapping pair within one diameter: a few at most),
# doubled on overflow.
FIND_CHUNKS = 64
PAIRS_PER_PARTICLE = 16


@nb.njit(inline="always")
def column_cell(cx, ddx, yi, ncx, ncy, ly, offset):
    """For a point at y = yi in cell column cx of _cell_grid's cells: (c0, cy), c0 the first
    cell of the neighbouring column cx + ddx (wrapped) and cy the point's y cell there. Across
    x = -lx/2 that column holds images shifted by +offset in y (-offset across +lx/2), so the
    point is looked up at yi -+ offset."""
    qx = cx + ddx
    yq = yi
    if qx < 0:
        qx += ncx
        yq -= offset
    elif qx >= ncx:
        qx -= ncx
        yq += offset
    yq -= ly * math.floor((yq + 0.5 * ly) / ly)
    cy = min(max(int(math.floor((yq / ly + 0.5) * ncy)), 0), ncy - 1)
    return qx * ncy, cy


@nb.njit(inline="always")
def cell_run(c0, cy, ddy, ncy, start):
    """The places (s0, s1) of the cell order in cell cy + ddy (wrapped in y) of the column
    whose first cell is c0. A column's three cells around an inner cy are consecutive in the
    cell order, so they come as one run at ddy = -1 and empty runs at 0 and 1 (the same
    candidates in the same order: 1.8x faster at N 1600-5052 than cell by cell,
    docs/performance/profile_run.md)."""
    if 1 <= cy <= ncy - 2:
        if ddy != -1:
            return 0, 0
        return start[c0 + cy - 1], start[c0 + cy + 2]
    qy = cy + ddy
    if qy < 0:
        qy += ncy
    elif qy >= ncy:
        qy -= ncy
    return start[c0 + qy], start[c0 + qy + 1]


@nb.njit(inline="always")
def _scan_particle(q, pos, box, size, ncx, ncy, cell, start, order, pairs, dist, m, cap):
    """Append the pairs (i, j > i) closer than their contact distance (``contact(size, i, j)``)
    to pairs/dist from row m, i the particle at place q of the cell order; rows at or past cap
    are counted but not written. Returns the new m. pos, size and cell are by place in the cell
    order (_cell_grid's sorted positions, ``in_order``), the pairs by particle index;
    box = (lx, ly, 1 / lx, 1 / ly, offset).

    The cells are visited column by column (column_cell), bottom to top (cell_run). The
    candidates are read from the sorted copy, a run of consecutive rows, not gathered from the
    particles' rows: at N 1e6 the gather was a cache miss a candidate, 0.7 s a search
    (docs/performance/tree_accuracy.md, "The collision search at N 1e6")."""
    lx, ly, inv_lx, inv_ly, offset = box
    i = order[q]
    cx = cell[q] // ncy
    xi, yi, zi = pos[q, 0], pos[q, 1], pos[q, 2]
    for ddx in range(-1, 2):
        c0, cy = column_cell(cx, ddx, yi, ncx, ncy, ly, offset)
        for ddy in range(-1, 2):
            s0, s1 = cell_run(c0, cy, ddy, ncy, start)
            for s in range(s0, s1):
                j = order[s]
                dx, dy, _dvy, _k = nearest_image(pos[s, 0] - xi, pos[s, 1] - yi, 0.0, lx, ly,
                                                 inv_lx, inv_ly, offset)
                dz = pos[s, 2] - zi
                r2 = dx * dx + dy * dy + dz * dz
                reach = contact(size, q, s)
                if (r2 < reach * reach) & (j > i):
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
    ncx, ncy, start, order, sorted_pos, cell = _cell_grid(pos, lx, ly, cell_min)
    sorted_size = in_order(size, order)
    box = (lx, ly, 1.0 / lx, 1.0 / ly, offset)
    n = pos.shape[0]
    n_chunks = max(1, min(FIND_CHUNKS, n))
    per = PAIRS_PER_PARTICLE
    while True:
        cap = per * ((n + n_chunks - 1) // n_chunks) + 16  # rows of one range's buffer
        pairs = np.empty((n_chunks * cap, 2), dtype=np.int64)
        dist = np.empty(n_chunks * cap, dtype=np.float64)
        counts = np.zeros(n_chunks, dtype=np.int64)
        for c in nb.prange(n_chunks):
            q0 = c * n // n_chunks
            q1 = (c + 1) * n // n_chunks
            base = c * cap
            m = 0
            for q in range(q0, q1):
                m = _scan_particle(q, sorted_pos, box, sorted_size, ncx, ncy, cell, start,
                                   order, pairs[base:], dist[base:], m, cap)
            counts[c] = m
        if counts.max() <= cap:
            break
        per *= 2
    # the ranges' pairs, in order, sorted by i by a stable counting sort: each i's pairs keep
    # the scan's order, so the result is that of a scan over i in index order
    first = np.zeros(n + 1, dtype=np.int64)
    for c in range(n_chunks):
        base = c * cap
        for m in range(counts[c]):
            first[pairs[base + m, 0] + 1] += 1
    for i in range(n):
        first[i + 1] += first[i]
    total = first[n]
    out_pairs = np.empty((total, 2), dtype=np.int64)
    out_dist = np.empty(total, dtype=np.float64)
    for c in range(n_chunks):
        base = c * cap
        for m in range(counts[c]):
            i = pairs[base + m, 0]
            k = first[i]
            first[i] = k + 1
            out_pairs[k, 0] = i
            out_pairs[k, 1] = pairs[base + m, 1]
            out_dist[k] = dist[base + m]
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
                       share_i, share_j, acc, mass):
    """Resolve a pair at the moment it touched, tau ago: the normal and the normal speed are
    those at contact, the impulse Eq. 7's, and each particle then moves on for tau with its new
    velocity (its position changes by its velocity change times tau), so the pair ends as far
    apart as a bounce at contact takes it, its centre of mass where it was (tallied into acc,
    the flux at the contact separation)."""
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
    opened = -(1.0 + epsilon) * vn * tau
    tally_impact(acc, pos, vel, i, j, mass, share_i, share_j, cx, cy, nx, ny, nz, vn, epsilon,
                 opened, cx - dx)
    _bounce(pos, vel, i, j, nx, ny, nz, vn, epsilon, opened, share_i, share_j)


@nb.njit(inline="always")
def _resolve(pos, vel, lx, ly, offset, pairs, dist, size, mass, law, sweeps, backtrack, acc):
    """Resolve the pairs found, in order: (n_collisions, max_overlap, changed, old_pos,
    old_vel) (the entry points' docstrings), each impact added to the sums acc (None: no
    tallies). ``backtrack`` > 0 (the
    step just taken) resolves a pair that touched within it at its contact time
    (``_bounce_at_contact``), and max_overlap is then the deepest overlap the resolution leaves:
    of the pairs that recede, and of those already overlapping a step ago, which Eqs. 8-9 part;
    0 keeps Eqs. 8-9 for every pair and max_overlap the deepest found."""
    n = pos.shape[0]
    max_overlap = _max_overlap(pairs, dist, size) if backtrack == 0.0 else 0.0
    slot = np.full(n, -1, dtype=np.int64)
    # each particle is remembered once: at most n, however many pairs (a step's candidate list
    # holds several a particle)
    room = min(2 * pairs.shape[0], n)
    changed = np.empty(room, dtype=np.int64)
    old_pos = np.empty((room, 3))
    old_vel = np.empty((room, 3))
    n_changed = 0
    n_coll = 0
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
                    _bounce_at_contact(pos, vel, i, j, dx, dy, dz, dvx, dvy, dvz, tau, touch,
                                       law, share_i, share_j, acc, mass)
                    n_coll += 1
                    continue
                max_overlap = max(max_overlap, 1.0 - r / touch)  # overlapping a step ago
            epsilon = coefficient(law, vn)
            tally_impact(acc, pos, vel, i, j, mass, share_i, share_j, dx, dy, nx, ny, nz, vn,
                         epsilon, touch - r, 0.0)
            _bounce(pos, vel, i, j, nx, ny, nz, vn, epsilon, touch - r, share_i, share_j)
            n_coll += 1
    return (n_coll, max_overlap, changed[:n_changed].copy(),
            old_pos[:n_changed].copy(), old_vel[:n_changed].copy())


@nb.njit(cache=True)
def resolve_collisions(pos, vel, lx, ly, offset, diameter, law, sweeps, tally=None,
                       backtrack=0.0):
    """Detect and resolve collisions of equal spheres in place; ``law`` is a restitution law
    packed for the kernel (``collision_laws.RestitutionLaw.kernel_args``).

    Returns (n_collisions, max_overlap (fraction of the diameter, over all overlapping pairs
    found, approaching or not, before any correction), changed (indices of the particles whose
    state changed, in order of first change), old_pos, old_vel (their states before)).
    ``tally``, a float64 array of N_TALLY entries if given, has this call's sums over the
    impacts added to it (TALLY_*: the epsilons, the collisional flux, the energy dissipated and
    the overlap work; the module docstring defines them; length 1: the epsilons alone).
    ``backtrack`` > 0, the step just taken,
    resolves each pair that touched within it at its contact time instead of by Eqs. 8-9
    (``_resolve``; max_overlap is then the deepest the resolution leaves).
    """
    acc = open_tally(tally)
    pairs, dist = find_pairs(pos, lx, ly, offset, diameter)
    n_coll, max_overlap, changed, old_pos, old_vel = _resolve(
        pos, vel, lx, ly, offset, pairs, dist, diameter, None, law, sweeps, backtrack, acc)
    close_tally(tally, acc)
    return n_coll, max_overlap, changed, old_pos, old_vel


@nb.njit(cache=True)
def resolve_collisions_sized(pos, vel, lx, ly, offset, radius, mass, law, sweeps,
                             tally=None, backtrack=0.0):
    """``resolve_collisions`` for spheres of radii ``radius`` (N,) and masses ``mass`` (N,): a
    pair touches at radius[i] + radius[j], the impulse and the overlap are shared by the
    partners' mass fractions, and max_overlap is a fraction of each pair's radius[i] +
    radius[j]. Returns the same tuple (and adds to ``tally`` the same way, with the masses
    ``mass``). The box must be at
    least three largest diameters on each side (ValueError otherwise)."""
    if mass.shape[0] != pos.shape[0]:
        raise ValueError("mass must have one entry per particle")
    acc = open_tally(tally)
    pairs, dist = find_pairs_sized(pos, lx, ly, offset, radius)
    n_coll, max_overlap, changed, old_pos, old_vel = _resolve(
        pos, vel, lx, ly, offset, pairs, dist, radius, mass, law, sweeps, backtrack, acc)
    close_tally(tally, acc)
    return n_coll, max_overlap, changed, old_pos, old_vel


# --- a step's candidate pairs (integrators that check collisions several times a step) -------


@nb.njit(cache=True)
def largest_drift(pos, pos0, tau):
    """The largest move of a particle from pos0 in the time tau since, less the shear flow's
    at its start (y by -SHEAR x0 tau): max |pos - pos0 + (0, SHEAR x0 tau, 0)|. Positions are
    not wrapped in between."""
    worst = 0.0
    for i in range(pos.shape[0]):
        dx = pos[i, 0] - pos0[i, 0]
        dy = pos[i, 1] - pos0[i, 1] + SHEAR * pos0[i, 0] * tau
        dz = pos[i, 2] - pos0[i, 2]
        d = dx * dx + dy * dy + dz * dz
        if d > worst:
            worst = d
    return math.sqrt(worst)


@nb.njit(inline="always")
def _pair_distances(pos, lx, ly, offset, pairs):
    dist = np.empty(pairs.shape[0])
    for p in range(pairs.shape[0]):
        i = pairs[p, 0]
        j = pairs[p, 1]
        dx, dy, _dvy, _k = nearest_image(pos[j, 0] - pos[i, 0], pos[j, 1] - pos[i, 1], 0.0,
                                         lx, ly, 1.0 / lx, 1.0 / ly, offset)
        dz = pos[j, 2] - pos[i, 2]
        dist[p] = math.sqrt(dx * dx + dy * dy + dz * dz)
    return dist


@nb.njit(cache=True)
def resolve_listed(pos, vel, lx, ly, offset, pairs, size, mass, law, sweeps, tally=None,
                   backtrack=0.0):
    """``resolve_collisions`` over the candidate pairs ``pairs`` (find_pairs' output at a
    larger reach) instead of a new search: those that overlap now are resolved, in the list's
    order, the same way (``size``: the diameter or the (N,) radii; ``mass``: None or the (N,)
    masses). Returns the same tuple; max_overlap is over the candidates overlapping now."""
    acc = open_tally(tally)
    dist = _pair_distances(pos, lx, ly, offset, pairs)
    n_coll, max_overlap, changed, old_pos, old_vel = _resolve(
        pos, vel, lx, ly, offset, pairs, dist, size, mass, law, sweeps, backtrack, acc)
    close_tally(tally, acc)
    return n_coll, max_overlap, changed, old_pos, old_vel
