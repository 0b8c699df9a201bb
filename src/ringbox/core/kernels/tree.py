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
internal nodes' from their children's, the split data (one sort per axis, then per level a
partition of the parents' orders) in parallel over nodes. Nodes hold their
particles' tight bounding box, count, centre of mass and mean velocity (equal masses); with
per-particle masses, their mass instead of the count and the mass-weighted centre and velocity
(the monopole of unequal masses), and every particle term is weighted by its mass.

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

Stress (``stress_tree``): the same walk, each member also summing d d / |d|^3 over everything
its field counted (its interaction list, the masked entries it counts, its parts of the cut
nodes), weighted as the field is; W = -(1/2) G sum_i m_i S_i, since each pair is seen from
both sides (kernels/stress.py has the exact sum and the conventions). The walk without stress
is compiled apart (st None), the very code it was.

Modules: kernels/tree_build.py builds the tree (``build_tree``, ``split_levels``), and
kernels/tree_walk.py walks it (``walk``, ``_walk``, ``_walk_group``); this one is the public face.
"""

import numpy as np

from .stress import sum_rows
from .tree_build import (
    TREE_LEAF_SIZE,
    TREE_THETA,
    TreeWork,
    build_tree,
    node_quadrupoles,
    split_levels,
)
from .tree_walk import EDGE_MARGIN, walk

__all__ = ["EDGE_MARGIN", "MULTIPOLES", "TREE_LEAF_SIZE", "TREE_THETA", "build_tree",
           "gravity_tree",
           "gravity_tree_acc", "gravity_tree_acc32", "split_levels", "stress_tree",
           "tree_stats", "TreeWork"]


def gravity_tree(pos, vel, lx, ly, offset, gm, acc, jerk, theta=TREE_THETA,
                 leaf_size=TREE_LEAF_SIZE, masses=None, stress=None, work=None):
    """acc[i], jerk[i] = the tree's approximation of gravity_direct's sum (overwrites).

    Same arguments as ``gravity.gravity_direct``, then the opening angle and the leaf size,
    then the masses (None: equal, gm = G m; else gm = G, as for gravity_direct).
    theta = 0 opens every node: the direct sum, to rounding.
    stress: None, or an (N, 3) float64 array that receives (overwritten) each particle's
    S_i = sum over what its field counted of w (d d / |d|^3)_(xx, xy, yy), d = source image -
    r_i, w the source's count or mass (not times gm): ``stress_tree`` turns it into W.
    work: a TreeWork whose arrays the build reuses (None: fresh ones), as for every function
    here.
    """
    tree = build_tree(pos, vel, lx, ly, theta, leaf_size, masses, work=work)
    walk(tree, theta, lx, ly, offset, gm, acc, jerk, _NO_STATS, stress, None, None)


def _quadrupoles(tree, multipole):
    """The walk's qd for ``multipole`` (MULTIPOLES): None for the monopole, else the nodes'
    quadrupoles."""
    if multipole == "monopole":
        return None
    if multipole != "quadrupole":
        raise ValueError(f"multipole must be one of {MULTIPOLES}, not {multipole!r}")
    _, s, node_i, node_f, _, ws = tree
    return node_quadrupoles(s, node_i, node_f, ws)


def gravity_tree_acc(pos, vel, lx, ly, offset, gm, acc, theta=TREE_THETA,
                     leaf_size=TREE_LEAF_SIZE, masses=None, multipole="monopole", work=None):
    """acc[i] = gravity_tree's acceleration (overwrites), by the walk without the jerk's
    terms (its own compiled specialisation: the same nodes, lists and cuts, so the same
    approximation, to rounding). vel still builds the tree (the nodes' mean velocities, unused
    here; the split data's sums leave them out). multipole "quadrupole": the nodes taken
    whole add their quadrupole terms (kernels/tree_walk.py; the same nodes and lists
    otherwise), a smaller error at the same theta, so the same error at a larger one
    (docs/performance/tree_accuracy.md, "Quadrupoles in the walk")."""
    tree = build_tree(pos, vel, lx, ly, theta, leaf_size, masses, velocities=False, work=work)
    walk(tree, theta, lx, ly, offset, gm, acc, None, _NO_STATS, None, None,
         _quadrupoles(tree, multipole))


def gravity_tree_acc32(pos, vel, lx, ly, offset, gm, acc, theta=TREE_THETA,
                       leaf_size=TREE_LEAF_SIZE, masses=None, multipole="monopole",
                       work=None):
    """gravity_tree_acc with each group's interaction list summed in float32 pair arithmetic
    (positions relative to the group's first member, rounded to float32; the masked list and
    the edge cuts, a few percent of the terms, stay float64): the same approximation, plus
    float32's rounding, about 1e-6 of |a|, a thousand times below the tree's own error (tests:
    tests/test_tree.py; cost: docs/performance/tree_accuracy.md). multipole: as for
    gravity_tree_acc (the quadrupole list is summed in float64)."""
    tree = build_tree(pos, vel, lx, ly, theta, leaf_size, masses, velocities=False, work=work)
    walk(tree, theta, lx, ly, offset, gm, acc, None, _NO_STATS, None, _F32_LISTS,
         _quadrupoles(tree, multipole))


def stress_tree(pos, vel, lx, ly, offset, gm2, theta=TREE_THETA, leaf_size=TREE_LEAF_SIZE,
                masses=None, work=None):
    """The tree's [W_xx, W_xy, W_yy] = -(1/2) gm2 sum_i m_i S_i (gravity_tree's stress rows):
    its approximation of ``stress.stress_direct``, same gm2 and masses convention (gm2 = G m^2
    with masses None, else G). One walk, compiled without the acceleration and the jerk."""
    rows = np.empty((pos.shape[0], 3))
    tree = build_tree(pos, vel, lx, ly, theta, leaf_size, masses, velocities=False, work=work)
    walk(tree, theta, lx, ly, offset, 1.0, None, None, _NO_STATS, rows, None, None)  # stress
    if masses is not None:
        rows *= np.asarray(masses, dtype=np.float64).reshape(-1, 1)
    return -0.5 * gm2 * sum_rows(rows)


_NO_STATS = np.zeros((1, 5), dtype=np.int64)
# the expansion of a node taken whole: gravity_tree_acc's and gravity_tree_acc32's multipole
MULTIPOLES = ("monopole", "quadrupole")
_F32_LISTS = np.zeros(1, dtype=np.float32)  # _walk's f32 flag: an array, the float32 lists


def tree_stats(pos, vel, lx, ly, offset, theta=TREE_THETA, leaf_size=TREE_LEAF_SIZE,
               masses=None, multipole="monopole"):
    """Work per particle of one walk, (N, 5): nodes taken whole, nodes taken split, leaf
    particles visited (pair terms, counted or masked), nodes opened; and the number of
    particles the field counted (whole, split or one by one, itself included), which is N
    when each is counted exactly once. With masses, that last column is the mass the field
    counted, rounded to an integer: the total mass when each particle is counted exactly once
    (exact for integer masses). For the benchmarks and the tests. multipole "quadrupole":
    the acceleration walk with quadrupoles (the same work but for the nodes' terms)."""
    acc = np.empty_like(pos)
    stats = np.zeros((len(pos), 5), dtype=np.int64)
    jerk = np.empty_like(pos) if multipole == "monopole" else None
    tree = build_tree(pos, vel, lx, ly, theta, leaf_size, masses, velocities=jerk is not None)
    qd = _quadrupoles(tree, multipole)
    walk(tree, theta, lx, ly, offset, 1.0, acc, jerk, stats, None, None, qd)
    return stats
