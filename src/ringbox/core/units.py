"""Hill units and the ring's derived quantities (Daisaka & Ida 1999, Sec. 2).

Length is the mutual Hill radius r_h, time 1/Omega and G = 1; then every particle has mass
m = 3/2 (Eq. 4) and velocities are in r_h Omega. The functions take and return Hill units
unless their name says otherwise, and work on scalars and numpy arrays alike.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

G = 1.0
OMEGA = 1.0
MASS = 1.5  # G m / r_h^3 = 1.5 Omega^2 (Eq. 4)
SHEAR = 1.5  # shear flow vy = -SHEAR * Omega * x
T_ORBIT = 2.0 * math.pi

SATURN_MASS = 5.69e26  # kg, the value the paper assumes (Eq. 6)
G_SI = 6.674e-11  # m^3 kg^-1 s^-2


def particle_radius(rh_ratio):
    """Particle radius r_p in r_h, from rh_ratio = r_h / (2 r_p)."""
    return 1.0 / (2.0 * rh_ratio)


def optical_depth(n, lx, ly, rh_ratio):
    """Dynamical optical depth tau = N pi r_p^2 / (Lx Ly) (Eq. 5)."""
    return n * np.pi * particle_radius(rh_ratio) ** 2 / (lx * ly)


def n_for_tau(tau, lx, ly, rh_ratio):
    """Particle number (a float, not rounded) that gives optical depth tau (inverse of Eq. 5)."""
    return tau * lx * ly / (np.pi * particle_radius(rh_ratio) ** 2)


def surface_density(n, lx, ly):
    """Surface density Sigma = N m / (Lx Ly)."""
    return n * MASS / (lx * ly)


def toomre_q(vx_rms, sigma):
    """Toomre's Q = kappa c_r / (3.36 G Sigma) with kappa = Omega (Eq. 1)."""
    return OMEGA * vx_rms / (3.36 * G * sigma)


def vx_for_q(q, sigma):
    """Radial velocity dispersion that gives Toomre parameter q (inverse of Eq. 1)."""
    return q * 3.36 * G * sigma / OMEGA


def lambda_cr(sigma):
    """Longest unstable wavelength of a thin disk, 4 pi^2 G Sigma / kappa^2 (Eq. 21)."""
    return 4.0 * np.pi**2 * G * sigma / OMEGA**2


def lambda_un(v, sigma):
    """Most unstable wavelength 2 v^2 / (G Sigma) for random velocity v.

    Eq. 20 as printed reads v^2 / (G Sigma); the values of Table 4 follow from 2 v^2 / (G Sigma),
    so the factor 2 is kept here to match the paper's numbers.
    """
    return 2.0 * v**2 / (G * sigma)


def escape_velocity(rh_ratio):
    """Surface escape velocity v_es = sqrt(2 G m / r_p) (Sec. 3.1)."""
    return np.sqrt(2.0 * G * MASS / particle_radius(rh_ratio))


def particle_mass_kg(rho, r_p):
    """Mass of a sphere of density rho [kg m^-3] and radius r_p [m]."""
    return 4.0 / 3.0 * np.pi * rho * r_p**3


def hill_radius_m(a0, rho, r_p, planet_mass=SATURN_MASS):
    """Mutual Hill radius r_h = a0 (2 m / (3 M))^(1/3) in metres (Eq. 3)."""
    return a0 * np.cbrt(2.0 * particle_mass_kg(rho, r_p) / (3.0 * planet_mass))


def rh_ratio_physical(a0, rho, planet_mass=SATURN_MASS):
    """r_h / (2 r_p) for orbital radius a0 [m] and particle density rho [kg m^-3] (Eq. 6).

    r_p cancels: r_h / (2 r_p) = a0 (8 pi rho / (9 M))^(1/3) / 2, which the paper rounds to
    0.82 (rho / 900 kg m^-3)^(1/3) (a0 / 1e8 m) for Saturn.
    """
    return 0.5 * a0 * np.cbrt(8.0 * np.pi * rho / (9.0 * planet_mass))


@dataclass(frozen=True)
class PhysicalScale:
    """The SI values of the Hill units for one ring: a0 [m], rho [kg m^-3], r_p [m], M [kg]."""

    a0: float
    rho: float
    r_p: float
    planet_mass: float = SATURN_MASS

    @property
    def r_h(self) -> float:
        """Length unit in metres."""
        return float(hill_radius_m(self.a0, self.rho, self.r_p, self.planet_mass))

    @property
    def omega(self) -> float:
        """Orbital frequency sqrt(G M / a0^3) in 1/s."""
        return math.sqrt(G_SI * self.planet_mass / self.a0**3)

    @property
    def time_unit(self) -> float:
        """Time unit 1/Omega in seconds."""
        return 1.0 / self.omega

    @property
    def orbit_s(self) -> float:
        """One orbital period in seconds."""
        return T_ORBIT * self.time_unit

    @property
    def velocity_unit(self) -> float:
        """Velocity unit r_h Omega in m/s."""
        return self.r_h * self.omega

    @property
    def rh_ratio(self) -> float:
        """r_h / (2 r_p) (Eq. 6)."""
        return float(rh_ratio_physical(self.a0, self.rho, self.planet_mass))

    def length_m(self, x):
        """Hill length to metres."""
        return x * self.r_h

    def time_s(self, t):
        """Hill time to seconds."""
        return t * self.time_unit

    def velocity_ms(self, v):
        """Hill velocity to m/s."""
        return v * self.velocity_unit
