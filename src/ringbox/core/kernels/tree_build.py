"""The Barnes-Hut tree of a state (``build_tree``): Morton keys, topology, moments, split data.

A quadtree in (x, y) over the box, z entering each node through its mean and extent; the
algorithm is described in kernels/tree.py, the walk is in kernels/tree_walk.py. Built from 2-D
Morton keys (21 bits per axis; keys and the gather in parallel, a stable numpy sort), the nodes
breadth-first by binary searches on the sorted keys (serial: cheap), the leaves' moments in
parallel and the internal nodes' from their children's, the split data (the particles of the top
levels' nodes sorted by x and by y, with running sums) from one stable sort per axis, each
level a stable partition of its parents' orders, in parallel over nodes; the nodes'
quadrupoles (``node_quadrupoles``) only for a walk that takes them.

Masses (``masses``, optional): a node's _CNT is then its mass (the sum of its particles'
masses) instead of its count, its centre and velocity the mass-weighted means, and the split
data's running sums are of m x, m y, ..., m vz with a seventh column, m; the tree's weights
``ws`` (the masses in the tree's order, or None) go with it to the walk. Without masses every
weight helper (kernels/gravity.py, ``_w_at``) is the identity: the code of the equal-mass tree.

Node arrays: node_i (n_nodes, _NI) int64 with columns _START, _END (particle range [start, end)
in the Morton order), _CHILD (first child, -1: leaf), _NCHILD, _LEVEL; node_f (n_nodes, _NF)
with columns _CNT (count, or mass), _CX.._CZ (centre of mass), _VX.._VZ (mean velocity),
_X0.._Z1 (tight box), _RC2 (squared opening radius).
"""

import math

import numba as nb
import numpy as np
from numba.extending import overload

from .gravity import _uniform, _w_at, _w_mul, _w_val

TREE_THETA = 0.5  # default opening angle: config.DEFAULT_TREE_THETA (tests/test_tree.py checks)
TREE_LEAF_SIZE = 32  # most particles in a leaf (docs/performance/tree_accuracy.md)

_BITS = 21  # Morton key bits per axis: 42-bit keys, cells down to box / 2^21

# node_f columns
_CNT, _CX, _CY, _CZ, _VX, _VY, _VZ, _X0, _X1, _Y0, _Y1, _Z0, _Z1, _RC2 = range(14)
_NF = 14
# node_i columns: particle range [start, end), first child (-1: leaf), children, level
_START, _END, _CHILD, _NCHILD, _LEVEL = range(5)
_NI = 5
# split data running sums: x, y, z, and vx, vy, vz for a walk with the jerk (times m with
# masses, whose running sum of m is then the last column)
_PRE_POS = 3
_PRE = 6


def _pre_mass(pre, axis, lev, q, run, wp):
    """With masses, add wp to the running mass (the last column of run) and store it; else
    nothing."""


@overload(_pre_mass, inline="always")
def _ov_pre_mass(pre, axis, lev, q, run, wp):
    if _uniform(wp):
        return lambda pre, axis, lev, q, run, wp: None

    def impl(pre, axis, lev, q, run, wp):
        last = run.shape[0] - 1
        run[last] += wp
        pre[axis, lev, q, last] = run[last]

    return impl


class TreeWork:
    """The large arrays of a build kept for the next one (``build_tree``'s ``work``): a solver
    that builds a tree every step of the same N reuses them instead of asking the system for
    fresh pages each time (at N 1e6 the split data is 400-640 MB: the build 0.51 s with the
    arrays kept against 0.61 s; docs/performance/tree_accuracy.md, "Position sums and reused
    arrays"). A tree built
    with a work is valid until the next build with it."""

    def __init__(self):
        self._arrays = {}

    def array(self, name: str, shape: tuple, dtype=np.float64) -> np.ndarray:
        """An uninitialised array of this shape and dtype, the one kept under ``name`` when
        it matches."""
        a = self._arrays.pop(name, None)
        if a is None or a.shape != shape or a.dtype != np.dtype(dtype):
            a = None  # the old one goes before the new one is made
            a = np.empty(shape, dtype)
        self._arrays[name] = a
        return a


