"""4th-order Hermite predictor-corrector (Makino & Aarseth 1992) for Hill's equations.

Predictor: x_p = x + h v + h^2 a/2 + h^3 j/6, v_p = v + h a + h^2 j/2, with a, j the full
acceleration and jerk of Eq. (2). Self-gravity g and its jerk are evaluated once, at the predicted
state (the expensive part). Corrector, the time-symmetric form:

    v1 = v0 + h/2 (a0 + a1) + h^2/12 (j0 - j1)
    x1 = x0 + h/2 (v0 + v1) + h^2/12 (a0 - a1)

The Coriolis term makes a1 depend on v1 (and the tidal term on x1), so the corrector is implicit.
Those terms are linear: a1 = A x1 + B v1 + g1 and j1 = A v1 + B a1 + jg1 with constant 3x3
matrices A (tidal) and B (Coriolis). The corrector is therefore one 6x6 linear system, the same
for every particle, which is solved exactly each step instead of iterated: the Hill part is
treated implicitly and exactly, gravity explicitly at the predicted state as in the standard
scheme. For free particles (no gravity) the step is then the (2,2) Pade approximant of the exact
epicyclic propagator, which keeps the epicycle's amplitude and errs only in phase, O(h^4).

Step size (Eq. 10 and two bounds, all named in RingConfig):
    h = min( alpha min_i |a_i|/|da_i/dt|,  dt_max,  eta_coll 2 r_p / (2 max_i |u_i|) )
with a the full acceleration of Eq. (2) and u the peculiar velocity. Eq. 10 collapses where a
particle's |a| passes near zero (the tidal, Coriolis and gravity terms cancel) though nothing
there changes fast; ``hermite_step = "aarseth"`` replaces its first term by Aarseth's criterion
(Makino & Aarseth 1992, Eq. 7),
    h_i = sqrt( eta_aarseth (|a| |a2| + |a1|^2) / (|a1| |a3| + |a2|^2) ),
a1, a2, a3 the first three time derivatives of a, where |a1|^2 and |a2|^2 keep the step finite
as |a| -> 0. a2 and a3 come from the last step's Hermite interpolation, from a and its jerk at
both ends (before that step's collisions, which are jumps, not motion),
    a2(t0) = (-6 (a0 - a1) - h (4 j0 + 2 j1)) / h^2,   a3 = (12 (a0 - a1) + 6 h (j0 + j1)) / h^3,
    a2(t1) = a2(t0) + h a3,
and are carried in the state (``State.a2``, ``a3``: a checkpoint resumes bit for bit); the first
step, with none, takes Eq. 10's. A step cut much shorter than the criterion's (to land on a
sample time) interpolates nothing: its differences (a0 - a1) / h^3 would be rounding error, which
makes the next step shorter still; the carried a2 moves on by h a3 instead
(``AARSETH_MIN_FRACTION``). The last bound keeps the
approach of any pair in one step below eta_coll of a diameter (2 max |u| bounds every relative
speed), hence overlaps shallow; with a size distribution the diameter is that of the smallest
particles, 2 r_min (``Integrator.min_contact``), the shortest contact distance of any pair.

Collisions change velocities (and overlap removal positions) after the corrector, so the
gravity and jerk computed at the predicted state are stale for the particles involved (the jerk
above all: it depends on relative velocities, which a collision reverses). ``after_collisions``
brings them up to date through the solver's ``update``: for direct summation, rows of the
changed particles are recomputed at the post-collision state, every other row swaps the old
pair term of each changed particle for the new one (cost O(N k) for k changed particles,
against O(N^2) for a fresh evaluation). What remains is the scheme's own O(h^4) difference
between the predicted and the corrected state, as in any Hermite code. The Hill terms are
recomputed from the state whenever they are needed, so they are never stale.
"""

from __future__ import annotations

import numpy as np

from ..box import peculiar
from ..kernels.hill import CORIOLIS, TIDAL, derivatives
from .base import Integrator


def _norm(a):
    return np.sqrt(np.einsum("ij,ij->i", a, a))


def interpolated_derivatives(a0, j0, a1, j1, h):
    """(a2, a3) at the end of a step h from the acceleration and jerk at both ends: the cubic
    Hermite interpolant's second derivative there and its (constant) third."""
    da = a0 - a1
    a2_start = (-6.0 * da - h * (4.0 * j0 + 2.0 * j1)) / (h * h)
    a3 = (12.0 * da + 6.0 * h * (j0 + j1)) / (h * h * h)
    return a2_start + h * a3, a3


def aarseth_step(eta, a, a1, a2, a3) -> float:
    """Aarseth's criterion, the smallest over the particles; inf when every denominator is 0
    (no particle changes)."""
    na, n1, n2, n3 = _norm(a), _norm(a1), _norm(a2), _norm(a3)
    num = na * n2 + n1 * n1
    den = n1 * n3 + n2 * n2
    moving = den > 0.0
    if not moving.any():
        return float("inf")
    return float(np.sqrt(eta * np.min(num[moving] / den[moving])))

_I = np.eye(3)
# Below this fraction of the criterion's step a step's Hermite interpolation is not used (see the
# module docstring): landing steps reach 1e-12 of it, where the a3 estimate is rounding noise
# ~ 1e-16 |a| / h^3; at a tenth the noise is ~1e-13 of the smooth a3 at the study's steps.
AARSETH_MIN_FRACTION = 0.1


