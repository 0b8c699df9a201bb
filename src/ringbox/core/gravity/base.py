"""The interface every self-gravity solver implements.

A solver is bound to the box once; each call takes a state (positions, full rotating-frame
velocities) and the time, which fixes the shearing images' offset. Integrators ask for
- ``acc_jerk``: the acceleration and its time derivative (Hermite, and every start);
- ``acc``: the acceleration alone (SEI's kick), None when there is no self-gravity;
- ``update``: acc and jerk brought up to date after collisions changed a few particles;
and analysis asks for
- ``stress``: the pair virial W = [W_xx, W_xy, W_yy] of self-gravity (the gravitational part
  of the angular-momentum flux; kernels/stress.py has the definition and signs).
The kernels' box arguments come from ``ShearingBox.kernel_args``.

Masses: ``solver(config, box, masses)`` binds per-particle masses (N,), in Hill units (the
uniform mass is units.MASS); None binds the uniform mass units.MASS. Every kernel call then
goes through ``self.gm`` and ``self.mass_args``: (G m, ()) for equal masses, today's path and
bits; (G, (masses,)) for unequal ones, each pair term weighted by its source's mass. An array
whose entries are all equal takes the equal-mass path with its own m (bit for bit the same
as None when that m is units.MASS), so a caller may always pass arrays.
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from .. import units


def bind_masses(masses, n: int) -> tuple[float, tuple]:
    """(gm, mass_args) for the kernels from per-particle masses: None or all equal, the
    equal-mass path (G m, ()); else (G, (masses as a contiguous float64 copy,)). Raises
    ValueError for an array that is not (n,), finite and positive."""
    if masses is None:
        return units.G * units.MASS, ()
    m = np.array(masses, dtype=np.float64, copy=True).reshape(-1)
    if np.shape(masses) != (n,):
        raise ValueError(f"masses must have shape ({n},), not {np.shape(masses)}")
    if not (np.all(np.isfinite(m)) and np.all(m > 0.0)):
        raise ValueError("masses must be finite and positive")
    if m.size == 0:
        return units.G * units.MASS, ()
    if np.all(m == m[0]):
        return units.G * float(m[0]), ()
    m.setflags(write=False)
    return units.G, (m,)

# Above this fraction of particles changed by collisions in one step, a fresh O(N^2) sum is
# cheaper than the O(N k) update (measured at N = 2460: the update costs 0.31 of a fresh sum
# at k/N = 0.12, 0.57 at 0.24, 0.76 at 0.37; benchmarks/bench_delta.py).
DELTA_MAX_FRACTION = 0.5
MASS_BYTES = 8  # the solver's own float64 copy of unequal masses, per particle


class GravitySolver:
    """Base class: ``name`` (the registry key), and the RingConfig values that select it."""

    name: ClassVar[str]
    gravity: ClassVar[str]  # RingConfig.gravity
    precision: ClassVar[str] = "float64"  # RingConfig.gravity_precision
    # whether acc_jerk is computed in ``precision`` (False: only ``acc`` is, acc_jerk is the
    # float64 sum, so an integrator that steps with the jerk cannot use this solver)
    jerk_in_precision: ClassVar[bool] = True
    active: ClassVar[bool] = True  # False: no self-gravity (nothing to kick, nothing to update)

    def __init__(self, config, box, masses=None):
        self.config = config
        self.box = box
        # gm multiplies every kernel's sum; mass_args, () or (masses,), ends every kernel call
        self.gm, self.mass_args = bind_masses(masses, config.n)
        from ..kernels.gravity import gravity_delta  # at bind time: the registry stays light

        self._gravity_delta = gravity_delta

    @property
    def masses(self) -> np.ndarray | None:
        """The per-particle masses the kernels weight by (read-only), None when all are equal
        (then ``gm`` = G m)."""
        return self.mass_args[0] if self.mass_args else None

    @classmethod
    def available(cls) -> bool:
        """Whether this process can build the solver (the GPU ones need a CUDA GPU)."""
        return True

    @classmethod
    def config_problem(cls, config, integrator) -> str | None:
        """What is wrong with this solver's own RingConfig keys for ``integrator`` (its
        class), as the sentence of a ConfigError, or None."""
        return None

    @classmethod
    def memory_bytes(cls, config, masses: bool = False) -> float:
        """Peak memory of this solver's own arrays beyond the particles' (core/memory.py);
        masses: whether it is bound to unequal masses (its copy of them, MASS_BYTES each)."""
        return float(config.n * MASS_BYTES) if masses else 0.0

    def acc_jerk(self, pos, vel, t) -> tuple[np.ndarray, np.ndarray]:
        raise NotImplementedError

    def acc(self, pos, vel, t) -> np.ndarray | None:
        return self.acc_jerk(pos, vel, t)[0]

    @property
    def gm2(self) -> float:
        """The stress kernels' factor: G m^2 with equal masses (the pair has two masses; gm is
        G m), G with per-particle masses (each pair term then weighted by m_i m_j)."""
        return self.gm if self.mass_args else self.gm * self.gm / units.G

    def stress(self, pos, vel, t) -> np.ndarray:
        """[W_xx, W_xy, W_yy] (3,) float64, W_ab = sum over pairs i < j of (r_i - r_j*)_a
        F_ij,b = - sum_{i<j} G m_i m_j d_a d_b / |d|^3, d = r_j* - r_i, r_j* the image of j
        nearest to i (the force's rule), F_ij the force on i from j; Hill units, the bound
        masses. Not divided by the box area: the pressure tensor's part is W / (lx ly)."""
        raise NotImplementedError

    def update_is_cheaper(self, k: int, n: int) -> bool:
        """Whether the O(N k) update beats a fresh evaluation for k changed of n particles."""
        return k <= DELTA_MAX_FRACTION * n

    def update(self, pos, vel, old_pos, old_vel, changed, t, g, jg):
        """(g, jg) at (pos, vel) after the particles ``changed`` moved from old_pos, old_vel:
        g, jg updated in place by exact pair terms when that is cheaper, else a fresh
        evaluation."""
        if self.update_is_cheaper(len(changed), len(pos)):
            self._gravity_delta(pos, vel, old_pos, old_vel, changed, *self.box.kernel_args(t),
                                self.gm, g, jg, *self.mass_args)
            return g, jg
        return self.acc_jerk(pos, vel, t)
