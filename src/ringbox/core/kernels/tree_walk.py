"""The walk of the Barnes-Hut tree (``_walk``, entered through ``walk``, which loads the group
walk's compiled code first so that a cached walk rounds as a fresh one): each group, a leaf of
the tree, walks it once per image shift and then sums its lists for every member (the
algorithm: kernels/tree.py).

The tree is ``tree_build.build_tree``'s tuple (order, s, node_i, node_f, split), the box the
scalars (lx, ly, offset). Per group (``_walk_group``): at every image shift each node is
skipped, taken whole as a monopole (``_whole``: the opening test), its particles put on the
interaction list (``_put_leaf``) or on the masked list (``_put_masked``), cut by a window edge
(``_edge_cut``, ``_put_edge``) or opened. The members then sum the lists and their shares of
the cut nodes (``_member_sums``: ``_sum_list``, ``_sum_masked``, ``_edge_sums``).

Masses: the tree's weights ws (``build_tree``'s last element: the masses in the tree's order,
or None) weight every term: a node's monopole has its mass (node_f's _CNT), a particle on the
interaction list its own mass, one on the masked list its mass in a ninth row, a cut node's
part the mass from the running sums; tree_stats then counts the mass seen instead of the
particles. Without masses the weight helpers are the identity (kernels/gravity.py).

Stress (``st``, optional, the last argument of _walk): None, or an (N, 3) array whose row i
receives S_i = sum over everything member i's field counted (list entries at their image, the
masked entries it counts, its parts of the cut nodes and their one-by-one particles) of
w_e (d d / |d|^3)_(xx, xy, yy), d = entry - member, w_e the entry's count or mass
(kernels/stress.py: W = -(1/2) G sum_i m_i S_i, each pair being seen from both sides). The
helpers the walk calls for it (the column count _count(st, ...), _edge_stress,
_member_stress) are resolved by st's type, as the weights are: for None they are nothing (a
constant, a no-op), so the None specialisation compiles to the walk without stress (the same
machine code for _walk_group, checked; docs/validation/gravity_stress.md); the field's sums are
never touched, only extra sums beside them.

Fields left out (None): the acceleration's and the jerk's sums are only stored or added
through _store3 and _add3, which for a None field are nothing, so the compiler drops that
field's terms and the loads they need. SEI's kick walks with the jerk None
(kernels/tree.py, ``gravity_tree_acc``), the stress walk with both None (``stress_tree``); the
walk with both compiles to the code it was.

Float32 lists (f32 not None: tree32's kick, ``gravity_tree_acc32``, jerk None): each group's
interaction list is copied once to float32 relative to its first member (_lists32) and each
member sums it in float32 (_sum_list32); the masked list and the edge cuts stay float64.

Quadrupoles (qd not None: node_quadrupoles' moments, jerk None): a node taken whole goes on a
quadrupole list of its own instead of the interaction list (_put_whole), and each member sums
its monopole and quadrupole terms there (_sum_quad, float64 also with f32 lists); the
particles, the masked list and the edge cuts are as without (the cut nodes' parts stay
monopoles: their opening test is the stricter one of _edge_cut).

That case analysis stays inline in _walk_group's loop: a helper returning a case code for the
loop to dispatch on made the walk 10% slower (measured at N 20000), the branches no longer
falling through as they do here.
"""

import numba as nb
import numpy as np
from numba.extending import overload

try:  # the dispatcher's own key of argument types (cheap); else typeof, the same key
    from numba._dispatcher import compute_fingerprint as _types_key
except ImportError:  # pragma: no cover - depends on numba's internals
    def _types_key(args):
        return tuple(nb.typeof(a) for a in args)

from .gravity import _F32, _count, _pair_acc_term32, _pair_term, _uniform, _w_at, _w_mul, _w_val
from .images import SHEAR, nearest_image
from .stress import _stress_term
from .tree_build import (
    _BITS,
    _CHILD,
    _CNT,
    _CX,
    _CY,
    _CZ,
    _END,
    _LEVEL,
    _NCHILD,
    _RC2,
    _START,
    _VX,
    _VY,
    _VZ,
    _X0,
    _X1,
    _Y0,
    _Y1,
    _Z0,
    _Z1,
    _lower_bound,
)

EDGE_MARGIN = 1e-9  # whole-node window tests keep this fraction of lx + ly from the edges

_LIST0 = 1024  # initial interaction and masked list lengths per task (they grow)
# groups per task of the walk: n_groups // GROUPS_PER_BLOCK_DIV, between 1 and
# GROUPS_PER_BLOCK (docs/performance/tree_accuracy.md, "Blocks of groups")
GROUPS_PER_BLOCK = 16
GROUPS_PER_BLOCK_DIV = 512
_EDGE0 = 128  # initial edge list length per task (it grows)
_STACK = 4 * (_BITS + 2)  # depth-first stack: at most 3 siblings wait per level
_MASKED = 8  # masked list rows: x, y, z, vx, vy, vz, image k, m (and the mass, with masses)
_MASKED_M = 8  # the masked list's mass row, with masses
_EDGE_COLS = 9  # _edge_sums' columns: six sums, mass taken, tested one by one, nodes taken
_EDGE_ST = 9  # with stress, its three sums (xx, xy, yy) in columns 9..11
_QUAD = 9  # quadrupole list rows: centre x, y, z, mass, Q xx, xy, xz, yy, yz


