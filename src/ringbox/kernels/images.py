"""Shearing-periodic image arithmetic shared by every kernel."""

import math

import numba as nb

SHEAR = 1.5  # units.SHEAR, repeated here so kernels stay free of Python-level imports


def shear_offset(lx, ly, t):
    """y shift of the image at +lx, SHEAR lx t reduced into [0, ly)."""
    s = math.fmod(SHEAR * lx * t, ly)
    if s < 0.0:
        s += ly
    return s


@nb.njit(cache=True)
def wrap_inplace(pos, vel, lx, ly, offset):
    n_cross = 0
    hx = 0.5 * lx
    hy = 0.5 * ly
    for i in range(pos.shape[0]):
        k = math.floor((pos[i, 0] + hx) / lx)
        if k != 0:
            # leaving through +lx/2 (k = 1) is re-entering from the image at -lx: y += offset
            pos[i, 0] -= k * lx
            pos[i, 1] += k * offset
            vel[i, 1] += k * SHEAR * lx
            n_cross += 1
        pos[i, 1] -= ly * math.floor((pos[i, 1] + hy) / ly)
        # floor rounding can land exactly on +h; keep the half-open interval
        if pos[i, 0] >= hx:
            pos[i, 0] -= lx
            pos[i, 1] += offset
            vel[i, 1] += SHEAR * lx
            pos[i, 1] -= ly * math.floor((pos[i, 1] + hy) / ly)
        if pos[i, 1] >= hy:
            pos[i, 1] -= ly
    return n_cross


@nb.njit(inline="always")
def nearest_image(dx, dy, dvy, lx, ly, offset):
    """Map the raw separation r_j - r_i (and vy_j - vy_i) to j's nearest image."""
    k = -math.floor(dx / lx + 0.5)
    dx += k * lx
    dy -= k * offset
    dy -= ly * math.floor(dy / ly + 0.5)
    dvy -= k * SHEAR * lx
    return dx, dy, dvy
