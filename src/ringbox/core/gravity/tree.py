"""Barnes-Hut tree over nearest images (kernels/tree.py), opening angle ``tree_theta``."""

from __future__ import annotations

import numpy as np

from .base import GravitySolver

# The update after collisions (the changed rows recomputed in full, the others corrected by
# exact pair terms: consistent with the tree's field to its own error) wins below this many
# changed particles, whatever N: measured crossing at k = 1500 (N 21290) and 1640 (N 1e5) with
# the group-walk tree (benchmarks/tree_delta.py; docs/performance/tree_accuracy.md).
TREE_DELTA_MAX_CHANGED = 1500
# Memory of the split data per particle and level (kernels/tree_build.py, split_levels): 2 axes
# x (int64 order + float64 coordinate), and 2 axes x float64 per running sum (3 positions; 6
# with the velocities, for a walk with the jerk); of the sorted states, keys, nodes and the
# sort's scratch besides, 8 bytes per summed value for its rows. All kept from step to step
# (TreeWork). docs/validation/input_bounds.md, Memory.
TREE_LEVEL_BYTES = 32
TREE_SUM_BYTES = 16
TREE_BYTES = 112
TREE_ROW_BYTES = 8
# With unequal masses: the running mass in the split data, 2 axes x float64 per particle and
# level, and the masses in the tree's order, per particle (kernels/tree_build.py)
TREE_MASS_LEVEL_BYTES = 16
TREE_MASS_BYTES = 8
# the expansions of a node taken whole, the default first (kernels.tree.MULTIPOLES, which the
# registry does not import: it would load numba)
MULTIPOLES = ("monopole", "quadrupole")
# With quadrupoles: 6 float64 a node, about 0.09 nodes a particle (87381 at N 1e6, leaves of 32)
TREE_QUAD_BYTES = 5


class TreeGravity(GravitySolver):
    name = "tree"
    gravity = "tree"

    def __init__(self, config, box, masses=None):
        super().__init__(config, box, masses)
        from ..kernels.tree import TreeWork, gravity_tree

        self._gravity_tree = gravity_tree
        self.theta = config.tree_theta
        # the build's large arrays, kept from one step to the next (kernels/tree_build.py)
        self._work = TreeWork()

    @classmethod
    def config_problem(cls, config, integrator) -> str | None:
        # the quadrupole walk has no jerk (kernels/tree.py: gravity_tree_acc's multipole)
        if config.tree_multipole != MULTIPOLES[0] and integrator.uses_jerk:
            return (f"tree_multipole = {config.tree_multipole} is implemented for the "
                    f"acceleration alone (integrator = sei), not for integrator = "
                    f"{integrator.name}, which needs the jerk; use tree_multipole = monopole.")
        return None

    @classmethod
    def memory_bytes(cls, config, masses: bool = False) -> float:
        from ..integrators import INTEGRATORS
        from ..kernels.tree_build import split_levels

        sums = 6 if INTEGRATORS[config.integrator].uses_jerk else 3  # build_tree's velocities
        level = TREE_LEVEL_BYTES + TREE_SUM_BYTES * sums + TREE_MASS_LEVEL_BYTES * masses
        return super().memory_bytes(config, masses) + float(
            config.n * (TREE_BYTES + TREE_ROW_BYTES * sums + TREE_MASS_BYTES * masses
                        + TREE_QUAD_BYTES * (config.tree_multipole != MULTIPOLES[0])
                        + level * split_levels(config.tree_theta)))

    def acc_jerk(self, pos, vel, t):
        g = np.zeros_like(pos)
        jg = np.zeros_like(pos)
        self._gravity_tree(pos, vel, *self.box.kernel_args(t), self.gm, g, jg, self.theta,
                           masses=self.masses, work=self._work)
        return g, jg

    # the walk without the jerk's terms: 1.1-1.3x faster at N 5052-1e5, the same
    # approximation to 3e-16 (docs/performance/tree_accuracy.md, "Acceleration only")
    ACC_KERNEL = "gravity_tree_acc"  # kernels/tree.py's function for ``acc``

    def acc(self, pos, vel, t):
        from ..kernels import tree as kernels

        g = np.zeros_like(pos)
        getattr(kernels, self.ACC_KERNEL)(pos, vel, *self.box.kernel_args(t), self.gm, g,
                                          self.theta, masses=self.masses,
                                          multipole=self.config.tree_multipole,
                                          work=self._work)
        return g

    def stress(self, pos, vel, t):
        """The tree's W at the solver's theta (kernels/tree.py, ``stress_tree``): one walk,
        its error that of the field (docs/validation/gravity_stress.md)."""
        from ..kernels.tree import stress_tree

        return stress_tree(pos, vel, *self.box.kernel_args(t), self.gm2, self.theta,
                           masses=self.masses, work=self._work)

    def update_is_cheaper(self, k: int, n: int) -> bool:
        # the update costs about 3 N k pair terms; a fresh tree about N times a per-particle
        # cost that grows only like log N: a number of changed particles, not a fraction
        return super().update_is_cheaper(k, n) and k <= TREE_DELTA_MAX_CHANGED


class TreeGravity32(TreeGravity):
    """``acc`` with the interaction lists summed in float32 (kernels/tree.py,
    ``gravity_tree_acc32``); as for direct32, only the acceleration: acc_jerk, the stress and
    the update stay float64, so only SEI takes it."""

    name = "tree32"
    precision = "float32"
    jerk_in_precision = False
    ACC_KERNEL = "gravity_tree_acc32"
