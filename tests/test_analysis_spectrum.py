"""Spectrum and peak period (Fig. 6) on synthetic series with known answers."""

import numpy as np
import pytest

from ringbox.analysis.spectrum import (
    SIGNIFICANCE_THRESHOLD,
    peak_period,
    power_spectrum,
    white_noise_ratio,
)

T_K = 2.0 * np.pi
DT = 0.016 * T_K  # the paper's sampling interval


def series(n, rng, period=None, amp=0.5, noise=0.5, trend=0.0, phase=0.3):
    t = 3.0 + np.arange(n) * DT
    x = 5.0 + trend * t + noise * rng.normal(size=n)
    if period is not None:
        x += amp * np.sin(2 * np.pi * t / period + phase)
    return t, x


@pytest.mark.parametrize("period_orbits, seed", [(0.6, 0), (0.63, 1), (1.3, 2), (0.25, 3)])
def test_sine_in_noise_recovered_within_its_uncertainty(period_orbits, seed):
    rng = np.random.default_rng(seed)
    period = period_orbits * T_K
    t, x = series(1250, rng, period=period, trend=0.02, phase=seed)  # 20 orbits, S/N ~ 1
    res = peak_period(t, x)
    assert res.period is not None and res.significance > SIGNIFICANCE_THRESHOLD
    assert abs(res.period - period) < res.uncertainty
    # the quoted uncertainty is the Hann resolution, HWHM ~ 0.72 / T in frequency
    duration = len(t) * DT
    assert res.uncertainty == pytest.approx(0.72 * period**2 / duration, rel=0.25)


def test_parabolic_refinement_beats_the_grid():
    # noiseless sine: the refined period is far better than the padded grid spacing
    rng = np.random.default_rng(4)
    period = 0.6 * T_K
    t, x = series(600, rng, period=period, noise=0.0)
    res = peak_period(t, x, pad=1)
    grid_step = period**2 / (len(t) * DT)  # one unpadded bin, as a period
    assert abs(res.period - period) < 0.1 * grid_step


def test_white_noise_has_no_significant_peak():
    rng = np.random.default_rng(5)
    for _ in range(20):
        t, x = series(1250, rng)
        res = peak_period(t, x)
        assert res.period is None and res.uncertainty is None
        assert res.significance < SIGNIFICANCE_THRESHOLD


@pytest.mark.parametrize("n", [128, 1250])
def test_threshold_bounds_the_white_noise_99_percent_point(n):
    # measure X, the 99% point of max/median for white noise of this length, through
    # peak_period itself, and check the named threshold lies above it but is not absurd
    rng = np.random.default_rng(6)
    t = np.arange(n) * DT
    ratios = np.array([peak_period(t, rng.normal(size=n)).significance for _ in range(1000)])
    x99 = np.quantile(ratios, 0.99)
    assert 0.5 * SIGNIFICANCE_THRESHOLD < x99 < SIGNIFICANCE_THRESHOLD
    assert np.mean(ratios > SIGNIFICANCE_THRESHOLD) < 0.01
    # the vectorised simulator gives the same null distribution
    sim = white_noise_ratio(n, n_sims=1000, seed=7, dt=DT)
    assert np.quantile(sim, 0.9) == pytest.approx(np.quantile(ratios, 0.9), rel=0.1)


def test_power_spectrum_normalisation_and_detrending():
    rng = np.random.default_rng(8)
    n, s = 4096, 0.7
    t = np.arange(n) * DT
    means = []
    for _ in range(8):
        f, p = power_spectrum(t, 2.0 + 0.1 * t + s * rng.normal(size=n))
        means.append(np.mean(p[1:-1]))
    assert f[0] == 0 and f[-1] == pytest.approx(0.5 / DT)
    # white noise of variance s^2: one-sided density 2 s^2 dt (each mean scatters by ~2.7%)
    assert np.mean(means) == pytest.approx(2 * s * s * DT, rel=0.04)
    # a pure line leaves (numerically) nothing after linear detrending, not with the mean only
    _, p_lin = power_spectrum(t, 1.0 + 0.3 * t)
    _, p_const = power_spectrum(t, 1.0 + 0.3 * t, detrend="constant")
    assert p_lin.max() < 1e-20 * p_const.max()
    periods, p2 = power_spectrum(t, rng.normal(size=n), return_period=True)
    assert periods[0] == pytest.approx(n * DT) and len(p2) == len(periods)


def test_rejects_non_uniform_sampling():
    t = np.cumsum(np.r_[0.0, np.full(99, 0.1)])
    t[50:] += 0.05
    with pytest.raises(ValueError):
        peak_period(t, np.sin(t))
