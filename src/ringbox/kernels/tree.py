"""Barnes-Hut tree self-gravity over nearest images, with the jerk: ``gravity_tree``.

It approximates the field of ``gravity.gravity_direct``: every particle j acts on i once,
through its image nearest to i (``images.nearest_image``), i.e. from the box-sized window
centred on i across the shearing boundaries.

Tree: a quadtree in (x, y) over the box. A ring is a thin sheet (a few r_h thick, tens to
thousands of r_h wide), so splitting in z would only add levels until the cells reach the
sheet's thickness; z enters each node through its mass-weighted mean and its extent (the node
size in the opening test is the largest of its x, y and z extents). Built from 2-D Morton keys
(21 bits per axis; keys and the gather in parallel, a stable numpy sort), the nodes breadth-first
by binary searches on the sorted keys (serial: cheap), the leaves' moments in parallel and the
internal nodes' from their children's, the split data in parallel over nodes. Nodes hold their
particles' tight bounding box, count, centre of mass and mean velocity (equal masses).

Walk (prange over groups, the tree's leaves; each group writes only its members' rows, in a
fixed order, so the result does not depend on the thread count): once per image shift (k, m)
of the box, the image at (x + k lx, y - k offset + m ly) moving with vy - 1.5 k lx, k in -1..1,
m in -2..2, the tree is walked once for the whole group against the group's tight box
(``_walk_group``). With W the members' box-sized windows, a node is
- skipped if its shifted box lies outside the union of W,
- taken whole as a monopole (mass, centre of mass, mean velocity: the pair term of the direct
  sum, so the jerk is the exact time derivative of the monopole force) if its shifted box lies
  inside the intersection of W and it passes the opening test d > s / theta + delta at the
  point of the group box nearest to its centre of mass, so for every member (d: distance to
  its centre of mass, s: its size, delta: centre of mass to box centre; Barnes 1994's guard
  against a far-off centre of mass),
- cut by the window edge when it straddles the band between the two (x or y, not both) and
  every part of it passes the opening test from the whole group: the particles of a node in
  the top levels are also kept sorted by x and by y with running sums of their moments
  (``split_levels``, ``_split_data``); the group finds the band's particles by two binary
  searches, and each member cuts the band at its own window edge by one more and takes the
  part inside as a monopole, testing the (rare) particles within EDGE_MARGIN of its edge one
  by one with the nearest-image rule (``_edge_sums``),
- else opened; an opened leaf inside the intersection puts its particles on the group's list,
  one straddling the band puts them on a masked list, where each member counts each one only
  at the shift the nearest-image rule gives it.
The members then sum the lists in branch-free, vectorised loops (``_sum_list``,
``_sum_masked``).
So every particle is counted exactly once by every member, at its nearest image, and theta -> 0
reproduces the direct sum to rounding. Whole-node and band decisions keep a margin
(EDGE_MARGIN) from the window edges so that rounding can never put a particle taken in bulk
on the other side of the rule.

Positions must lie within half a box of the box (predicted, not yet wrapped states do).
"""

import math

import numba as nb
import numpy as np

from .gravity import _pair_term
from .images import SHEAR, nearest_image

TREE_THETA = 0.5  # default opening angle: config.DEFAULT_TREE_THETA (tests/test_tree.py checks)
TREE_LEAF_SIZE = 32  # most particles in a leaf (docs/performance/tree_accuracy.md)
EDGE_MARGIN = 1e-9  # whole-node window tests keep this fraction of lx + ly from the edges

_BITS = 21  # Morton key bits per axis: 42-bit keys, cells down to box / 2^21
_LIST0 = 1024  # initial interaction and masked list lengths per group (they grow)
_EDGE0 = 128  # initial edge list length per group
_STACK = 4 * (_BITS + 2)  # depth-first stack: at most 3 siblings wait per level

# node_f columns
_CNT, _CX, _CY, _CZ, _VX, _VY, _VZ, _X0, _X1, _Y0, _Y1, _Z0, _Z1, _RC2 = range(14)
_NF = 14
# node_i columns: particle range [start, end), first child (-1: leaf), children, level
_START, _END, _CHILD, _NCHILD, _LEVEL = range(5)
_NI = 5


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
def _gather(pos, vel, order):
    n = order.shape[0]
    s = np.empty((6, n))
    for p in nb.prange(n):
        i = order[p]
        for d in range(3):
            s[d, p] = pos[i, d]
            s[3 + d, p] = vel[i, d]
    return s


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


