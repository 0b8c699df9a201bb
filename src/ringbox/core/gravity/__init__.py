"""Self-gravity solvers by name: the registry.

Each solver is one class in its own module, bound to the box (and the particles' masses) once
(``solver(config, box, masses=None)``),
with one call for each thing an integrator asks of gravity (``base.GravitySolver``). A
RingConfig selects one by its ``gravity`` and ``gravity_precision`` keys; a new solver is a
module with a ``GravitySolver`` subclass and one entry here (as the GPU sum, gpu.py, is).
"""

from __future__ import annotations

from .base import GravitySolver
from .direct import DirectGravity, DirectGravity32, SubregionGravity, SubregionGravity32
from .gpu import GpuGravity, GpuGravity32
from .none import NoGravity
from .tree import TreeGravity, TreeGravity32

GRAVITY_SOLVERS: dict[str, type[GravitySolver]] = {
    cls.name: cls
    for cls in (DirectGravity, DirectGravity32, TreeGravity, TreeGravity32, NoGravity,
                GpuGravity, GpuGravity32, SubregionGravity, SubregionGravity32)
}


def gravity_choices() -> tuple[str, ...]:
    """The values RingConfig.gravity accepts."""
    return tuple(dict.fromkeys(cls.gravity for cls in GRAVITY_SOLVERS.values()))


def precision_choices() -> tuple[str, ...]:
    """The values RingConfig.gravity_precision accepts."""
    return tuple(dict.fromkeys(cls.precision for cls in GRAVITY_SOLVERS.values()))


def solver_class(gravity: str, precision: str) -> type[GravitySolver] | None:
    """The solver for RingConfig's (gravity, gravity_precision), None if there is none."""
    for cls in GRAVITY_SOLVERS.values():
        if (cls.gravity, cls.precision) == (gravity, precision):
            return cls
    return None


def make_gravity(config, box, masses=None) -> GravitySolver:
    """The solver RingConfig selects, bound to the box and to per-particle masses (N,) in Hill
    units (None: every particle has units.MASS; base.GravitySolver)."""
    cls = solver_class(config.gravity, config.gravity_precision)
    if cls is None:
        raise KeyError(f"no gravity solver for gravity = {config.gravity}, precision = "
                       f"{config.gravity_precision}")
    return cls(config, box, masses)


__all__ = ["GRAVITY_SOLVERS", "GravitySolver", "gravity_choices", "make_gravity",
           "precision_choices", "solver_class"]
