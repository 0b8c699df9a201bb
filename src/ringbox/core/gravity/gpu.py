"""Direct summation over nearest images on a CUDA GPU (kernels/gpu_gravity.py): the direct
solvers' sums, one GPU thread per particle; ``gpu32`` its float32 variant for SEI's kick.

Needs numba's CUDA target and a GPU with its driver, or numba's simulator
(NUMBA_ENABLE_CUDASIM=1, how the tests run it); a RingConfig that names it is valid anywhere,
the solver refuses to be built where there is none. The stress and the update after
collisions are the CPU's float64 sums (diagnostics, and a few changed rows).
"""

from __future__ import annotations

import numpy as np

from .base import GravitySolver

UNAVAILABLE = ("gravity = 'gpu' needs a CUDA GPU and driver (numba.cuda.is_available() is "
               "False); use gravity = 'direct' or 'tree'.")
NO_CUDA_TARGET = ("gravity = 'gpu' needs numba's CUDA target, which this numba lacks "
                  "(pip install 'ringbox[gpu]'); use gravity = 'direct' or 'tree'.")


class GpuGravity(GravitySolver):
    """The direct sum on the GPU, each particle's row by one thread, every other particle
    through the image nearest to it (float64: DirectGravity's fields to rounding)."""

    name = "gpu"
    gravity = "gpu"
    _acc_kernel = "acc64"  # kernels().acc64 or acc32: what ``acc`` launches
    _weights_dtype = np.float64

    def __init__(self, config, box, masses=None):
        super().__init__(config, box, masses)
        from ..config import ConfigError
        from ..kernels import gpu_gravity as kernels

        try:
            cuda = kernels.cuda_module()
        except ImportError:
            raise ConfigError(NO_CUDA_TARGET) from None
        if not cuda.is_available():
            raise ConfigError(UNAVAILABLE)
        self._cuda = cuda
        self._kernels = kernels
        compiled = kernels.kernels()
        weighted = bool(self.mass_args)
        self._acc_jerk = compiled.acc_jerk64[weighted]
        self._acc = getattr(compiled, self._acc_kernel)[weighted]
        # the masses go to the device once, at bind time (collisions change no mass); the
        # uniform kernels ignore theirs
        w = self.masses if weighted else np.zeros(1)
        self._w64 = cuda.to_device(np.ascontiguousarray(w, dtype=np.float64))
        self._w_acc = (self._w64 if self._weights_dtype is np.float64
                       else cuda.to_device(np.asarray(w, dtype=self._weights_dtype)))

    @classmethod
    def available(cls) -> bool:
        """Whether this process can build the solver: numba.cuda finds a GPU and driver (or
        runs the simulator). Imports numba.cuda."""
        from ..kernels.gpu_gravity import cuda_available

        return cuda_available()

    # Host memory: the base's copy of the masses only. Each call's device arrays (pos, vel,
    # acc, jerk: 96 bytes a particle at most, and the masses once) live in GPU memory, which
    # the preflight (core/memory.py) does not count.

    def _box(self, t):
        lx, ly, offset = self.box.kernel_args(t)
        return lx, ly, 1.0 / lx, 1.0 / ly, offset

    def _acc_box(self, t):
        return self._box(t)

    def _launch(self, kernel, n, *args):
        if n:  # a grid of no blocks is a launch error
            kernel[self._kernels.blocks(n), self._kernels.TILE](*args)

    # Positions (and velocities) go host -> device and the fields back at every call: the
    # state lives on the host, where the drift, the kick and the collision search run.
    # Keeping the state on the device between steps is a later step.
    def acc_jerk(self, pos, vel, t):
        cuda = self._cuda
        n = len(pos)
        d_pos = cuda.to_device(np.ascontiguousarray(pos, dtype=np.float64))
        d_vel = cuda.to_device(np.ascontiguousarray(vel, dtype=np.float64))
        d_acc = cuda.device_array((n, 3), dtype=np.float64)
        d_jerk = cuda.device_array((n, 3), dtype=np.float64)
        self._launch(self._acc_jerk, n, d_pos, d_vel, self._w64, *self._box(t), self.gm, d_acc,
                     d_jerk)
        return d_acc.copy_to_host(), d_jerk.copy_to_host()

    def acc(self, pos, vel, t):
        cuda = self._cuda
        n = len(pos)
        d_pos = cuda.to_device(np.ascontiguousarray(pos, dtype=np.float64))
        d_acc = cuda.device_array((n, 3), dtype=np.float64)
        self._launch(self._acc, n, d_pos, self._w_acc, *self._acc_box(t), self.gm, d_acc)
        return d_acc.copy_to_host()

    def stress(self, pos, vel, t):
        # the CPU's exact float64 pair sum (DirectGravity's): a diagnostic, not a kick
        from ..kernels.stress import stress_direct

        return stress_direct(pos, *self.box.kernel_args(t), self.gm2, *self.mass_args)

    # update: the base class's, the CPU's O(N k) correction (kernels/gravity.py,
    # gravity_delta) below DELTA_MAX_FRACTION, else a fresh acc_jerk on the GPU; that
    # threshold was measured for the CPU sum, not for this one.


class GpuGravity32(GpuGravity):
    """``acc`` in float32 pair arithmetic on the GPU, as ``direct32`` on the CPU; acc_jerk
    stays float64, so only integrators that kick with the acceleration alone (SEI) take it."""

    name = "gpu32"
    precision = "float32"
    jerk_in_precision = False
    _acc_kernel = "acc32"
    _weights_dtype = np.float32

    def _acc_box(self, t):
        # rounded as gravity_direct_acc32 rounds them: 1 / lx in float64, then to float32
        f = np.float32
        lx, ly, inv_lx, inv_ly, offset = self._box(t)
        return f(lx), f(ly), f(inv_lx), f(inv_ly), f(offset)