@nb.njit(inline="always")
def _finish(node_f, nd, theta):
    """Means from sums, and the squared opening radius (s / theta + delta)^2."""
    inv = 1.0 / node_f[nd, _CNT]
    for d in range(6):
        node_f[nd, _CX + d] *= inv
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
def _moments(s, node_i, theta):
    """node_f: count, centre of mass, mean velocity, tight box, squared opening radius.
    Leaves (all the particle work) in one parallel region; then the internal nodes, children
    before parents (breadth-first order reversed), from their children's moments."""
    n_nodes = node_i.shape[0]
    node_f = np.empty((n_nodes, _NF))
    for nd in nb.prange(n_nodes):
        if node_i[nd, _CHILD] >= 0:
            continue
        _empty_moments(node_f, nd)
        for p in range(node_i[nd, _START], node_i[nd, _END]):
            node_f[nd, _CNT] += 1.0
            for d in range(6):
                node_f[nd, _CX + d] += s[d, p]
            for d in range(3):
                node_f[nd, _X0 + 2 * d] = min(node_f[nd, _X0 + 2 * d], s[d, p])
                node_f[nd, _X1 + 2 * d] = max(node_f[nd, _X1 + 2 * d], s[d, p])
        _finish(node_f, nd, theta)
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
        _finish(node_f, nd, theta)
    return node_f


def split_levels(theta):
    """Levels 1..L whose nodes can be cut by a window edge: a node straddling an edge is
    about half a box side from the group, so it is taken (cut) once its size is below about
    theta / 2 of the box, from level log2(2 / theta) on; two levels more cover clumped
    (smaller) nodes and off-centre parts. Finer straddling nodes are opened as usual (6
    levels instead of 4 at theta 0.5 cut the leaf terms by 16% at N 1e5, at 128 bytes per
    particle and level: not adopted, docs/performance/tree_accuracy.md)."""
    if theta <= 0.0:
        return 0
    return max(1, math.ceil(math.log2(2.0 / theta)) + 2)


