"""Symplectic epicyclic integrator (SEI, Rein & Tremaine 2011, MNRAS 415, 3168).

Hill's equations split into a part solved exactly and a kick: H = H_0 + Phi, with H_0 the free
motion (tides and Coriolis: epicycles in x-y, a harmonic oscillation in z) and Phi the
self-gravity. One step of size h is drift(h/2) kick(h) drift(h/2) (DKD): the kick adds h g to
the velocities, g the self-gravity at the drifted positions, evaluated once per step. Each part
is a symplectic map, the composition is symmetric, hence time-reversible and second order; a
free particle (g = 0) is integrated exactly for any h.

The free solution (Omega = 1, see tests/test_epicycle.py): with the guiding centre
b = 4 x + 2 vy and the epicycle vector (X, Y) = (x - b, vx), (X, Y) turns clockwise at unit rate,
and
    x = b + X,  vx = Y,  vy = -1.5 b - 2 X,  y(t + h) = y(t) - 1.5 b h + 2 (Y(t + h) - Y(t));
(z, vz) turns the same way. A rotation by -h is applied as three shears (x += -tan(h/2) y,
y += sin(h) x, x += -tan(h/2) y), as REBOUND does: each shear is exactly invertible, so the
rotation stays area-preserving to round-off and drift(-h) undoes drift(h) to round-off.
"""

from __future__ import annotations

import math

import numba as nb

from ..kernels.images import SHEAR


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


def sei_step(pos, vel, h, gravity):
    """One DKD step of size h from (pos, vel); returns (x1, v1, g), new arrays.

    ``gravity(x_mid, v_mid)`` returns the self-gravity acceleration at the drifted state, at
    the time h/2 later (the image offsets of that time); it may be None (no self-gravity).
    v_mid is passed for gravity kernels that also compute a jerk (the tree); the kick needs
    only the acceleration.
    g is what the kick used (None without gravity).
    """
    x1 = pos.copy()
    v1 = vel.copy()
    drift(x1, v1, 0.5 * h)
    g = None
    if gravity is not None:
        g = gravity(x1, v1)
        kick(v1, g, h)
    drift(x1, v1, 0.5 * h)
    return x1, v1, g
