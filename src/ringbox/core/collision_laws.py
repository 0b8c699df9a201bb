"""Collision laws by name: how much of the normal relative velocity survives an impact.

A law is a small object with its parameters; ``kernel_args()`` packs it for the compiled
collision kernel as one float64 array, ``[code, p0, p1, ...]``, and the kernel's
``kernels.restitution.coefficient`` maps (that array, the impact's normal speed) to epsilon.
``coefficient(vn)`` here is the same law in numpy, for analysis. Adding a law: a subclass here
with a new ``code``, one entry in COLLISION_LAWS, and one branch in ``kernels/restitution.py``;
the collision loop and the simulation do not change.

RingConfig selects the law by ``restitution`` and holds its parameters, in Hill units (speeds in
r_h Omega): ``epsilon`` (constant), ``restitution_vc``, ``restitution_exponent`` (power) and
``restitution_floor`` (all three). A law reads its own keys and ignores the others' (as the
speed-dependent laws ignore ``epsilon``); ``from_config`` raises ConfigError when a key it needs
is not given.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

# the kernel's law codes (kernels/restitution.py branches on them)
CONSTANT = 0
BRIDGES = 1
POWER = 2

# Bridges, Hatzes & Lin (1984), frost-covered ice at 165 K: epsilon = (v_n / v_c)^-0.234,
# v_c = 0.0077 cm/s, capped at 1 below v_c.
BRIDGES_EXPONENT = 0.234
BRIDGES_VC_CM_S = 0.0077
# A power law's exponent p: in (0, 1], so that the rebound speed eps |v_n| = v_c^p |v_n|^(1 - p)
# never falls as the impact speed grows (p = 0 would be elastic; Bridges' 0.234 is the default).
EXPONENT_RANGE = (0.0, 1.0)


@dataclass(frozen=True)
class RestitutionLaw:
    name: ClassVar[str]
    code: ClassVar[int]

    @classmethod
    def from_config(cls, config) -> RestitutionLaw:
        raise NotImplementedError

    def params(self) -> tuple[float, ...]:
        raise NotImplementedError

    def coefficient(self, vn):
        """epsilon for impacts of normal relative velocity vn (a number or an array)."""
        raise NotImplementedError

    def kernel_args(self) -> np.ndarray:
        return np.array([float(self.code), *self.params()], dtype=np.float64)


@dataclass(frozen=True)
class ConstantRestitution(RestitutionLaw):
    """epsilon, whatever the impact speed (the paper's Eq. 7); with a floor, max(epsilon,
    floor)."""

    epsilon: float
    floor: float = 0.0
    name = "constant"
    code = CONSTANT

    @classmethod
    def from_config(cls, config) -> ConstantRestitution:
        return cls(config.epsilon, config.restitution_floor)

    def params(self) -> tuple[float, ...]:
        # the floor is applied here, once, so the kernel's branch is today's: law[1]
        return (self.epsilon if self.epsilon >= self.floor else self.floor,)

    def coefficient(self, vn):
        return np.full(np.shape(vn), self.params()[0])[()]


def _capped_power(vn, v_c, exponent, floor):
    """min(1, (|vn| / v_c)^-exponent), at least floor: the kernel's formula, in numpy."""
    with np.errstate(divide="ignore", over="ignore"):
        eps = np.minimum(1.0, (np.abs(np.asarray(vn, dtype=np.float64)) / v_c) ** -exponent)
    return np.maximum(eps, floor)[()]


def _need_vc(law: str, config) -> float:
    from .config import ConfigError  # config imports this module

    if not config.restitution_vc > 0:
        hint = {"bridges": ": its physical default, 0.0077 cm/s (Bridges et al. 1984), is "
                           "taken when the ring is given in SI (a [physical] table or "
                           "--physical), else give 0.0077 cm/s over your ring's r_h Omega "
                           "(about 0.27 for 1 m, 900 kg m^-3 particles at 1.3e8 m)"}.get(law, "")
        raise ConfigError(f"restitution = {law!r} needs restitution_vc, its velocity scale v_c "
                          f"in r_h Omega (> 0){hint}.")
    return config.restitution_vc


@dataclass(frozen=True)
class BridgesRestitution(RestitutionLaw):
    """Bridges et al. (1984): epsilon = min(1, (|v_n| / v_c)^-0.234), at least floor."""

    v_c: float
    floor: float = 0.0
    name = "bridges"
    code = BRIDGES

    @classmethod
    def from_config(cls, config) -> BridgesRestitution:
        return cls(_need_vc(cls.name, config), config.restitution_floor)

    def params(self) -> tuple[float, ...]:
        return (self.v_c, self.floor)

    def coefficient(self, vn):
        return _capped_power(vn, self.v_c, BRIDGES_EXPONENT, self.floor)


@dataclass(frozen=True)
class PowerRestitution(RestitutionLaw):
    """A power law: epsilon = min(1, (|v_n| / v_c)^-exponent), at least floor."""

    v_c: float
    exponent: float
    floor: float = 0.0
    name = "power"
    code = POWER

    @classmethod
    def from_config(cls, config) -> PowerRestitution:
        return cls(_need_vc(cls.name, config), config.restitution_exponent,
                   config.restitution_floor)

    def params(self) -> tuple[float, ...]:
        return (self.v_c, self.exponent, self.floor)

    def coefficient(self, vn):
        return _capped_power(vn, self.v_c, self.exponent, self.floor)


COLLISION_LAWS: dict[str, type[RestitutionLaw]] = {
    cls.name: cls for cls in (ConstantRestitution, BridgesRestitution, PowerRestitution)}


def make_law(config) -> RestitutionLaw:
    return COLLISION_LAWS[config.restitution].from_config(config)