def _add3(out, r, c, a, b, d, target):
    """out[r, c:c + 3] += (a, b, d): a field's part of an edge sum (the acceleration's columns
    0..2, the jerk's 3..5), nothing when that field (target) is None."""


@overload(_add3, inline="always")
def _ov_add3(out, r, c, a, b, d, target):
    if _uniform(target):
        return lambda out, r, c, a, b, d, target: None

    def add(out, r, c, a, b, d, target):
        out[r, c] += a
        out[r, c + 1] += b
        out[r, c + 2] += d

    return add


def _store3(field, i, gm, a, b, d):
    """field[i] = gm (a, b, d), nothing when field is None (a walk without it)."""


@overload(_store3, inline="always")
def _ov_store3(field, i, gm, a, b, d):
    if _uniform(field):
        return lambda field, i, gm, a, b, d: None

    def store(field, i, gm, a, b, d):
        field[i, 0] = gm * a
        field[i, 1] = gm * b
        field[i, 2] = gm * d

    return store


@nb.njit(fastmath=True, cache=True, boundscheck=False)
def _sum_list32(xi, yi, zi, l32, n):
    """The acceleration part of _sum_list in float32: l32 the list's positions relative to the
    group's first member and its weights (rows x, y, z, w), (xi, yi, zi) the member relative
    to the same point. A function of its own (called once a member): the loop vectorises at
    twice the float64 width."""
    ax = ay = az = _F32(0.0)
    for j in range(n):
        px, py, pz = _pair_acc_term32(l32[0, j] - xi, l32[1, j] - yi, l32[2, j] - zi)
        w = l32[3, j]
        ax += w * px
        ay += w * py
        az += w * pz
    return ax, ay, az


def _quad_buf(qd):
    """A task's quadrupole list (_QUAD rows, _LIST0 long; it grows), or a placeholder of
    one column when the walk has no quadrupoles (qd None)."""


@overload(_quad_buf, inline="always")
def _ov_quad_buf(qd):
    if _uniform(qd):
        return lambda qd: np.empty((_QUAD, 1))
    return lambda qd: np.empty((_QUAD, _LIST0))


def _put_whole(lst, n_list, qls, n_q, node_f, nd, sx, sy, svy, qd):
    """Node nd taken whole at shift (sx, sy, svy): without quadrupoles (qd None) a monopole
    entry on the interaction list, as a particle is; with them (qd: node_quadrupoles), an
    entry on the quadrupole list (centre, mass, Q's xx, xy, xz, yy, yz: a shift moves the
    centre, not Q). Returns (lst, n_list, qls, n_q)."""


@overload(_put_whole, inline="always")
def _ov_put_whole(lst, n_list, qls, n_q, node_f, nd, sx, sy, svy, qd):
    if _uniform(qd):
        def mono(lst, n_list, qls, n_q, node_f, nd, sx, sy, svy, qd):
            lst = _put(lst, n_list, node_f[nd, _CX] + sx, node_f[nd, _CY] + sy,
                       node_f[nd, _CZ], node_f[nd, _VX], node_f[nd, _VY] + svy,
                       node_f[nd, _VZ], node_f[nd, _CNT])
            return lst, n_list + 1, qls, n_q

        return mono

    def quad(lst, n_list, qls, n_q, node_f, nd, sx, sy, svy, qd):
        qls = _grown(qls, n_q)
        qls[0, n_q] = node_f[nd, _CX] + sx
        qls[1, n_q] = node_f[nd, _CY] + sy
        qls[2, n_q] = node_f[nd, _CZ]
        qls[3, n_q] = node_f[nd, _CNT]
        for k in range(5):  # zz = -(xx + yy): traceless
            qls[4 + k, n_q] = qd[nd, k]
        return lst, n_list, qls, n_q + 1

    return quad


@nb.njit(fastmath=True, cache=True, boundscheck=False)
def _sum_quad(xi, yi, zi, qls, n):
    """The acceleration of the first n entries of a quadrupole list on a member at (xi, yi,
    zi): per node, with d its centre minus the member (G = 1),
        M d / r^3 - Q d / r^5 + (5/2) (d.Q.d) d / r^7,
    the monopole and the traceless quadrupole Q = sum m (3 x x - |x|^2 I) about the centre
    (the field of -grad of -(M / r + x.Q.x / (2 r^5)) at x = -d). A node taken whole never
    holds the member, so r > 0."""
    ax = ay = az = 0.0
    for j in range(n):
        dx = qls[0, j] - xi
        dy = qls[1, j] - yi
        dz = qls[2, j] - zi
        rinv = 1.0 / np.sqrt(dx * dx + dy * dy + dz * dz)
        rinv2 = rinv * rinv
        rinv3 = rinv * rinv2
        rinv5 = rinv3 * rinv2
        qxx, qxy, qxz, qyy, qyz = qls[4, j], qls[5, j], qls[6, j], qls[7, j], qls[8, j]
        qzz = -(qxx + qyy)
        qdx = qxx * dx + qxy * dy + qxz * dz
        qdy = qxy * dx + qyy * dy + qyz * dz
        qdz = qxz * dx + qyz * dy + qzz * dz
        f = qls[3, j] * rinv3 + 2.5 * (dx * qdx + dy * qdy + dz * qdz) * rinv5 * rinv2
        ax += f * dx - qdx * rinv5
        ay += f * dy - qdy * rinv5
        az += f * dz - qdz * rinv5
    return ax, ay, az


def _lists32(lst, n, s, p, f32):
    """With f32 not None, the interaction list's first n entries as float32 rows x, y, z
    (relative to member p's position) and weight, for _sum_list32; else None."""


