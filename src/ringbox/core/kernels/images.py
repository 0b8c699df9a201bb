"""Shearing-periodic image arithmetic shared by every kernel (the compiled half of box.py:
``ShearingBox.offset`` gives the offset these take, ``kernel_args`` the whole box)."""

import math

import numba as nb
import numpy as np

from ..units import SHEAR


@nb.njit(cache=True)
def wrap_inplace(pos, vel, lx, ly, offset):
    """Put particles into [-lx/2, lx/2) x [-ly/2, ly/2); returns the radial crossings.

    Leaving through x = +lx/2 is re-entering from the image at -lx: y += offset, vy += SHEAR lx.
    Only particles actually outside move (floor((x + lx/2)/lx) can round up just inside a
    face), and a final check per face keeps the interval half-open.
    """
    n_cross = 0
    hx = 0.5 * lx
    hy = 0.5 * ly
    for i in range(pos.shape[0]):
        x0 = pos[i, 0]
        if x0 >= hx or x0 < -hx:
            k = math.floor((x0 + hx) / lx)
            pos[i, 0] -= k * lx
            pos[i, 1] += k * offset
            vel[i, 1] += k * SHEAR * lx
            if pos[i, 0] >= hx:
                pos[i, 0] -= lx
                pos[i, 1] += offset
                vel[i, 1] += SHEAR * lx
            elif pos[i, 0] < -hx:
                pos[i, 0] += lx
                pos[i, 1] -= offset
                vel[i, 1] -= SHEAR * lx
            if pos[i, 0] != x0:
                n_cross += 1
        y = pos[i, 1]
        if y >= hy or y < -hy:
            y -= ly * math.floor((y + hy) / ly)
            if y >= hy:
                y -= ly
            elif y < -hy:
                y += ly
            pos[i, 1] = y
    return n_cross


@nb.njit(inline="always")
def nearest_image_xy(dx, dy, lx, ly, inv_lx, inv_ly, offset):
    """The positional half of ``nearest_image``: (dx, dy, k), in the arguments' own precision
    (the float32 kernel takes it so that no float64 enters its vectorised loop)."""
    k = -np.rint(dx * inv_lx)  # inv_lx = 1 / lx: a multiply keeps the gravity loop fast
    dx += k * lx
    dy -= k * offset
    dy -= ly * np.rint(dy * inv_ly)
    return dx, dy, k


@nb.njit(inline="always")
def nearest_image(dx, dy, dvy, lx, ly, inv_lx, inv_ly, offset):
    """Map the raw separation r_j - r_i (and vy_j - vy_i) to j's image in the box-sized window
    centred on i (the paper's nine-subregion rule centres it on i's subregion instead:
    kernels/subregion.py); returns (dx, dy, dvy, k), k the image's radial index. Every kernel
    uses this one rule (ties round to even, as np.rint does)."""
    dx, dy, k = nearest_image_xy(dx, dy, lx, ly, inv_lx, inv_ly, offset)
    dvy -= k * SHEAR * lx
    return dx, dy, dvy, k
