"""Hill units and derived quantities against their definitions and the paper's tables."""

import json
import math
from pathlib import Path

import numpy as np
import pytest

from ringbox.core import units
from ringbox.paper.reference import paper_values, table

PAPER = paper_values()
SHARED = Path(__file__).resolve().parents[2] / "shared/reference/paper_values.json"


def rows(name):
    return table(name)


@pytest.mark.skipif(not SHARED.exists(), reason="no ../shared beside this checkout")
def test_shipped_paper_values_are_the_shared_copy():
    assert json.loads(SHARED.read_text()) == PAPER


def test_mass_follows_from_hill_scaling():
    # G m / r_h^3 = 1.5 Omega^2 (Eq. 4), checked in SI for a B-ring-like particle.
    s = units.PhysicalScale(a0=1e8, rho=900.0, r_p=1.0)
    m = units.particle_mass_kg(900.0, 1.0)
    assert units.G_SI * m / s.r_h**3 / s.omega**2 == pytest.approx(units.MASS, rel=1e-12)


def test_round_trips():
    tau = np.array([0.1, 0.4, 1.2, 2.0])
    n = units.n_for_tau(tau, 240.0, 260.0, 0.675)
    np.testing.assert_allclose(units.optical_depth(n, 240.0, 260.0, 0.675), tau, rtol=1e-14)
    np.testing.assert_allclose(units.toomre_q(units.vx_for_q(tau, 0.7), 0.7), tau, rtol=1e-14)
    assert units.particle_radius(0.5) == 1.0
    assert units.toomre_q(3.36, 1.0) == pytest.approx(1.0)


def test_rh_ratio_of_eq6():
    assert round(units.rh_ratio_physical(1e8, 900.0), 2) == 0.82
    # Eq. 6's scalings: linear in a0, cube root in rho; r_p cancels.
    base = units.rh_ratio_physical(1e8, 900.0)
    assert units.rh_ratio_physical(2e8, 900.0) == pytest.approx(2 * base)
    assert units.rh_ratio_physical(1e8, 7200.0) == pytest.approx(2 * base)
    for r_p in (0.5, 1.0, 3.0):
        s = units.PhysicalScale(a0=1e8, rho=900.0, r_p=r_p)
        assert s.r_h / (2 * r_p) == pytest.approx(s.rh_ratio, rel=1e-12)


def test_physical_scale_matches_paper_lengths():
    # Sec. 3.1: rh_ratio 0.82 with a0 = 1e8 m, rho = 900, r_p = 1 m; L = 68.3 r_h is 112 m.
    s = units.PhysicalScale(a0=1e8, rho=900.0, r_p=1.0)
    assert s.length_m(68.3) == pytest.approx(112.0, rel=0.01)
    assert s.time_s(units.T_ORBIT) == pytest.approx(s.orbit_s)
    assert s.orbit_s == pytest.approx(2 * math.pi * math.sqrt(1e24 / (units.G_SI * 5.69e26)))
    assert s.velocity_ms(1.0) == pytest.approx(s.r_h * s.omega)


def test_escape_velocity_in_si():
    s = units.PhysicalScale(a0=1e8, rho=900.0, r_p=1.0)
    v_es_si = math.sqrt(2 * units.G_SI * units.particle_mass_kg(900.0, 1.0) / 1.0)
    assert s.velocity_ms(units.escape_velocity(s.rh_ratio)) == pytest.approx(v_es_si, rel=1e-12)


@pytest.mark.parametrize("row", rows("table1_vs_tau"), ids=lambda r: f"tau{r['tau']}")
def test_table1_box_over_lambda_cr(row):
    rh, box = 0.82, 68.3
    assert units.optical_depth(row["N"], box, box, rh) == pytest.approx(row["tau"], rel=0.01)
    sigma = units.surface_density(row["N"], box, box)
    assert box / units.lambda_cr(sigma) == pytest.approx(row["L_over_lambda_cr"], rel=0.02)


def _sigma_from_tau(tau, rh_ratio):
    return tau * units.MASS / (math.pi * units.particle_radius(rh_ratio) ** 2)


@pytest.mark.parametrize("row", rows("table3_vs_N"), ids=lambda r: f"N{r['N']}")
def test_table3_box_over_lambda_cr(row):
    lam = units.lambda_cr(_sigma_from_tau(1.2, 0.675))
    assert row["Lx"] / lam == pytest.approx(row["Lx_over_lambda_cr"], rel=0.02)
    assert row["Ly"] / lam == pytest.approx(row["Ly_over_lambda_cr"], rel=0.02)


@pytest.mark.parametrize("row", rows("table4_wavelengths"), ids=lambda r: f"tau{r['tau']}")
def test_table4_wavelengths(row):
    sigma = _sigma_from_tau(row["tau"], 0.675)
    assert units.lambda_cr(sigma) == pytest.approx(row["lambda_cr"], rel=0.02)
    assert units.lambda_un(row["vx_rms"], sigma) == pytest.approx(row["lambda_un_total"], rel=0.02)
    assert units.lambda_un(row["vx_local_rms"], sigma) == pytest.approx(
        row["lambda_un_local"], rel=0.02
    )


def test_table4_runs_are_consistent_with_eq5():
    run = PAPER["table4_wavelengths"]["runs"]["0.3"]
    assert units.optical_depth(run["N"], run["L"], run["L"], 0.675) == pytest.approx(0.3, rel=0.01)


def test_surface_density_and_tau_agree():
    # Sigma = N m / A and tau = N pi r_p^2 / A give Sigma = tau m / (pi r_p^2).
    n, lx, ly, rh = 1600, 68.3, 68.3, 0.82
    tau = units.optical_depth(n, lx, ly, rh)
    assert units.surface_density(n, lx, ly) == pytest.approx(_sigma_from_tau(tau, rh), rel=1e-14)
