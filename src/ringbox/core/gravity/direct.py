"""Direct summation over nearest images (kernels/gravity.py): the exact reference, and its
float32 variant for SEI's kick."""

from __future__ import annotations

import numpy as np

from .base import GravitySolver


class DirectGravity(GravitySolver):
    """Every pair once, through the image nearest to the particle it acts on."""

    name = "direct"
    gravity = "direct"

    def __init__(self, config, box, masses=None):
        super().__init__(config, box, masses)
        from ..kernels import gravity as kernels

        self._kernels = kernels

    def acc_jerk(self, pos, vel, t):
        g = np.zeros_like(pos)
        jg = np.zeros_like(pos)
        self._kernels.gravity_direct(pos, vel, *self.box.kernel_args(t), self.gm, g, jg,
                                     *self.mass_args)
        return g, jg

    def acc(self, pos, vel, t):
        # the acceleration-only kernel: 1.1-1.2x faster than acc + jerk at N = 1600-5052, one
        # thread (benchmarks/bench_sei.py)
        g = np.empty_like(pos)
        self._kernels.gravity_direct_acc(pos, *self.box.kernel_args(t), self.gm, g,
                                         *self.mass_args)
        return g

    STRESS_KERNEL = "stress_direct"  # kernels/stress.py's sum for ``stress``: exact, float64

    def stress(self, pos, vel, t):
        from ..kernels import stress as kernels

        return getattr(kernels, self.STRESS_KERNEL)(pos, *self.box.kernel_args(t), self.gm2,
                                                    *self.mass_args)


class DirectGravity32(DirectGravity):
    """``acc`` in float32 pair arithmetic, each pair once (3.4-5x the float64 kernel;
    accuracy: docs/validation/accuracy.md). Only the acceleration: acc_jerk stays float64, so
    only integrators that kick with the acceleration alone (SEI) take it."""

    name = "direct32"
    precision = "float32"
    jerk_in_precision = False
    RANGE_BYTES = 12  # gravity_direct_acc32's buffer: 3 float32 per particle and range

    MASS32_BYTES = 4  # with unequal masses, the kernel's float32 copy of them per particle

    @classmethod
    def memory_bytes(cls, config, masses: bool = False) -> float:
        from ..kernels.gravity import ACC32_MAX_RANGES, ACC32_PARTICLES_PER_RANGE

        n = config.n
        return (super().memory_bytes(config, masses) + float(n * cls.MASS32_BYTES * masses)
                + float(n * cls.RANGE_BYTES
                        * max(1, min(ACC32_MAX_RANGES, n // ACC32_PARTICLES_PER_RANGE))))

    # the same pair sum in float32: 2.7-2.8x faster (at N 21290 the float64 one was 11% of a
    # whole run), its error at most 4e-7 of max |W|, that of the rounded positions
    # (docs/validation/gravity_stress.md)
    STRESS_KERNEL = "stress_direct32"

    def acc(self, pos, vel, t):
        g = np.empty_like(pos)
        self._kernels.gravity_direct_acc32(pos, *self.box.kernel_args(t), self.gm, g,
                                           *self.mass_args)
        return g


class SubregionGravity(DirectGravity):
    """The paper's nine-subregion window (kernels/subregion.py): the direct float64 sum with
    each particle's window centred on its subregion, to measure that method against the
    nearest image. Collisions are followed by a fresh sum (no O(N k) update), and the stress
    keeps the nearest image (the viscosity's definition)."""

    name = "subregion"
    gravity = "subregion"

    def __init__(self, config, box, masses=None):
        super().__init__(config, box, masses)
        from ..kernels import subregion

        self._subregion = subregion

    def acc_jerk(self, pos, vel, t):
        g = np.zeros_like(pos)
        jg = np.zeros_like(pos)
        self._subregion.gravity_subregion(pos, vel, *self.box.kernel_args(t), self.gm, g, jg,
                                          *self.mass_args)
        return g, jg

    def acc(self, pos, vel, t):
        return self.acc_jerk(pos, vel, t)[0]

    def update_is_cheaper(self, k: int, n: int) -> bool:
        return False


class SubregionGravity32(SubregionGravity):
    """``acc`` of the paper's window in float32 pair arithmetic, each row in full (1.5x the
    float32 nearest-image kernel's time at N 5054, which takes each pair once; one thread);
    SEI only, as direct32."""

    name = "subregion32"
    precision = "float32"
    jerk_in_precision = False

    def acc(self, pos, vel, t):
        g = np.empty_like(pos)
        self._subregion.gravity_subregion_acc32(pos, *self.box.kernel_args(t), self.gm, g,
                                                *self.mass_args)
        return g
