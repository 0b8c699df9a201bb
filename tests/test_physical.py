"""The physical front end (core/physical.py, units.PhysicalScale) against SI formulas written out
here: Hill radius, Toomre Q, lambda_cr, sigma <-> tau with numerically integrated moments,
Bridges' v_c, and every refused input."""

import json
import math

import numpy as np
import pytest

from ringbox.core import units
from ringbox.core.config import ConfigError
from ringbox.core.physical import PhysicalRing

try:
    import tomllib
except ImportError:  # Python 3.10
    import tomli as tomllib

G = 6.674e-11  # m^3 kg^-1 s^-2, the value ringbox uses (units.G_SI)
SATURN_GM = 3.7931187e16  # m^3 s^-2, JPL
PAPER_SATURN = 5.69e26  # kg, the paper's Eq. 6
A_RING = dict(a=1.3e8, density=900.0, radius=1.0)  # a ring of the brief: 1 m ice at 1.3e8 m


def sphere(rho, r):
    return 4.0 / 3.0 * math.pi * rho * r**3


def hand_units(a, rho, r, planet_mass):
    """r_h = a (2 m / (3 M))^(1/3), Omega = sqrt(G M / a^3)."""
    r_h = a * (2.0 * sphere(rho, r) / (3.0 * planet_mass)) ** (1.0 / 3.0)
    omega = math.sqrt(G * planet_mass / a**3)
    return r_h, omega


def power_moments(r_min, r_max, q, ks, points=400_001):
    """<(r / r_max)^k> for dN/dr ~ r^-q on [r_min, r_max], by the trapezoid rule on a log grid."""
    r = np.geomspace(r_min, r_max, points)
    w = r**-q
    norm = np.trapezoid(w, r)
    return [np.trapezoid(w * (r / r_max) ** k, r) / norm for k in ks]


# --- PhysicalScale ------------------------------------------------------------------------------

def test_scale_units_by_hand():
    s = units.PhysicalScale(a0=1.3e8, rho=900.0, r_p=1.0)
    r_h, omega = hand_units(1.3e8, 900.0, 1.0, PAPER_SATURN)
    assert s.r_h == pytest.approx(r_h, rel=1e-12)
    assert s.omega == pytest.approx(omega, rel=1e-12)
    assert s.gm == pytest.approx(G * PAPER_SATURN, rel=1e-15)
    assert s.mass_unit == pytest.approx(r_h**3 * omega**2 / G, rel=1e-12)
    # the largest particle is 3/2 mass units (Eq. 4)
    assert s.mass_kg(1.5) == pytest.approx(sphere(900.0, 1.0), rel=1e-12)
    assert s.surface_density_si(1.0) == pytest.approx(r_h * omega**2 / G, rel=1e-12)


def test_scale_round_trips():
    s = units.PhysicalScale(a0=1.3e8, rho=900.0, r_p=2.5, planet_mass=5.0e26)
    x = np.array([1e-3, 0.7, 68.3, 1e5])
    pairs = [(s.length_m, s.length_hill), (s.time_s, s.time_hill),
             (s.velocity_ms, s.velocity_hill), (s.mass_kg, s.mass_hill),
             (s.surface_density_si, s.surface_density_hill)]
    for to_si, to_hill in pairs:
        np.testing.assert_allclose(to_hill(to_si(x)), x, rtol=1e-14)
        np.testing.assert_allclose(to_si(to_hill(x)), x, rtol=1e-14)
    assert s.length_hill(s.r_h) == pytest.approx(1.0, rel=1e-15)
    assert s.time_hill(s.orbit_s) == pytest.approx(2 * math.pi, rel=1e-15)


