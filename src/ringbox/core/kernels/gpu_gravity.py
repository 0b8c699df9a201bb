"""Direct-summation self-gravity on a CUDA GPU (numba.cuda): the sums of kernels/gravity.py,
one thread per target particle.

Each block's threads share a tile of TILE source particles in shared memory: every thread
loads one source of the tile, then all of them sum that tile's pair terms on their own target,
so each source is read from global memory once per block instead of once per thread. A thread
sums its own row only, in source order, so the result does not depend on the launch (and
there is no atomic, no race). The pair maths is kernels/gravity.py's, line for line: the
nearest image of kernels/images.py (ties to even, as np.rint), the same self-pair guard, the
same operations in the same order within a pair, so the float64 fields agree with the CPU
kernels to rounding (the CPU sums a row in SIMD lanes, this kernel in source order; the GPU
fuses multiplies and adds into FMAs). The float32 kernel rounds the absolute positions, the
box and the offset to float32 as gravity_direct_acc32 does and sums in float32; the CPU
kernel takes each pair once, this one each row in full, so the two differ by float32
rounding only.

Masses as in kernels/gravity.py: the weighted kernels take the source's m_j (gm = G), the
uniform ones none (gm = G m), the uniform specialisation compiled without the weight (so it is
the uniform path's arithmetic, not a multiply by 1).

numba.cuda is imported by ``kernels()`` at first use, never at import: importing ringbox
(and this module) needs no CUDA, and the environment (NUMBA_ENABLE_CUDASIM, the simulator)
is read when a solver is first built.
"""

from __future__ import annotations

import functools
import math
import warnings
from types import SimpleNamespace

import numpy as np

from ..units import SHEAR

# Sources per shared-memory tile, and threads per block (one thread loads one source): a
# multiple of the 32-thread warp, small enough that the float64 jerk kernel's seven tiles
# (7 x 128 x 8 B = 7 KiB) leave room for several blocks per multiprocessor, large enough to
# amortise each tile's two barriers over 128 pair terms. Not tuned: no GPU has measured it.
TILE = 128
_TINY = 1e-300  # kernels/gravity.py's self-pair guard, float64
_TINY32 = np.float32(1e-30)  # and float32's
# numba.cuda, bound by kernels() at first use. A module global, not a local of kernels(): the
# simulator runs a kernel with every global that is numba.cuda swapped for its fake module
# (threadIdx, shared arrays, barriers), and a closure's cell would escape that swap.
cuda = None


def cuda_module():
    """numba.cuda, imported now; ImportError when this numba has no CUDA target."""
    from numba import cuda

    return cuda


def cuda_available() -> bool:
    """Whether numba.cuda finds a GPU and its driver (or runs the simulator,
    NUMBA_ENABLE_CUDASIM=1); False also when numba has no CUDA target at all."""
    try:
        return bool(cuda_module().is_available())
    except ImportError:
        return False


def blocks(n: int) -> int:
    """The grid: one thread per particle, TILE a block."""
    return (n + TILE - 1) // TILE


