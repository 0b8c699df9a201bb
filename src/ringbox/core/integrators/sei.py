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
"""

from __future__ import annotations

import numpy as np

from .base import Integrator


class SEI(Integrator):
    name = "sei"
    uses_jerk = False
    step_bound_key = "dt_sei"
    overlap_step_key = "dt_sei"
    bytes_per_particle = 300  # measured peaks 272-276

    def __init__(self, config, gravity, timers):
        super().__init__(config, gravity, timers)
        from ..kernels.epicycle import drift, kick

        self._drift, self._kick = drift, kick

    def timestep(self, state, prep) -> float:
        return self.config.dt_sei

    def advance(self, state, h, prep):
        t_mid = state.t + 0.5 * h
        x1 = state.pos.copy()
        v1 = state.vel.copy()
        with self.timers("integrator"):
            self._drift(x1, v1, 0.5 * h)
            g = None
            if self.gravity.active:
                with self.timers("gravity"):
                    g = self.gravity.acc(x1, v1, t_mid)
                self._kick(v1, g, h)
            self._drift(x1, v1, 0.5 * h)
        return x1, v1, (g if g is not None else np.zeros_like(x1)), np.zeros_like(x1)