def test_scale_from_gm_and_omega():
    s = units.PhysicalScale.from_gm(1.3e8, 900.0, 1.0, SATURN_GM)
    assert s.planet_mass == pytest.approx(SATURN_GM / G, rel=1e-15)
    assert s.gm == pytest.approx(SATURN_GM, rel=1e-15)
    omega = math.sqrt(SATURN_GM / 1.3e8**3)
    t = units.PhysicalScale.from_omega(omega, 900.0, 1.0, gm=SATURN_GM)
    assert t.a0 == pytest.approx(1.3e8, rel=1e-14)
    assert t.omega == pytest.approx(omega, rel=1e-14)
    # the default planet of from_omega is the constructor's: the paper's Saturn
    u = units.PhysicalScale.from_omega(1e-4, 900.0, 1.0)
    assert u.a0 == pytest.approx((G * PAPER_SATURN / 1e-8) ** (1 / 3), rel=1e-14)
    assert u.planet_mass == pytest.approx(PAPER_SATURN, rel=1e-15)


def test_scale_to_dict_round_trip():
    s = units.PhysicalScale(a0=1.3e8, rho=917.0, r_p=3.0, planet_mass=5.68e26)
    d = json.loads(json.dumps(s.to_dict()))
    assert d == {"a0": 1.3e8, "rho": 917.0, "r_p": 3.0, "planet_mass": 5.68e26}
    assert units.PhysicalScale.from_dict(d) == s
    assert all(type(v) is float for v in units.PhysicalScale(a0=10**8, rho=900, r_p=1)
               .to_dict().values())
    # planet_mass may be left out: the default planet
    assert units.PhysicalScale.from_dict({"a0": 1e8, "rho": 900, "r_p": 1}).planet_mass == (
        PAPER_SATURN)


@pytest.mark.parametrize("d, key", [
    ([1e8, 900, 1], "scale"),
    ({"a0": 1e8, "rho": 900}, "r_p"),
    ({"a0": 1e8, "rho": 900, "r_p": 1, "omega": 1e-4}, "omega"),
    ({"a0": 1e8, "rho": 900, "r_p": True}, "scale.r_p"),
    ({"a0": "1e8", "rho": 900, "r_p": 1}, "scale.a0"),
    ({"a0": 1e8, "rho": float("nan"), "r_p": 1}, "scale.rho"),
    ({"a0": 1e8, "rho": 900, "r_p": 1, "planet_mass": float("inf")}, "scale.planet_mass"),
    ({"a0": -1e8, "rho": 900, "r_p": 1}, "scale.a0"),
    ({"a0": 1e8, "rho": 0, "r_p": 1}, "scale.rho"),
    ({"a0": 10**400, "rho": 900, "r_p": 1}, "scale.a0"),
])
def test_scale_from_dict_refuses(d, key):
    with pytest.raises(ConfigError, match=key):
        units.PhysicalScale.from_dict(d)


# --- PhysicalRing: units of a known ring --------------------------------------------------------

def test_hill_radius_of_saturn_a_ring():
    ring = PhysicalRing(planet="saturn", tau=0.5, lx=100.0, **A_RING)
    r_h, omega = hand_units(1.3e8, 900.0, 1.0, SATURN_GM / G)
    s = ring.scale
    assert s.r_h == pytest.approx(r_h, rel=1e-12)
    assert s.omega == pytest.approx(math.sqrt(SATURN_GM / 1.3e8**3), rel=1e-12)
    assert s.r_p == 1.0 and s.a0 == 1.3e8
    # rh_ratio = r_h / (2 r) = 0.5 a (8 pi rho / (9 M))^(1/3): the config's, independent of r
    inputs = ring.config_inputs()
    assert inputs["rh_ratio"] == pytest.approx(r_h / 2.0, rel=1e-12)
    assert inputs["rh_ratio"] == pytest.approx(
        0.5 * 1.3e8 * (8 * math.pi * 900.0 / (9 * SATURN_GM / G)) ** (1 / 3), rel=1e-12)
    # Eq. 4 in SI: G m / r_h^3 = 1.5 Omega^2
    assert G * sphere(900.0, 1.0) / s.r_h**3 / s.omega**2 == pytest.approx(1.5, rel=1e-12)


