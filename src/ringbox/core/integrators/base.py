"""The interface every integrator implements; ``Simulation`` drives it.

One step of the run loop, as ``Simulation.step`` takes it::

    prep = integrator.prepare(state)             # work shared by the next two (Hermite: Eq. 2)
    h = integrator.timestep(state, prep)         # the integrator's own step rule
    x1, v1, g1, jg1 = integrator.advance(state, h, prep, collide)  # new arrays; asks gravity
    ... the simulation wraps the boundaries and resolves collisions in x1, v1 ...
    g1, jg1 = integrator.after_collisions(x1, v1, t + h, g1, jg1, changed, old_pos, old_vel)

An integrator whose ``collision_checks`` is c > 1 resolves collisions c times a step, evenly: it
calls ``collide(x, v, t, since)`` (wrap, then resolve in place the pairs that touched in the
``since`` = h / c before t) at h / c, ..., (c - 1) h / c, and the simulation makes the last
check at h. ``g1, jg1`` is what the integrator carries to the next step (``State.g``, ``State.jg``).
An integrator holds the config, the bound gravity solver and the simulation's timers; it
charges its own arithmetic to "integrator" and its gravity calls to "gravity" (and
"gravity_update" after collisions).
"""

from __future__ import annotations

from typing import ClassVar


class Integrator:
    name: ClassVar[str]
    # steps with the self-gravity's jerk: needs a solver whose jerk is in its own precision
    uses_jerk: ClassVar[bool]
    # the config key of the largest step this integrator takes: a run of T takes at least
    # T / config[step_bound_key] steps (config.py bounds that count)
    step_bound_key: ClassVar[str]
    # the config key that sets how far pairs approach within a step, which overlaps scale with
    # (the run's runaway advice names it: core/runaway.py)
    overlap_step_key: ClassVar[str]
    # peak memory per particle of a run with this integrator (the state, the step's temporaries,
    # the collision search), measured: docs/validation/input_bounds.md (Memory)
    bytes_per_particle: ClassVar[int]
    # collisions resolved this many times a step (the last by the simulation, after advance)
    collision_checks: int = 1
    # whether config.collision_checks sets that number (else it is always 1)
    takes_collision_checks: ClassVar[bool] = False
    # whether config.far_every > 1 splits its gravity into a near and a far part (gravity/split.py)
    takes_far_every: ClassVar[bool] = False

    def __init__(self, config, gravity, timers):
        self.config = config
        self.gravity = gravity
        self.timers = timers
        # the smallest distance at which two particles touch: 2 r_p, or twice the smallest
        # radius with a size distribution (make_integrator sets it)
        self.min_contact = 2.0 * config.r_p

    def prepare(self, state):
        """Whatever ``timestep`` and ``advance`` both need at this state (None: nothing)."""
        return None

    def timestep(self, state, prep) -> float:
        raise NotImplementedError

    def advance(self, state, h, prep, collide=None):
        """(x1, v1, g1, jg1) a step h later, before the boundaries and the collisions of its
        end; ``collide`` (None: no collisions) for the checks within the step."""
        raise NotImplementedError

    def after_collisions(self, x1, v1, t1, g1, jg1, changed, old_pos, old_vel):
        """The carried forces once collisions changed the particles ``changed`` (old_pos,
        old_vel: their states before); by default nothing carried goes stale."""
        return g1, jg1

    def carried(self) -> dict:
        """State fields besides g, jg that the last ``advance`` made for the next step (for
        Hermite with Aarseth's criterion, a2 and a3); the simulation sets them on the state
        when it accepts the step, so a checkpoint holds them. By default none."""
        return {}
