"""Power spectrum of a timeseries and the period of its strongest oscillation (Fig. 6, Fig. 7).

The paper measures the period of the regular oscillation of <vx^2>^(1/2)(t) (sampled every
0.016 t_K) by a Fourier transform: a strong peak near 0.6 t_K in the structured case
(tau = 1.2), none in the non-structured one (tau = 0.3). Here:

- ``power_spectrum`` is the one-sided periodogram of the series after removing its mean and
  linear trend, tapered by a window (Hann by default) and optionally zero-padded;
- ``peak_period`` finds the most significant peak between ``min_period`` and ``max_period``
  against a fitted AR(1) red-noise background, calls it a regular oscillation when it is
  significant, carries at least half of the series' variance and is a peak inside the band,
  not the edge of a rise that goes on beyond it (``EDGE_DROP``), refines its period by
  a parabola through the log power of the three bins around it (exact for a Gaussian-shaped
  peak, and the Hann main lobe is close to one), and quotes the peak's half width at half
  maximum as the uncertainty;
- ``red_noise_significance`` measures, by simulation, the null distributions of both tests
  for AR(1) noise of a given length and lag-1 correlation, which is what the thresholds are
  judged against.

Times and periods are in the units of ``t`` (1/Omega for ringbox series; divide by 2 pi for
orbits). Frequencies are in cycles per unit of ``t`` (not angular).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

#: Significance (peak power over the fitted AR(1) red-noise background) above which a peak is
#: not noise. Its 99% point for AR(1) noise searched over the default band, measured with
#: ``red_noise_significance`` (1000 series each, r = 0, 0.9, 0.98, 0.995), is 9.8-10.5 for
#: 64-438 samples, 10.8-12.1 for 1250 and 12.0-12.5 for 4000 (it does not depend on r: the
#: background is fitted), so 15 keeps the false-alarm rate below 1% up to ~10^4 samples.
SIGNIFICANCE_THRESHOLD = 15.0

#: Share of the series' variance a peak must carry to count as a regular oscillation.
MIN_POWER_FRACTION = 0.5

#: Half width, in natural 1/T bins, of the band a peak's power is summed over (the Hann main
#: lobe is +-2 bins; one more takes in a slowly drifting period).
PEAK_BINS = 3

#: Upper clip of the fitted lag-1 autocorrelation, so a series dominated by one slow
#: oscillation does not produce a degenerate (r -> 1) background.
MAX_LAG1 = 0.999

#: A candidate is a peak only if the significance falls below this share of its own value
#: between it and each end of the searched band: its half maximum lies inside the band on both
#: sides, so it has a period and a width there. Otherwise it is the edge of a rise that goes on
#: beyond the band (a short series' red excess over the AR(1) fit rising to its long-period end:
#: a 3-orbit run gave significance 21 and 87% of the variance at exactly T / 4), and is no
#: regular oscillation whatever its significance.
EDGE_DROP = 0.5

#: Default zero-padding factor of ``peak_period``: the periodogram is evaluated on a grid this
#: many times finer than the natural 1/T spacing, so the peak and its half width are sampled.
PAD = 8


class PeakPeriod(NamedTuple):
    period: float | None  # None unless the peak is a regular oscillation (every test passes)
    uncertainty: float | None  # half width at half maximum of the peak, as a period
    significance: float  # peak power / fitted red-noise background
    power_fraction: float  # share of the series' variance in the peak
    candidate: float  # period of the most significant peak, whatever the tests say
    # "long" or "short": the candidate is that end of the band (EDGE_DROP), not a peak in it
    edge: str | None = None
    band: tuple[float, float] | None = None  # (min_period, max_period) searched, units of t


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


def _band_limits(n: int, dt: float, min_period, max_period) -> tuple[float, float]:
    """(min_period, max_period) searched: the given ones, else [4 dt, n dt / 4]."""
    lo = 4.0 * dt if min_period is None else float(min_period)
    hi = n * dt / 4.0 if max_period is None else float(max_period)
    if not 0 < lo < hi:
        raise ValueError(f"need 0 < min_period < max_period, got {lo} and {hi}")
    return lo, hi


def _band(freq: np.ndarray, n: int, dt: float, min_period, max_period) -> np.ndarray:
    lo, hi = _band_limits(n, dt, min_period, max_period)
    band = (freq >= 1.0 / hi) & (freq <= 1.0 / lo) & (freq > 0)
    if band.sum() < 3:
        raise ValueError("the period band holds fewer than 3 frequencies; widen it or use a "
                         "longer series")
    return np.flatnonzero(band)


def _lag1(y: np.ndarray) -> np.ndarray:
    """Lag-1 autocorrelation along the last axis (series already detrended), clipped to
    [0, MAX_LAG1]: the AR(1) parameter of the red-noise background."""
    r = np.sum(y[..., 1:] * y[..., :-1], axis=-1) / np.sum(y * y, axis=-1)
    return np.clip(r, 0.0, MAX_LAG1)


def _detect(x: np.ndarray, dt: float, min_period, max_period, pad: int, window: str,
            with_edge: bool = False):
    """(freq, power, i, significance, power_fraction) along the last axis of x, and with
    ``with_edge`` the edge code after them.

    i is the padded bin of the most significant peak in the band: the highest ratio of the
    power to the fitted AR(1) background. Its significance is that ratio, and its power
    fraction the share of the series' (detrended, windowed) variance within +-PEAK_BINS
    natural bins of it. The edge code is 1 when the ratio does not fall below EDGE_DROP of
    the peak's between it and the band's long-period end (its lowest frequency), else -1 when
    it does not toward the short-period end, else 0 (a peak inside the band).
    """
    n = x.shape[-1]
    freq, power = _periodogram(x, dt, window, "linear", pad)
    idx = _band(freq, n, dt, min_period, max_period)
    s = np.arange(n) - 0.5 * (n - 1)
    y = x - x.mean(axis=-1, keepdims=True)
    y = y - np.sum(y * s, axis=-1, keepdims=True) / np.sum(s * s) * s
    r = _lag1(y)[..., None]
    shape = (1.0 - r * r) / (1.0 - 2.0 * r * np.cos(2.0 * np.pi * freq * dt) + r * r)
    # a periodogram ordinate is S(f) chi^2_2 / 2, whose median is S(f) ln 2: the median is not
    # pulled up by the peak itself the way a mean would be
    rel = power[..., idx] / shape[..., idx]
    scale = np.median(rel, axis=-1, keepdims=True) / math.log(2.0)
    ratio = rel / np.where(scale > 0, scale, np.inf)
    k = np.argmax(ratio, axis=-1)
    i = idx[k]
    significance = np.take_along_axis(ratio, k[..., None], axis=-1)[..., 0]
    half = PEAK_BINS * int(pad)
    lo = np.maximum(i - half, 1)
    hi = np.minimum(i + half + 1, power.shape[-1])
    csum = np.concatenate([np.zeros(power.shape[:-1] + (1,)), np.cumsum(power, axis=-1)],
                          axis=-1)
    total = csum[..., -1] - csum[..., 1]
    peak = (np.take_along_axis(csum, hi[..., None], axis=-1)[..., 0]
            - np.take_along_axis(csum, lo[..., None], axis=-1)[..., 0])
    fraction = np.where(total > 0, peak / np.where(total > 0, total, 1.0), 0.0)
    if not with_edge:
        return freq, power, i, significance, fraction
    # the band runs from low to high frequency: up to k is its long-period side
    j = np.arange(ratio.shape[-1])
    floor = EDGE_DROP * significance
    long_side = np.min(np.where(j <= k[..., None], ratio, np.inf), axis=-1) >= floor
    short_side = np.min(np.where(j >= k[..., None], ratio, np.inf), axis=-1) >= floor
    edge = np.where(long_side, 1, np.where(short_side, -1, 0))
    return freq, power, i, significance, fraction, edge


def red_noise_significance(n: int, r: float = 0.0, min_period: float | None = None,
                           max_period: float | None = None, *, n_sims: int = 2000,
                           seed: int = 0, pad: int = PAD, window: str = "hann",
                           dt: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Significances and power fractions that ``peak_period`` finds in ``n_sims`` series of
    AR(1) noise x_k = r x_(k-1) + e_k (r = 0: white noise) of ``n`` samples, step ``dt``,
    searched over the same band: the null distributions the two thresholds are judged
    against. Returns (significance, power_fraction) arrays."""
    if not 0.0 <= r < 1.0:
        raise ValueError("need 0 <= r < 1")
    rng = np.random.default_rng(seed)
    burn = int(math.ceil(10.0 / max(1e-12, -math.log(r)))) if r > 0 else 0
    batch = max(1, 2_000_000 // (pad * n))
    sig, frac = [], []
    for start in range(0, n_sims, batch):
        e = rng.normal(size=(min(batch, n_sims - start), n + burn))
        if r > 0:
            x = np.empty_like(e)
            x[:, 0] = e[:, 0] / math.sqrt(1.0 - r * r)
            for k in range(1, e.shape[1]):
                x[:, k] = r * x[:, k - 1] + e[:, k]
            e = x[:, burn:]
        _, _, _, s, f = _detect(e, dt, min_period, max_period, pad, window)
        sig.append(s)
        frac.append(f)
    return np.concatenate(sig), np.concatenate(frac)


def peak_period(t, x, min_period: float | None = None, max_period: float | None = None, *,
                threshold: float = SIGNIFICANCE_THRESHOLD,
                min_power_fraction: float = MIN_POWER_FRACTION, pad: int = PAD,
                window: str = "hann") -> PeakPeriod:
    """Period of the regular oscillation of x(t) between min_period and max_period (Fig. 6).

    The search band defaults to [4 dt, T / 4] (T the series' duration): a peak must be sampled
    by at least four points per cycle and repeat at least four times in the series.

    Detection. A dispersion that relaxes and fluctuates has a red spectrum, so the highest
    power is no test (it sits at the band's low-frequency end). The background is an AR(1)
    process fitted to the detrended series (its lag-1 autocorrelation r gives the shape
    (1 - r^2) / (1 - 2 r cos(2 pi f dt) + r^2), the median of power / shape its level, a
    periodogram ordinate being background x chi^2_2 / 2 with median ln 2), and the candidate
    is the bin of highest power / background: its ``significance``. Three conditions make it
    the period of a regular oscillation, as the paper's strong peak at tau = 1.2 is:
    - significance > ``threshold`` (not noise: <1% false alarms, see SIGNIFICANCE_THRESHOLD);
    - ``power_fraction`` >= ``min_power_fraction``: the peak (+-PEAK_BINS natural bins)
      carries at least half of the series' variance, i.e. the oscillation dominates the
      fluctuation. A pure sine of amplitude A in white noise of variance s^2 has the fraction
      (A^2 / 2) / (A^2 / 2 + s^2). A weak but real oscillation (the paper's "no peak" at
      tau = 0.3 still holds one of ~1.5% amplitude near 0.5 t_K) fails this one;
    - it is a peak inside the band: its significance falls below ``EDGE_DROP`` (half) of its
      value between it and each end of the band. A maximum at (or still rising toward) an end
      is the edge of power that goes on beyond the band, not a period: ``edge`` is then
      "long" or "short" (which end), and ``candidate`` that bin's period, unrefined. In the
      default band a sine in noise needs about 5 cycles in the series to pass (its Hann peak's
      half width is ~0.72 / T, and the band ends at 4 / T).

    The period is refined by a parabola through the log power of the peak bin of the
    zero-padded (``pad``) periodogram and its two neighbours (a Gaussian-shaped peak is a
    parabola in log power). Uncertainty: the peak's half width at half maximum, measured on
    both sides by linear interpolation of the power and averaged, converted to a period as
    P^2 HWHM_f. This is the spectral resolution (~0.72 / T in frequency for a Hann window and
    a pure sine, broader when the oscillation itself drifts or is damped, as Fig. 7d's wider
    peaks are), not a statistical standard error.

    Returns ``PeakPeriod(period, uncertainty, significance, power_fraction, candidate, edge,
    band)``; ``candidate`` is the refined period of the most significant peak whatever the
    tests say, period and uncertainty are it and its width when every test passes, else None;
    ``band`` is the (min_period, max_period) searched.
    """
    t = np.asarray(t, dtype=float)
    x = np.asarray(x, dtype=float)
    if x.shape != t.shape:
        raise ValueError("t and x must have the same shape")
    dt = _uniform_step(t)
    band = _band_limits(len(x), dt, min_period, max_period)
    freq, power, i, significance, fraction, edge_code = _detect(
        x, dt, min_period, max_period, pad, window, with_edge=True)
    i, significance, fraction = int(i), float(significance), float(fraction)
    edge = {1: "long", -1: "short"}.get(int(edge_code))
    peak = float(power[i])
    df = freq[1] - freq[0]
    f_peak = freq[i]
    # a parabola through a slope that rises out of the band would put the "peak" outside it
    if edge is None and 0 < i < len(power) - 1 and np.all(power[i - 1:i + 2] > 0):
        la, lb, lc = np.log(power[i - 1:i + 2])
        denom = la - 2.0 * lb + lc
        if denom < 0:
            f_peak = freq[i] + 0.5 * df * (la - lc) / denom
    candidate = 1.0 / f_peak
    if edge is not None or not (significance > threshold and fraction >= min_power_fraction):
        return PeakPeriod(None, None, significance, fraction, float(candidate), edge, band)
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
    return PeakPeriod(float(candidate), float(candidate**2 * hwhm_f), significance, fraction,
                      float(candidate), None, band)