def test_planet_by_mass_gm_or_default_and_orbit_by_omega():
    by_mass = PhysicalRing(planet_mass=5.0e26, tau=0.5, lx=100.0, **A_RING).scale
    assert by_mass.planet_mass == 5.0e26
    assert by_mass.r_h == pytest.approx(hand_units(1.3e8, 900.0, 1.0, 5.0e26)[0], rel=1e-12)
    by_gm = PhysicalRing(planet_gm=G * 5.0e26, tau=0.5, lx=100.0, **A_RING).scale
    assert by_gm.r_h == pytest.approx(by_mass.r_h, rel=1e-14)
    default = PhysicalRing(tau=0.5, lx=100.0, **A_RING).scale
    assert default.planet_mass == PAPER_SATURN
    omega = math.sqrt(SATURN_GM / 1.3e8**3)
    by_omega = PhysicalRing(planet="saturn", omega=omega, density=900.0, radius=1.0, tau=0.5,
                            lx=100.0)
    assert by_omega.scale.a0 == pytest.approx(1.3e8, rel=1e-14)
    assert by_omega.a_m == pytest.approx(1.3e8, rel=1e-14)


def test_toomre_q_and_lambda_cr_by_hand_and_in_hill_units():
    ring = PhysicalRing(planet="saturn", tau=0.5, lx=100.0, **A_RING)
    r_h, omega = hand_units(1.3e8, 900.0, 1.0, SATURN_GM / G)
    sigma = 0.5 * sphere(900.0, 1.0) / (math.pi * 1.0**2)  # Sigma = tau m / (pi r^2)
    assert ring.surface_density == pytest.approx(sigma, rel=1e-14)
    c_r = 2.0e-3  # m/s, a radial velocity dispersion of a few r_h Omega
    q_si = omega * c_r / (3.36 * G * sigma)
    lam_si = 4.0 * math.pi**2 * G * sigma / omega**2
    s = ring.scale
    sigma_hill = s.surface_density_hill(sigma)
    assert units.toomre_q(s.velocity_hill(c_r), sigma_hill) == pytest.approx(q_si, rel=1e-12)
    assert s.length_m(units.lambda_cr(sigma_hill)) == pytest.approx(lam_si, rel=1e-12)
    assert ring.lambda_cr_m == pytest.approx(lam_si, rel=1e-12)
    # the config's Sigma = n m_max / (lx ly), n = tau lx ly / (pi r_p^2): the same Sigma
    r_p = 1.0 / (2.0 * ring.config_inputs()["rh_ratio"])
    assert s.surface_density_si(0.5 * 1.5 / (math.pi * r_p**2)) == pytest.approx(sigma,
                                                                                 rel=1e-12)


@pytest.mark.parametrize("q", [3.0, 2.5, 1.0, 0.0])
def test_sigma_tau_of_a_power_law(q):
    r_min, r_max, rho, sigma = 0.05, 3.0, 900.0, 400.0
    m2, m3 = power_moments(r_min, r_max, q, (2, 3))
    # tau = Sigma pi <r^2> / <m>, <m> = 4/3 pi rho <r^3>
    tau = sigma * math.pi * r_max**2 * m2 / (4.0 / 3.0 * math.pi * rho * r_max**3 * m3)
    ring = PhysicalRing(a=1.3e8, density=rho, r_min=r_min, r_max=r_max, size_index=q,
                        sigma=sigma, lx=300.0)
    assert ring.optical_depth == pytest.approx(tau, rel=1e-6)
    inputs = ring.config_inputs()
    assert inputs["tau"] == pytest.approx(tau, rel=1e-6)
    assert inputs["size_distribution"] == "power"
    assert inputs["size_ratio"] == pytest.approx(r_max / r_min, rel=1e-14)
    assert inputs["size_index"] == q
    assert inputs["scale"]["r_p"] == r_max
    # and back: the tau it found gives the sigma
    back = PhysicalRing(a=1.3e8, density=rho, r_min=r_min, r_max=r_max, size_index=q,
                        tau=ring.optical_depth, lx=300.0)
    assert back.surface_density == pytest.approx(sigma, rel=1e-12)
    # n = tau lx ly / (pi <r^2>)
    assert ring.n_expected == pytest.approx(tau * 300.0**2 / (math.pi * r_max**2 * m2), rel=1e-6)


