"""The exact free motion of Hill's equations (SEI's drift) and the kick, compiled.

The free solution (Omega = 1, see tests/test_epicycle.py): with the guiding centre
b = 4 x + 2 vy and the epicycle vector (X, Y) = (x - b, vx), (X, Y) turns clockwise at unit rate,
and
    x = b + X,  vx = Y,  vy = -1.5 b - 2 X,  y(t + h) = y(t) - 1.5 b h + 2 (Y(t + h) - Y(t));
(z, vz) turns the same way. A rotation by -h is applied as three shears (x += -tan(h/2) y,
y += sin(h) x, x += -tan(h/2) y), as REBOUND does: each shear is exactly invertible, so the
rotation stays area-preserving to round-off and drift(-h) undoes drift(h) to round-off.
"""

import math

import numba as nb

from .images import SHEAR


@nb.njit(cache=True)
def drift(pos, vel, h):
    """Advance (pos, vel) in place by h under Hill's equations without self-gravity (exact)."""
    t = math.tan(0.5 * h)
    s = math.sin(h)
    for i in range(pos.shape[0]):
        # vertical: (z, vz) rotates by -h
        z = pos[i, 2]
        vz = vel[i, 2]
        z += t * vz
        vz -= s * z
        z += t * vz
        pos[i, 2] = z
        vel[i, 2] = vz
        # radial-azimuthal: the epicycle vector (X, Y) rotates by -h about the guiding centre
        b = 4.0 * pos[i, 0] + 2.0 * vel[i, 1]
        x_ep = pos[i, 0] - b
        y_ep = vel[i, 0]
        y_old = y_ep
        x_ep += t * y_ep
        y_ep -= s * x_ep
        x_ep += t * y_ep
        pos[i, 0] = b + x_ep
        pos[i, 1] += -SHEAR * b * h + 2.0 * (y_ep - y_old)
        vel[i, 0] = y_ep
        vel[i, 1] = -SHEAR * b - 2.0 * x_ep


@nb.njit(cache=True)
def kick(vel, g, h):
    """vel += h g in place."""
    for i in range(vel.shape[0]):
        for d in range(3):
            vel[i, d] += h * g[i, d]
