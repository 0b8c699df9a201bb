"""Particle size distributions by name: the radii of a ring's particles, as fractions of the
largest.

Hill units need one mass to define r_h. ringbox takes the *largest* particle: r_h is the mutual
Hill radius of two particles of radius r_max, rh_ratio = r_h / (2 r_max) (so r_max =
RingConfig.r_p = 1 / (2 rh_ratio) r_h, and equal-size runs keep the paper's units), and a particle
of radius r has mass m = 3/2 (r / r_max)^3 (one material density). docs/design.md section 2 gives
the mixed-size definitions built on these (tau, Sigma, Q, lambda_cr, r_h* of a pair).

A distribution is a small object with its parameters: ``moment(k)`` is the mean of s^k over it
(s = r / r_max), which turns the config's n into tau, Sigma and the filling factor;
``fractions(n, rng)`` draws n values of s, largest first (the order in which the initial
conditions place them: big spheres first pack a slab far better); ``cdf(s)`` is the law, for the
tests. RingConfig selects one by ``size_distribution`` and holds its parameters ``size_ratio``
(r_max / r_min) and ``size_index`` (q in dN/dr ~ r^-q).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

DEFAULT_SIZE_INDEX = 3.0  # dN/dr ~ r^-3: the usual ring value (Zebker et al. 1985, q ~ 2.75-3.5)
# r_max / r_min at most this: Saturn's A ring spans about 1 cm - 5 m, but the collision cells are
# sized for the largest pair, so a cell holds ~ratio^2 small particles and the search grows with
# it (docs/validation/input_bounds.md).
MAX_SIZE_RATIO = 100.0
SIZE_INDEX_RANGE = (0.0, 10.0)  # closed; beyond 10 nearly every particle is r_min
_LOG_BRANCH = 1e-9  # |1 - q| below this: the q = 1 (logarithmic) forms


@dataclass(frozen=True)
class SizeDistribution:
    name: ClassVar[str]

    def moment(self, k: float) -> float:
        """The mean of (r / r_max)^k."""
        raise NotImplementedError

    def fractions(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """n radii as fractions of r_max, in decreasing order."""
        raise NotImplementedError

    @property
    def uniform(self) -> bool:
        """Whether every particle has radius r_max (the paper's equal spheres)."""
        return False


@dataclass(frozen=True)
class EqualSizes(SizeDistribution):
    name = "equal"

    def moment(self, k: float) -> float:
        return 1.0

    def fractions(self, n: int, rng: np.random.Generator) -> np.ndarray:
        return np.ones(n)

    def cdf(self, s):
        return np.where(np.asarray(s) >= 1.0, 1.0, 0.0)

    @property
    def uniform(self) -> bool:
        return True


@dataclass(frozen=True)
class PowerLawSizes(SizeDistribution):
    """dN/dr ~ r^-q for r_min <= r <= r_max, ratio = r_max / r_min."""

    name = "power"
    ratio: float
    q: float = DEFAULT_SIZE_INDEX

    @property
    def s_min(self) -> float:
        return 1.0 / self.ratio

    def _integral(self, p: float, lo: float, hi: float = 1.0) -> float:
        """The integral of s^p from lo to hi."""
        if abs(p + 1.0) < _LOG_BRANCH:
            return math.log(hi / lo)
        return (hi ** (p + 1.0) - lo ** (p + 1.0)) / (p + 1.0)

    def moment(self, k: float) -> float:
        if self.ratio == 1.0:
            return 1.0
        return self._integral(k - self.q, self.s_min) / self._integral(-self.q, self.s_min)

    def cdf(self, s):
        """The fraction of particles with r / r_max <= s."""
        s = np.clip(np.asarray(s, dtype=np.float64), self.s_min, 1.0)
        if self.ratio == 1.0:
            return np.where(s >= 1.0, 1.0, 0.0)
        total = self._integral(-self.q, self.s_min)
        if abs(1.0 - self.q) < _LOG_BRANCH:
            return np.log(s / self.s_min) / total
        return (s ** (1.0 - self.q) - self.s_min ** (1.0 - self.q)) / (1.0 - self.q) / total

    def quantile(self, u):
        """The inverse of ``cdf``: s with cdf(s) = u, for u in [0, 1]."""
        u = np.asarray(u, dtype=np.float64)
        if self.ratio == 1.0:
            return np.ones_like(u)
        a = self.s_min
        if abs(1.0 - self.q) < _LOG_BRANCH:
            s = a * np.exp(u * math.log(1.0 / a))
        else:
            e = 1.0 - self.q
            s = (a**e + u * (1.0 - a**e)) ** (1.0 / e)
        return np.clip(s, a, 1.0)

    def fractions(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """One draw in each of n equal-probability strata (u_i = (i + U_i) / n): a sample from
        the law whose sum of r^2, hence tau, is within O(1/n) of n times its mean, where plain
        draws scatter by O(1/sqrt n)."""
        u = (np.arange(n) + rng.random(n)) / n
        return np.ascontiguousarray(self.quantile(u)[::-1])


SIZE_DISTRIBUTIONS = {cls.name: cls for cls in (EqualSizes, PowerLawSizes)}


def make_distribution(config) -> SizeDistribution:
    """The distribution RingConfig selects, with its parameters."""
    if config.size_distribution == "equal":
        return EqualSizes()
    return PowerLawSizes(ratio=config.size_ratio, q=config.size_index)


def masses_of(radius, r_ref: float) -> np.ndarray:
    """Hill-unit masses of spheres of radius ``radius`` (r_h) of the density whose sphere of
    radius r_ref has mass 3/2 (units.MASS)."""
    from .units import MASS

    return MASS * (np.asarray(radius, dtype=np.float64) / r_ref) ** 3