def test_default_size_index():
    ring = PhysicalRing(a=1.3e8, r_min=0.1, r_max=1.0, tau=0.5, lx=100.0)
    assert ring.config_inputs()["size_index"] == 3.0  # sizes.DEFAULT_SIZE_INDEX


def test_box_in_lambda_cr():
    ring = PhysicalRing(planet="saturn", tau=0.5, lx_lambda_cr=2.0, ly_lambda_cr=0.5, **A_RING)
    r_h, omega = hand_units(1.3e8, 900.0, 1.0, SATURN_GM / G)
    sigma = 0.5 * sphere(900.0, 1.0) / math.pi
    lam = 4.0 * math.pi**2 * G * sigma / omega**2
    assert ring.box_m == pytest.approx((2.0 * lam, 0.5 * lam), rel=1e-12)
    inputs = ring.config_inputs()
    assert inputs["lx"] == pytest.approx(2.0 * lam / r_h, rel=1e-12)
    assert inputs["ly"] == pytest.approx(0.5 * lam / r_h, rel=1e-12)
    # the Hill route: lambda_cr of the config's Sigma = tau m / (pi r_p^2)
    r_p = 1.0 / (2.0 * inputs["rh_ratio"])
    lam_hill = units.lambda_cr(0.5 * 1.5 / (math.pi * r_p**2))
    assert inputs["lx"] == pytest.approx(2.0 * lam_hill, rel=1e-12)
    # a side not given equals the other; metres and lambda_cr mix
    square = PhysicalRing(planet="saturn", tau=0.5, ly=80.0, **A_RING)
    assert square.box_m == (80.0, 80.0)
    mixed = PhysicalRing(planet="saturn", tau=0.5, lx=80.0, ly_lambda_cr=3.0, **A_RING)
    assert mixed.box_m == pytest.approx((80.0, 3.0 * lam), rel=1e-12)


def test_bridges_default_vc_in_hill_units():
    r_h, omega = hand_units(1.3e8, 900.0, 1.0, SATURN_GM / G)
    vc_hill = 7.7e-5 / (r_h * omega)  # 0.0077 cm/s over r_h Omega
    for law in ("bridges", "power"):
        ring = PhysicalRing(planet="saturn", tau=0.5, lx=100.0, restitution=law, **A_RING)
        inputs = ring.config_inputs()
        assert inputs["restitution"] == law
        assert inputs["restitution_vc"] == pytest.approx(vc_hill, rel=1e-12)
    given = PhysicalRing(planet="saturn", tau=0.5, lx=100.0, restitution="power", v_c=1e-3,
                         exponent=0.5, floor=0.2, **A_RING).config_inputs()
    assert given["restitution_vc"] == pytest.approx(1e-3 / (r_h * omega), rel=1e-12)
    assert given["restitution_exponent"] == 0.5 and given["restitution_floor"] == 0.2
    constant = PhysicalRing(tau=0.5, lx=100.0, epsilon=0.3, **A_RING).config_inputs()
    assert constant["restitution"] == "constant" and constant["epsilon"] == 0.3
    assert "restitution_vc" not in constant


