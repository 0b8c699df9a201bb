"""Cadence arithmetic of the run loop: samples, snapshots, checkpoints and the end happen at
exact times i * every, the very floats a longer or a resumed run lands on."""

from __future__ import annotations

import math

from . import units

# Cadence times within SLACK (relative, 1e-9 absolute below t = 1) of t count as reached.
SLACK = 1e-9
# A cadence must be at least this many slacks at the run's end long: events never merge, the
# search loops of next_index take a step or two, and a run has at most 1e7 events of each
# cadence (docs/validation/input_bounds.md).
MIN_SPACING_SLACKS = 100


def event_time(i: int, every_orbits: float) -> float:
    """The i-th time of a cadence; the one formula every comparison uses, so landing is exact."""
    return i * (every_orbits * units.T_ORBIT)


def slack(t: float) -> float:
    """Cadence times this close to t count as reached: 40 orbits and the 2500th sample at
    0.016 orbits are the same moment, though their floats differ in the last bit."""
    return SLACK * max(1.0, abs(t))


def min_every(orbits: float) -> float:
    """The shortest cadence (in orbits) allowed in a run that ends at ``orbits``."""
    return MIN_SPACING_SLACKS * slack(orbits * units.T_ORBIT) / units.T_ORBIT


def on_cadence(t: float, cadences) -> float:
    """The earliest cadence time within the slack of t, else t: the very float a longer run
    lands on there, so that a run stopped at t and resumed repeats the longer one bit for bit."""
    near = [event_time(round(t / (every * units.T_ORBIT)), every) for every in cadences]
    return min((x for x in near if abs(x - t) <= slack(t)), default=t)


def next_index(t: float, every_orbits: float) -> int:
    """Index of the first cadence time after t (beyond the slack)."""
    i = int(math.floor(t / (every_orbits * units.T_ORBIT))) + 1
    while event_time(i, every_orbits) <= t + slack(t):
        i += 1
    while event_time(i - 1, every_orbits) > t + slack(t):
        i -= 1
    return i


def is_due(t: float, i: int, every_orbits: float) -> bool:
    """Whether the i-th event of a cadence is reached at t."""
    return t >= event_time(i, every_orbits) - slack(t)