@overload(_lists32, inline="always")
def _ov_lists32(lst, n, s, p, f32):
    if _uniform(f32):
        return lambda lst, n, s, p, f32: None

    def impl(lst, n, s, p, f32):
        out = np.empty((4, n), dtype=np.float32)
        cx, cy, cz = s[0, p], s[1, p], s[2, p]
        for j in range(n):
            out[0, j] = lst[0, j] - cx
            out[1, j] = lst[1, j] - cy
            out[2, j] = lst[2, j] - cz
            out[3, j] = lst[6, j]
        return out

    return impl


def _list_sums(me, lst, n, l32, s, p):
    """_sum_list's six sums on member me, or with the float32 list l32 (_lists32, relative to
    member p) its acceleration in float32 and three zeros (the jerk is not asked for then)."""


@overload(_list_sums, inline="always")
def _ov_list_sums(me, lst, n, l32, s, p):
    if _uniform(l32):
        return lambda me, lst, n, l32, s, p: _sum_list(me, lst, n)

    def impl(me, lst, n, l32, s, p):
        ax, ay, az = _sum_list32(_F32(me[0] - s[0, p]), _F32(me[1] - s[1, p]),
                                 _F32(me[2] - s[2, p]), l32, n)
        return float(ax), float(ay), float(az), 0.0, 0.0, 0.0

    return impl


def _masked_weight(lst, j, ws):
    """The mass of masked entry j (row _MASKED_M), or None without masses."""


@overload(_masked_weight, inline="always")
def _ov_masked_weight(lst, j, ws):
    if _uniform(ws):
        return lambda lst, j, ws: None
    return lambda lst, j, ws: lst[_MASKED_M, j]


def _put_masked_weight(lst, n, ws, p):
    """With masses, the mass of particle p in row _MASKED_M of entry n; else nothing."""


@overload(_put_masked_weight, inline="always")
def _ov_put_masked_weight(lst, n, ws, p):
    if _uniform(ws):
        return lambda lst, n, ws, p: None

    def impl(lst, n, ws, p):
        lst[_MASKED_M, n] = ws[p]

    return impl


def _part_weight(pre, lo, hi, a, ws):
    """(1 / w, w) of positions lo..hi-1 of a node starting at a: w their count, or their mass
    from the running sums (the last column) with masses."""


@overload(_part_weight, inline="always")
def _ov_part_weight(pre, lo, hi, a, ws):
    if _uniform(ws):
        return lambda pre, lo, hi, a, ws: (1.0 / (hi - lo), float(hi - lo))

    def impl(pre, lo, hi, a, ws):
        w = _part_sum(pre, lo, hi, a, pre.shape[1] - 1)
        return 1.0 / w, w

    return impl


def _part_vel(pre, lo, hi, a, jerk):
    """The sums of vx, vy, vz over positions lo..hi-1 of a node starting at a (the running
    sums' columns 3..5); zeros for a walk without the jerk (jerk None), whose split data has no
    velocities (build_tree's velocities)."""


@overload(_part_vel, inline="always")
def _ov_part_vel(pre, lo, hi, a, jerk):
    if _uniform(jerk):
        return lambda pre, lo, hi, a, jerk: (0.0, 0.0, 0.0)
    return lambda pre, lo, hi, a, jerk: (_part_sum(pre, lo, hi, a, 3),
                                         _part_sum(pre, lo, hi, a, 4),
                                         _part_sum(pre, lo, hi, a, 5))


def _edge_stress(out, r, dx, dy, dz, w, st):
    """With stress, w times the stress term of separation d added to out[r, 9..11]; else
    nothing."""


@overload(_edge_stress, inline="always")
def _ov_edge_stress(out, r, dx, dy, dz, w, st):
    if _uniform(st):
        return lambda out, r, dx, dy, dz, w, st: None

    def impl(out, r, dx, dy, dz, w, st):
        txx, txy, tyy = _stress_term(dx, dy, dz)
        out[r, _EDGE_ST] += w * txx
        out[r, _EDGE_ST + 1] += w * txy
        out[r, _EDGE_ST + 2] += w * tyy

    return impl


@nb.njit(inline="always", fastmath=True)
def _stress_list(me, lst, n):
    """The weighted stress terms of the first n entries of an interaction list (as _sum_list:
    already at their image) on the member me."""
    xi, yi, zi = me[0], me[1], me[2]
    sxx = sxy = syy = 0.0
    for j in range(n):
        w = lst[6, j]
        txx, txy, tyy = _stress_term(lst[0, j] - xi, lst[1, j] - yi, lst[2, j] - zi)
        sxx += w * txx
        sxy += w * txy
        syy += w * tyy
    return sxx, sxy, syy


@nb.njit(inline="always", fastmath=True)
def _stress_masked(me, lst, n, box, ws):
    """The stress terms of the masked entries the member me counts (_sum_masked's mask and
    weight)."""
    xi, yi, zi = me[0], me[1], me[2]
    lx, ly, offset = box
    inv_lx, inv_ly = 1.0 / lx, 1.0 / ly
    sxx = sxy = syy = 0.0
    for j in range(n):
        dy0 = lst[1, j] - yi
        dx, dy, _dvy, k = nearest_image(lst[0, j] - xi, dy0, 0.0, lx, ly, inv_lx, inv_ly,
                                        offset)
        m = np.rint((dy - (dy0 - k * offset)) * inv_ly)
        w = _w_mul(_masked_weight(lst, j, ws), 1.0 if (k == lst[6, j] and m == lst[7, j])
                   else 0.0)
        txx, txy, tyy = _stress_term(dx, dy, lst[2, j] - zi)
        sxx += w * txx
        sxy += w * txy
        syy += w * tyy
    return sxx, sxy, syy


