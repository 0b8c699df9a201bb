"""The linear Hill terms of Eq. (2) (Omega = 1): a = A x + B v + g, and their jerk."""

import numpy as np

from ..units import SHEAR

# tidal term diag(2 q, 0, -1) with q = SHEAR, so 3 x for Kepler; Coriolis -2 Omega x v
TIDAL = np.diag([2.0 * SHEAR, 0.0, -1.0])
CORIOLIS = np.array([[0.0, 2.0, 0.0], [-2.0, 0.0, 0.0], [0.0, 0.0, 0.0]])


def total_acc(pos, vel, g):
    """Full acceleration of Eq. (2): tidal + Coriolis + self-gravity g."""
    a = g.copy()
    a[:, 0] += 2.0 * vel[:, 1] + 2.0 * SHEAR * pos[:, 0]
    a[:, 1] -= 2.0 * vel[:, 0]
    a[:, 2] -= pos[:, 2]
    return a


def total_jerk(vel, acc, jg):
    """Time derivative of Eq. (2): A v + B a + dg/dt, with a the full acceleration."""
    j = jg.copy()
    j[:, 0] += 2.0 * acc[:, 1] + 2.0 * SHEAR * vel[:, 0]
    j[:, 1] -= 2.0 * acc[:, 0]
    j[:, 2] -= vel[:, 2]
    return j


def derivatives(pos, vel, g, jg):
    """Full acceleration and jerk of Eq. (2) at a state whose self-gravity is g, jg."""
    a = total_acc(pos, vel, g)
    return a, total_jerk(vel, a, jg)