def test_config_inputs_keys_and_scale():
    ring = PhysicalRing(planet="saturn", tau=0.5, lx=100.0, ly=50.0, **A_RING)
    inputs = ring.config_inputs()
    assert set(inputs) == {"rh_ratio", "size_distribution", "size_ratio", "size_index", "tau",
                           "lx", "ly", "restitution", "scale"}
    assert inputs["size_distribution"] == "equal" and inputs["size_ratio"] == 1.0
    assert units.PhysicalScale.from_dict(inputs["scale"]) == ring.scale
    json.dumps(inputs)  # JSON-able
    r_h = hand_units(1.3e8, 900.0, 1.0, SATURN_GM / G)[0]
    assert inputs["lx"] == pytest.approx(100.0 / r_h, rel=1e-12)
    assert inputs["ly"] == pytest.approx(50.0 / r_h, rel=1e-12)
    # n = tau lx ly / (pi r^2)
    assert ring.n_expected == pytest.approx(0.5 * 100.0 * 50.0 / math.pi, rel=1e-14)


def test_ring_config_takes_the_inputs():
    """RingConfig takes the ring's Hill-unit inputs, its size keys and its scale."""
    from ringbox.core.config import RingConfig

    ring = PhysicalRing(planet="saturn", tau=0.5, lx=100.0, restitution="bridges", **A_RING)
    cfg = RingConfig(**ring.config_inputs())
    assert cfg.tau == pytest.approx(0.5, rel=0.01)
    assert cfg.n == pytest.approx(ring.n_expected, abs=0.5)
    # a power law given by Sigma: the config's Sigma (n rounded) is the ring's, in SI
    ring = PhysicalRing(planet="saturn", a=1.3e8, density=900.0, r_min=0.2, r_max=2.0,
                        sigma=400.0, lx=150.0, ly=100.0)
    cfg = RingConfig(**ring.config_inputs())
    assert cfg.n == pytest.approx(ring.n_expected, abs=0.5)
    scale = units.PhysicalScale.from_dict(cfg.scale)
    assert scale.surface_density_si(cfg.sigma) == pytest.approx(400.0, rel=1.0 / cfg.n)
    assert scale.length_m(cfg.r_p) == pytest.approx(2.0, rel=1e-12)
    assert scale.length_m(cfg.r_min) == pytest.approx(0.2, rel=1e-12)


def test_from_mapping_of_a_toml_table():
    table = tomllib.loads("""
        [physical]
        planet = "saturn"
        a = 1.3e8
        density = 900
        r_min = 0.1
        r_max = 2
        size_index = 3
        sigma = 400
        lx_lambda_cr = 2
        restitution = "bridges"
        floor = 0.1
    """)["physical"]
    ring = PhysicalRing.from_mapping(table)
    assert ring == PhysicalRing(planet="saturn", a=1.3e8, density=900.0, r_min=0.1, r_max=2.0,
                                size_index=3.0, sigma=400.0, lx_lambda_cr=2.0,
                                restitution="bridges", floor=0.1)
    assert isinstance(ring.density, float)


def test_describe():
    ring = PhysicalRing(planet="saturn", tau=0.5, lx_lambda_cr=2.0, restitution="bridges",
                        **A_RING)
    text = ring.describe()
    r_h, omega = hand_units(1.3e8, 900.0, 1.0, SATURN_GM / G)
    sigma = 0.5 * sphere(900.0, 1.0) / math.pi
    lam = 4.0 * math.pi**2 * G * sigma / omega**2
    for part in (f"r_h = {r_h:.4g} m", f"{2 * math.pi / omega / 3600:.4g} h",
                 f"{r_h * omega * 1e3:.4g} mm/s", "tau = 0.5", f"Sigma = {sigma:.4g} kg m^-2",
                 f"lambda_cr = {lam:.4g} m", f"{2 * lam:.4g} x {2 * lam:.4g} m",
                 f"{2 * lam / r_h:.4g} x {2 * lam / r_h:.4g} r_h",
                 f"n expected {0.5 * (2 * lam) ** 2 / math.pi:.0f}",
                 f"v_c = {7.7e-5:.4g} m/s"):
        assert part in text, part
    assert 4 <= len(text.splitlines()) <= 8