def _member_stress(st, i, me, lists, box, ws, er):
    """With stress, st[i] = member me's stress sums: the interaction list, the masked entries
    it counts (lists = (lst, n_list, msk, n_msk)) and its share of the cut nodes (columns
    9..11 of its row er of _edge_sums); without (st None), nothing."""


@overload(_member_stress, inline="always")
def _ov_member_stress(st, i, me, lists, box, ws, er):
    if _uniform(st):
        return lambda st, i, me, lists, box, ws, er: None

    def impl(st, i, me, lists, box, ws, er):
        lst, n_list, msk, n_msk = lists
        sxx, sxy, syy = _stress_list(me, lst, n_list)
        txx, txy, tyy = _stress_masked(me, msk, n_msk, box, ws)
        st[i, 0] = sxx + txx + er[_EDGE_ST]
        st[i, 1] = sxy + txy + er[_EDGE_ST + 1]
        st[i, 2] = syy + tyy + er[_EDGE_ST + 2]

    return impl


@nb.njit(inline="always")
def _part_sum(pre, lo, hi, a, d):
    """Sum of quantity d over positions lo..hi-1 of a node starting at a (running sums)."""
    return pre[hi - 1, d] - (pre[lo - 1, d] if lo > a else 0.0)


@nb.njit(inline="always")
def _grown(a, used):
    """a (2-D), or a copy twice as long when its columns are all used."""
    if used < a.shape[1]:
        return a
    b = np.empty((a.shape[0], 2 * a.shape[1]), dtype=a.dtype)
    b[:, :used] = a[:, :used]
    return b


@nb.njit(inline="always", fastmath=True)
def _sum_list(me, lst, n):
    """Weighted pair terms of the first n entries of an interaction list (rows x, y, z, vx,
    vy, vz, weight, already at their image) on the member me = (x, y, z, vx, vy, vz): one
    branch-free, vectorised loop."""
    xi, yi, zi, vxi, vyi, vzi = me
    ax = ay = az = jx = jy = jz = 0.0
    for j in range(n):
        w = lst[6, j]
        px, py, pz, qx, qy, qz = _pair_term(lst[0, j] - xi, lst[1, j] - yi, lst[2, j] - zi,
                                            lst[3, j] - vxi, lst[4, j] - vyi, lst[5, j] - vzi)
        ax += w * px
        ay += w * py
        az += w * pz
        jx += w * qx
        jy += w * qy
        jz += w * qz
    return ax, ay, az, jx, jy, jz


@nb.njit(inline="always", fastmath=True)
def _sum_masked(me, lst, n, box, ws):
    """Pair terms of the first n entries of a masked list (rows x, y, z, vx, vy, vz as stored,
    image indices k, m; with masses (ws not None), the mass) on the member me: each entry
    counts only if the nearest-image rule itself puts it at image (k, m) seen from the member,
    times its mass. Returns the sums and how many entries counted (their mass, with
    masses)."""
    xi, yi, zi, vxi, vyi, vzi = me
    lx, ly, offset = box
    inv_lx, inv_ly = 1.0 / lx, 1.0 / ly
    ax = ay = az = jx = jy = jz = cw = 0.0
    for j in range(n):
        dy0 = lst[1, j] - yi
        dx, dy, dvy, k = nearest_image(lst[0, j] - xi, dy0, lst[4, j] - vyi, lx, ly, inv_lx,
                                       inv_ly, offset)
        # the rule's y image index: dy - (dy0 - k offset) is m ly up to rounding
        m = np.rint((dy - (dy0 - k * offset)) * inv_ly)
        w = _w_mul(_masked_weight(lst, j, ws), 1.0 if (k == lst[6, j] and m == lst[7, j])
                   else 0.0)
        px, py, pz, qx, qy, qz = _pair_term(dx, dy, lst[2, j] - zi, lst[3, j] - vxi, dvy,
                                            lst[5, j] - vzi)
        ax += w * px
        ay += w * py
        az += w * pz
        jx += w * qx
        jy += w * qy
        jz += w * qz
        cw += w
    return ax, ay, az, jx, jy, jz, cw


@nb.njit(inline="always")
def _put(lst, n, x, y, z, vx, vy, vz, w):
    lst = _grown(lst, n)
    lst[0, n] = x
    lst[1, n] = y
    lst[2, n] = z
    lst[3, n] = vx
    lst[4, n] = vy
    lst[5, n] = vz
    lst[6, n] = w
    return lst


@nb.njit(inline="always")
def _put_leaf(lst, n, s, a, b, sx, sy, svy, ws):
    """Particles a..b-1 on the interaction list at image shift (sx, sy, svy), each with its
    weight (1, or its mass); returns the list and its new length."""
    for p in range(a, b):
        lst = _put(lst, n, s[0, p] + sx, s[1, p] + sy, s[2, p], s[3, p], s[4, p] + svy,
                   s[5, p], _w_val(_w_at(ws, p)))
        n += 1
    return lst, n


