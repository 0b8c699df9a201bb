"""Symplectic epicyclic integrator (SEI, Rein & Tremaine 2011, MNRAS 415, 3168).

Hill's equations split into a part solved exactly and a kick: H = H_0 + Phi, with H_0 the free
motion (tides and Coriolis: epicycles in x-y, a harmonic oscillation in z) and Phi the
self-gravity. One step of size h is drift(h/2) kick(h) drift(h/2) (DKD): the kick adds h g to
the velocities, g the self-gravity at the drifted positions, evaluated once per step. Each part
is a symplectic map, the composition is symmetric, hence time-reversible and second order; a
free particle (g = 0) is integrated exactly for any h. The drift and the kick are compiled in
kernels/epicycle.py.

The step is the fixed ``dt_sei`` (shortened only to land on cadence times, by the run loop's
rule). Nothing is carried from one step to the next, so collisions leave nothing stale: the
state's ``g`` holds the last kick's gravity (for inspection) and ``jg`` zeros.

Collisions are resolved ``collision_checks`` times a step, at h/c, 2h/c, ..., h: the drift is
exact for any length, so it is cut at those times (and at h/2, where the kick is) and the
loop's ``collide`` is called at each but the last, which the loop makes itself after
``advance``. With c even the kick's gravity is taken after the mid-step check. Checking more
often than the gravity is evaluated is what keeps a dense ring's overlaps shallow at the
gravity's step: at tau 1.2 they are pairs pressed together between two checks, not impacts
missed (docs/validation/collision_checks.md).
"""

from __future__ import annotations

import numpy as np

from .base import Integrator


class SEI(Integrator):
    name = "sei"
    uses_jerk = False
    step_bound_key = "dt_sei"
    overlap_step_key = "dt_sei"
    takes_collision_checks = True
    bytes_per_particle = 300  # measured peaks 272-276

    def __init__(self, config, gravity, timers):
        super().__init__(config, gravity, timers)
        from ..kernels.epicycle import drift, kick

        self._drift, self._kick = drift, kick

    @property
    def collision_checks(self) -> int:
        return self.config.collision_checks

    def timestep(self, state, prep) -> float:
        return self.config.dt_sei

    def advance(self, state, h, prep, collide=None):
        c = self.collision_checks if collide is not None else 1
        x1 = state.pos.copy()
        v1 = state.vel.copy()
        g = None
        done = 0.0  # the time advanced so far
        # the check times q h / c (q < c; the loop makes the last) and the kick's h / 2, in
        # order; at a tie the check comes first, so the kick sees the resolved positions
        stops = sorted([(q / c, 0) for q in range(1, c)] + [(0.5, 1)])
        for at, is_kick in stops:
            with self.timers("integrator"):
                if at * h != done:
                    self._drift(x1, v1, at * h - done)
                    done = at * h
            if is_kick:
                if self.gravity.active:
                    with self.timers("gravity"):
                        g = self.gravity.acc(x1, v1, state.t + done)
                    with self.timers("integrator"):
                        self._kick(v1, g, h)
            else:
                collide(x1, v1, state.t + done, h / c)
        with self.timers("integrator"):
            self._drift(x1, v1, h - done)
        return x1, v1, (g if g is not None else np.zeros_like(x1)), np.zeros_like(x1)
