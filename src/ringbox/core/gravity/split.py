"""The self-gravity split into a near and a far part, for SEI's multiple time steps
(integrators/sei.py, ``far_every`` > 1).

near(x) = sum over pairs closer than r_out of K(r) G m_j d / r^3 (kernels/near.py: K is 1
inside r_in = NEAR_INNER_FRACTION r_out and falls smoothly to 0 at r_out); far(x) = the bound
solver's full acceleration minus near(x), so near + far is the solver's own field, with its own
images and errors. The near part holds every close encounter and contact, and changes as fast
as they do; the far part, the wakes' pull from beyond r_out, changes on the shear's time
(about t_K / 10), so SEI kicks with it every few steps and with the near part every step.
"""

from __future__ import annotations

import numpy as np

# r_in / r_out: the changeover spans the outer half of the near sphere, the contact distance
# (1.48 r_h at r_h/2r_p 0.675) inside r_in at near_radius 3; the far kick's error at near_radius
# 2, 3, 4 with it: docs/validation/far_every.md
NEAR_INNER_FRACTION = 0.5
# the near sum's memory per particle: _cell_grid's cell of each particle, order, sorted
# positions and cell by place (48 bytes), near_acc's columns and weights (32); peak RSS growth
# of one call measured 75 bytes a particle at N 1e6
NEAR_BYTES = 80


class NearFarSplit:
    """The near and far parts of ``solver``'s field (bound to the same box and masses)."""

    def __init__(self, config, solver):
        from ..kernels import near as kernels

        self._kernels = kernels
        self.solver = solver
        self.box = solver.box
        self.r_out = float(config.near_radius)
        self.r_in = NEAR_INNER_FRACTION * self.r_out
        masses = solver.masses
        self._w = (np.full(config.n, solver.gm) if masses is None
                   else np.ascontiguousarray(solver.gm * masses))

    @staticmethod
    def memory_bytes(config) -> float:
        return float(config.n * NEAR_BYTES)

    def near(self, pos, t) -> np.ndarray:
        acc = np.empty_like(pos)
        self._kernels.near_acc(pos, *self.box.kernel_args(t), self.r_in, self.r_out, self._w,
                               acc)
        return acc

    def far(self, pos, vel, t) -> np.ndarray:
        g = self.solver.acc(pos, vel, t)
        g -= self.near(pos, t)
        return g