@nb.njit(inline="always")
def _put_masked(lst, n, s, a, b, ks, ms, ws):
    """Particles a..b-1 on the masked list, raw, with the image index (ks, ms) (and the mass,
    with masses); returns the list and its new length."""
    for p in range(a, b):
        lst = _grown(lst, n)
        for d in range(6):
            lst[d, n] = s[d, p]
        lst[6, n] = ks
        lst[7, n] = ms
        _put_masked_weight(lst, n, ws, p)
        n += 1
    return lst, n


@nb.njit(inline="always")
def _lower_bounds(keys, a, b, values, found):
    """found[r] = _lower_bound(keys, a, b, values[r]) for every r: the members' searches in
    lockstep. The halving steps depend only on b - a, so all members take the same steps,
    without data-dependent branches (the halving is a select), and the loads of one step are
    independent, so their latencies overlap (one search after another was about 30% of the
    walk at N 1e6: docs/performance/tree_accuracy.md)."""
    m = values.shape[0]
    for r in range(m):
        found[r] = a
    length = b - a
    while length > 1:
        half = length >> 1
        for r in range(m):
            j = found[r]
            found[r] = j + half if keys[j + half - 1] < values[r] else j
        length -= half
    if length == 1:
        for r in range(m):
            if keys[found[r]] < values[r]:
                found[r] += 1


@nb.njit(inline="always", fastmath=True)
def _edge_sums(edge, n_edge, gs, ge, s, split, box, marg, ws, st, acc, jerk):
    """Each member's share of the nodes cut by a window edge (the edge list of _put_edge:
    axis, level, node range a..b, band q0..q1, whether the inside lies above the band, image
    k, m): the particles on the inside of the member's own window edge, as one node from the
    running sums, and those within marg of that edge one by one by the nearest-image rule
    (almost always none). Rows of the result, for members gs..ge-1: the six sums, the count
    taken (the mass, with masses ws: the running sums are then of m x, ..., and m), how many
    were tested one by one, how many nodes were taken; with stress (st not None), the three
    stress sums (_edge_stress); acc or jerk None: their columns are left zero (_add3). Edge
    entries outside,
    members inside: each entry's data is read once. The split data is read flattened over
    (axis, level), n particles per level."""
    lx, ly, offset = box
    inv_lx, inv_ly = 1.0 / lx, 1.0 / ly
    n = s.shape[1]
    perm, coord, pre = split
    flat = perm.shape[0] * perm.shape[1] * n
    perm, coord, pre = (perm.reshape(flat), coord.reshape(flat),
                        pre.reshape((flat, pre.shape[3])))
    n_split = coord.shape[0] // (2 * n)
    out = np.zeros((ge - gs, _count(st, _EDGE_COLS, 3)))
    value = np.empty(ge - gs)  # each member's cut less the margin
    found = np.empty(ge - gs, dtype=np.int64)  # its place in the band
    for e in range(n_edge):
        axis, lev, a, b = edge[0, e], edge[1, e], edge[2, e], edge[3, e]
        q0, q1, hi_in, ks, ms = edge[4, e], edge[5, e], edge[6, e], edge[7, e], edge[8, e]
        base = (axis * n_split + lev - 1) * n
        sx = ks * lx
        sy = -ks * offset + ms * ly
        svy = -ks * SHEAR * lx
        if axis == 0:
            cut0 = -sx + (-0.5 * lx if hi_in else 0.5 * lx)
        else:
            cut0 = -sy + (-0.5 * ly if hi_in else 0.5 * ly)
        for r in range(ge - gs):
            value[r] = s[axis, gs + r] + cut0 - marg
        _lower_bounds(coord, base + q0, base + q1, value, found)
        for r in range(ge - gs):
            p = gs + r
            xi, yi, zi = s[0, p], s[1, p], s[2, p]
            vxi, vyi, vzi = s[3, p], s[4, p], s[5, p]
            cut = s[axis, p] + cut0
            j0 = found[r]
            j1 = j0
            while j1 < base + q1 and coord[j1] < cut + marg:
                j1 += 1
            lo, hi = (j1, base + b) if hi_in else (base + a, j0)
            if hi > lo:
                inv, w = _part_weight(pre, lo, hi, base + a, ws)
                dxc = _part_sum(pre, lo, hi, base + a, 0) * inv + sx - xi
                dyc = _part_sum(pre, lo, hi, base + a, 1) * inv + sy - yi
                dzc = _part_sum(pre, lo, hi, base + a, 2) * inv - zi
                svx, svy_, svz = _part_vel(pre, lo, hi, base + a, jerk)
                px, py, pz, qx, qy, qz = _pair_term(dxc, dyc, dzc, svx * inv - vxi,
                                                    svy_ * inv + svy - vyi, svz * inv - vzi)
                _add3(out, r, 0, w * px, w * py, w * pz, acc)
                _add3(out, r, 3, w * qx, w * qy, w * qz, jerk)
                out[r, 6] += w
                out[r, 8] += 1.0
                _edge_stress(out, r, dxc, dyc, dzc, w, st)
            for q in range(j0, j1):
                pj = perm[q]
                dy0 = s[1, pj] - yi
                dx, dy, dvy, k = nearest_image(s[0, pj] - xi, dy0, s[4, pj] - vyi, lx, ly,
                                               inv_lx, inv_ly, offset)
                m = np.rint((dy - (dy0 - k * offset)) * inv_ly)
                if k == ks and m == ms:
                    px, py, pz, qx, qy, qz = _pair_term(dx, dy, s[2, pj] - zi, s[3, pj] - vxi,
                                                        dvy, s[5, pj] - vzi)
                    wq = _w_at(ws, pj)
                    _add3(out, r, 0, _w_mul(wq, px), _w_mul(wq, py), _w_mul(wq, pz), acc)
                    _add3(out, r, 3, _w_mul(wq, qx), _w_mul(wq, qy), _w_mul(wq, qz), jerk)
                    out[r, 6] += _w_val(wq)
                    _edge_stress(out, r, dx, dy, s[2, pj] - zi, _w_val(wq), st)
            out[r, 7] += j1 - j0
    return out


