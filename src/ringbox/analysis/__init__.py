"""Analyses of run files: plain functions over arrays."""

from .dispersion import Equilibrium, equilibrium, relaxation_time

__all__ = ["Equilibrium", "equilibrium", "relaxation_time"]
