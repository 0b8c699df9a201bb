"""Integrators by name: the registry. Each is an ``Integrator`` subclass in its own module
(base.py says what one implements); a new one is a module and one entry here."""

from __future__ import annotations

from .base import Integrator
from .hermite import Hermite
from .sei import SEI

INTEGRATORS: dict[str, type[Integrator]] = {cls.name: cls for cls in (Hermite, SEI)}


def make_integrator(config, gravity, timers) -> Integrator:
    return INTEGRATORS[config.integrator](config, gravity, timers)


__all__ = ["INTEGRATORS", "Integrator", "make_integrator"]
