"""The pairs that may touch within one step: a candidate list for several collision checks a
step (``collision_checks`` > 1, integrators/sei.py).

A collision search (cells across the shearing boundaries, kernels/collisions.py) costs more
than resolving what it finds. A step that checks c times searches once, for the pairs closer
than the contact distance plus a skin, and each check then looks only at those. The list stays
complete while no pair can have closed the skin: a pair outside it at the search (at least
reach + skin apart) can touch only if the two moved towards each other by the skin. Between
two wraps each particle moves by d (its largest drift from where it was at the search, less the
shear flow's there, ``largest_drift``), and a pair that touches now was at most reach + 2 d
apart radially, so the shear moves it by at most |SHEAR| (reach + 2 d) tau: the list is kept
while 2 d + |SHEAR| (reach + 2 d) tau < skin, else the particles are wrapped and searched
again. Positions are not wrapped between checks otherwise (the search is from wrapped ones; the
pairs' separations are the nearest images', whatever the positions).
"""

from __future__ import annotations

from .kernels.collisions import find_pairs, largest_drift, resolve_listed
from .units import SHEAR

# The skin, as a fraction of the largest contact distance: wider costs more candidates a check,
# thinner more searches. 0.3 kept one search a step at t_K/1000 in every measured case at tau
# 1.2 (1.24 a step at t_K/500 with 8 checks; docs/validation/collision_checks.md).
SKIN = 0.3


class ContactList:
    """The candidate pairs of one step for the box ``box``; ``reach`` is the largest contact
    distance (2 r_p, or twice the largest radius)."""

    def __init__(self, box, reach: float, skin: float = SKIN):
        self.box = box
        self.reach = float(reach)
        # find_pairs' cells must be as wide as what it looks for, and a box is at least three
        # of them a side (a box of few diameters gets a thinner skin: more searches)
        self.skin = max(0.0, min(skin * self.reach, min(box.lx, box.ly) / 3.0 - self.reach))
        self.pairs = None
        self.searches = 0

    def complete(self, x, t) -> bool:
        """Whether the list holds every pair of x that can overlap at t (False before the
        first search)."""
        if self.pairs is None:
            return False
        tau = abs(t - self._t0)
        d = largest_drift(x, self._x0, t - self._t0)
        return 2.0 * d + abs(SHEAR) * (self.reach + 2.0 * d) * tau < self.skin

    def search(self, x, v, t) -> None:
        """Wrap (x, v) at t in place and list the pairs closer than reach + skin."""
        self.box.wrap(x, v, t)
        self.pairs = find_pairs(x, *self.box.kernel_args(t), self.reach + self.skin)[0]
        self._x0 = x.copy()
        self._t0 = t
        self.searches += 1

    def resolve(self, x, v, t, size, mass, law, sweeps, tally, backtrack):
        """Resolve in place the pairs of (x, v) that overlap at t (``resolve_listed``; size
        the diameter or the radii, mass None or the masses), searching first if the list is
        not complete at t; returns resolve_listed's tuple."""
        if not self.complete(x, t):
            self.search(x, v, t)
        return resolve_listed(x, v, *self.box.kernel_args(t), self.pairs, size, mass, law,
                              sweeps, tally, backtrack)


__all__ = ["SKIN", "ContactList"]
