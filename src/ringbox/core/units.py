"""Hill units and the ring's derived quantities (Daisaka & Ida 1999, Sec. 2).

Length is the mutual Hill radius r_h, time 1/Omega and G = 1; then every particle has mass
m = 3/2 (Eq. 4) and velocities are in r_h Omega. The functions take and return Hill units
unless their name says otherwise, and work on scalars and numpy arrays alike.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

G = 1.0
OMEGA = 1.0
MASS = 1.5  # G m / r_h^3 = 1.5 Omega^2 (Eq. 4)
SHEAR = 1.5  # shear flow vy = -SHEAR * Omega * x
T_ORBIT = 2.0 * math.pi

SATURN_MASS = 5.69e26  # kg, the value the paper assumes (Eq. 6)
G_SI = 6.674e-11  # m^3 kg^-1 s^-2
# Saturn's GM (JPL): known to 1e-8, where its mass inherits G's 2e-5; GM / G_SI = 5.683e26 kg,
# 0.1% below the paper's SATURN_MASS, which stays the default planet.
SATURN_GM = 3.7931187e16  # m^3 s^-2
PLANETS = {"saturn": SATURN_GM}  # planets by name: GM in m^3 s^-2
M_PER_CM = 0.01  # centimetres to metres, for laws published in cm/s (Bridges et al. 1984)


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


# The fields of PhysicalScale.to_dict(); planet_mass may be left out (the default planet).
_SCALE_KEYS = ("a0", "rho", "r_p", "planet_mass")


@dataclass(frozen=True)
class PhysicalScale:
    """The SI values of the Hill units for one ring: orbital radius a0 [m], particle density
    rho [kg m^-3], reference radius r_p [m] and planet mass M [kg].

    r_p is the radius of the *largest* particles (sizes.py): r_h is their mutual Hill radius and
    one of them has mass 3/2 in Hill units. The planet is kept as its mass, the paper's choice;
    ``from_gm`` and ``from_omega`` take the better-known GM (and Omega) and divide by G_SI. The
    constructor does not check its arguments (``from_dict`` does, for what comes from a file).
    """

    a0: float
    rho: float
    r_p: float
    planet_mass: float = SATURN_MASS

    @classmethod
    def from_gm(cls, a0, rho, r_p, gm) -> PhysicalScale:
        """The scale of a ring at a0 [m] around a planet of GM [m^3 s^-2]."""
        return cls(a0=float(a0), rho=float(rho), r_p=float(r_p), planet_mass=float(gm) / G_SI)

    @classmethod
    def from_omega(cls, omega, rho, r_p, gm=G_SI * SATURN_MASS) -> PhysicalScale:
        """The scale of a ring of orbital frequency omega [1/s] around a planet of GM
        [m^3 s^-2] (the paper's Saturn by default): a0 = (GM / Omega^2)^(1/3)."""
        return cls.from_gm(np.cbrt(gm / omega**2), rho, r_p, gm)

    @property
    def gm(self) -> float:
        """The planet's G M in m^3 s^-2."""
        return G_SI * self.planet_mass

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
    def mass_unit(self) -> float:
        """Mass unit r_h^3 Omega^2 / G in kg (a particle of radius r_p has 3/2 of it)."""
        return self.r_h**3 * self.omega**2 / G_SI

    @property
    def surface_density_unit(self) -> float:
        """Surface density unit (mass unit) / r_h^2 in kg m^-2."""
        return self.mass_unit / self.r_h**2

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

    def mass_kg(self, m):
        """Hill mass to kg."""
        return m * self.mass_unit

    def surface_density_si(self, sigma):
        """Hill surface density to kg m^-2."""
        return sigma * self.surface_density_unit

    def length_hill(self, x_m):
        """Metres to Hill lengths."""
        return x_m / self.r_h

    def time_hill(self, t_s):
        """Seconds to Hill times."""
        return t_s / self.time_unit

    def velocity_hill(self, v_ms):
        """m/s to Hill velocities."""
        return v_ms / self.velocity_unit

    def mass_hill(self, m_kg):
        """kg to Hill masses."""
        return m_kg / self.mass_unit

    def surface_density_hill(self, sigma_si):
        """kg m^-2 to Hill surface densities."""
        return sigma_si / self.surface_density_unit

    def to_dict(self) -> dict:
        """The four fields as JSON-able floats (the inverse of ``from_dict``)."""
        return {key: float(getattr(self, key)) for key in _SCALE_KEYS}

    @classmethod
    def from_dict(cls, d) -> PhysicalScale:
        """A scale from ``to_dict``'s mapping; ConfigError unless it holds a0, rho and r_p (and
        optionally planet_mass) as positive finite numbers, and nothing else."""
        from .config import ConfigError, real_number  # config imports this module

        if not isinstance(d, Mapping):
            raise ConfigError(f"scale must be a mapping of {', '.join(_SCALE_KEYS)}, got {d!r}.")
        unknown = sorted(map(str, set(d) - set(_SCALE_KEYS)))
        if unknown:
            raise ConfigError(f"scale has unknown key(s) {', '.join(unknown)}; its keys are "
                              f"{', '.join(_SCALE_KEYS)}.")
        missing = [key for key in _SCALE_KEYS[:3] if key not in d]
        if missing:
            raise ConfigError(f"scale is missing {', '.join(missing)} (it has "
                              f"{', '.join(map(str, d)) or 'no keys'}).")
        values = {}
        for key in _SCALE_KEYS:
            if key not in d:
                continue
            x = real_number(f"scale.{key}", d[key])
            if not x > 0:
                raise ConfigError(f"scale.{key} must be a positive finite number, got "
                                  f"{d[key]!r}.")
            values[key] = x
        return cls(**values)