def _array(work, name, shape, dtype=np.float64):
    return np.empty(shape, dtype) if work is None else work.array(name, shape, dtype)


@nb.njit(inline="always")
def _spread2(v):
    """The bits of v (< 2^21) moved to the even bit positions (2-D interleave)."""
    v &= 0x1FFFFF
    v = (v | (v << 16)) & 0x0000FFFF0000FFFF
    v = (v | (v << 8)) & 0x00FF00FF00FF00FF
    v = (v | (v << 4)) & 0x0F0F0F0F0F0F0F0F
    v = (v | (v << 2)) & 0x3333333333333333
    v = (v | (v << 1)) & 0x5555555555555555
    return v


@nb.njit(parallel=True, cache=True)
def _morton_keys(pos, lx, ly):
    n = pos.shape[0]
    keys = np.empty(n, dtype=np.int64)
    scale = float(1 << _BITS)
    top = (1 << _BITS) - 1
    for i in nb.prange(n):
        ix = int(math.floor((pos[i, 0] / lx + 0.5) * scale))
        iy = int(math.floor((pos[i, 1] / ly + 0.5) * scale))
        ix = min(max(ix, 0), top)  # a predicted state may stick out of the box a little
        iy = min(max(iy, 0), top)
        keys[i] = (_spread2(ix) << 1) | _spread2(iy)
    return keys


@nb.njit(parallel=True, cache=True)
def _gather(pos, vel, order, s):
    """s[:, p] = (pos, vel)[order[p]]: the states in the tree's order, (6, N)."""
    n = order.shape[0]
    for p in nb.prange(n):
        i = order[p]
        for d in range(3):
            s[d, p] = pos[i, d]
            s[3 + d, p] = vel[i, d]


@nb.njit(cache=True)
def _lower_bound(keys, a, b, value):
    """First index in [a, b) with keys[index] >= value (keys sorted)."""
    while a < b:
        mid = (a + b) >> 1
        if keys[mid] < value:
            a = mid + 1
        else:
            b = mid
    return a


