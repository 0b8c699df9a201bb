"""Spectrum and peak period (Fig. 6) on synthetic series with known answers."""

import numpy as np
import pytest

from ringbox.analysis.spectrum import (
    MIN_POWER_FRACTION,
    SIGNIFICANCE_THRESHOLD,
    peak_period,
    power_spectrum,
    red_noise_significance,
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
    t, x = series(1250, rng, period=period, amp=1.0, trend=0.02, phase=seed)  # 20 orbits
    res = peak_period(t, x)
    assert res.period is not None and res.significance > SIGNIFICANCE_THRESHOLD
    # sine variance 1/2 against noise variance 1/4: the peak holds 2/3 of the variance
    assert res.power_fraction == pytest.approx(2 / 3, abs=0.04)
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


def ar1(n, r, rng, sims=1):
    e = rng.normal(size=(sims, n + 2000))
    x = np.empty_like(e)
    x[:, 0] = e[:, 0]
    for k in range(1, e.shape[1]):
        x[:, k] = r * x[:, k - 1] + e[:, k]
    return x[:, 2000:]


def test_white_and_red_noise_have_no_regular_oscillation():
    rng = np.random.default_rng(5)
    t = np.arange(1250) * DT
    for r in (0.0, 0.98):
        for x in 5.0 + 0.3 * ar1(1250, r, rng, sims=20):
            res = peak_period(t, x)
            assert res.period is None and res.uncertainty is None


def test_weak_real_oscillation_is_significant_but_not_regular():
    # a sine carrying 1/5 of the variance: detected (significant), but it does not
    # dominate the fluctuation, as the weak ~0.5 t_K oscillation of unstructured runs
    rng = np.random.default_rng(9)
    period = 0.5 * T_K
    t, x = series(1250, rng, period=period, amp=0.5 * np.sqrt(0.5), noise=0.5)
    res = peak_period(t, x)
    assert res.significance > SIGNIFICANCE_THRESHOLD
    assert res.power_fraction == pytest.approx(0.2, abs=0.04)
    assert res.power_fraction < MIN_POWER_FRACTION
    assert res.period is None
    assert res.candidate == pytest.approx(period, rel=0.02)


def test_a_red_spectrum_does_not_hide_a_dominant_oscillation():
    # the highest power of red noise lies at the band's low end; the oscillation is found
    # against the fitted background, not as the highest power
    rng = np.random.default_rng(10)
    period = 0.6 * T_K
    t = np.arange(1250) * DT
    x = 0.05 * ar1(1250, 0.98, rng)[0] + np.sin(2 * np.pi * t / period)
    res = peak_period(t, x)
    assert res.period == pytest.approx(period, rel=0.01)


@pytest.mark.parametrize("n, r", [(128, 0.0), (438, 0.98), (1250, 0.9)])
def test_threshold_bounds_the_red_noise_99_percent_point(n, r):
    # measure the 99% point of the significance of AR(1) noise through peak_period itself:
    # the named threshold lies above it, but not absurdly
    rng = np.random.default_rng(6)
    t = np.arange(n) * DT
    res = [peak_period(t, x) for x in ar1(n, r, rng, sims=400)]
    sig = np.array([p.significance for p in res])
    x99 = np.quantile(sig, 0.99)
    assert 0.5 * SIGNIFICANCE_THRESHOLD < x99 < SIGNIFICANCE_THRESHOLD
    assert np.mean([p.period is not None for p in res]) < 0.01
    # the vectorised simulator gives the same null distribution
    sim, _ = red_noise_significance(n, r, n_sims=400, seed=7, dt=DT)
    assert np.quantile(sim, 0.9) == pytest.approx(np.quantile(sig, 0.9), rel=0.1)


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
