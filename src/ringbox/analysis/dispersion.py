"""Equilibrium values of a timeseries: the mean after relaxation, its fluctuation and error.

The paper (Sec. 3.1) quotes each equilibrium value as the time average after the initial
relaxation with the fluctuation (standard deviation) of the series as its error bar. The
statistical uncertainty of the mean is smaller than that and comes from the integrated
autocorrelation time, since consecutive samples (0.016 t_K apart) are far from independent.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.units import T_ORBIT


@dataclass(frozen=True)
class Equilibrium:
    mean: float
    fluct: float  # standard deviation of the series after t_min (the paper's error bar)
    err: float  # statistical uncertainty of the mean, from the autocorrelation time
    t_min: float  # start of the average, in 1/Omega
    tau_int: float  # integrated autocorrelation time, in samples
    n: int  # samples averaged


def autocorrelation_time(x: np.ndarray) -> float:
    """Integrated autocorrelation time in samples, 1 + 2 sum rho(k), with Sokal's window
    (stop at the first lag k >= 5 tau_int(k)) so the noisy tail does not dominate."""
    x = np.asarray(x, dtype=float) - np.mean(x)
    n = len(x)
    if n < 4 or not np.any(x):
        return 1.0
    f = np.fft.rfft(x, 2 * n)
    acf = np.fft.irfft(f * np.conj(f))[:n]
    rho = acf / acf[0]
    tau = 1.0
    for k in range(1, n):
        tau += 2.0 * rho[k]
        if k >= 5.0 * tau:
            break
    return max(tau, 1.0)


#: Batch length of ``relaxation_time``, in orbits. MSER-5's five-sample batches (0.08 t_K at
#: the paper's cadence) leave the ~0.6 t_K oscillation of structured runs in the batch means,
#: and MSER then truncates inside the first trough (0.24 t_K measured on Fig. 4's tau 1.2 run,
#: before the dispersion has grown back). One-orbit batches average that oscillation (and the
#: epicyclic one) out, so MSER judges the trend: 3.0 t_K on that run, where the growth ends
#: (Fig. 4), and Table 1's equilibria move by at most 1% (measured on the runs of
#: docs/validation/table1.md: 0.4%, 0.8%, 0.04%, 1.0% for tau 0.1-0.4).
RELAX_BATCH_ORBITS = 1.0


def relaxation_time(t: np.ndarray, x: np.ndarray, batch_orbits: float = RELAX_BATCH_ORBITS,
                    max_fraction: float = 0.5) -> float:
    """Start of the equilibrium part of a series by MSER (White 1997) over batch means: the
    truncation d that minimises sum_{i>=d} (x_i - mean_d)^2 / (n - d)^2 over the batch means
    x_i, i.e. the squared standard error of the truncated mean, which grows when the relaxing
    start is kept (bias) and when too much is thrown away (variance). Batches span
    ``batch_orbits`` (at least 5 samples, and short enough to make 8 batches), d is at most
    ``max_fraction`` of the run. Returns that time (same units as t)."""
    t = np.asarray(t, dtype=float)
    x = np.asarray(x, dtype=float)
    if len(x) < 2:
        return float(t[0]) if len(t) else 0.0
    dt = (t[-1] - t[0]) / (len(t) - 1)
    batch = int(round(batch_orbits * T_ORBIT / dt)) if dt > 0 else 5
    batch = max(5, min(batch, len(x) // 8))
    m = len(x) // batch
    if m < 4:
        return float(t[0])
    xb = x[: m * batch].reshape(m, batch).mean(axis=1)
    # suffix sums give every truncation's mean and squared deviations in O(m)
    s1 = np.cumsum(xb[::-1])[::-1]
    s2 = np.cumsum((xb * xb)[::-1])[::-1]
    k = np.arange(m, 0, -1, dtype=float)
    mser = (s2 - s1 * s1 / k) / (k * k)
    d = int(np.argmin(mser[: max(1, int(max_fraction * m))]))
    return float(t[d * batch])


def equilibrium(t, x, t_min: float | None = None) -> Equilibrium:
    """Mean of x over t >= t_min (chosen by ``relaxation_time`` when None), its fluctuation
    (standard deviation) and its statistical error std sqrt(tau_int / n)."""
    t = np.asarray(t, dtype=float)
    x = np.asarray(x, dtype=float)
    if t_min is None:
        t_min = relaxation_time(t, x)
    sel = x[t >= t_min]
    if len(sel) == 0:
        raise ValueError(f"no samples after t_min = {t_min / T_ORBIT:.3g} orbits")
    tau_int = autocorrelation_time(sel)
    fluct = float(sel.std())
    return Equilibrium(mean=float(sel.mean()), fluct=fluct,
                       err=fluct * float(np.sqrt(tau_int / len(sel))), t_min=float(t_min),
                       tau_int=tau_int, n=len(sel))
