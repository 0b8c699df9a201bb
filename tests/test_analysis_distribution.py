"""Velocity distributions (Figs. 8b, 8c, 9): KS test, velocity ellipse and its revolution."""

import numpy as np
import pytest

from ringbox.analysis.distribution import ellipse_revolution_period, ks_gaussian, velocity_ellipse
from ringbox.analysis.orbits import orbital_elements


def test_gaussian_sample_is_accepted():
    for seed in range(5):
        vx = np.random.default_rng(seed).normal(0.0, 3.0, 2000)
        assert ks_gaussian(vx) > 0.05


def test_bimodal_sample_is_rejected():
    rng = np.random.default_rng(10)
    vx = np.concatenate([rng.normal(-3.0, 1.0, 1000), rng.normal(3.0, 1.0, 1000)])
    assert ks_gaussian(vx) < 1e-10


def test_scaled_by_rms_about_zero_not_by_std():
    # N(1, 1): standardising by mean and std would accept it; the rms about zero (sqrt 2)
    # makes vx / rms a N(0.71, 0.71), which is rejected
    vx = np.random.default_rng(11).normal(1.0, 1.0, 2000)
    assert ks_gaussian(vx) < 1e-10
    assert ks_gaussian((vx - vx.mean()) / vx.std()) > 0.05
    assert ks_gaussian(7.0 * vx) == pytest.approx(ks_gaussian(vx))


@pytest.mark.parametrize("angle, ratio", [(0.0, 3.0), (35.0, 2.0), (-60.0, 4.0), (90.0, 1.5)])
def test_ellipse_of_a_rotated_gaussian_cloud(angle, ratio):
    rng = np.random.default_rng(12)
    a = np.radians(angle)
    major, minor = rng.normal(0, ratio, 20000), rng.normal(0, 1.0, 20000)
    u_x = 0.5 + major * np.cos(a) - minor * np.sin(a)
    u_y = -1.0 + major * np.sin(a) + minor * np.cos(a)
    got_angle, got_ratio = velocity_ellipse(u_x, u_y)
    assert -90.0 < got_angle <= 90.0
    assert abs((got_angle - angle + 90.0) % 180.0 - 90.0) < 1.0
    assert got_ratio == pytest.approx(ratio, rel=0.03)


def test_angle_range_is_half_open():
    rng = np.random.default_rng(13)
    s = rng.normal(size=5000)
    # a scatter exactly along u_y: +90 (never -90), and a degenerate axis ratio; along 120
    # degrees: -60
    for sign in (1.0, -1.0):
        angle, ratio = velocity_ellipse(np.zeros(5000), sign * s)
        assert angle == 90.0 and ratio == np.inf
    a = np.radians(120.0)
    got = velocity_ellipse(s * np.cos(a) + 0.01 * rng.normal(size=5000), s * np.sin(a)).angle
    assert got == pytest.approx(-60.0, abs=0.5)


def free_epicycle_velocities(e, varpi, t):
    """Peculiar (vx, vy + 1.5 x) of Eq. 11."""
    return e * np.sin(t - varpi), 0.5 * e * np.cos(t - varpi)


def test_free_epicycle_velocity_ellipse_is_two_to_one():
    # one epicycle sampled over its phase: the 2:1 ellipse of Sec. 3.2, along vx
    phase = np.linspace(0, 2 * np.pi, 400, endpoint=False)
    u_x, u_y = free_epicycle_velocities(2.0, 0.0, phase)
    angle, ratio = velocity_ellipse(u_x, u_y)
    assert ratio == pytest.approx(2.0, rel=1e-6)
    assert abs(angle) < 1e-6 or abs(abs(angle) - 180) < 1e-6


def test_coherent_epicycles_revolve_clockwise_once_per_orbit():
    # particles with phases delta or delta + pi (Sec. 3.2): the bar of Fig. 8b; for free
    # epicycles it turns clockwise with a full-revolution period of one orbit
    rng = np.random.default_rng(14)
    n = 500
    e = rng.uniform(0.5, 3.0, n)
    varpi = 0.4 + np.pi * rng.integers(0, 2, n) + 0.05 * rng.normal(size=n)
    times = np.arange(0, 4 * 2 * np.pi, 0.05)
    angles = [velocity_ellipse(*free_epicycle_velocities(e, varpi, t)).angle for t in times]
    period = ellipse_revolution_period(times, angles)
    assert period == pytest.approx(-2 * np.pi, rel=0.01)
    # and orbital_elements sees the same common perihelion longitude (mod pi)
    x = 1.0 - e * np.cos(times[7] - varpi)
    vx, u_y = free_epicycle_velocities(e, varpi, times[7])
    el = orbital_elements(np.column_stack([x, x]), np.column_stack([vx, u_y]), times[7],
                          peculiar=True)
    assert np.allclose(np.mod(el.varpi - varpi + 0.5 * np.pi, np.pi) - 0.5 * np.pi, 0, atol=1e-9)


@pytest.mark.parametrize("period", [8.2, -8.2, 1.3 * 2 * np.pi])
def test_revolution_period_from_angles_mod_180(period):
    times = np.linspace(0.0, 20.0, 200)
    raw = 30.0 + 360.0 * times / period
    angles = (raw + 90.0) % 180.0 - 90.0  # into [-90, 90) like an axis angle
    angles[angles == -90.0] = 90.0
    assert ellipse_revolution_period(times, angles) == pytest.approx(period, rel=1e-9)
    assert ellipse_revolution_period(times, np.full_like(times, 12.0)) == np.inf