@functools.cache
def kernels() -> SimpleNamespace:
    """The kernels, by name: ``acc_jerk64``, ``acc64`` and ``acc32``, each a pair (uniform,
    weighted) of numba.cuda kernels compiled at their first launch. Their arguments:
    acc_jerk64[grid, TILE](pos, vel, w, lx, ly, inv_lx, inv_ly, offset, gm, acc, jerk),
    acc64[grid, TILE](pos, w, lx, ly, inv_lx, inv_ly, offset, gm, acc) and acc32 as acc64 with
    lx ... offset float32 and w float32; pos, vel (N, 3) float64 device arrays, acc and jerk
    (N, 3) float64 outputs (overwritten), w the masses (N,) in the weighted kernels (ignored
    by the uniform ones: pass any 1-element array)."""
    global cuda
    from numba import config, float32, float64
    from numba.core.errors import NumbaPerformanceWarning

    cuda = cuda_module()
    # one thread a particle gives fewer than numba's 128 blocks below N = 16384, most of
    # ringbox's runs: intended, and numba would warn at every launch
    warnings.filterwarnings("ignore", message=r"Grid size \d+ will likely result in GPU",
                            category=NumbaPerformanceWarning)

    if config.ENABLE_CUDASIM:
        # the simulator runs the kernels as Python and has no libdevice; numpy's rint and
        # sqrt keep a float32's type (math.sqrt would return a Python float)
        rint64, rint32, sqrt32 = np.rint, np.rint, np.sqrt
    else:
        from numba.cuda import libdevice

        # one instruction each (cvt.rni, round to nearest even as np.rint); np.rint itself
        # does not compile for the device
        rint64, rint32, sqrt32 = libdevice.rint, libdevice.rintf, math.sqrt

    def device(fn):
        return cuda.jit(device=True)(fn)

    @device
    def image64(dx, dy, lx, ly, inv_lx, inv_ly, offset):
        k = -rint64(dx * inv_lx)
        dx += k * lx
        dy -= k * offset
        dy -= ly * rint64(dy * inv_ly)
        return dx, dy, k

    @device
    def image32(dx, dy, lx, ly, inv_lx, inv_ly, offset):
        k = -rint32(dx * inv_lx)
        dx += k * lx
        dy -= k * offset
        dy -= ly * rint32(dy * inv_ly)
        return dx, dy

    @device
    def rinv64(r2):
        # max(r2, _TINY) as a branch (the same, NaN aside): numba.cuda's max did not compile
        # to PTX without a driver, and tests/test_gpu_gravity.py compiles the kernels without one
        if r2 < _TINY:
            r2 = _TINY
        rinv = 1.0 / math.sqrt(r2)
        if r2 == _TINY:
            rinv = 0.0
        return rinv

    @device
    def pair_jerk64(dx, dy, dz, dvx, dvy, dvz):
        rinv = rinv64(dx * dx + dy * dy + dz * dz)
        rinv2 = rinv * rinv
        rinv3 = rinv * rinv2
        rv3 = 3.0 * (dx * dvx + dy * dvy + dz * dvz) * rinv2
        return (dx * rinv3, dy * rinv3, dz * rinv3,
                (dvx - rv3 * dx) * rinv3, (dvy - rv3 * dy) * rinv3, (dvz - rv3 * dz) * rinv3)

    @device
    def pair_acc64(dx, dy, dz):
        rinv = rinv64(dx * dx + dy * dy + dz * dz)
        rinv3 = rinv * rinv * rinv
        return dx * rinv3, dy * rinv3, dz * rinv3

    @device
    def pair_acc32(dx, dy, dz):
        r2 = dx * dx + dy * dy + dz * dz
        if r2 < _TINY32:
            r2 = _TINY32
        rinv = float32(1.0) / sqrt32(r2)
        if r2 == _TINY32:
            rinv = float32(0.0)
        rinv3 = rinv * rinv * rinv
        return dx * rinv3, dy * rinv3, dz * rinv3

    @device
    def tile_count(n, start):
        m = n - start
        return TILE if m > TILE else m

    def make_acc_jerk64(weighted):
        @cuda.jit
        def acc_jerk64(pos, vel, w, lx, ly, inv_lx, inv_ly, offset, gm, acc, jerk):
            sx = cuda.shared.array(TILE, float64)
            sy = cuda.shared.array(TILE, float64)
            sz = cuda.shared.array(TILE, float64)
            svx = cuda.shared.array(TILE, float64)
            svy = cuda.shared.array(TILE, float64)
            svz = cuda.shared.array(TILE, float64)
            sw = cuda.shared.array(TILE, float64)
            n = pos.shape[0]
            t = cuda.threadIdx.x
            i = cuda.blockIdx.x * TILE + t
            live = i < n  # a thread past the end still loads tiles and meets the barriers
            ii = i if live else 0
            xi, yi, zi = pos[ii, 0], pos[ii, 1], pos[ii, 2]
            vxi, vyi, vzi = vel[ii, 0], vel[ii, 1], vel[ii, 2]
            ax = ay = az = jx = jy = jz = 0.0
            for start in range(0, n, TILE):
                j = start + t
                if j < n:
                    sx[t], sy[t], sz[t] = pos[j, 0], pos[j, 1], pos[j, 2]
                    svx[t], svy[t], svz[t] = vel[j, 0], vel[j, 1], vel[j, 2]
                    if weighted:
                        sw[t] = w[j]
                cuda.syncthreads()
                if live:
                    for c in range(tile_count(n, start)):
                        dx, dy, k = image64(sx[c] - xi, sy[c] - yi, lx, ly, inv_lx, inv_ly,
                                            offset)
                        dvy = (svy[c] - vyi) - k * SHEAR * lx
                        px, py, pz, qx, qy, qz = pair_jerk64(dx, dy, sz[c] - zi, svx[c] - vxi,
                                                             dvy, svz[c] - vzi)
                        if weighted:
                            wj = sw[c]
                            px, py, pz = wj * px, wj * py, wj * pz
                            qx, qy, qz = wj * qx, wj * qy, wj * qz
                        ax += px
                        ay += py
                        az += pz
                        jx += qx
                        jy += qy
                        jz += qz
                cuda.syncthreads()  # the tile is read by all before any thread overwrites it
            if live:
                acc[i, 0] = gm * ax
                acc[i, 1] = gm * ay
                acc[i, 2] = gm * az
                jerk[i, 0] = gm * jx
                jerk[i, 1] = gm * jy
                jerk[i, 2] = gm * jz

        return acc_jerk64

    def make_acc64(weighted):
        @cuda.jit
        def acc64(pos, w, lx, ly, inv_lx, inv_ly, offset, gm, acc):
            sx = cuda.shared.array(TILE, float64)
            sy = cuda.shared.array(TILE, float64)
            sz = cuda.shared.array(TILE, float64)
            sw = cuda.shared.array(TILE, float64)
            n = pos.shape[0]
            t = cuda.threadIdx.x
            i = cuda.blockIdx.x * TILE + t
            live = i < n
            ii = i if live else 0
            xi, yi, zi = pos[ii, 0], pos[ii, 1], pos[ii, 2]
            ax = ay = az = 0.0
            for start in range(0, n, TILE):
                j = start + t
                if j < n:
                    sx[t], sy[t], sz[t] = pos[j, 0], pos[j, 1], pos[j, 2]
                    if weighted:
                        sw[t] = w[j]
                cuda.syncthreads()
                if live:
                    for c in range(tile_count(n, start)):
                        dx, dy, _k = image64(sx[c] - xi, sy[c] - yi, lx, ly, inv_lx, inv_ly,
                                             offset)
                        px, py, pz = pair_acc64(dx, dy, sz[c] - zi)
                        if weighted:
                            wj = sw[c]
                            px, py, pz = wj * px, wj * py, wj * pz
                        ax += px
                        ay += py
                        az += pz
                cuda.syncthreads()
            if live:
                acc[i, 0] = gm * ax
                acc[i, 1] = gm * ay
                acc[i, 2] = gm * az

        return acc64

    def make_acc32(weighted):
        @cuda.jit
        def acc32(pos, w, lx, ly, inv_lx, inv_ly, offset, gm, acc):
            sx = cuda.shared.array(TILE, float32)
            sy = cuda.shared.array(TILE, float32)
            sz = cuda.shared.array(TILE, float32)
            sw = cuda.shared.array(TILE, float32)
            n = pos.shape[0]
            t = cuda.threadIdx.x
            i = cuda.blockIdx.x * TILE + t
            live = i < n
            ii = i if live else 0
            # the absolute positions rounded, then differences in float32: gravity_direct_acc32
            xi, yi, zi = float32(pos[ii, 0]), float32(pos[ii, 1]), float32(pos[ii, 2])
            ax = ay = az = float32(0.0)
            for start in range(0, n, TILE):
                j = start + t
                if j < n:
                    sx[t] = float32(pos[j, 0])
                    sy[t] = float32(pos[j, 1])
                    sz[t] = float32(pos[j, 2])
                    if weighted:
                        sw[t] = w[j]
                cuda.syncthreads()
                if live:
                    for c in range(tile_count(n, start)):
                        dx, dy = image32(sx[c] - xi, sy[c] - yi, lx, ly, inv_lx, inv_ly,
                                         offset)
                        px, py, pz = pair_acc32(dx, dy, sz[c] - zi)
                        if weighted:
                            wj = sw[c]
                            px, py, pz = wj * px, wj * py, wj * pz
                        ax += px
                        ay += py
                        az += pz
                cuda.syncthreads()
            if live:
                acc[i, 0] = gm * float64(ax)
                acc[i, 1] = gm * float64(ay)
                acc[i, 2] = gm * float64(az)

        return acc32

    return SimpleNamespace(
        acc_jerk64=(make_acc_jerk64(False), make_acc_jerk64(True)),
        acc64=(make_acc64(False), make_acc64(True)),
        acc32=(make_acc32(False), make_acc32(True)),
    )
