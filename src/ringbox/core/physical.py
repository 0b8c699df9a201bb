"""The physical front end: a ring described in SI, turned into RingConfig's Hill units.

A ``PhysicalRing`` holds what an observer would quote -- the planet, the orbit, the particles'
density and radii, the optical depth or surface density, the box in metres or in critical
wavelengths, the restitution law with its speeds in m/s -- and ``config_inputs()`` gives the
RingConfig keyword arguments of that ring in Hill units, with the scale that converts the run's
output back (``scale``: a units.PhysicalScale whose r_p is the largest radius, so r_h is the
mutual Hill radius of two of the largest particles, as sizes.py defines it).

``PhysicalRing.from_mapping`` reads the [physical] table of a config file (the same key names
as the fields). Every input is checked when the ring is made: one ConfigError, one sentence,
names the key(s) and value(s) of the first problem.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields

from . import units
from .collision_laws import BRIDGES_VC_CM_S, COLLISION_LAWS, EXPONENT_RANGE
from .config import ConfigError, real_number, shown
from .sizes import (
    DEFAULT_SIZE_INDEX,
    MAX_SIZE_RATIO,
    SIZE_INDEX_RANGE,
    EqualSizes,
    PowerLawSizes,
    SizeDistribution,
)

DEFAULT_DENSITY = 900.0  # kg m^-3: the paper's icy particles (Eq. 6)
DEFAULT_RESTITUTION = "constant"  # RingConfig's default law, with its default epsilon
# Bridges et al. (1984)'s v_c in m/s: the v_c of "bridges" and "power" when none is given.
BRIDGES_VC_MS = BRIDGES_VC_CM_S * units.M_PER_CM
SECONDS_PER_HOUR = 3600.0  # describe() gives the orbit in hours
MM_PER_M = 1e3  # describe() gives the velocity unit in mm/s: r_h Omega is ~0.1-1 mm/s in rings
M_PER_KM = 1e3  # describe() gives the orbit's radius in km

# the keys of one kind of input: each group must be given once (or, for the planet, at most once)
_PLANET = ("planet", "planet_mass", "planet_gm")
_ORBIT = ("a", "omega")
_AMOUNT = ("tau", "sigma")
_SIDES = (("lx", "lx_lambda_cr"), ("ly", "ly_lambda_cr"))
# the units of the numeric keys, for the messages
_UNITS = {
    "planet_mass": "kg", "planet_gm": "m^3 s^-2", "a": "m", "omega": "1/s",
    "density": "kg m^-3", "radius": "m", "r_min": "m", "r_max": "m", "size_index": "",
    "tau": "", "sigma": "kg m^-2", "lx": "m", "ly": "m", "lx_lambda_cr": "lambda_cr",
    "ly_lambda_cr": "lambda_cr", "epsilon": "", "v_c": "m/s", "exponent": "", "floor": "",
}
_POSITIVE = ("planet_mass", "planet_gm", "a", "omega", "density", "radius", "r_min", "r_max",
             "tau", "sigma", "lx", "ly", "lx_lambda_cr", "ly_lambda_cr", "v_c")
# the restitution keys each law reads; a key given to a law that does not read it is refused,
# since it would be silently ignored
_LAW_KEYS = {"constant": ("epsilon", "floor"), "bridges": ("v_c", "floor"),
             "power": ("v_c", "exponent", "floor")}


def _given(key, value) -> str:
    """``key = value unit`` for a message."""
    unit = _UNITS.get(key, "")
    return f"{key} = {value:.6g}{' ' + unit if unit else ''}"


def _number(key, value) -> float | None:
    """value as a float (None stays None); ConfigError for a bool, a non-number or a non-finite
    number (config.real_number's rule)."""
    return None if value is None else real_number(key, value)


def _one_of(ring, keys, what, required=True) -> str | None:
    """The one key of ``keys`` that is given; ConfigError if several are (or none, when
    required)."""
    given = [k for k in keys if getattr(ring, k) is not None]
    if len(given) > 1:
        listed = " and ".join(f"{k} = {shown(getattr(ring, k))}" for k in given)
        both = "both" if len(given) == 2 else "all"
        raise ConfigError(f"{listed} are {both} given for the {what}; give only one of "
                          f"{', '.join(keys)}.")
    if not given and required:
        raise ConfigError(f"The {what} is missing: give one of {', '.join(keys)}.")
    return given[0] if given else None


@dataclass(frozen=True, kw_only=True)
class PhysicalRing:
    """A ring in SI units.

    planet: a name of units.PLANETS, or planet_mass [kg], or planet_gm [m^3 s^-2]; none of them
    is the paper's Saturn (units.SATURN_MASS). Orbit: a [m] or omega [1/s]. Particles: density
    [kg m^-3] and either radius [m] (equal spheres) or r_min and r_max [m] with size_index q
    (dN/dr ~ r^-q, sizes.DEFAULT_SIZE_INDEX by default). Amount: tau or sigma [kg m^-2]. Box:
    each side in metres (lx, ly) or in this ring's lambda_cr (lx_lambda_cr, ly_lambda_cr); a side
    not given equals the other. Restitution: "constant" (epsilon), "bridges" (v_c), "power"
    (v_c, exponent), each with a floor; v_c in m/s, Bridges' 0.0077 cm/s when not given; keys
    not given take RingConfig's defaults.
    """

    planet: str | None = None
    planet_mass: float | None = None
    planet_gm: float | None = None
    a: float | None = None
    omega: float | None = None
    density: float = DEFAULT_DENSITY
    radius: float | None = None
    r_min: float | None = None
    r_max: float | None = None
    size_index: float | None = None
    tau: float | None = None
    sigma: float | None = None
    lx: float | None = None
    ly: float | None = None
    lx_lambda_cr: float | None = None
    ly_lambda_cr: float | None = None
    restitution: str = DEFAULT_RESTITUTION
    epsilon: float | None = None
    v_c: float | None = None
    exponent: float | None = None
    floor: float | None = None

    def __post_init__(self):
        for key in _UNITS:
            object.__setattr__(self, key, _number(key, getattr(self, key)))
        self._check_names()
        self._check_bounds()
        _one_of(self, _PLANET, "planet", required=False)
        _one_of(self, _ORBIT, "orbit")
        _one_of(self, _AMOUNT, "amount of ring material (optical depth or surface density)")
        self._check_sizes()
        self._check_box()
        self._check_restitution()

    def _check_names(self) -> None:
        if self.planet is not None:
            if not isinstance(self.planet, str) or self.planet.lower() not in units.PLANETS:
                raise ConfigError(f"planet must be one of {', '.join(units.PLANETS)}, got "
                                  f"{shown(self.planet)}.")
            object.__setattr__(self, "planet", self.planet.lower())
        if not isinstance(self.restitution, str) or self.restitution not in COLLISION_LAWS:
            raise ConfigError(f"restitution must be one of {', '.join(COLLISION_LAWS)}, got "
                              f"{shown(self.restitution)}.")

    def _check_bounds(self) -> None:
        for key in _POSITIVE:
            x = getattr(self, key)
            if x is not None and not x > 0:
                raise ConfigError(f"{_given(key, x)} must be > 0.")
        lo, hi = SIZE_INDEX_RANGE
        if self.size_index is not None and not lo <= self.size_index <= hi:
            raise ConfigError(f"size_index = {self.size_index:.6g} must be in [{lo:g}, {hi:g}] "
                              "(sizes.SIZE_INDEX_RANGE).")
        for key in ("epsilon", "floor"):
            x = getattr(self, key)
            if x is not None and not 0 <= x <= 1:
                raise ConfigError(f"{key} = {x:.6g} must be in [0, 1].")
        lo, hi = EXPONENT_RANGE
        if self.exponent is not None and not lo < self.exponent <= hi:
            raise ConfigError(f"exponent = {self.exponent:.6g} must be in ({lo:g}, {hi:g}] "
                              "(collision_laws.EXPONENT_RANGE).")

    def _check_sizes(self) -> None:
        pair = [k for k in ("r_min", "r_max") if getattr(self, k) is not None]
        if self.radius is not None:
            others = [k for k in (*pair, "size_index") if getattr(self, k) is not None]
            if others:
                listed = ", ".join(_given(k, getattr(self, k)) for k in others)
                verb = "contradicts" if len(others) == 1 else "contradict"
                raise ConfigError(f"radius = {self.radius:.6g} m gives equal sizes, which "
                                  f"{listed} {verb}; give radius alone, or r_min and r_max (with "
                                  "size_index) instead.")
            return
        if len(pair) < 2:
            alone = f" ({_given(pair[0], getattr(self, pair[0]))} alone)" if pair else ""
            raise ConfigError(f"The particle sizes are missing{alone}: give radius (equal "
                              "sizes) or both r_min and r_max (a power law).")
        if self.r_min > self.r_max:
            raise ConfigError(f"r_min = {self.r_min:.6g} m is larger than r_max = "
                              f"{self.r_max:.6g} m.")
        ratio = self.r_max / self.r_min
        if not ratio <= MAX_SIZE_RATIO:
            raise ConfigError(f"r_max / r_min = {ratio:.6g} (r_min = {self.r_min:.6g} m, r_max = "
                              f"{self.r_max:.6g} m) is above sizes.MAX_SIZE_RATIO = "
                              f"{MAX_SIZE_RATIO:g}.")

    def _check_box(self) -> None:
        sides = [_one_of(self, keys, f"box side {keys[0]}", required=False) for keys in _SIDES]
        if sides == [None, None]:
            raise ConfigError("The box is missing: give lx or lx_lambda_cr, ly or ly_lambda_cr "
                              "(a side not given equals the other).")

    def _check_restitution(self) -> None:
        reads = _LAW_KEYS.get(self.restitution, ("floor",))  # a new law: only the floor known
        unread = [k for k in ("epsilon", "v_c", "exponent")
                  if getattr(self, k) is not None and k not in reads]
        if unread:
            listed = ", ".join(_given(k, getattr(self, k)) for k in unread)
            raise ConfigError(f"restitution = {self.restitution!r} does not read {listed}; it "
                              f"reads {', '.join(reads)}.")

    # --- the ring in SI --------------------------------------------------------------------

    @classmethod
    def from_mapping(cls, d) -> PhysicalRing:
        """A ring from a [physical] table: the fields' names as keys, values in SI."""
        if not isinstance(d, Mapping):
            raise ConfigError(f"The [physical] table must be a mapping of keys to values, got "
                              f"{shown(d)}.")
        known = [f.name for f in fields(cls)]
        unknown = sorted(map(str, set(d) - set(known)))
        if unknown:
            raise ConfigError(f"Unknown key(s) {', '.join(unknown)} in [physical]; its keys are "
                              f"{', '.join(known)}.")
        return cls(**d)

    @property
    def gm(self) -> float:
        """The planet's G M in m^3 s^-2."""
        if self.planet is not None:
            return units.PLANETS[self.planet]
        if self.planet_gm is not None:
            return self.planet_gm
        return units.G_SI * self._mass()

    def _mass(self) -> float:
        return self.planet_mass if self.planet_mass is not None else units.SATURN_MASS

    @property
    def r_max_m(self) -> float:
        """The largest radius in metres (every radius for equal sizes)."""
        return self.radius if self.radius is not None else self.r_max

    @property
    def distribution(self) -> SizeDistribution:
        """The radii's law, as fractions of r_max."""
        if self.radius is not None:
            return EqualSizes()
        q = DEFAULT_SIZE_INDEX if self.size_index is None else self.size_index
        return PowerLawSizes(ratio=self.r_max / self.r_min, q=q)

    @property
    def scale(self) -> units.PhysicalScale:
        """The SI values of this ring's Hill units (r_p = the largest radius)."""
        by_mass = self.planet is None and self.planet_gm is None  # keep the mass exact
        if self.omega is not None:
            return units.PhysicalScale.from_omega(self.omega, self.density, self.r_max_m, self.gm)
        if by_mass:
            return units.PhysicalScale(a0=self.a, rho=self.density, r_p=self.r_max_m,
                                       planet_mass=self._mass())
        return units.PhysicalScale.from_gm(self.a, self.density, self.r_max_m, self.gm)

    @property
    def mean_area_m2(self) -> float:
        """<pi r^2> over the size distribution, m^2."""
        return math.pi * self.r_max_m**2 * self.distribution.moment(2)

    @property
    def mean_mass_kg(self) -> float:
        """<m> = 4/3 pi rho <r^3> over the size distribution, kg."""
        return float(units.particle_mass_kg(self.density, self.r_max_m)
                     * self.distribution.moment(3))

    @property
    def optical_depth(self) -> float:
        """tau, given or from sigma: tau = Sigma <pi r^2> / <m>."""
        if self.tau is not None:
            return self.tau
        return self.sigma * self.mean_area_m2 / self.mean_mass_kg

    @property
    def surface_density(self) -> float:
        """Sigma in kg m^-2, given or from tau: Sigma = tau <m> / <pi r^2>."""
        if self.sigma is not None:
            return self.sigma
        return self.tau * self.mean_mass_kg / self.mean_area_m2

    @property
    def lambda_cr_m(self) -> float:
        """The critical wavelength 4 pi^2 G Sigma / Omega^2 in metres (Eq. 21)."""
        return 4.0 * math.pi**2 * units.G_SI * self.surface_density / self.scale.omega**2

    @property
    def box_m(self) -> tuple[float, float]:
        """(lx, ly) in metres."""
        sides = []
        for metres, in_lambda in _SIDES:
            if getattr(self, metres) is not None:
                sides.append(getattr(self, metres))
            elif getattr(self, in_lambda) is not None:
                sides.append(getattr(self, in_lambda) * self.lambda_cr_m)
            else:
                sides.append(None)
        lx, ly = sides
        return (lx if lx is not None else ly, ly if ly is not None else lx)

    @property
    def n_expected(self) -> float:
        """The number of particles of the box, tau lx ly / <pi r^2> (a float, not rounded)."""
        lx, ly = self.box_m
        return self.optical_depth * lx * ly / self.mean_area_m2

    @property
    def v_c_ms(self) -> float | None:
        """The restitution law's v_c in m/s (Bridges' when not given), None for "constant"."""
        if "v_c" not in _LAW_KEYS.get(self.restitution, ()):
            return None
        return self.v_c if self.v_c is not None else BRIDGES_VC_MS

    # --- to Hill units ----------------------------------------------------------------------

    def config_inputs(self) -> dict:
        """RingConfig's keyword arguments for this ring, in Hill units, with ``scale``."""
        scale = self.scale
        dist = self.distribution
        lx, ly = self.box_m
        d = {
            "rh_ratio": scale.rh_ratio,
            "size_distribution": dist.name,
            "size_ratio": float(getattr(dist, "ratio", 1.0)),
            "size_index": float(getattr(dist, "q", DEFAULT_SIZE_INDEX)),
            "tau": float(self.optical_depth),
            "lx": float(scale.length_hill(lx)),
            "ly": float(scale.length_hill(ly)),
            "restitution": self.restitution,
        }
        if self.epsilon is not None:
            d["epsilon"] = self.epsilon
        if self.v_c_ms is not None:
            d["restitution_vc"] = float(scale.velocity_hill(self.v_c_ms))
        if self.exponent is not None:
            d["restitution_exponent"] = self.exponent
        if self.floor is not None:
            d["restitution_floor"] = self.floor
        d["scale"] = scale.to_dict()
        return d

    def describe(self) -> str:
        """A few lines on the ring and its units, for a CLI to print."""
        s = self.scale
        lx, ly = self.box_m
        lam = self.lambda_cr_m
        if self.planet is not None:
            planet = f"{self.planet.capitalize()} (GM {self.gm:.8g} m^3 s^-2)"
        elif self.planet_gm is not None:
            planet = f"a planet of GM {self.gm:.6g} m^3 s^-2"
        elif self.planet_mass is not None:
            planet = f"a planet of mass {self.planet_mass:.6g} kg"
        else:
            planet = f"Saturn (the paper's mass, {units.SATURN_MASS:.4g} kg)"
        if self.radius is not None:
            sizes = f"radius {self.radius:.4g} m"
        else:
            sizes = (f"radii {self.r_min:.4g}-{self.r_max:.4g} m, dN/dr ~ r^-"
                     f"{self.distribution.q:.4g}")
        lines = [
            f"orbit: {self.a_m / M_PER_KM:.6g} km from {planet}, period "
            f"{s.orbit_s / SECONDS_PER_HOUR:.4g} h (Omega = {s.omega:.4g} 1/s)",
            f"particles: {sizes}, density {self.density:.4g} kg m^-3",
            f"units: r_h = {s.r_h:.4g} m (rh_ratio {s.rh_ratio:.4g}), 1/Omega = "
            f"{s.time_unit:.4g} s, r_h Omega = {s.velocity_unit * MM_PER_M:.4g} mm/s, "
            f"mass {s.mass_unit:.4g} kg",
            f"tau = {self.optical_depth:.4g}, Sigma = {self.surface_density:.4g} kg m^-2, "
            f"lambda_cr = {lam:.4g} m ({s.length_hill(lam):.4g} r_h)",
            f"box: {lx:.4g} x {ly:.4g} m = {s.length_hill(lx):.4g} x {s.length_hill(ly):.4g} r_h "
            f"= {lx / lam:.4g} x {ly / lam:.4g} lambda_cr; n expected {self.n_expected:.0f}",
        ]
        law = f"restitution: {self.restitution}"
        if self.epsilon is not None:
            law += f", epsilon {self.epsilon:.4g}"
        if self.v_c_ms is not None:
            law += (f", v_c = {self.v_c_ms:.4g} m/s ({s.velocity_hill(self.v_c_ms):.4g} "
                    "r_h Omega)")
        if self.exponent is not None:
            law += f", exponent {self.exponent:.4g}"
        if self.floor is not None:
            law += f", floor {self.floor:.4g}"
        lines.append(law)
        return "\n".join(lines)

    @property
    def a_m(self) -> float:
        """The orbit's radius in metres, given or from omega."""
        return self.a if self.a is not None else self.scale.a0
