"""Analyses of run files: plain functions over arrays."""

from .correlation import autocorrelation_map, lag_edges, wake_wavelength
from .dispersion import Equilibrium, equilibrium, relaxation_time
from .distribution import Ellipse, ellipse_revolution_period, ks_gaussian, velocity_ellipse
from .neighbours import bulk_local_dispersions, bulk_velocity, local_velocity, nearest_neighbours
from .orbits import OrbitalElements, orbital_elements, unwrap_tracks
from .spectrum import (
    MIN_POWER_FRACTION,
    SIGNIFICANCE_THRESHOLD,
    PeakPeriod,
    peak_period,
    power_spectrum,
    red_noise_significance,
)

__all__ = [
    "MIN_POWER_FRACTION",
    "SIGNIFICANCE_THRESHOLD",
    "Ellipse",
    "Equilibrium",
    "OrbitalElements",
    "PeakPeriod",
    "autocorrelation_map",
    "bulk_local_dispersions",
    "bulk_velocity",
    "ellipse_revolution_period",
    "equilibrium",
    "ks_gaussian",
    "lag_edges",
    "local_velocity",
    "nearest_neighbours",
    "orbital_elements",
    "peak_period",
    "power_spectrum",
    "relaxation_time",
    "unwrap_tracks",
    "velocity_ellipse",
    "wake_wavelength",
    "red_noise_significance",
]
