"""Integrators by name: the registry. Each is an ``Integrator`` subclass in its own module
(base.py says what one implements); a new one is a module and one entry here."""

from __future__ import annotations

import numpy as np

from .base import Integrator
from .hermite import Hermite
from .sei import SEI

INTEGRATORS: dict[str, type[Integrator]] = {cls.name: cls for cls in (Hermite, SEI)}


def make_integrator(config, gravity, timers, radius=None) -> Integrator:
    """The integrator RingConfig selects; ``radius`` (N,), the particles' own radii (None:
    equal spheres of radius config.r_p), sets the smallest contact distance its steps bound
    the approach by."""
    integrator = INTEGRATORS[config.integrator](config, gravity, timers)
    if radius is not None:
        integrator.min_contact = 2.0 * float(np.min(radius))
    return integrator


__all__ = ["INTEGRATORS", "Integrator", "make_integrator"]