@nb.njit(inline="always")
def _group_windows(node_f, g, box, marg):
    """The group's tight box (gx0, gx1, gy0, gy1, gz0, gz1) and the bounds of its members'
    windows (ix0, ix1, iy0, iy1, ux0, ux1, uy0, uy1): inside every window ix0 < x < ix1,
    iy0 < y < iy1; outside all beyond ux0..ux1, uy0..uy1."""
    lx, ly, _ = box
    hx, hy = 0.5 * lx, 0.5 * ly
    gx0, gx1 = node_f[g, _X0], node_f[g, _X1]
    gy0, gy1 = node_f[g, _Y0], node_f[g, _Y1]
    gz0, gz1 = node_f[g, _Z0], node_f[g, _Z1]
    ix0, ix1, iy0, iy1 = gx1 - hx + marg, gx0 + hx - marg, gy1 - hy + marg, gy0 + hy - marg
    ux0, ux1, uy0, uy1 = gx0 - hx - marg, gx1 + hx + marg, gy0 - hy - marg, gy1 + hy + marg
    return (gx0, gx1, gy0, gy1, gz0, gz1), (ix0, ix1, iy0, iy1, ux0, ux1, uy0, uy1)


@nb.njit(inline="always")
def _whole(node_f, nd, sx, sy, gbox):
    """Whether node nd at shift (sx, sy) passes the opening test at the point of the group box
    nearest to its centre of mass (so for every member)."""
    gx0, gx1, gy0, gy1, gz0, gz1 = gbox
    cx = node_f[nd, _CX] + sx
    cy = node_f[nd, _CY] + sy
    cz = node_f[nd, _CZ]
    ex = max(gx0 - cx, 0.0, cx - gx1)
    ey = max(gy0 - cy, 0.0, cy - gy1)
    ez = max(gz0 - cz, 0.0, cz - gz1)
    return ex * ex + ey * ey + ez * ez > node_f[nd, _RC2]


@nb.njit(inline="always")
def _edge_cut(node_f, nd, lev, nbox, x_in, gbox, win, inv_theta):
    """Whether node nd (level lev; nbox = (x0, x1, y0, y1, sx, sy): its box at the image shift
    (sx, sy)), inside the windows' intersection along one axis (x_in: along x), straddling the
    band along the other, is cut along that one: each of its parts passes the opening test from
    the whole group, and some part lies inside. And the cut: (axis, level, the shift along the
    axis, whether the inside lies above the band, the band's bounds v0 < v1 along the axis)."""
    gx0, gx1, gy0, gy1, gz0, gz1 = gbox
    ix0, ix1, iy0, iy1, ux0, ux1, uy0, uy1 = win
    x0, x1, y0, y1, sx, sy = nbox
    size = max(x1 - x0, y1 - y0, node_f[nd, _Z1] - node_f[nd, _Z0])
    ex = max(x0 - gx1, 0.0, gx0 - x1)
    ey = max(y0 - gy1, 0.0, gy0 - y1)
    ez = max(node_f[nd, _Z0] - gz1, 0.0, gz0 - node_f[nd, _Z1])
    rc = size * (inv_theta + 0.8661)  # + half the cube's diagonal
    if x_in:
        axis, sh, lo_in, hi_in = 1, sy, y0 > iy0, y1 < iy1
        in0, in1, out0, out1 = iy0, iy1, uy0, uy1
    else:
        axis, sh, lo_in, hi_in = 0, sx, x0 > ix0, x1 < ix1
        in0, in1, out0, out1 = ix0, ix1, ux0, ux1
    ok = ex * ex + ey * ey + ez * ez > rc * rc and (lo_in or hi_in)
    if hi_in:  # straddles the low band: outside, band, inside
        return ok, (axis, lev, sh, hi_in, out0, in0)
    return ok, (axis, lev, sh, hi_in, in1, out1)  # inside, band, outside


@nb.njit(inline="always")
def _put_edge(edge, n, coord, cut, a, b, ks, ms):
    """Node a..b cut (_edge_cut's cut) at image (ks, ms) on the edge list as row n: sorted
    along the axis, its band [q0, q1) between v0 and v1 by two binary searches; each member
    cuts the band itself (_edge_sums). Returns the (possibly grown) list."""
    axis, lev, sh, hi_in, v0, v1 = cut
    c = coord[axis, lev - 1]
    q0 = _lower_bound(c, a, b, v0 - sh)
    q1 = _lower_bound(c, q0, b, v1 - sh)
    edge = _grown(edge, n)
    edge[0, n] = axis
    edge[1, n] = lev
    edge[2, n] = a
    edge[3, n] = b
    edge[4, n] = q0
    edge[5, n] = q1
    edge[6, n] = hi_in
    edge[7, n] = ks
    edge[8, n] = ms
    return edge