@nb.njit(parallel=True, fastmath=True, cache=True)
def _split_data(s, node_i, n_levels):
    """For the nodes of levels 1..n_levels: their particles sorted by x (axis 0) and by y
    (axis 1), perm[axis, level - 1, q] (indices into s), that coordinate in that order,
    coord[axis, level - 1, q] (contiguous, for the binary searches), and the running sums of
    x, y, z, vx, vy, vz along each order within each node, pre[axis, level - 1, q, :]
    (inclusive)."""
    n = s.shape[1]
    perm = np.empty((2, n_levels, n), dtype=np.int64)
    coord = np.empty((2, n_levels, n))
    pre = np.empty((2, n_levels, n, 6))
    nodes = np.nonzero((node_i[:, _LEVEL] >= 1) & (node_i[:, _LEVEL] <= n_levels))[0]
    for t in nb.prange(2 * nodes.shape[0]):
        axis = t % 2
        nd = nodes[t // 2]
        lev = node_i[nd, _LEVEL] - 1
        a, b = node_i[nd, _START], node_i[nd, _END]
        idx = np.argsort(s[axis, a:b])
        run = np.zeros(6)
        for q in range(b - a):
            p = a + idx[q]
            perm[axis, lev, a + q] = p
            coord[axis, lev, a + q] = s[axis, p]
            for d in range(6):
                run[d] += s[d, p]
                pre[axis, lev, a + q, d] = run[d]
    return perm, coord, pre


def build_tree(pos, vel, lx, ly, theta=TREE_THETA, leaf_size=TREE_LEAF_SIZE):
    """The tree of a state: (order, sorted (6, N) states, node_i, node_f, split data)."""
    keys = _morton_keys(pos, lx, ly)
    order = np.argsort(keys, kind="mergesort")  # stable: ties keep the particles' order
    s = _gather(pos, vel, order)
    node_i, level_start = _topology(keys[order], leaf_size)
    node_f = _moments(s, node_i, theta)
    n_split = min(split_levels(theta), len(level_start) - 2)
    split = _split_data(s, node_i, n_split)
    return order, s, node_i, node_f, split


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
def _sum_list(xi, yi, zi, vxi, vyi, vzi, lst, n):
    """Weighted pair terms of the first n entries of an interaction list (rows x, y, z, vx,
    vy, vz, weight, already at their image): one branch-free, vectorised loop."""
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
def _sum_masked(xi, yi, zi, vxi, vyi, vzi, lst, n, lx, ly, inv_lx, inv_ly, offset):
    """Pair terms of the first n entries of a masked list (rows x, y, z, vx, vy, vz as stored,
    image indices k, m): each entry counts only if the nearest-image rule itself puts it at
    image (k, m) seen from i. Returns the sums and how many entries counted."""
    ax = ay = az = jx = jy = jz = cw = 0.0
    for j in range(n):
        dy0 = lst[1, j] - yi
        dx, dy, dvy, k = nearest_image(lst[0, j] - xi, dy0, lst[4, j] - vyi, lx, ly, inv_lx,
                                       inv_ly, offset)
        # the rule's y image index: dy - (dy0 - k offset) is m ly up to rounding
        m = np.rint((dy - (dy0 - k * offset)) * inv_ly)
        w = 1.0 if (k == lst[6, j] and m == lst[7, j]) else 0.0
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
def _put_masked(lst, n, s, p, ks, ms):
    lst = _grown(lst, n)
    for d in range(6):
        lst[d, n] = s[d, p]
    lst[6, n] = ks
    lst[7, n] = ms
    return lst


@nb.njit(inline="always")
def _lower_bound_branchless(keys, a, b, value):
    """_lower_bound without data-dependent branches: its steps depend only on b - a, the
    same for every member of a group, so they predict, and the halving is a select."""
    length = b - a
    while length > 1:
        half = length >> 1
        a = a + half if keys[a + half - 1] < value else a
        length -= half
    if length == 1 and keys[a] < value:
        a += 1
    return a


@nb.njit(inline="always", fastmath=True)
def _edge_sums(edge, n_edge, gs, ge, s, perm, coord, pre, n, lx, ly, inv_lx, inv_ly, offset,
               marg):
    """Each member's share of the nodes cut by a window edge (the edge list of _walk_group:
    axis, level, node range a..b, band q0..q1, whether the inside lies above the band, image
    k, m): the particles on the inside of the member's own window edge, as one node from the
    running sums, and those within marg of that edge one by one by the nearest-image rule
    (almost always none). Rows of the result, for members gs..ge-1: the six sums, the count
    taken, how many were tested one by one, how many nodes were taken. Edge entries outside,
    members inside: each entry's data is read once. perm, coord, pre: the split data
    flattened over (axis, level), n particles per level."""
    n_split = coord.shape[0] // (2 * n)
    out = np.zeros((ge - gs, 9))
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
            p = gs + r
            xi, yi, zi = s[0, p], s[1, p], s[2, p]
            vxi, vyi, vzi = s[3, p], s[4, p], s[5, p]
            cut = s[axis, p] + cut0
            j0 = _lower_bound_branchless(coord, base + q0, base + q1, cut - marg)
            j1 = j0
            while j1 < base + q1 and coord[j1] < cut + marg:
                j1 += 1
            lo, hi = (j1, base + b) if hi_in else (base + a, j0)
            if hi > lo:
                inv = 1.0 / (hi - lo)
                w = float(hi - lo)
                px, py, pz, qx, qy, qz = _pair_term(
                    _part_sum(pre, lo, hi, base + a, 0) * inv + sx - xi,
                    _part_sum(pre, lo, hi, base + a, 1) * inv + sy - yi,
                    _part_sum(pre, lo, hi, base + a, 2) * inv - zi,
                    _part_sum(pre, lo, hi, base + a, 3) * inv - vxi,
                    _part_sum(pre, lo, hi, base + a, 4) * inv + svy - vyi,
                    _part_sum(pre, lo, hi, base + a, 5) * inv - vzi)
                out[r, 0] += w * px
                out[r, 1] += w * py
                out[r, 2] += w * pz
                out[r, 3] += w * qx
                out[r, 4] += w * qy
                out[r, 5] += w * qz
                out[r, 6] += w
                out[r, 8] += 1.0
            for q in range(j0, j1):
                pj = perm[q]
                dy0 = s[1, pj] - yi
                dx, dy, dvy, k = nearest_image(s[0, pj] - xi, dy0, s[4, pj] - vyi, lx, ly,
                                               inv_lx, inv_ly, offset)
                m = np.rint((dy - (dy0 - k * offset)) * inv_ly)
                if k == ks and m == ms:
                    px, py, pz, qx, qy, qz = _pair_term(dx, dy, s[2, pj] - zi, s[3, pj] - vxi,
                                                        dvy, s[5, pj] - vzi)
                    out[r, 0] += px
                    out[r, 1] += py
                    out[r, 2] += pz
                    out[r, 3] += qx
                    out[r, 4] += qy
                    out[r, 5] += qz
                    out[r, 6] += 1.0
            out[r, 7] += j1 - j0
    return out


@nb.njit(fastmath=True, cache=True)
def _walk_group(g, stack, lst, msk, edge, s, order, node_i, node_f, perm, coord, pre, inv_theta,
                lx, ly, offset, gm, acc, jerk, stats):
    """Rows of the particles of leaf g (the group). The tree is walked once per image shift
    for the whole group, against the group's tight box; with W the members' windows (shifted
    into the node's frame):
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
    n_split = perm.shape[1]
    hx, hy = 0.5 * lx, 0.5 * ly
    inv_lx, inv_ly = 1.0 / lx, 1.0 / ly
    marg = EDGE_MARGIN * (lx + ly)
    gx0, gx1 = node_f[g, _X0], node_f[g, _X1]
    gy0, gy1 = node_f[g, _Y0], node_f[g, _Y1]
    gz0, gz1 = node_f[g, _Z0], node_f[g, _Z1]
    # inside every window: ix0 < x < ix1, iy0 < y < iy1; outside all: beyond ux0..ux1, uy0..uy1
    ix0, ix1, iy0, iy1 = gx1 - hx + marg, gx0 + hx - marg, gy1 - hy + marg, gy0 + hy - marg
    ux0, ux1, uy0, uy1 = gx0 - hx - marg, gx1 + hx + marg, gy0 - hy - marg, gy1 + hy + marg
    n_list = n_msk = n_edge = g_mono = g_open = 0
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
                    continue
                leaf = node_i[nd, _CHILD] < 0
                a, b = node_i[nd, _START], node_i[nd, _END]
                x_in = x0 > ix0 and x1 < ix1
                y_in = y0 > iy0 and y1 < iy1
                if x_in and y_in:
                    cx = node_f[nd, _CX] + sx
                    cy = node_f[nd, _CY] + sy
                    cz = node_f[nd, _CZ]
                    ex = max(gx0 - cx, 0.0, cx - gx1)
                    ey = max(gy0 - cy, 0.0, cy - gy1)
                    ez = max(gz0 - cz, 0.0, cz - gz1)
                    if ex * ex + ey * ey + ez * ez > node_f[nd, _RC2]:
                        lst = _put(lst, n_list, cx, cy, cz, node_f[nd, _VX],
                                   node_f[nd, _VY] + svy, node_f[nd, _VZ], node_f[nd, _CNT])
                        n_list += 1
                        g_mono += 1
                        continue
                    if leaf:
                        for p in range(a, b):
                            lst = _put(lst, n_list, s[0, p] + sx, s[1, p] + sy, s[2, p],
                                       s[3, p], s[4, p] + svy, s[5, p], 1.0)
                            n_list += 1
                        continue
                elif leaf:
                    for p in range(a, b):
                        msk = _put_masked(msk, n_msk, s, p, ks, ms)
                        n_msk += 1
                    continue
                else:
                    lev = node_i[nd, _LEVEL]
                    if (x_in or y_in) and 1 <= lev <= n_split:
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
                        if ex * ex + ey * ey + ez * ez > rc * rc and (lo_in or hi_in):
                            c = coord[axis, lev - 1]
                            # sorted along the axis: the band [q0, q1) between the part
                            # outside every window and the part inside every window; each
                            # member cuts the band itself (_edge_sums)
                            if hi_in:  # straddles the low band: outside, band, inside
                                q0 = _lower_bound(c, a, b, out0 - sh)
                                q1 = _lower_bound(c, q0, b, in0 - sh)
                            else:  # straddles the high band: inside, band, outside
                                q0 = _lower_bound(c, a, b, in1 - sh)
                                q1 = _lower_bound(c, q0, b, out1 - sh)
                            edge = _grown(edge, n_edge)
                            edge[0, n_edge] = axis
                            edge[1, n_edge] = lev
                            edge[2, n_edge] = a
                            edge[3, n_edge] = b
                            edge[4, n_edge] = q0
                            edge[5, n_edge] = q1
                            edge[6, n_edge] = hi_in
                            edge[7, n_edge] = ks
                            edge[8, n_edge] = ms
                            n_edge += 1
                            continue
                g_open += 1
                c0 = node_i[nd, _CHILD]
                for c in range(c0, c0 + node_i[nd, _NCHILD]):
                    stack[top] = c
                    top += 1
    gs, ge = node_i[g, _START], node_i[g, _END]
    n = s.shape[1]
    flat = perm.shape[0] * perm.shape[1] * n  # the split data flattened over (axis, level)
    edge_out = _edge_sums(edge, n_edge, gs, ge, s, perm.reshape(flat), coord.reshape(flat),
                          pre.reshape((flat, 6)), n, lx, ly, inv_lx, inv_ly, offset, marg)
    count = stats.shape[0] > 1
    seen0 = 0.0
    if count:
        for j in range(n_list):
            seen0 += lst[6, j]
    for p in range(gs, ge):
        xi, yi, zi = s[0, p], s[1, p], s[2, p]
        vxi, vyi, vzi = s[3, p], s[4, p], s[5, p]
        ax, ay, az, jx, jy, jz = _sum_list(xi, yi, zi, vxi, vyi, vzi, lst, n_list)
        bx, by, bz, kx, ky, kz, cw = _sum_masked(xi, yi, zi, vxi, vyi, vzi, msk, n_msk, lx, ly,
                                                 inv_lx, inv_ly, offset)
        er = edge_out[p - gs]
        ax, ay, az = ax + er[0], ay + er[1], az + er[2]
        jx, jy, jz = jx + er[3], jy + er[4], jz + er[5]
        cw += er[6]
        n_amb, n_split_taken = int(er[7]), int(er[8])
        i = order[p]
        if count:
            stats[i, 0] = g_mono
            stats[i, 1] = n_split_taken
            stats[i, 2] = n_list - g_mono + n_msk + n_amb
            stats[i, 3] = g_open
            stats[i, 4] = int(seen0 + cw + 0.5)
        acc[i, 0] = gm * (ax + bx)
        acc[i, 1] = gm * (ay + by)
        acc[i, 2] = gm * (az + bz)
        jerk[i, 0] = gm * (jx + kx)
        jerk[i, 1] = gm * (jy + ky)
        jerk[i, 2] = gm * (jz + kz)
    return lst, msk, edge


@nb.njit(parallel=True, cache=True)
def _walk(s, order, node_i, node_f, split, theta, lx, ly, offset, gm, acc, jerk, stats):
    perm, coord, pre = split
    inv_theta = 1.0 / theta if theta > 0.0 else np.inf
    leaves = np.nonzero(node_i[:, _CHILD] < 0)[0]
    n_groups = leaves.shape[0]
    # tasks interleaved over the Morton order, so that each thread's contiguous share of
    # tasks spreads over the whole box (clumps do not load one thread)
    stride = 16
    per = (n_groups + stride - 1) // stride
    for t in nb.prange(per * stride):
        grp = (t % per) * stride + t // per  # a permutation of range(per * stride)
        if grp < n_groups:
            stack = np.empty(_STACK, dtype=np.int64)
            lst = np.empty((7, _LIST0))
            msk = np.empty((8, _LIST0))
            edge = np.empty((9, _EDGE0), dtype=np.int64)
            _walk_group(leaves[grp], stack, lst, msk, edge, s, order, node_i, node_f, perm, coord,
                        pre, inv_theta, lx, ly, offset, gm, acc, jerk, stats)


def gravity_tree(pos, vel, lx, ly, offset, gm, acc, jerk, theta=TREE_THETA,
                 leaf_size=TREE_LEAF_SIZE):
    """acc[i], jerk[i] = the tree's approximation of gravity_direct's sum (overwrites).

    Same arguments as ``gravity.gravity_direct``, then the opening angle and the leaf size.
    theta = 0 opens every node: the direct sum, to rounding.
    """
    order, s, node_i, node_f, split = build_tree(pos, vel, lx, ly, theta, leaf_size)
    _walk(s, order, node_i, node_f, split, theta, lx, ly, offset, gm, acc, jerk, _NO_STATS)


_NO_STATS = np.zeros((1, 5), dtype=np.int64)


def tree_stats(pos, vel, lx, ly, offset, theta=TREE_THETA, leaf_size=TREE_LEAF_SIZE):
    """Work per particle of one walk, (N, 5): nodes taken whole, nodes taken split, leaf
    particles visited (pair terms, counted or masked), nodes opened; and the number of
    particles the field counted (whole, split or one by one, itself included), which is N
    when each is counted exactly once. For the benchmarks and the tests."""
    acc, jerk = np.empty_like(pos), np.empty_like(pos)
    stats = np.zeros((len(pos), 5), dtype=np.int64)
    order, s, node_i, node_f, split = build_tree(pos, vel, lx, ly, theta, leaf_size)
    _walk(s, order, node_i, node_f, split, theta, lx, ly, offset, 1.0, acc, jerk, stats)
    return stats
