"""Collision laws by name: how much of the normal relative velocity survives an impact.

A law is a small object with its parameters; ``kernel_args()`` packs it for the compiled
collision kernel as one float64 array, ``[code, p0, p1, ...]``, and the kernel's
``kernels.restitution.coefficient`` maps (that array, the impact's normal speed) to epsilon.
Adding a law: a subclass here with a new ``code``, one entry in COLLISION_LAWS, and one branch
in ``kernels/restitution.py``; the collision loop and the simulation do not change.
RingConfig selects the law by ``restitution`` and holds its parameters.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

# the kernel's law codes (kernels/restitution.py branches on them)
CONSTANT = 0


@dataclass(frozen=True)
class RestitutionLaw:
    name: ClassVar[str]
    code: ClassVar[int]

    @classmethod
    def from_config(cls, config) -> RestitutionLaw:
        raise NotImplementedError

    def params(self) -> tuple[float, ...]:
        raise NotImplementedError

    def kernel_args(self) -> np.ndarray:
        return np.array([float(self.code), *self.params()], dtype=np.float64)


@dataclass(frozen=True)
class ConstantRestitution(RestitutionLaw):
    """epsilon, whatever the impact speed (the paper's Eq. 7)."""

    epsilon: float
    name = "constant"
    code = CONSTANT

    @classmethod
    def from_config(cls, config) -> ConstantRestitution:
        return cls(config.epsilon)

    def params(self) -> tuple[float, ...]:
        return (self.epsilon,)


COLLISION_LAWS: dict[str, type[RestitutionLaw]] = {cls.name: cls for cls in (ConstantRestitution,)}


def make_law(config) -> RestitutionLaw:
    return COLLISION_LAWS[config.restitution].from_config(config)