@nb.njit(cache=True)
def _topology(keys, leaf_size):
    """Nodes in breadth-first order (each level contiguous, a node's children contiguous);
    returns node_i (n_nodes, _NI) and the first node of each level (levels + 1,).

    Serial: it costs O(nodes) binary searches (under 1% of a walk, measured), and a parallel
    region per level costs more than that on a loaded machine (each waits for a descheduled
    thread)."""
    n = keys.shape[0]
    cap = max(64, 2 * (n // max(leaf_size, 1)) + 64)
    node_i = np.empty((cap, _NI), dtype=np.int64)
    node_i[0, _START], node_i[0, _END], node_i[0, _CHILD] = 0, n, -1
    node_i[0, _NCHILD], node_i[0, _LEVEL] = 0, 0
    level_start = [0, 1]
    bounds = np.empty(5, dtype=np.int64)
    top = 1
    level = 0
    while level < _BITS:
        shift = 2 * (_BITS - 1 - level)
        for nd in range(level_start[-2], level_start[-1]):
            s, e = node_i[nd, _START], node_i[nd, _END]
            if e - s <= leaf_size:
                continue
            prefix = keys[s] >> (shift + 2)
            bounds[0], bounds[4] = s, e
            for c in range(1, 4):
                bounds[c] = _lower_bound(keys, s, e, ((prefix << 2) | c) << shift)
            if top + 4 > node_i.shape[0]:
                grown = np.empty((2 * node_i.shape[0], _NI), dtype=np.int64)
                grown[:top] = node_i[:top]
                node_i = grown
            node_i[nd, _CHILD] = top
            for c in range(4):
                if bounds[c + 1] > bounds[c]:
                    node_i[top, _START] = bounds[c]
                    node_i[top, _END] = bounds[c + 1]
                    node_i[top, _CHILD] = -1
                    node_i[top, _NCHILD] = 0
                    node_i[top, _LEVEL] = level + 1
                    top += 1
            node_i[nd, _NCHILD] = top - node_i[nd, _CHILD]
        if top == level_start[-1]:
            break
        level_start.append(top)
        level += 1
    return node_i[:top].copy(), np.array(level_start, dtype=np.int64)


def _clamp_centre(node_f, nd, ws):
    """With masses, the centre of mass clamped into the node's tight box (where it lies but
    for rounding); else nothing. A weighted mean m x / m can miss x by an ulp, and a node of
    one particle would then be a monopole a distance 1e-16 from that particle itself, since
    its opening radius (size 0, plus that ulp) no longer holds it back: the clamp keeps such
    a centre on the particle. Equal masses need none: x / 1 is x."""


@overload(_clamp_centre, inline="always")
def _ov_clamp_centre(node_f, nd, ws):
    if _uniform(ws):
        return lambda node_f, nd, ws: None

    def impl(node_f, nd, ws):
        for d in range(3):
            node_f[nd, _CX + d] = min(max(node_f[nd, _CX + d], node_f[nd, _X0 + 2 * d]),
                                      node_f[nd, _X1 + 2 * d])

    return impl


@nb.njit(inline="always")
def _finish(node_f, nd, theta, ws):
    """Means from sums, and the squared opening radius (s / theta + delta)^2."""
    inv = 1.0 / node_f[nd, _CNT]
    for d in range(6):
        node_f[nd, _CX + d] *= inv
    _clamp_centre(node_f, nd, ws)
    size = max(node_f[nd, _X1] - node_f[nd, _X0], node_f[nd, _Y1] - node_f[nd, _Y0],
               node_f[nd, _Z1] - node_f[nd, _Z0])
    delta = math.sqrt((node_f[nd, _CX] - 0.5 * (node_f[nd, _X0] + node_f[nd, _X1])) ** 2
                      + (node_f[nd, _CY] - 0.5 * (node_f[nd, _Y0] + node_f[nd, _Y1])) ** 2
                      + (node_f[nd, _CZ] - 0.5 * (node_f[nd, _Z0] + node_f[nd, _Z1])) ** 2)
    rc = size / theta + delta if theta > 0.0 else np.inf
    node_f[nd, _RC2] = rc * rc


@nb.njit(inline="always")
def _empty_moments(node_f, nd):
    for f in range(_NF):
        node_f[nd, f] = 0.0
    node_f[nd, _X0] = node_f[nd, _Y0] = node_f[nd, _Z0] = np.inf
    node_f[nd, _X1] = node_f[nd, _Y1] = node_f[nd, _Z1] = -np.inf


@nb.njit(parallel=True, fastmath=True, cache=True)
def _moments(s, node_i, theta, ws):
    """node_f: count (or mass), centre of mass, mean velocity (mass-weighted with weights ws,
    the masses in the tree's order; None: equal), tight box, squared opening radius.
    Leaves (all the particle work) in one parallel region; then the internal nodes, children
    before parents (breadth-first order reversed), from their children's moments."""
    n_nodes = node_i.shape[0]
    node_f = np.empty((n_nodes, _NF))
    for nd in nb.prange(n_nodes):
        if node_i[nd, _CHILD] >= 0:
            continue
        _empty_moments(node_f, nd)
        for p in range(node_i[nd, _START], node_i[nd, _END]):
            wp = _w_at(ws, p)
            node_f[nd, _CNT] += _w_val(wp)
            for d in range(6):
                node_f[nd, _CX + d] += _w_mul(wp, s[d, p])
            for d in range(3):
                node_f[nd, _X0 + 2 * d] = min(node_f[nd, _X0 + 2 * d], s[d, p])
                node_f[nd, _X1 + 2 * d] = max(node_f[nd, _X1 + 2 * d], s[d, p])
        _finish(node_f, nd, theta, ws)
    for nd in range(n_nodes - 1, -1, -1):
        c0 = node_i[nd, _CHILD]
        if c0 < 0:
            continue
        _empty_moments(node_f, nd)
        for c in range(c0, c0 + node_i[nd, _NCHILD]):
            w = node_f[c, _CNT]
            node_f[nd, _CNT] += w
            for d in range(6):
                node_f[nd, _CX + d] += w * node_f[c, _CX + d]
            for d in range(3):
                node_f[nd, _X0 + 2 * d] = min(node_f[nd, _X0 + 2 * d], node_f[c, _X0 + 2 * d])
                node_f[nd, _X1 + 2 * d] = max(node_f[nd, _X1 + 2 * d], node_f[c, _X1 + 2 * d])
        _finish(node_f, nd, theta, ws)
    return node_f


# node quadrupole columns (node_quadrupoles): xx, xy, xz, yy, yz, zz of the traceless tensor
_NQ = 6


@nb.njit(inline="always")
def _add_quadrupole(q, nd, w, dx, dy, dz):
    """q[nd] += w (3 d d - |d|^2 I) for d = (dx, dy, dz): a point mass w at d from the centre."""
    d2 = dx * dx + dy * dy + dz * dz
    q[nd, 0] += w * (3.0 * dx * dx - d2)
    q[nd, 1] += w * (3.0 * dx * dy)
    q[nd, 2] += w * (3.0 * dx * dz)
    q[nd, 3] += w * (3.0 * dy * dy - d2)
    q[nd, 4] += w * (3.0 * dy * dz)
    q[nd, 5] += w * (3.0 * dz * dz - d2)


@nb.njit(parallel=True, cache=True)
def node_quadrupoles(s, node_i, node_f, ws):
    """Each node's traceless quadrupole about its centre of mass, (n_nodes, _NQ):
    Q_ab = sum_p w_p (3 d_a d_b - |d|^2 delta_ab), d = r_p - the centre, w_p 1 or the masses ws
    (the tree's order). Leaves from their particles in parallel; internal nodes, children
    before parents, from their children's by the parallel-axis rule Q = sum_c [Q_c + w_c (3 D D
    - |D|^2 I)], D = the child's centre - the node's: exact, so every node's Q is its
    particles' (tests/test_tree_quadrupole.py). Only the acceleration walk takes it
    (kernels/tree.py, multipole "quadrupole")."""
    n_nodes = node_i.shape[0]
    q = np.zeros((n_nodes, _NQ))
    for nd in nb.prange(n_nodes):
        if node_i[nd, _CHILD] >= 0:
            continue
        cx, cy, cz = node_f[nd, _CX], node_f[nd, _CY], node_f[nd, _CZ]
        for p in range(node_i[nd, _START], node_i[nd, _END]):
            _add_quadrupole(q, nd, _w_val(_w_at(ws, p)), s[0, p] - cx, s[1, p] - cy,
                            s[2, p] - cz)
    for nd in range(n_nodes - 1, -1, -1):
        c0 = node_i[nd, _CHILD]
        if c0 < 0:
            continue
        for c in range(c0, c0 + node_i[nd, _NCHILD]):
            for k in range(_NQ):
                q[nd, k] += q[c, k]
            _add_quadrupole(q, nd, node_f[c, _CNT], node_f[c, _CX] - node_f[nd, _CX],
                            node_f[c, _CY] - node_f[nd, _CY], node_f[c, _CZ] - node_f[nd, _CZ])
    return q


def split_levels(theta):
    """Levels 1..L whose nodes can be cut by a window edge: a node straddling an edge is
    about half a box side from the group, so it is taken (cut) once its size is below about
    theta / 2 of the box, from level log2(2 / theta) on; three levels more cover clumped
    (smaller) nodes, off-centre parts and the nodes beside a window's corners (which straddle
    one edge and are opened to leaves for the masked list when their level has no split
    data: 977 masked terms a particle at N 1e6 with two levels more). Finer straddling nodes
    are opened as usual. Three levels more than that log (5 at theta 0.5) against two: the
    walk 7-13% faster at N 42780-1e6, the same errors, 128 bytes a particle more
    (docs/performance/tree_accuracy.md, "Split levels")."""
    if theta <= 0.0:
        return 0
    return max(1, math.ceil(math.log2(2.0 / theta)) + 3)


@nb.njit(parallel=True, cache=True)
def _split_data(s, node_i, ws, perm, coord, pre, rows, root):
    """Fill the split data of the nodes of levels 1..L (L = perm.shape[1]): their particles
    sorted by x (axis 0) and by y (axis 1), perm[axis, level - 1, q] (indices into s), that
    coordinate in that order, coord[axis, level - 1, q] (contiguous, for the binary searches),
    and the running sums along each order within each node, pre[axis, level - 1, q, :]
    (inclusive), of x, y, z and, when pre has the columns for them, vx, vy, vz; with weights
    ws (masses in the tree's order), of m x, ... and, in the last column, of m. rows (N, the
    sums' values) and root (2, N) are scratch.

    The orders come from one stable sort of all particles per axis, then level by level a
    stable partition of each parent's order into its children (their particle ranges are
    contiguous and partition the parent's): O(N) a level instead of a sort of every node
    (0.92-0.99 s of a 1.30 s build at N 1e6 before; docs/performance/tree_accuracy.md). Ties
    in a coordinate keep the tree's order at every level."""
    n_levels = perm.shape[1]
    if n_levels == 0:
        return
    nv = rows.shape[1]  # the summed values: positions, and velocities with the jerk
    for axis in nb.prange(2):
        root[axis] = np.argsort(s[axis], kind="mergesort")
    for p in nb.prange(s.shape[1]):  # each particle's values in one cache line for the sums
        for d in range(nv):
            rows[p, d] = s[d, p]
    for lev in range(1, n_levels + 1):
        parents = np.nonzero((node_i[:, _LEVEL] == lev - 1) & (node_i[:, _CHILD] >= 0))[0]
        for t in nb.prange(2 * parents.shape[0]):
            axis = t % 2
            nd = parents[t // 2]
            a, b = node_i[nd, _START], node_i[nd, _END]
            c0, nc = node_i[nd, _CHILD], node_i[nd, _NCHILD]
            cursor = np.empty(nc, dtype=np.int64)
            for c in range(nc):
                cursor[c] = node_i[c0 + c, _START]
            for q in range(a, b):
                p = root[axis, q] if lev == 1 else perm[axis, lev - 2, q]
                c = 0
                while p >= node_i[c0 + c, _END]:
                    c += 1
                perm[axis, lev - 1, cursor[c]] = p
                cursor[c] += 1
        nodes = np.nonzero(node_i[:, _LEVEL] == lev)[0]
        for t in nb.prange(2 * nodes.shape[0]):
            axis = t % 2
            nd = nodes[t // 2]
            run = np.zeros(pre.shape[3])
            for q in range(node_i[nd, _START], node_i[nd, _END]):
                p = perm[axis, lev - 1, q]
                coord[axis, lev - 1, q] = rows[p, axis]
                wp = _w_at(ws, p)
                for d in range(nv):
                    run[d] += _w_mul(wp, rows[p, d])
                    pre[axis, lev - 1, q, d] = run[d]
                _pre_mass(pre, axis, lev - 1, q, run, wp)


def build_tree(pos, vel, lx, ly, theta=TREE_THETA, leaf_size=TREE_LEAF_SIZE, masses=None,
               velocities=True, work=None):
    """The tree of a state: (order, sorted (6, N) states, node_i, node_f, split data, ws);
    ws: the masses (float64) in the tree's order, None without masses (equal masses).
    velocities False leaves the velocities out of the split data's sums (the walks without
    the jerk read none: 240 MB less at N 1e6); work: a TreeWork whose arrays the tree may
    use (None: fresh ones)."""
    n = pos.shape[0]
    keys = _morton_keys(pos, lx, ly)
    order = np.argsort(keys, kind="mergesort")  # stable: ties keep the particles' order
    s = _array(work, "s", (6, n))
    _gather(pos, vel, order, s)
    ws = None if masses is None else np.ascontiguousarray(masses, dtype=np.float64)[order]
    node_i, level_start = _topology(keys[order], leaf_size)
    node_f = _moments(s, node_i, theta, ws)
    n_split = min(split_levels(theta), len(level_start) - 2)
    nv = _PRE if velocities else _PRE_POS
    split = (_array(work, "perm", (2, n_split, n), np.int64),
             _array(work, "coord", (2, n_split, n)),
             _array(work, "pre", (2, n_split, n, nv + (masses is not None))))
    _split_data(s, node_i, ws, *split, _array(work, "rows", (n, nv)),
                _array(work, "root", (2, n), np.int64))
    return order, s, node_i, node_f, split, ws
