"""Runaway states: overlaps too deep for the step, or a state that is no longer finite.

Hard spheres should barely overlap: an overlap is the approach of a pair within one step that
collisions remove only afterwards, so its depth grows with the step and with the speeds the
density and self-gravity bring (halving SEI's step halves the overlaps, docs/validation/
sei_dt.md). The loop measures the deepest overlap of every step (as a fraction of a diameter,
``resolve_collisions``). Past ``OVERLAP_WARN`` it records a warning, once per run, in the run
file and says it; past ``OVERLAP_STOP``, or when a position or velocity turns non-finite, it
stops: the step has outrun the collisions and what follows is not a ring. Both depths are chosen
from the deepest overlaps of ringbox's committed validation and reproduction runs
(docs/validation/runaway.md).
"""

from __future__ import annotations

import math

from . import units
from .config import MAX_COLLISION_CHECKS, RingboxWarning
from .integrators import INTEGRATORS

# A run records a warning when a step's deepest overlap passes this fraction of a diameter:
# above every committed production run (SEI at t_K/1000 reaches 0.26, Hermite 0.055), below the
# step study's too-coarse t_K/250 (0.37) (docs/validation/runaway.md).
OVERLAP_WARN = 0.3
# A run stops when a step's deepest overlap passes this fraction of a diameter: 1.35 times the
# deepest overlap of any committed ringbox run (0.37), below every runaway measured (0.56-0.95)
# (docs/validation/runaway.md).
OVERLAP_STOP = 0.5

# The depth a suggested step aims at: half the warning depth, between the deepest overlaps of
# SEI's production runs at tau 0.4 (0.09-0.12) and at tau 1.2 (0.12-0.26) (docs/validation/
# runaway.md).
ADVICE_DEPTH = 0.5 * OVERLAP_WARN


class RunawayWarning(RingboxWarning):
    """A run whose overlaps passed OVERLAP_WARN: it goes on, but its step is too large."""


class RunawayError(RuntimeError):
    """A run stopped because its state ran away (not a user error: exit status 3 in the CLI).

    ``kind`` ("overlap" or "non-finite"), ``t`` (1/Omega, the step that ran away), ``depth`` (its
    deepest overlap, a fraction of a diameter; nan for a non-finite state), ``step`` (the step's
    size, 1/Omega), ``t_good`` (the time of the last good state, which the run file's checkpoint
    holds) and ``path`` (the run file, which also holds a snapshot of the state that ran away).
    """

    def __init__(self, message: str, *, kind: str, t: float, depth: float, step: float,
                 t_good: float, path):
        super().__init__(message)
        self.kind, self.t, self.depth, self.step = kind, t, depth, step
        self.t_good, self.path = t_good, path


def _orbits(t: float) -> str:
    return f"{t / units.T_ORBIT:.6g} orbits"


def _advice(config, depth: float, step: float) -> str:
    """What to lower, and to about what: overlaps scale with the step (docs/validation/
    sei_dt.md), so a step of ``step * ADVICE_DEPTH / depth`` keeps them near ADVICE_DEPTH."""
    name = INTEGRATORS[config.integrator].overlap_step_key
    what = f"lower {name} (now {getattr(config, name):.4g})"
    if math.isfinite(depth) and depth > 0:
        what += (f": a step of about {step * ADVICE_DEPTH / depth:.2g} 1/Omega keeps overlaps "
                 f"near {ADVICE_DEPTH:g}")
    takes = INTEGRATORS[config.integrator].takes_collision_checks
    if takes and config.collision_checks < MAX_COLLISION_CHECKS:
        # pairs that one resolution leaves pressed together are what goes deep at high tau
        # (docs/validation/collision_checks.md): more checks a step cost less than a smaller step
        what += (f"; or raise collision_checks (now {config.collision_checks}, at most "
                 f"{MAX_COLLISION_CHECKS})")
    return what


def _density(config) -> str:
    return f"tau {config.tau:.4g}, rh_ratio {config.rh_ratio:g}"


def warning_record(config, t: float, depth: float, step: float) -> dict:
    """The run file's record of a run whose overlaps passed OVERLAP_WARN at t."""
    message = (f"at t = {_orbits(t)} a step's overlaps reached {depth:.3g} of a diameter (the "
               f"warning depth is {OVERLAP_WARN:g}) with a step of {step:.4g} 1/Omega at "
               f"{_density(config)}: the step is too large for the density and biases the run; "
               f"{_advice(config, depth, step)}")
    return {"kind": "overlap", "t": float(t), "depth": float(depth), "step": float(step),
            "message": message}


def overlap_error(config, t: float, depth: float, step: float, t_good: float,
                  path) -> RunawayError:
    message = (f"the run ran away at t = {_orbits(t)}: a step's overlaps reached {depth:.3g} of "
               f"a diameter (the stop depth is {OVERLAP_STOP:g}) with a step of {step:.4g} "
               f"1/Omega at {_density(config)}; the step is too large for the density, so "
               f"{_advice(config, depth, step)}; '{path}' holds the checkpoint of the last good "
               f"state (t = {_orbits(t_good)}) and a snapshot of the one that ran away")
    return RunawayError(message, kind="overlap", t=t, depth=depth, step=step, t_good=t_good,
                        path=path)


def non_finite_error(config, t: float, step: float, t_good: float, path) -> RunawayError:
    message = (f"the run ran away at t = {_orbits(t)}: positions or velocities turned non-finite "
               f"(inf or nan) in a step of {step:.4g} 1/Omega at {_density(config)}; the step is "
               f"most likely too large for the density, so {_advice(config, math.nan, step)}; "
               f"'{path}' holds the checkpoint of the last good state (t = {_orbits(t_good)}) "
               f"and a snapshot of the one that ran away")
    return RunawayError(message, kind="non-finite", t=t, depth=math.nan, step=step,
                        t_good=t_good, path=path)