@nb.njit(inline="always")
def _member_sums(gs, ge, s, order, lists, edge_out, counts, box, gm, out, ws, st, f32,
                 quads):
    """Each member's field (rows gs..ge-1 of s, rows order[p] of out = (acc, jerk, stats)):
    the interaction list, the masked list (lists = (lst, n_list, msk, n_msk)) and its share of
    the cut nodes (edge_out of _edge_sums); stats when it has N rows, from the group's
    counts = (nodes taken whole, nodes opened); its stress sums in row order[p] of st (not
    times gm) when st is not None; with f32 not None, the interaction list summed in float32
    (acceleration only); quads = (quadrupole list, its length): the nodes taken whole when
    the walk has quadrupoles (acceleration only; length 0 without)."""
    lst, n_list, msk, n_msk = lists
    qls, n_q = quads
    g_mono, g_open = counts
    acc, jerk, stats = out
    count = stats.shape[0] > 1
    seen0 = 0.0
    if count:
        for j in range(n_list):
            seen0 += lst[6, j]
        for j in range(n_q):
            seen0 += qls[3, j]
    l32 = _lists32(lst, n_list, s, gs, f32)
    for p in range(gs, ge):
        me = (s[0, p], s[1, p], s[2, p], s[3, p], s[4, p], s[5, p])
        ax, ay, az, jx, jy, jz = _list_sums(me, lst, n_list, l32, s, gs)
        if n_q > 0:
            cx, cy, cz = _sum_quad(me[0], me[1], me[2], qls, n_q)
            ax, ay, az = ax + cx, ay + cy, az + cz
        bx, by, bz, kx, ky, kz, cw = _sum_masked(me, msk, n_msk, box, ws)
        er = edge_out[p - gs]
        ax, ay, az = ax + er[0], ay + er[1], az + er[2]
        jx, jy, jz = jx + er[3], jy + er[4], jz + er[5]
        cw += er[6]
        n_amb, n_split_taken = int(er[7]), int(er[8])
        i = order[p]
        _member_stress(st, i, me, lists, box, ws, er)
        if count:
            stats[i, 0] = g_mono
            stats[i, 1] = n_split_taken
            stats[i, 2] = n_list - (g_mono - n_q) + n_msk + n_amb  # the lists' particles
            stats[i, 3] = g_open
            stats[i, 4] = int(seen0 + cw + 0.5)
        _store3(acc, i, gm, ax + bx, ay + by, az + bz)
        _store3(jerk, i, gm, jx + kx, jy + ky, jz + kz)


@nb.njit(fastmath=True, cache=True)
def _walk_group(g, bufs, tree, inv_theta, box, gm, acc, jerk, stats, ws, st, f32, qd):
    """Rows of the particles of leaf g (the group); bufs = (stack, list, masked list, edge
    list, quadrupole list); ws the tree's weights (masses in the tree's order, or None); st
    the stress rows, or None; qd the nodes' quadrupoles, or None (the module's docstring).
    The tree is walked
    once per image shift for the whole group, against the group's tight box; with W the
    members' windows (shifted into the node's frame):
    - a node outside the union of W is skipped: it is outside every member's window;
    - a node inside the intersection of W is inside every member's window: it goes whole on
      the interaction list if it passes the opening test at the point of the group box
      nearest to its centre of mass (so it passes for every member), else its particles do
      if it is a leaf, else it is opened;
    - a leaf straddling the band between them (some member's window edge) puts its particles
      on the masked list, raw, with the image index (k, m): each member counts each one only
      where the nearest-image rule itself puts it;
    - a node with split data straddling one band (x or y), inside on the other axis, whose
      every part passes the opening test from the whole group (box-to-box gap against s /
      theta + half the node's diagonal, an upper bound of any part's opening radius), is cut
      along that axis by two binary searches: the particles inside the intersection go on
      the list as one node (from the running sums), those in the band on the masked list,
      those beyond it are skipped;
    - any other node is opened.
    At each shift those cases partition the tree, so every particle is counted once, at its
    nearest image, for every member. Each member then sums both lists in branch-free,
    vectorised loops. Returns the (possibly grown) buffers."""
    stack, lst, msk, edge, qls = bufs
    order, s, node_i, node_f, split = tree
    n_split = split[0].shape[1]
    lx, ly, offset = box
    marg = EDGE_MARGIN * (lx + ly)
    gbox, win = _group_windows(node_f, g, box, marg)
    ix0, ix1, iy0, iy1, ux0, ux1, uy0, uy1 = win
    n_list = n_msk = n_edge = n_q = g_mono = g_open = 0
    for ks in range(-1, 2):
        sx = ks * lx
        svy = -ks * SHEAR * lx
        for ms in range(-2, 3):
            sy = -ks * offset + ms * ly
            stack[0] = 0
            top = 1
            while top > 0:
                top -= 1
                nd = stack[top]
                x0 = node_f[nd, _X0] + sx
                x1 = node_f[nd, _X1] + sx
                y0 = node_f[nd, _Y0] + sy
                y1 = node_f[nd, _Y1] + sy
                if x1 < ux0 or x0 > ux1 or y1 < uy0 or y0 > uy1:
                    continue  # outside the union of W
                leaf = node_i[nd, _CHILD] < 0
                a, b = node_i[nd, _START], node_i[nd, _END]
                x_in = x0 > ix0 and x1 < ix1
                y_in = y0 > iy0 and y1 < iy1
                if x_in and y_in:  # inside the intersection of W
                    if _whole(node_f, nd, sx, sy, gbox):  # taken whole
                        lst, n_list, qls, n_q = _put_whole(lst, n_list, qls, n_q, node_f, nd,
                                                           sx, sy, svy, qd)
                        g_mono += 1
                        continue
                    if leaf:
                        lst, n_list = _put_leaf(lst, n_list, s, a, b, sx, sy, svy, ws)
                        continue
                elif leaf:  # straddling the band
                    msk, n_msk = _put_masked(msk, n_msk, s, a, b, ks, ms, ws)
                    continue
                else:  # neither: cut by a window edge?
                    lev = node_i[nd, _LEVEL]
                    if (x_in or y_in) and 1 <= lev <= n_split:
                        ok, cut = _edge_cut(node_f, nd, lev, (x0, x1, y0, y1, sx, sy), x_in,
                                            gbox, win, inv_theta)
                        if ok:
                            edge = _put_edge(edge, n_edge, split[1], cut, a, b, ks, ms)
                            n_edge += 1
                            continue
                g_open += 1  # opened
                c0 = node_i[nd, _CHILD]
                for c in range(c0, c0 + node_i[nd, _NCHILD]):
                    stack[top] = c
                    top += 1
    gs, ge = node_i[g, _START], node_i[g, _END]
    edge_out = _edge_sums(edge, n_edge, gs, ge, s, split, box, marg, ws, st, acc, jerk)
    _member_sums(gs, ge, s, order, (lst, n_list, msk, n_msk), edge_out, (g_mono, g_open), box,
                 gm, (acc, jerk, stats), ws, st, f32, (qls, n_q))
    return lst, msk, edge, qls