def corrector_matrices(h: float):
    """M^-1 of the corrector's 6x6 system for step h.

    Unknowns X = x1, V = v1. Moving every term in x1, v1 to the left:
        (I + h^2/12 A) X + (-h/2 I + h^2/12 B) V = x0 + h/2 v0 + h^2/12 (a0 - g1)
        (-h/2 A + h^2/12 B A) X + (I - h/2 B + h^2/12 (A + B B)) V
            = v0 + h/2 (a0 + g1) + h^2/12 (j0 - B g1 - jg1)
    """
    A, B = TIDAL, CORIOLIS
    h2 = h * h / 12.0
    M = np.block([
        [_I + h2 * A, -0.5 * h * _I + h2 * B],
        [-0.5 * h * A + h2 * (B @ A), _I - 0.5 * h * B + h2 * (A + B @ B)],
    ])
    return np.linalg.inv(M)


def predict(pos, vel, acc, jerk, h):
    h2 = 0.5 * h * h
    h3 = h * h2 / 3.0
    return pos + h * vel + h2 * acc + h3 * jerk, vel + h * acc + h2 * jerk


def correct(pos, vel, acc, jerk, g1, jg1, h, minv):
    """Solve the implicit corrector exactly; returns (x1, v1)."""
    h2 = h * h / 12.0
    rx = pos + 0.5 * h * vel + h2 * (acc - g1)
    rv = vel + 0.5 * h * (acc + g1) + h2 * (jerk - g1 @ CORIOLIS.T - jg1)
    rhs = np.concatenate([rx, rv], axis=1)
    sol = rhs @ minv.T
    return np.ascontiguousarray(sol[:, :3]), np.ascontiguousarray(sol[:, 3:])


def hermite_step(pos, vel, a0, j0, h, gravity):
    """One Hermite step of size h from (pos, vel), whose full acceleration and jerk are a0, j0.

    ``gravity(xp, vp)`` returns the self-gravity (g, jg) at the predicted state, at the time h
    later. Returns (x1, v1, g1, jg1), with g1, jg1 the gravity at the predicted state, which
    the scheme carries to the next step.
    """
    xp, vp = predict(pos, vel, a0, j0, h)
    g1, jg1 = gravity(xp, vp)
    x1, v1 = correct(pos, vel, a0, j0, g1, jg1, h, corrector_matrices(h))
    return x1, v1, g1, jg1


class Hermite(Integrator):
    """The paper's integrator: Eq. (10)'s step, gravity and jerk carried from step to step."""

    name = "hermite"
    uses_jerk = True
    step_bound_key = "dt_max"
    overlap_step_key = "eta_coll"  # Eq. 10's collision bound: the largest approach per step
    bytes_per_particle = 560  # measured peaks 460-531

    def prepare(self, state):
        return derivatives(state.pos, state.vel, state.g, state.jg)

    def __init__(self, config, gravity, timers):
        super().__init__(config, gravity, timers)
        self._aarseth = config.hermite_step == "aarseth"
        self._carried = {}
        self._h_criterion = 0.0  # the last step timestep() gave (0: none yet)

    def timestep(self, state, prep) -> float:
        cfg = self.config
        acc, jerk = prep
        h = cfg.dt_max
        if self._aarseth and state.a2 is not None:
            h = min(h, aarseth_step(cfg.eta_aarseth, acc, jerk, state.a2, state.a3))
        else:
            amag, jmag = _norm(acc), _norm(jerk)
            moving = jmag > 0.0
            if moving.any():
                h = min(h, cfg.alpha * float(np.min(amag[moving] / jmag[moving])))
        if cfg.collisions:
            u = peculiar(state.pos, state.vel)
            umax = float(np.sqrt(np.max(np.einsum("ij,ij->i", u, u))))
            if umax > 0.0:
                h = min(h, cfg.eta_coll * self.min_contact / (2.0 * umax))
        self._h_criterion = h
        return h

    def advance(self, state, h, prep, collide=None):  # one check a step: collide unused
        acc, jerk = prep
        t1 = state.t + h

        def gravity(xp, vp):
            with self.timers("gravity"):
                return self.gravity.acc_jerk(xp, vp, t1)

        with self.timers("integrator"):
            x1, v1, g1, jg1 = hermite_step(state.pos, state.vel, acc, jerk, h, gravity)
            if self._aarseth:
                if state.a2 is not None and h < AARSETH_MIN_FRACTION * self._h_criterion:
                    a2, a3 = state.a2 + h * state.a3, state.a3
                else:
                    a1, j1 = derivatives(x1, v1, g1, jg1)
                    a2, a3 = interpolated_derivatives(acc, jerk, a1, j1, h)
                self._carried = {"a2": a2, "a3": a3}
            return x1, v1, g1, jg1

    def carried(self) -> dict:
        return self._carried

    def after_collisions(self, x1, v1, t1, g1, jg1, changed, old_pos, old_vel):
        if not len(changed) or not self.gravity.active:
            return g1, jg1
        with self.timers("gravity_update"):
            return self.gravity.update(x1, v1, old_pos, old_vel, changed, t1, g1, jg1)
