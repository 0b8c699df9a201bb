"""Power spectrum of a timeseries and the period of its strongest oscillation (Fig. 6, Fig. 7).

The paper measures the period of the regular oscillation of <vx^2>^(1/2)(t) (sampled every
0.016 t_K) by a Fourier transform: a strong peak near 0.6 t_K in the structured case
(tau = 1.2), none in the non-structured one (tau = 0.3). Here:

- ``power_spectrum`` is the one-sided periodogram of the series after removing its mean and
  linear trend, tapered by a window (Hann by default) and optionally zero-padded;
- ``peak_period`` takes the highest peak between ``min_period`` and ``max_period``, refines it by
  a parabola through the log power of the three bins around it (exact for a Gaussian-shaped
  peak, and the Hann main lobe is close to one), quotes the peak's half width at half maximum
  as the uncertainty, and judges significance by the ratio of the peak power to the median
  power of the searched band;
- ``white_noise_ratio`` measures, by simulation, the distribution of that ratio for white noise
  of a given length, which is what the significance threshold is judged against.

Times and periods are in the units of ``t`` (1/Omega for ringbox series; divide by 2 pi for
orbits). Frequencies are in cycles per unit of ``t`` (not angular).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

#: Peak-to-median power ratio above which ``peak_period`` calls a peak significant. Gaussian
#: white noise searched over the default band exceeds it rarely: its 99% point, measured with
#: ``white_noise_ratio`` (1000-6000 series each), is 14.6, 14.3, 14.6, 15.8, 17.8 and 18.1 for
#: 64, 128, 300, 1250, 4000 and 10^4 samples (it grows only slowly with the length, and short
#: series have a noisy median), so 20 keeps the false-alarm rate below 1% for series up to
#: ~10^4 samples (160 orbits at the paper's 0.016 t_K cadence; 0.3% measured there) and near
#: 0.1% for 300-1250 samples. ``tests/test_analysis_spectrum.py`` re-measures this.
SIGNIFICANCE_THRESHOLD = 20.0

#: Default zero-padding factor of ``peak_period``: the periodogram is evaluated on a grid this
#: many times finer than the natural 1/T spacing, so the peak and its half width are sampled.
PAD = 8


class PeakPeriod(NamedTuple):
    period: float | None  # None when the peak is not significant
    uncertainty: float | None  # half width at half maximum of the peak, as a period
    significance: float  # peak power / median power in the searched band


def _uniform_step(t: np.ndarray) -> float:
    if t.ndim != 1 or len(t) < 8:
        raise ValueError("need a 1-D time array of at least 8 samples")
    dt = np.diff(t)
    step = float(np.mean(dt))
    if step <= 0 or np.max(np.abs(dt - step)) > 1e-6 * step + 1e-12 * abs(t[-1]):
        raise ValueError("the series must be uniformly sampled in time")
    return step


def _periodogram(x: np.ndarray, dt: float, window: str, detrend: str, pad: int):
    """Periodogram along the last axis of x (any leading shape): (freq, power)."""
    n = x.shape[-1]
    if detrend == "linear":
        s = np.arange(n) - 0.5 * (n - 1)
        y = x - x.mean(axis=-1, keepdims=True)
        y = y - np.sum(y * s, axis=-1, keepdims=True) / np.sum(s * s) * s
    elif detrend == "constant":
        y = x - x.mean(axis=-1, keepdims=True)
    else:
        raise ValueError(f"detrend must be 'linear' or 'constant', not {detrend!r}")
    if window == "hann":
        w = 0.5 - 0.5 * np.cos(2.0 * np.pi * np.arange(n) / n)  # periodic Hann
    elif window == "boxcar":
        w = np.ones(n)
    else:
        raise ValueError(f"window must be 'hann' or 'boxcar', not {window!r}")
    nfft = int(pad) * n
    spec = np.fft.rfft(y * w, nfft, axis=-1)
    power = 2.0 * dt * (spec.real**2 + spec.imag**2) / np.sum(w * w)
    power[..., 0] /= 2.0
    if nfft % 2 == 0:
        power[..., -1] /= 2.0
    return np.fft.rfftfreq(nfft, dt), power


def power_spectrum(t, x, *, window: str = "hann", detrend: str = "linear", pad: int = 1,
                   return_period: bool = False):
    """One-sided power spectrum (periodogram) of a uniformly sampled series (Fig. 6).

    The mean (``detrend="constant"``) or the mean and a least-squares linear trend
    (``detrend="linear"``, the default: a slowly relaxing <vx^2>^(1/2) otherwise leaks power into
    the low frequencies) is removed, the series is multiplied by the window (``"hann"`` or
    ``"boxcar"``), zero-padded to ``pad`` times its length, and Fourier transformed. Returns
    ``(frequency, power)`` with frequency in cycles per unit of t, from 0 to the Nyquist
    frequency, and power a one-sided power spectral density (x^2 times t; the window's power is
    divided out, so white noise of variance s^2 has mean density 2 s^2 dt). With
    ``return_period=True`` the zero frequency is dropped and ``(period, power)`` is returned.
    """
    t = np.asarray(t, dtype=float)
    x = np.asarray(x, dtype=float)
    if x.shape != t.shape:
        raise ValueError("t and x must have the same shape")
    freq, power = _periodogram(x, _uniform_step(t), window, detrend, pad)
    if return_period:
        return 1.0 / freq[1:], power[1:]
    return freq, power


def _band(freq: np.ndarray, n: int, dt: float, min_period, max_period) -> np.ndarray:
    lo = 4.0 * dt if min_period is None else float(min_period)
    hi = n * dt / 4.0 if max_period is None else float(max_period)
    if not 0 < lo < hi:
        raise ValueError(f"need 0 < min_period < max_period, got {lo} and {hi}")
    band = (freq >= 1.0 / hi) & (freq <= 1.0 / lo) & (freq > 0)
    if band.sum() < 3:
        raise ValueError("the period band holds fewer than 3 frequencies; widen it or use a "
                         "longer series")
    return np.flatnonzero(band)


def white_noise_ratio(n: int, min_period: float | None = None, max_period: float | None = None,
                      *, n_sims: int = 2000, seed: int = 0, pad: int = PAD,
                      window: str = "hann", dt: float = 1.0) -> np.ndarray:
    """Peak-to-median power ratios (the significance of ``peak_period``) of ``n_sims`` Gaussian
    white-noise series of ``n`` samples, step ``dt``, searched over the same band: the null
    distribution a peak's significance is judged against. ``np.quantile(ratios, 0.99)`` is the
    threshold with a 1% false-alarm rate for that length."""
    freq = np.fft.rfftfreq(int(pad) * n, dt)
    idx = _band(freq, n, dt, min_period, max_period)
    rng = np.random.default_rng(seed)
    batch = max(1, 2_000_000 // (pad * n))
    out = []
    for start in range(0, n_sims, batch):
        x = rng.normal(size=(min(batch, n_sims - start), n))
        _, power = _periodogram(x, dt, window, "linear", pad)
        p = power[:, idx]
        out.append(p.max(axis=1) / np.median(p, axis=1))
    return np.concatenate(out)


def peak_period(t, x, min_period: float | None = None, max_period: float | None = None, *,
                threshold: float = SIGNIFICANCE_THRESHOLD, pad: int = PAD,
                window: str = "hann") -> PeakPeriod:
    """Period of the highest spectral peak of x(t) between min_period and max_period (Fig. 6).

    The search band defaults to [4 dt, T / 4] (T the series' duration): a peak must be sampled
    by at least four points per cycle and repeat at least four times in the series. The peak
    bin of the zero-padded (``pad``) periodogram is refined by a parabola through the log power
    of it and its two neighbours (a Gaussian-shaped peak is a parabola in log power).

    Uncertainty: the peak's half width at half maximum, measured on both sides by linear
    interpolation of the power and averaged, converted to a period as P^2 HWHM_f. This is the
    spectral resolution (~0.72 / T in frequency for a Hann window and a pure sine, broader when
    the oscillation itself drifts or is damped, as Fig. 7d's wider peaks are), not a
    statistical standard error: the centre of a clear peak is known much better than its width.

    Significance: peak power / median power over the searched band. The peak is significant
    when this exceeds ``threshold`` (``SIGNIFICANCE_THRESHOLD`` = 20: white noise of up to ~10^4
    samples stays below it with more than 99% probability; see that constant, and
    ``white_noise_ratio`` to measure the null distribution for another length or band).
    Red noise, as a relaxing dispersion has, raises the low-frequency power; narrow the band
    (or start the series later) before trusting a peak near ``max_period``.

    Returns ``PeakPeriod(period, uncertainty, significance)``; period and
    uncertainty are None when the peak is not significant.
    """
    t = np.asarray(t, dtype=float)
    x = np.asarray(x, dtype=float)
    if x.shape != t.shape:
        raise ValueError("t and x must have the same shape")
    dt = _uniform_step(t)
    freq, power = _periodogram(x, dt, window, "linear", pad)
    idx = _band(freq, len(t), dt, min_period, max_period)
    median = float(np.median(power[idx]))
    i = int(idx[np.argmax(power[idx])])
    peak = float(power[i])
    significance = peak / median if median > 0 else math.inf
    if not significance > threshold:
        return PeakPeriod(None, None, float(significance))
    # parabolic refinement of the log power around the peak bin
    df = freq[1] - freq[0]
    f_peak = freq[i]
    if 0 < i < len(power) - 1 and np.all(power[i - 1:i + 2] > 0):
        la, lb, lc = np.log(power[i - 1:i + 2])
        denom = la - 2.0 * lb + lc
        if denom < 0:
            f_peak = freq[i] + 0.5 * df * (la - lc) / denom
    # half width at half maximum on each side, by linear interpolation of the power
    half = 0.5 * peak
    widths = []
    j = i
    while j > 0 and power[j] > half:
        j -= 1
    if power[j] <= half:
        widths.append(f_peak - (freq[j] + df * (half - power[j]) / (power[j + 1] - power[j])))
    j = i
    while j < len(power) - 1 and power[j] > half:
        j += 1
    if power[j] <= half:
        widths.append(freq[j] - df * (half - power[j]) / (power[j - 1] - power[j]) - f_peak)
    hwhm_f = float(np.mean(widths)) if widths else df
    period = 1.0 / f_peak
    return PeakPeriod(float(period), float(period**2 * hwhm_f), float(significance))