@nb.njit(parallel=True, cache=True)
def _walk(tree, theta, lx, ly, offset, gm, acc, jerk, stats, st, f32, qd):
    """acc, jerk (and stats, when it has N rows; the stress sums, when st is an (N, 3) array
    and not None; the interaction lists in float32 when f32 is not None, acc alone; the nodes
    taken whole with their quadrupoles qd, node_quadrupoles', when qd is not None, acc alone)
    of every
    particle: a prange over blocks of groups (the tree's leaves); tree:
    build_tree's tuple (its weights ws last). A prange body takes
    no tuple from outside: the tree's arrays and the box go in one by one and are packed again
    inside."""
    order, s, node_i, node_f, split, ws = tree
    perm, coord, pre = split
    inv_theta = 1.0 / theta if theta > 0.0 else np.inf
    leaves = np.nonzero(node_i[:, _CHILD] < 0)[0]
    n_groups = leaves.shape[0]
    # a task is a block of consecutive groups (neighbours in the Morton order: their cut
    # nodes' bands and lists overlap, so the split data they read stays in cache, and the
    # buffers are reused); blocks interleaved over the Morton order, so that each thread's
    # contiguous share of tasks spreads over the whole box (clumps do not load one thread)
    block = min(max(n_groups // GROUPS_PER_BLOCK_DIV, 1), GROUPS_PER_BLOCK)
    n_blocks = (n_groups + block - 1) // block
    stride = 16
    per = (n_blocks + stride - 1) // stride
    for t in nb.prange(per * stride):
        blk = (t % per) * stride + t // per  # a permutation of range(per * stride)
        if blk < n_blocks:
            stack = np.empty(_STACK, dtype=np.int64)
            lst = np.empty((7, _LIST0))
            msk = np.empty((_count(ws, _MASKED, 1), _LIST0))
            edge = np.empty((9, _EDGE0), dtype=np.int64)
            qls = _quad_buf(qd)
            for grp in range(blk * block, min((blk + 1) * block, n_groups)):
                lst, msk, edge, qls = _walk_group(
                    leaves[grp], (stack, lst, msk, edge, qls),
                    (order, s, node_i, node_f, (perm, coord, pre)),
                    inv_theta, (lx, ly, offset), gm, acc, jerk, stats, ws, st, f32, qd)


_GROUP_WALK_LOADED = set()  # the argument types whose _walk_group is loaded


def walk(tree, theta, lx, ly, offset, gm, acc, jerk, stats, st, f32, qd):
    """_walk, after loading the _walk_group specialisation it calls (from numba's cache, or
    compiled), so that a process that compiled the walk and one that loaded it from the cache
    run the same machine code, hence give the same bits.

    _walk's compiled code holds its own copy of _walk_group, linked in and optimised once more
    with _walk, and under fastmath that second optimisation reassociates some products and
    sums differently from _walk_group's own code (fresh and cached walks differed by up to
    1e-16 of |a| in thousands of values). The JIT resolves the call to the definition of the
    symbol it loaded first: _walk_group's own code where _walk was compiled (typing _walk
    compiles it first), _walk's copy where _walk came from the cache, unless _walk_group was
    loaded before it, as here. The types are those _walk passes (its body: the buffers'
    dtypes and ranks), once per set of argument types."""
    args = (tree, theta, lx, ly, offset, gm, acc, jerk, stats, st, f32, qd)
    key = _types_key(args)
    if key not in _GROUP_WALK_LOADED:
        order, s, node_i, node_f, split, ws = tree
        bufs = (np.empty(1, dtype=np.int64), np.empty((1, 1)), np.empty((1, 1)),
                np.empty((1, 1), dtype=np.int64), np.empty((1, 1)))
        group = (0, bufs, (order, s, node_i, node_f, split), 1.0, (lx, ly, offset), gm, acc,
                 jerk, stats, ws, st, f32, qd)
        _walk_group.compile(tuple(nb.typeof(a) for a in group))
        _GROUP_WALK_LOADED.add(key)
    _walk(*args)
