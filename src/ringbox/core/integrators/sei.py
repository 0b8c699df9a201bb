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

Multiple time steps (``far_every`` = k > 1; gravity/split.py): the kick takes only the near
part of the self-gravity (pairs within ``near_radius``, smoothly cut off), and the far part
(the rest of the solver's field) kicks once every k steps with the time since its last kick,
k h when the steps are even, at the middle of the k steps: at the start of step k/2 of each
cycle of k (the cycle's phase is the state's step count mod k) for even k, beside the near
kick of step (k - 1)/2 for odd k. Each cycle is then drift(k h / 2) kick_far(k h) drift(k h /
2) with the inner SEI steps as its drifts (the impulse form of r-RESPA, Tuckerman, Berne &
Martyna 1992, J. Chem. Phys. 97, 1990): symmetric and symplectic, and one full gravity
evaluation every k steps. The time of the last far kick is carried (``State.far_kick_t``), so a
checkpoint resumes bit for bit; the state's ``g`` is then the last near kick's field.
"""

from __future__ import annotations

import math

import numpy as np

from .base import Integrator


class SEI(Integrator):
    name = "sei"
    uses_jerk = False
    step_bound_key = "dt_sei"
    overlap_step_key = "dt_sei"
    takes_collision_checks = True
    takes_far_every = True
    bytes_per_particle = 300  # measured peaks 272-276

    def __init__(self, config, gravity, timers):
        super().__init__(config, gravity, timers)
        from ..kernels.epicycle import drift, kick

        self._drift, self._kick = drift, kick
        self._split = None
        if config.far_every > 1 and gravity.active:
            from ..gravity.split import NearFarSplit

            self._split = NearFarSplit(config, gravity)
        self._carried = {}

    @property
    def collision_checks(self) -> int:
        return self.config.collision_checks

    def timestep(self, state, prep) -> float:
        return self.config.dt_sei

    def _far_at(self, state) -> float | None:
        """Where in this step the far part kicks (0: its start, 0.5: beside the near kick), or
        None: not in this step (or no split)."""
        if self._split is None:
            return None
        k = self.config.far_every
        if state.n_steps % k != k // 2:
            return None
        return 0.0 if k % 2 == 0 else 0.5

    def _far_kick(self, state, x, v, t) -> None:
        """v += w far(x), w the time since the last far kick (k dt_sei before the first)."""
        last = state.far_kick_t
        weight = t - last if math.isfinite(last) else self.config.far_every * self.config.dt_sei
        with self.timers("gravity"):
            g_far = self._split.far(x, v, t)
        with self.timers("integrator"):
            self._kick(v, g_far, weight)
        self._carried = {"far_kick_t": t}

    def carried(self) -> dict:
        return self._carried

    def advance(self, state, h, prep, collide=None):
        c = self.collision_checks if collide is not None else 1
        x1 = state.pos.copy()
        v1 = state.vel.copy()
        g = None
        done = 0.0  # the time advanced so far
        self._carried = {}
        far_at = self._far_at(state)
        if far_at == 0.0:
            self._far_kick(state, x1, v1, state.t)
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
                    with self.timers("gravity" if self._split is None else "gravity_near"):
                        g = (self.gravity.acc(x1, v1, state.t + done) if self._split is None
                             else self._split.near(x1, state.t + done))
                    with self.timers("integrator"):
                        self._kick(v1, g, h)
                    if far_at == 0.5:
                        self._far_kick(state, x1, v1, state.t + done)
            else:
                collide(x1, v1, state.t + done, h / c)
        with self.timers("integrator"):
            self._drift(x1, v1, h - done)
        return x1, v1, (g if g is not None else np.zeros_like(x1)), np.zeros_like(x1)
