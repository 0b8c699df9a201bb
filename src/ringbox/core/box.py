"""The shearing box: boundary wrapping and nearest images (docs/design.md section 2).

The box is [-lx/2, lx/2) x [-ly/2, ly/2), open in z. The image of the box at radial offset
``k lx`` is shifted in y by ``-SHEAR k lx t`` (mod ly) and moves with ``vy - SHEAR k lx``.
Like JAX-MD's ``space.py``, the box offers two operations: ``displacement`` (the nearest-image
separation and relative velocity of a pair) and ``wrap`` (put particles back into the box).
The numba versions used inside kernels live in :mod:`ringbox.core.kernels.images`; this module
is the readable array-level interface built on them, and every kernel takes the box from
``ShearingBox.kernel_args``. (It imports the compiled helpers on first use, so that the
registries and the config, which use the box, stay importable without numba.)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .units import SHEAR


def peculiar(pos: np.ndarray, vel: np.ndarray) -> np.ndarray:
    """Peculiar velocities (vx, vy + 1.5 x, vz) of full rotating-frame velocities."""
    u = np.array(vel, dtype=float)
    u[..., 1] += SHEAR * np.asarray(pos)[..., 0]
    return u


@dataclass(frozen=True)
class ShearingBox:
    lx: float
    ly: float

    def offset(self, t: float) -> float:
        """SHEAR lx t reduced into [0, ly): the image of the box at radial offset k lx sits at
        y - k offset (and moves with vy - SHEAR k lx)."""
        s = math.fmod(SHEAR * self.lx * t, self.ly)
        return s + self.ly if s < 0.0 else s

    def kernel_args(self, t: float) -> tuple[float, float, float]:
        """(lx, ly, offset(t)): the box as every compiled kernel takes it (kernels/images.py
        holds the rule they apply to it), from this one place."""
        return self.lx, self.ly, self.offset(t)

    def wrap(self, pos: np.ndarray, vel: np.ndarray, t: float) -> int:
        """Wrap particles into the box in place; returns how many crossed the radial boundary.

        A particle leaving through x = +lx/2 re-enters at x - lx with y shifted by +SHEAR lx t and
        vy raised by SHEAR lx, so its peculiar velocity is unchanged.
        """
        from .kernels.images import wrap_inplace

        return wrap_inplace(pos, vel, *self.kernel_args(t))

    def displacement(self, ri, rj, vi, vj, t):
        """Nearest-image separation r_j - r_i and relative velocity v_j - v_i, for arrays of pairs.

        j is replaced by its image at radial offset k lx with k chosen so |dx| <= lx/2; that image
        sits at y_j - SHEAR k lx t and moves with vy_j - SHEAR k lx. Returns (dr, dv, k).
        """
        ri, rj, vi, vj = (np.asarray(a, dtype=float) for a in (ri, rj, vi, vj))
        dr = rj - ri
        dv = vj - vi
        k = -np.rint(dr[..., 0] / self.lx)
        dr[..., 0] += k * self.lx
        dr[..., 1] -= k * self.offset(t)
        dr[..., 1] -= self.ly * np.rint(dr[..., 1] / self.ly)
        dv[..., 1] -= k * SHEAR * self.lx
        return dr, dv, k.astype(int)

    def wrap_y(self, y) -> np.ndarray:
        """y put into [-ly/2, ly/2) by the azimuthal period alone (points, not particles: no
        radial crossing, no velocity), as a new array."""
        return (np.asarray(y, dtype=float) + self.ly / 2) % self.ly - self.ly / 2

    def image(self, pos, k, t: float) -> np.ndarray:
        """Positions of the particles' image at radial offset k lx at time t, as a new array:
        x + k lx and y - k offset(t), the shift ``displacement`` gives an image, with y not
        wrapped (a caller with another y range wraps it there); any further column (z) is
        unchanged. ``k`` is an integer, or integers broadcasting against ``pos[..., 0]``.
        """
        img = np.array(pos, dtype=float)
        img[..., 0] += k * self.lx
        img[..., 1] -= k * self.offset(t)
        return img
