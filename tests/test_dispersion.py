"""Equilibrium estimation on synthetic series with known answers."""

import numpy as np

from ringbox.analysis.dispersion import autocorrelation_time, equilibrium, relaxation_time


def ar1(n, phi, sigma, rng):
    x = np.empty(n)
    x[0] = rng.normal(0, sigma / np.sqrt(1 - phi**2))
    e = rng.normal(0, sigma, n)
    for i in range(1, n):
        x[i] = phi * x[i - 1] + e[i]
    return x


def test_autocorrelation_time_of_ar1():
    # AR(1) with coefficient phi has tau_int = (1 + phi) / (1 - phi)
    rng = np.random.default_rng(0)
    for phi in (0.0, 0.5, 0.9):
        x = ar1(200_000, phi, 1.0, rng)
        expected = (1 + phi) / (1 - phi)
        assert abs(autocorrelation_time(x) - expected) < 0.1 * expected + 0.05


def test_error_of_mean_matches_spread_of_means():
    # the quoted error must match the actual scatter of means of independent series
    rng = np.random.default_rng(1)
    t = np.arange(2000) * 0.1
    means, errs = [], []
    for _ in range(200):
        eq = equilibrium(t, 3.0 + ar1(2000, 0.9, 0.1, rng), t_min=0.0)
        means.append(eq.mean)
        errs.append(eq.err)
    assert 0.8 < np.std(means) / np.mean(errs) < 1.25


def test_relaxation_time_finds_the_end_of_a_decay():
    # exponential relaxation from 5 to 2 with e-folding 2 orbits, then stationary noise
    rng = np.random.default_rng(2)
    t = np.arange(0, 40 * 2 * np.pi, 0.1)
    x = 2.0 + 3.0 * np.exp(-t / (2 * 2 * np.pi)) + ar1(len(t), 0.8, 0.03, rng)
    t0 = relaxation_time(t, x) / (2 * np.pi)
    # the decay is below the noise (0.05) after ~ 2 ln(3 / 0.05) = 8 orbits
    assert 4.0 < t0 < 14.0
    eq = equilibrium(t, x)
    assert abs(eq.mean - 2.0) < 3 * eq.err + 0.01


def test_relaxation_time_is_not_fooled_by_a_regular_oscillation():
    # Fig. 4's structured case: a drop within 1 orbit, growth until ~3 orbits, then a steady
    # level with a large 0.6 t_K oscillation, sampled at the paper's 0.016 t_K
    t_k = 2 * np.pi
    rng = np.random.default_rng(4)
    t = np.arange(0, 10 * t_k, 0.016 * t_k)
    level = 2.5 + 2.0 * np.clip((t / t_k - 1.0) / 2.0, 0.0, 1.0)
    x = level + 1.0 * np.sin(2 * np.pi * t / (0.6 * t_k)) + ar1(len(t), 0.9, 0.05, rng)
    x[t < t_k] += 3.0 * (1 - t[t < t_k] / t_k)
    t0 = relaxation_time(t, x) / t_k
    assert 3.0 <= t0 <= 5.0  # after the growth ends (MSER-5 batches: 2.4)
    assert abs(equilibrium(t, x).mean - 4.5) < 0.1


def test_relaxation_time_of_a_stationary_series_is_early():
    rng = np.random.default_rng(3)
    t = np.arange(4000) * 0.1
    x = 1.0 + ar1(4000, 0.5, 0.1, rng)
    assert relaxation_time(t, x) < 0.25 * t[-1]