# --- PhysicalRing: refused inputs ---------------------------------------------------------------

BASE = dict(a=1.3e8, density=900.0, radius=1.0, tau=0.5, lx=100.0)


def without(*keys, **changes):
    d = {k: v for k, v in BASE.items() if k not in keys}
    d.update(changes)
    return d


@pytest.mark.parametrize("d, keys", [
    (without(colour="blue"), ["colour"]),
    (without("a"), ["a", "omega"]),
    (without(omega=1e-4), ["a", "omega"]),
    (without("radius"), ["radius", "r_min", "r_max"]),
    (without("radius", r_min=0.5), ["r_min", "r_max"]),
    (without("radius", r_max=0.5), ["r_max", "r_min"]),
    (without(r_min=0.1, r_max=2.0), ["radius", "r_min", "r_max"]),
    (without(size_index=3.0), ["radius", "size_index"]),
    (without("radius", r_min=2.0, r_max=1.0), ["r_min", "r_max"]),
    (without("radius", r_min=0.01, r_max=1.01), ["r_max / r_min", "MAX_SIZE_RATIO"]),
    (without("radius", r_min=0.1, r_max=1.0, size_index=-0.5), ["size_index"]),
    (without("radius", r_min=0.1, r_max=1.0, size_index=10.5), ["size_index"]),
    (without("tau"), ["tau", "sigma"]),
    (without(sigma=400.0), ["tau", "sigma"]),
    (without(planet="saturn", planet_mass=5.69e26), ["planet", "planet_mass"]),
    (without(planet_mass=5.69e26, planet_gm=3.8e16), ["planet_mass", "planet_gm"]),
    (without(planet="jupiter"), ["planet", "jupiter"]),
    (without(planet=1), ["planet"]),
    (without(density=-900.0), ["density", "-900"]),
    (without(density=0), ["density"]),
    (without(a=float("nan")), ["a", "nan"]),
    (without(tau=float("inf")), ["tau", "inf"]),
    (without(lx=10**400), ["lx"]),
    (without(radius=True), ["radius", "True"]),
    (without(tau=np.bool_(True)), ["tau"]),
    (without(density="900"), ["density", "'900'"]),
    (without("lx"), ["lx", "ly"]),
    (without(lx_lambda_cr=2.0), ["lx", "lx_lambda_cr"]),
    (without(ly=1.0, ly_lambda_cr=2.0), ["ly", "ly_lambda_cr"]),
    (without(lx=-100.0), ["lx"]),
    (without(restitution="sticky"), ["restitution", "sticky"]),
    (without(v_c=1e-4), ["restitution", "v_c"]),
    (without(restitution="bridges", epsilon=0.5), ["bridges", "epsilon"]),
    (without(restitution="bridges", exponent=0.5), ["bridges", "exponent"]),
    (without(restitution="power", exponent=1.5), ["exponent"]),
    (without(restitution="power", exponent=0.0), ["exponent"]),
    (without(restitution="power", v_c=0.0), ["v_c"]),
    (without(epsilon=1.5), ["epsilon"]),
    (without(floor=-0.1), ["floor"]),
])
def test_refused(d, keys):
    with pytest.raises(ConfigError) as err:
        PhysicalRing.from_mapping(d)
    message = str(err.value)
    for key in keys:
        assert key in message, (key, message)
    assert message.endswith(".") and message.count(". ") == 0, message  # one sentence


def test_from_mapping_refuses_a_non_mapping():
    with pytest.raises(ConfigError, match="physical"):
        PhysicalRing.from_mapping([("a", 1.3e8)])


def test_constructor_checks_too():
    with pytest.raises(ConfigError, match="r_min"):
        PhysicalRing(a=1.3e8, r_min=2.0, r_max=1.0, tau=0.5, lx=100.0)
