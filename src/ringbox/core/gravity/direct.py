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

    def stress(self, pos, vel, t):
        # the exact float64 pair sum
        from ..kernels.stress import stress_direct

        return stress_direct(pos, *self.box.kernel_args(t), self.gm2, *self.mass_args)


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

    def stress(self, pos, vel, t):
        # the same pair sum in float32: 2.9-3.3x faster (at N 21290 the float64 one was 11% of
        # a whole run), its error 1e-7-1e-6 of W, that of the rounded positions
        # (docs/validation/gravity_stress.md)
        from ..kernels.stress import stress_direct32

        return stress_direct32(pos, *self.box.kernel_args(t), self.gm2, *self.mass_args)

    def acc(self, pos, vel, t):
        g = np.empty_like(pos)
        self._kernels.gravity_direct_acc32(pos, *self.box.kernel_args(t), self.gm, g,
                                           *self.mass_args)
        return g
