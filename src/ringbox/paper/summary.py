"""The numbers behind ``ringbox analyze``: one run file summarised in the paper's quantities.

``summarize(path)`` reads a run file and returns a flat dict of plain Python values (floats,
ints, strings, None), ready for ``json.dumps``. Everything is in Hill units (r_h, 1/Omega,
r_h Omega), except that times and periods are in orbits (t_K = 2 pi / Omega) and angles in
degrees. A quantity that does not apply to the run (no significant spectral peak, no wakes,
snapshots too sparse for the ellipse's revolution, ...) is None, never NaN or inf.

What is computed, and from what (the analysis library does the work; this module only chooses
the data and averages):

- Equilibrium (Tables 1-3): ``analysis.equilibrium`` of vx_rms, vy_rms, vz_rms from the
  timeseries after ``t_min`` (``analysis.relaxation_time`` of vx_rms unless given; a run too
  short for it to judge, whose t_min comes out as its first sample, gets a note and an
  ``AnalysisWarning``: ``short_relaxation``). ``Q``
  (Eq. 1), ``lambda_cr`` (Eq. 21) and ``lambda_un`` (Table 4) from the equilibrium vx_rms and
  Sigma = n m / (lx ly); ``v_es`` the surface escape velocity.
- Spectrum (Fig. 6): ``analysis.peak_period`` of vx_rms(t) after t_min, in its default band.
- Gaussianity (Figs. 8c, 9): ``analysis.ks_gaussian`` of the peculiar vx of the last snapshot.
- Bulk and local dispersions (Eq. 12, Fig. 11, Table 4) and the wakes (Figs. 13, 14, Table 4):
  per snapshot after t_min, ``analysis.bulk_local_dispersions`` (the 10 nearest particles,
  i among them: Eq. 12's reading, docs/validation/eq12.md)
  and ``analysis.wake_wavelength`` of ``analysis.autocorrelation_map`` (about one bin per r_h),
  averaged over those snapshots; more than ``MAX_SNAPSHOTS`` of them are thinned by an integer
  stride (``snapshot_stride``).
- Synthetic occultation (``paper.observe``, fewer rays and snapshots than ``ringbox
  observe``): the face-on optical depth, the asymmetry of tau_obs(phi) at B = 10 degrees and
  the gaps of a face-on map, over at most ``MAX_OCCULTATION_SNAPSHOTS`` snapshots after t_min.
- Revolution of the velocity ellipse (Fig. 8b): ``analysis.velocity_ellipse`` of every
  snapshot after t_min (the last ``MAX_ELLIPSE_SNAPSHOTS``, consecutive, never thinned) and
  ``analysis.ellipse_revolution_period`` of its angles, when the snapshots are at most
  t_K / ``ELLIPSE_SAMPLES_PER_PERIOD`` apart and there are at least that many, and the period
  found is itself at least that many spacings long (otherwise the axis's 180-degree ambiguity
  makes the turning rate unknowable); else None.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable
from pathlib import Path

import numpy as np

from .. import analysis
from ..core import units
from ..core.box import peculiar
from ..core.config import RingboxWarning
from ..core.runfile import Run, Snapshot, open_run

T_ORBIT = units.T_ORBIT

#: Share of the snapshots after t_min in which ``analysis.wake_wavelength`` must find a crest
#: for the run to have wakes (and a lambda_ob, the mean over those snapshots): a wake pattern
#: persists, noise and faint passing structure do not (measured with
#: validation/wake_contrast.py: 3% of the snapshots of Fig. 4's non-structured tau 0.3 run,
#: 90-100% of Table 1's tau 0.3 and 0.4 runs).
MIN_WAKE_PERSISTENCE = 0.5
K_NEAREST = analysis.neighbours.K_NEAREST  # the paper's 10 (Sec. 3.2), i counted (INCLUDE_SELF)
MAX_SNAPSHOTS = 40  # snapshot-based means use at most this many snapshots (an even stride)
MAX_OCCULTATION_SNAPSHOTS = 4  # the synthetic occultation's numbers use at most this many
OCCULTATION_ELEVATION = 10.0  # degrees: within Cassini UVIS's stellar occultations (Colwell 2006)
OCCULTATION_AZIMUTHS = tuple(float(a) for a in range(0, 360, 15))
OCCULTATION_RAYS = 100_000
MAX_ELLIPSE_SNAPSHOTS = 400  # the ellipse's revolution uses at most the last this many
ELLIPSE_SAMPLES_PER_PERIOD = 8  # snapshots per orbit (and per revolution) the ellipse needs

Progress = Callable[[int, int], None]


class AnalysisError(ValueError):
    """The run file cannot be analysed as asked (for example --t-min after its end)."""


class AnalysisWarning(RingboxWarning):
    """The analysis goes ahead on data too short for one of its choices (the CLI prints it as
    one line, ``ringbox: warning: ...``)."""


#: ``analysis.relaxation_time`` averages its series in batches of ``RELAX_BATCH_ORBITS`` (one
#: orbit, to average the ~0.6 t_K oscillation out) only when the series holds this many of
#: them; a shorter one gets batches of n // 8 samples, shorter than that oscillation, and fewer
#: than 4 batches (20 samples) no MSER at all, its first sample. There MSER cannot tell the
#: transient from the equilibrium, and often keeps both (the first 0.5 orbit of the N 21290,
#: tau 1.2 run: t_min 0, through the initial drop of vx_rms).
RELAX_MIN_BATCHES = 8


# key, unit, meaning (the paper's name or equation): the order of the table and of the JSON
QUANTITIES: tuple[tuple[str, str, str], ...] = (
    ("n", "", "number of particles"),
    ("tau", "", "optical depth sum pi r^2 / (Lx Ly) (Eq. 5: N pi r_p^2 / (Lx Ly))"),
    ("epsilon", "", "coefficient of restitution (Eq. 7)"),
    ("rh_ratio", "", "r_h / 2 r_p (Eq. 6)"),
    ("lx", "r_h", "radial box size Lx"),
    ("ly", "r_h", "azimuthal box size Ly"),
    ("t_end", "t_K", "end of the run"),
    ("t_min", "t_K", "start of the equilibrium average (MSER relaxation time unless given)"),
    ("vx_rms", "r_h Omega", "<vx^2>^1/2, time average after t_min (Tables 1-3)"),
    ("vx_rms_fluct", "r_h Omega", "its fluctuation (std of the series): the paper's error bar"),
    ("vx_rms_err", "r_h Omega", "statistical error of the mean (autocorrelation time)"),
    ("vy_rms", "r_h Omega", "<(vy + 1.5 x)^2>^1/2, time average after t_min"),
    ("vz_rms", "r_h Omega", "<vz^2>^1/2, time average after t_min"),
    ("vx_rms_m", "r_h Omega", "mass-weighted (sum m vx^2 / sum m)^1/2, after t_min"),
    ("vx_rms_m_err", "r_h Omega", "its statistical error (autocorrelation time)"),
    ("vy_rms_m", "r_h Omega", "mass-weighted <(vy + 1.5 x)^2>^1/2, after t_min"),
    ("vz_rms_m", "r_h Omega", "mass-weighted <vz^2>^1/2, after t_min"),
    ("z_rms", "r_h", "scale height <z^2>^1/2 about the mid-plane (snapshots after t_min)"),
    ("z_rms_m", "r_h", "mass-weighted scale height (sum m z^2 / sum m)^1/2"),
    ("collision_frequency", "1/t_K", "impacts per particle per unit time, after t_min"),
    ("collision_frequency_err", "1/t_K", "its statistical error (autocorrelation time)"),
    ("nu_trans", "r_h^2 Omega", "translational viscosity sum m u_x u_y / (1.5 Omega M), after "
     "t_min (core/transport.py)"),
    ("nu_trans_err", "r_h^2 Omega", "its statistical error (autocorrelation time)"),
    ("nu_coll", "r_h^2 Omega", "collisional viscosity: impacts' (r_i - r_j)_x J_y per time"),
    ("nu_coll_err", "r_h^2 Omega", "its statistical error (autocorrelation time)"),
    ("nu_grav", "r_h^2 Omega", "gravitational viscosity: pairs' (r_i - r_j)_x F_y"),
    ("nu_grav_err", "r_h^2 Omega", "its statistical error (autocorrelation time)"),
    ("nu_total", "r_h^2 Omega", "kinematic viscosity, the sum of the three parts"),
    ("nu_total_err", "r_h^2 Omega", "its statistical error (autocorrelation time)"),
    ("nu_scaled", "", "nu_total Omega^3 / (G^2 Sigma^2): Daisaka, Tanaka & Ida 2001's constant"),
    ("heating", "r_h^2 Omega^3", "viscous heating 1.5 Omega P_xy per unit mass, after t_min"),
    ("dissipation", "r_h^2 Omega^3", "kinetic energy lost in impacts per unit mass and time"),
    ("overlap_work", "r_h^2 Omega^3", "energy overlap removal adds per unit mass and time"),
    ("energy_balance", "", "(heating + overlap_work) / dissipation: 1 in a steady state"),
    ("energy_balance_err", "", "its statistical error (autocorrelation of the imbalance)"),
    ("sigma", "r_h Omega^2 / G", "surface density: the particles' mass over Lx Ly"),
    ("r_min", "r_h", "smallest particle radius"),
    ("r_max", "r_h", "largest particle radius (r_p; its pair defines r_h)"),
    ("Q", "", "Toomre Q = Omega vx_rms_m / (3.36 G Sigma) (Eq. 1)"),
    ("lambda_cr", "r_h", "critical wavelength 4 pi^2 G Sigma / Omega^2 (Eq. 21)"),
    ("lambda_un", "r_h", "most unstable wavelength 2 vx_rms_m^2 / (G Sigma) (Table 4)"),
    ("v_es", "r_h Omega", "surface escape velocity sqrt(2 G m / r_p) (Sec. 3.1; of r_max)"),
    ("spectrum_peak_period", "t_K", "period of the peak of vx_rms(t)'s spectrum (Fig. 6)"),
    ("spectrum_peak_err", "t_K", "half width at half maximum of that peak"),
    ("spectrum_significance", "", "strongest peak / fitted red-noise background (> 15: real)"),
    ("spectrum_power_fraction", "", "share of the variance in that peak (>= 0.5: regular)"),
    ("spectrum_candidate_period", "t_K", "period of that peak, regular or not"),
    ("ks_probability", "", "KS probability that vx / vx_rms is Gaussian (Figs. 8c, 9)"),
    ("ks_time", "t_K", "time of the snapshot tested (the last)"),
    ("bulk_vx_rms", "r_h Omega", "bulk vx dispersion, 10 nearest neighbours (Eq. 12, Fig. 11)"),
    ("local_vx_rms", "r_h Omega", "local (random) vx dispersion <v_l,x^2>^1/2 (Table 4)"),
    ("local_vx_rms_fluct", "r_h Omega", "its standard deviation over the snapshots"),
    ("local_vx_rms_err", "r_h Omega", "its error of the mean over the snapshots (autocorrelation)"),
    ("Q_local", "", "Toomre Q of the local dispersion (Sec. 3.4)"),
    ("lambda_un_local", "r_h", "2 <v_l,x^2> / (G Sigma) (Table 4)"),
    ("lambda_ob", "r_h", "radial wake spacing from the autocorrelation (Fig. 14, Table 4)"),
    ("lambda_ob_err", "r_h", "its error of the mean over the wake snapshots (autocorrelation)"),
    ("pitch_angle_deg", "deg", "angle of the wakes from the azimuthal direction (Fig. 13)"),
    ("n_wake_snapshots", "", "snapshots in which a wake crest was found"),
    ("tau_obs_face", "", "optical depth seen face-on, -ln T of rays through the snapshots "
     "(ringbox observe)"),
    ("tau_obs_face_err", "", "its error of the mean over the snapshots"),
    ("occultation_phi_min", "deg", "azimuth of least tau_obs at B = 10 deg, from the radial "
     "direction (trailing wakes: 90 + pitch)"),
    ("occultation_phi_min_err", "deg", "its error of the mean over the snapshots"),
    ("occultation_amplitude", "", "(max - min) / (max + min) of tau_obs over the azimuth at "
     "B = 10 deg"),
    ("occultation_amplitude_err", "", "its error of the mean over the snapshots"),
    ("tau_gap", "", "face-on optical depth of the gaps between wakes (Otsu split of a map)"),
    ("gap_fraction", "", "share of the area in those gaps"),
    ("ellipse_period", "t_K", "revolution period of the (vx, vy + 1.5 x) ellipse (Fig. 8b)"),
    ("ellipse_sense", "", "its sense of revolution (the paper's bar: clockwise)"),
    ("ellipse_axis_ratio", "", "mean major / minor axis of that ellipse (free epicycles: 2)"),
    ("n_snapshots_used", "", "snapshots after t_min in the bulk/local and wake means"),
    ("snapshot_stride", "", "every how many of the snapshots after t_min were used"),
)
# besides these, ``notes`` maps some of the keys that are None to why they are
KEYS = tuple(q[0] for q in QUANTITIES)


# Hill unit -> (SI unit, its size in SI from a units.PhysicalScale): ``in_si`` converts by it
SI_UNITS = {
    "r_h": ("m", lambda sc: sc.r_h),
    "r_h Omega": ("mm/s", lambda sc: 1e3 * sc.velocity_unit),
    "t_K": ("h", lambda sc: sc.orbit_s / 3600.0),
    "1/t_K": ("1/h", lambda sc: 3600.0 / sc.orbit_s),
    "r_h Omega^2 / G": ("kg/m^2", lambda sc: sc.surface_density_unit),
    "r_h^2 Omega": ("m^2/s", lambda sc: sc.r_h * sc.velocity_unit),
    "r_h^2 Omega^3": ("W/kg", lambda sc: sc.velocity_unit**2 * sc.omega),
}


def in_si(summary: dict, scale: dict) -> tuple[dict, dict[str, str]]:
    """A ``summarize`` dict in SI with the scale of the run (``RingConfig.scale``): its values
    converted and the unit of each key (``SI_UNITS``; dimensionless keys unchanged)."""
    sc = units.PhysicalScale.from_dict(scale)
    out, unit_of = dict(summary), {}
    for key, unit, _ in QUANTITIES:
        si, size = SI_UNITS.get(unit, (unit, None))
        unit_of[key] = si
        if size is not None and out.get(key) is not None:
            out[key] = _f(out[key] * size(sc))
    return out, unit_of


def _f(x) -> float | None:
    """A plain float, or None for None, NaN and infinities (JSON has none of them)."""
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


def _orbits(t) -> float | None:
    return None if t is None else _f(t / T_ORBIT)


def sigma_of(config: dict, particles: dict | None = None) -> float:
    """Surface density of the run: the sum of its particles' masses over lx ly (``particles``:
    ``Run.particles``, with a size distribution), or n m / (lx ly) for equal spheres."""
    if particles is not None:
        return float(np.sum(particles["mass"]) / (config["lx"] * config["ly"]))
    return float(units.surface_density(config["n"], config["lx"], config["ly"]))


def radii_of(run: Run) -> tuple[float, float]:
    """(r_min, r_max) of the run's particles, r_h (both r_p for equal spheres)."""
    if run.particles is not None:
        r = run.particles["radius"]
        return float(r.min()), float(r.max())
    r_p = float(units.particle_radius(run.config["rh_ratio"]))
    return r_p, r_p


def equilibrium_start(run: Run, t_min_orbits: float | None = None,
                      floor_orbits: float | None = None) -> float | None:
    """Start of the equilibrium average in 1/Omega: t_min_orbits, or the relaxation time of
    vx_rms (``analysis.relaxation_time``) but not before ``floor_orbits`` (unless the floor is
    after the last sample: a run too short for it is averaged from its relaxation); None when
    the run has no timeseries."""
    ts = run.timeseries
    t_last = max(float(ts.t[-1]) if ts.n_rows else -math.inf,
                 float(run.snapshot_times[-1]) if run.n_snapshots else -math.inf)
    if t_min_orbits is not None:
        if not math.isfinite(t_min_orbits):
            raise AnalysisError(f"--t-min must be a number of orbits, got {t_min_orbits!r}.")
        t_min = float(t_min_orbits) * T_ORBIT
        if t_min > t_last * (1 + 1e-12) + 1e-12:
            raise AnalysisError(f"--t-min {t_min_orbits:g} orbits is after the run's end "
                                f"(t = {t_last / T_ORBIT:.4g} orbits).")
        return t_min
    if ts.n_rows == 0:
        return None
    t_min = float(analysis.relaxation_time(ts.t, ts.vx_rms))
    if floor_orbits is not None and floor_orbits * T_ORBIT < float(ts.t[-1]):
        t_min = max(t_min, floor_orbits * T_ORBIT)
    return t_min


def short_relaxation(run: Run, t_min: float | None) -> str | None:
    """Why an automatic t_min (``equilibrium_start`` without t_min_orbits) cannot be trusted,
    or None: when it is the timeseries' first sample and the series is shorter than
    ``RELAX_MIN_BATCHES`` batches of ``analysis.dispersion.RELAX_BATCH_ORBITS``, so the
    equilibrium averages start at the run's start and include its transient. A longer run
    whose relaxation comes out at its first sample was judged on whole-orbit batches (one
    continued from a relaxed state: no transient to drop), and a t_min after the first sample
    was found; neither gets a reason."""
    ts = run.timeseries
    if t_min is None or ts.n_rows == 0 or t_min > ts.t[0]:
        return None
    span = float(ts.t[-1] - ts.t[0])
    batch_orbits = analysis.dispersion.RELAX_BATCH_ORBITS
    if ts.n_rows >= 2 and span > 0:
        # relaxation_time's own choice: batches of one orbit's samples, unless n // 8 is fewer
        full_batch = round(batch_orbits * T_ORBIT / (span / (ts.n_rows - 1)))
        if ts.n_rows >= RELAX_MIN_BATCHES * full_batch:
            return None
    return (f"the run is {span / T_ORBIT:.3g} orbits long, shorter than the "
            f"{RELAX_MIN_BATCHES} batches of {batch_orbits:g} orbit that the relaxation time "
            f"(MSER) needs, so the equilibrium averages start at its first sample, "
            f"t = {ts.t[0] / T_ORBIT:.3g} orbits, and include the initial transient; give "
            "t_min (--t-min) or run longer")


def snapshots_after(run: Run, t_min: float | None,
                    max_snapshots: int | None = MAX_SNAPSHOTS) -> tuple[np.ndarray, int]:
    """Indices of the snapshots at t >= t_min (all when None), thinned by an integer stride to
    at most ``max_snapshots``; returns (indices, stride)."""
    times = run.snapshot_times
    lo = -math.inf if t_min is None else t_min - 1e-9 * max(1.0, abs(t_min))
    idx = np.flatnonzero(times >= lo)
    stride = 1
    if max_snapshots is not None and len(idx) > max_snapshots:
        stride = math.ceil(len(idx) / max_snapshots)
        idx = idx[::stride]
    return idx, stride


def spectrum(run: Run, t_min: float | None):
    """Power spectrum and peak of vx_rms(t) after t_min (Fig. 6).

    Returns ``(period, power, peak)``: period in t_K and power from
    ``analysis.power_spectrum(..., return_period=True)``, zero-padded as ``peak_period`` pads
    it (so the curve's maximum is the peak found) and cut at the series' duration, and peak
    an ``analysis.PeakPeriod`` in 1/Omega. Raises AnalysisError when the series is too short
    or not uniformly sampled.
    """
    ts = run.timeseries
    if ts.n_rows == 0:
        raise AnalysisError("the run has no timeseries")
    sel = ts.t >= (ts.t[0] if t_min is None else t_min)
    t, x = ts.t[sel], ts.vx_rms[sel]
    try:
        period, power = analysis.power_spectrum(t, x, pad=analysis.spectrum.PAD,
                                                return_period=True)
        peak = analysis.peak_period(t, x)
    except ValueError as e:
        raise AnalysisError(f"no spectrum of vx_rms after t_min ({len(t)} samples): {e}") from e
    within = period <= t[-1] - t[0]  # zero padding interpolates; longer periods mean nothing
    return period[within] / T_ORBIT, power[within], peak


def snapshot_stats(snap: Snapshot, lx: float, ly: float, *, k: int = K_NEAREST) -> dict:
    """Bulk/local dispersions (None where the neighbours reach beyond half the box), the
    velocity ellipse, and the wake wavelength and pitch of one snapshot."""
    out = {"t": snap.t, "vx_rms": None, "vx_bulk_rms": None, "vx_local_rms": None}
    try:
        d = analysis.bulk_local_dispersions(snap.pos, snap.vel, lx, ly, snap.t, k)
        out.update({key: d[key] for key in ("vx_rms", "vx_bulk_rms", "vx_local_rms")})
    except ValueError:
        u = peculiar(snap.pos, snap.vel)
        out["vx_rms"] = float(np.sqrt(np.mean(u[:, 0] ** 2)))
    u = peculiar(snap.pos, snap.vel)
    ellipse = analysis.velocity_ellipse(u[:, 0], u[:, 1])
    out["ellipse_angle"], out["ellipse_axis_ratio"] = ellipse.angle, ellipse.axis_ratio
    z2 = snap.pos[:, 2] ** 2
    out["z_rms"] = float(np.sqrt(np.mean(z2)))
    out["z_rms_m"] = (out["z_rms"] if snap.mass is None
                      else float(np.sqrt(snap.mass @ z2 / np.sum(snap.mass))))
    out["lambda_ob"], out["pitch"] = None, None
    if len(snap.pos) >= 2:
        r_edges, s_edges, corr = analysis.autocorrelation_map(snap.pos, lx, ly, snap.t)
        out["lambda_ob"], out["pitch"] = analysis.wake_wavelength(r_edges, s_edges, corr)
    return out


def ellipse_indices(run: Run, t_min: float | None) -> np.ndarray:
    """The consecutive snapshots after t_min (at most the last ``MAX_ELLIPSE_SNAPSHOTS``) that
    the ellipse's revolution is measured on; empty when they are too few or too far apart."""
    idx, _ = snapshots_after(run, t_min, None)
    idx = idx[-MAX_ELLIPSE_SNAPSHOTS:]
    m = ELLIPSE_SAMPLES_PER_PERIOD
    times = run.snapshot_times[idx]
    if len(idx) < m or np.max(np.diff(times)) > T_ORBIT / m * (1 + 1e-6):
        return idx[:0]
    return idx


def ellipse_series(run: Run, indices):
    """(times, angles, axis ratios) of the velocity ellipse of the snapshots ``indices``."""
    idx = np.asarray(indices, dtype=int)
    times, angles, ratios = [], [], []
    for i in idx:
        s = run.snapshot(int(i))
        u = peculiar(s.pos, s.vel)
        e = analysis.velocity_ellipse(u[:, 0], u[:, 1])
        times.append(s.t)
        angles.append(e.angle)
        ratios.append(e.axis_ratio)
    return np.array(times), np.array(angles), np.array(ratios)


def ellipse_period(times, angles) -> float | None:
    """Signed revolution period (1/Omega; negative clockwise) of the ellipse's axis, or None
    when the snapshots are too few or too far apart to follow it (see the module docstring)."""
    times = np.asarray(times, dtype=float)
    m = ELLIPSE_SAMPLES_PER_PERIOD
    if len(times) < m:
        return None
    spacing = float(np.max(np.diff(times)))
    if spacing > T_ORBIT / m * (1 + 1e-6):
        return None
    period = analysis.ellipse_revolution_period(times, angles)
    if not math.isfinite(period) or abs(period) < m * spacing * (1 - 1e-6):
        return None
    return float(period)


def error_of_mean(values) -> float | None:
    """The error of the mean of a series of snapshot values: std sqrt(tau_int / n), tau_int the
    integrated autocorrelation time of the series in samples (so correlated snapshots count as
    fewer); None for fewer than two values."""
    x = np.asarray(values, dtype=float)
    if len(x) < 2:
        return None
    tau = analysis.dispersion.autocorrelation_time(x)
    return float(x.std() * math.sqrt(tau / len(x)))


def _mean(values) -> float | None:
    values = [v for v in values if v is not None]
    return float(np.mean(values)) if values else None


def _number(v) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


def ensemble_summary(summaries: dict[str, dict]) -> dict:
    """One row's summary from its seeds' runs' summaries ({run file stem: summary}): each number
    the mean over the seeds; each error of the mean (KEY_err beside KEY) the seeds' spread,
    std (ddof 1) / sqrt(k), which counts what differs between runs and one run's own error
    does not (at N 2460 and 5054 that error understates the spread 1.6-4x,
    docs/validation/table3_seeds.md); a number that some seed lacks is None, with a note.
    Everything else is the first seed's. "seeds" keeps the runs' summaries, "n_seeds" counts
    them. One seed: its summary as it is."""
    if len(summaries) == 1:
        return next(iter(summaries.values()))
    runs = list(summaries.values())
    k = len(runs)
    out = dict(runs[0])
    out["notes"] = dict(runs[0].get("notes") or {})
    for key in runs[0]:
        values = [s.get(key) for s in runs]
        if key == "notes" or not any(_number(v) for v in values):
            continue
        if not all(_number(v) for v in values):
            out[key] = None
            out["notes"].setdefault(key, f"not measured in every seed ({sum(map(_number, values))}"
                                         f" of {k})")
        elif any(v != values[0] for v in values):
            out[key] = float(np.mean(values))
    for key in out:
        base = key[: -len("_err")] if key.endswith("_err") else None
        if base in out and _number(out[base]):
            out[key] = float(np.std([s[base] for s in runs], ddof=1) / math.sqrt(k))
    out.update(n_seeds=k, seeds=dict(summaries))
    return out


# Each ``_..._block`` below measures one group of QUANTITIES and returns (values, notes): the
# keys it could fill, and why the ones it could not are None. ``summarize`` merges them in
# order, so the notes keep the order in which the blocks are met.
Block = tuple[dict, dict[str, str]]


def _merge(out: dict, block: Block) -> None:
    values, notes = block
    out.update(values)
    out["notes"].update(notes)


def _run_end(run: Run) -> float:
    """Time (1/Omega) of the run's last sample or snapshot, 0 for an empty run."""
    ts = run.timeseries
    return max(float(ts.t[-1]) if ts.n_rows else 0.0,
               float(run.snapshot_times[-1]) if run.n_snapshots else 0.0)


def _parameters_block(run: Run, sigma: float) -> Block:
    """The run's configuration, its end, and the quantities that follow from the configuration
    alone (v_es, lambda_cr)."""
    cfg = run.config
    tau = cfg["tau"]
    if run.particles is not None:  # the drawn radii's, not the distribution's expected value
        tau = np.pi * np.sum(run.particles["radius"] ** 2) / (cfg["lx"] * cfg["ly"])
    r_min, r_max = radii_of(run)
    return dict(n=int(cfg["n"]), tau=_f(tau), epsilon=_f(cfg["epsilon"]),
                rh_ratio=_f(cfg["rh_ratio"]), lx=float(cfg["lx"]), ly=float(cfg["ly"]),
                t_end=_orbits(_run_end(run)), v_es=_f(units.escape_velocity(cfg["rh_ratio"])),
                lambda_cr=_f(units.lambda_cr(sigma)), sigma=_f(sigma), r_min=_f(r_min),
                r_max=_f(r_max)), {}


def _has_samples_after(run: Run, t_min: float | None) -> bool:
    ts = run.timeseries
    return bool(ts.n_rows and t_min is not None and np.any(ts.t >= t_min))


def _equilibrium_block(run: Run, t_min: float, sigma: float) -> Block:
    """Time averages after t_min of the timeseries' dispersions (Tables 1-3), and Q and
    lambda_un of the mean vx_rms."""
    ts = run.timeseries
    eq = analysis.equilibrium(ts.t, ts.vx_rms, t_min)
    values = dict(vx_rms=_f(eq.mean), vx_rms_fluct=_f(eq.fluct), vx_rms_err=_f(eq.err))
    for axis in ("vy_rms", "vz_rms", "vy_rms_m", "vz_rms_m"):
        if axis in ts:
            values[axis] = _f(analysis.equilibrium(ts.t, ts[axis], t_min).mean)
    # the disk's stability weighs each particle by its mass; a file older than the
    # mass-weighted columns holds equal spheres, whose two dispersions are one
    eq_m = analysis.equilibrium(ts.t, ts.vx_rms_m, t_min) if "vx_rms_m" in ts else eq
    values.update(vx_rms_m=_f(eq_m.mean), vx_rms_m_err=_f(eq_m.err),
                  Q=_f(units.toomre_q(eq_m.mean, sigma)),
                  lambda_un=_f(units.lambda_un(eq_m.mean, sigma)))
    values.update(collision_frequency(run, t_min))
    return values, {}


def _viscosity_block(run: Run, t_min: float, sigma: float) -> Block:
    """Time averages after t_min of the viscosity and energy-budget columns (core/transport.py),
    each with its error of the mean; the energy balance's error is that of the mean imbalance
    heating + overlap_work - dissipation (so the three series' correlation is counted) over the
    mean dissipation."""
    ts = run.timeseries
    if "nu_total" not in ts:
        return {}, {"nu_total": "the run recorded no viscosity (record_viscosity = false, or "
                                "a file older than it)"}
    values: dict = {}
    for key in ("nu_trans", "nu_coll", "nu_grav", "nu_total"):
        eq = finite_equilibrium(ts.t, ts[key], t_min)
        if eq is not None:
            values[key], values[key + "_err"] = _f(eq.mean), _f(eq.err)
    if values.get("nu_total") is not None:
        values["nu_scaled"] = _f(values["nu_total"] * units.OMEGA**3 / (units.G * sigma) ** 2)
    for key in ("heating", "dissipation", "overlap_work"):
        eq = finite_equilibrium(ts.t, ts[key], t_min)
        if eq is not None:
            values[key] = _f(eq.mean)
    imbalance = finite_equilibrium(ts.t, ts.heating + ts.overlap_work - ts.dissipation, t_min)
    dissipation = values.get("dissipation")
    if imbalance is None or not dissipation:
        return values, {"energy_balance": "no impacts after t_min to dissipate energy"}
    values["energy_balance"] = _f(1.0 + imbalance.mean / dissipation)
    values["energy_balance_err"] = _f(imbalance.err / abs(dissipation))
    return values, {}


def finite_equilibrium(t, x, t_min: float):
    """``analysis.equilibrium`` of the finite rows of x after t_min (a rate over the interval
    before a row is NaN at the first row), None when fewer than two are left."""
    t, x = np.asarray(t, dtype=float), np.asarray(x, dtype=float)
    ok = np.isfinite(x) & (t >= t_min)
    if np.count_nonzero(ok) < 2:
        return None
    return analysis.equilibrium(t[ok], x[ok], t_min)


def collision_frequency(run: Run, t_min: float) -> dict:
    """Impacts per particle per orbit after t_min, and its error: the mean over the sample
    intervals of n_collisions / (n dt / t_K), its error from their autocorrelation time."""
    ts = run.timeseries
    sel = np.flatnonzero(ts.t >= t_min)
    sel = sel[sel > 0]  # a row counts the impacts since the row before it
    if len(sel) < 2:
        return {}
    dt = ts.t[sel] - ts.t[sel - 1]
    ok = dt > 0
    rate = ts.n_collisions[sel][ok] / (int(run.config["n"]) * dt[ok] / T_ORBIT)
    tau_int = analysis.dispersion.autocorrelation_time(rate)
    err = float(rate.std()) * math.sqrt(tau_int / len(rate))
    return {"collision_frequency": _f(rate.mean()), "collision_frequency_err": _f(err)}


def _height_block(stats: list[dict]) -> Block:
    """The scale height, number- and mass-weighted, averaged over the snapshots."""
    return {"z_rms": _mean(s["z_rms"] for s in stats),
            "z_rms_m": _mean(s["z_rms_m"] for s in stats)}, {}


def _spectrum_block(run: Run, t_min: float) -> Block:
    """The peak of vx_rms(t)'s spectrum after t_min (Fig. 6); its period only when the peak is
    a regular oscillation (significant, carrying enough of the variance, and inside the band
    searched rather than at its edge)."""
    try:
        _, _, peak = spectrum(run, t_min)
    except AnalysisError as e:
        return {}, {"spectrum_peak_period": str(e)}
    values = {"spectrum_significance": _f(peak.significance),
              "spectrum_power_fraction": _f(peak.power_fraction),
              "spectrum_candidate_period": _orbits(peak.candidate)}
    if peak.period is not None:
        values["spectrum_peak_period"] = _orbits(peak.period)
        values["spectrum_peak_err"] = _orbits(peak.uncertainty)
        return values, {}
    if peak.edge is not None:
        lo, hi = (b / units.T_ORBIT for b in peak.band)
        if peak.edge == "long":
            span = (run.timeseries.t[-1] - t_min) / units.T_ORBIT
            end = (f"the band ends at a quarter of the {span:.3g} orbits after t_min: a longer "
                   "run resolves longer periods")
        else:
            end = "the band ends at four samples per period"
        return values, {"spectrum_peak_period": (
            f"no regular oscillation: the strongest peak ({peak.significance:.3g} x the "
            f"red-noise background, {100 * peak.power_fraction:.0f}% of the variance) lies at "
            f"the {peak.edge}-period edge of the searched band ({lo:.3g}-{hi:.3g} t_K) and the "
            f"power still rises beyond it, so it is no peak; {end}")}
    return values, {"spectrum_peak_period": (
        f"no regular oscillation: the strongest peak, at "
        f"{peak.candidate / units.T_ORBIT:.3g} t_K, is {peak.significance:.3g} x the "
        f"red-noise background ({analysis.SIGNIFICANCE_THRESHOLD:g} needed) and "
        f"carries {100 * peak.power_fraction:.0f}% of the variance "
        f"({100 * analysis.MIN_POWER_FRACTION:.0f}% needed)")}


def _gaussianity_block(last: Snapshot) -> Block:
    """KS test of the last snapshot's peculiar vx (Figs. 8c, 9); nothing when vx is all zero
    or has a single value (a test of nothing)."""
    vx = peculiar(last.pos, last.vel)[:, 0]
    if len(vx) >= 2 and np.any(vx):
        return {"ks_probability": _f(analysis.ks_gaussian(vx)), "ks_time": _orbits(last.t)}, {}
    return {}, {}


def _sampled_snapshot_stats(run: Run, t_min: float | None, max_snapshots: int,
                            progress: Progress | None) -> tuple[list[dict], int]:
    """``snapshot_stats`` of the snapshots after t_min, thinned to at most ``max_snapshots``
    (``snapshots_after``); returns (stats, stride) and reports each one to ``progress``."""
    lx, ly = float(run.config["lx"]), float(run.config["ly"])
    idx, stride = snapshots_after(run, t_min, max_snapshots)
    stats = []
    for j, i in enumerate(idx):
        stats.append(snapshot_stats(run.snapshot(int(i)), lx, ly))
        if progress is not None:
            progress(j + 1, len(idx))
    return stats, stride


def _dispersion_block(stats: list[dict], sigma: float) -> Block:
    """Bulk and local vx dispersions averaged over the snapshots (Eq. 12, Fig. 11, Table 4), and
    Q and lambda_un of the local one."""
    values = {"bulk_vx_rms": _mean(s["vx_bulk_rms"] for s in stats)}
    local = [s["vx_local_rms"] for s in stats if s["vx_local_rms"] is not None]
    if not local:
        return values, {"local_vx_rms": f"the {K_NEAREST} nearest neighbours reach beyond half "
                                        "the box (too few particles)"}
    v_l = float(np.mean(local))
    values.update(local_vx_rms=v_l, local_vx_rms_fluct=_f(np.std(local)),
                  local_vx_rms_err=_f(error_of_mean(local)),
                  Q_local=_f(units.toomre_q(v_l, sigma)),
                  lambda_un_local=_f(units.lambda_un(v_l, sigma)))
    return values, {}


def _wake_block(stats: list[dict]) -> Block:
    """lambda_ob and the pitch angle averaged over the snapshots (Figs. 13, 14, Table 4), when a
    wake crest is found in at least ``MIN_WAKE_PERSISTENCE`` of them."""
    n_wake = sum(s["lambda_ob"] is not None for s in stats)
    values = {"n_wake_snapshots": n_wake}
    if stats and n_wake >= MIN_WAKE_PERSISTENCE * len(stats):
        values["lambda_ob"] = _mean(s["lambda_ob"] for s in stats)
        values["lambda_ob_err"] = _f(error_of_mean([s["lambda_ob"] for s in stats
                                                    if s["lambda_ob"] is not None]))
        values["pitch_angle_deg"] = _mean(s["pitch"] for s in stats)
        return values, {}
    if n_wake:
        why = (f"a wake crest was found in only {n_wake} of the {len(stats)} snapshots after "
               f"t_min ({100 * MIN_WAKE_PERSISTENCE:.0f}% needed): faint or passing structure, "
               "or the box holds barely two wavelengths radially")
    else:
        why = (f"no wake crest in the autocorrelation of any of the {len(stats)} snapshots "
               "after t_min (no wakes, or the box holds fewer than two wavelengths radially)")
    return values, {"lambda_ob": why}


def _occultation_block(run: Run, t_min: float | None) -> Block:
    """A few numbers of the synthetic occultation (``paper.observe.observe_run``)."""
    from .observe import observe_run

    obs = observe_run(run.path, elevations=(OCCULTATION_ELEVATION,),
                      azimuths=OCCULTATION_AZIMUTHS, n_rays=OCCULTATION_RAYS,
                      t_min_orbits=None if t_min is None else t_min / T_ORBIT,
                      max_snapshots=MAX_OCCULTATION_SNAPSHOTS, wake_pitch=False)
    asym = obs["asymmetry"][0]
    values = {"tau_obs_face": obs["tau_normal"], "tau_obs_face_err": obs["tau_normal_err"],
              "occultation_phi_min": asym.get("phi_min"),
              "occultation_phi_min_err": asym.get("phi_min_err"),
              "occultation_amplitude": asym.get("amplitude"),
              "occultation_amplitude_err": asym.get("amplitude_err"),
              "tau_gap": obs["map_tau_gap"], "gap_fraction": obs["map_gap_fraction"]}
    notes = {}
    if "note" in asym:
        notes["occultation_phi_min"] = asym["note"]
    return values, notes


def _ellipse_block(run: Run, t_min: float | None, stats: list[dict]) -> Block:
    """The velocity ellipse (Fig. 8b): its mean axis ratio over ``stats``, and the period and
    sense of its revolution over the consecutive snapshots of ``ellipse_indices``."""
    values = {"ellipse_axis_ratio": _mean(r for r in (s["ellipse_axis_ratio"] for s in stats)
                                          if math.isfinite(r))}
    ellipse_idx = ellipse_indices(run, t_min)
    times, angles, _ = ellipse_series(run, ellipse_idx)
    period = ellipse_period(times, angles)
    if period is None:
        return values, {"ellipse_period": _no_ellipse_period(run, t_min, ellipse_idx, times)}
    values["ellipse_period"] = _orbits(abs(period))
    values["ellipse_sense"] = "clockwise" if period < 0 else "counterclockwise"
    return values, {}


def _no_ellipse_period(run: Run, t_min: float | None, ellipse_idx, times) -> str:
    """Why ``ellipse_period`` found no period on the snapshots ``ellipse_idx`` (at ``times``)."""
    m = ELLIPSE_SAMPLES_PER_PERIOD
    if len(ellipse_idx) == 0:
        all_idx, _ = snapshots_after(run, t_min, None)
        gaps = np.diff(run.snapshot_times[all_idx])
        gap = f"{gaps.max() / T_ORBIT:.3g} t_K apart" if len(gaps) else "a single one"
        return (f"needs at least {m} snapshots after t_min at most 1/{m} t_K apart; there are "
                f"{len(all_idx)}, {gap}")
    return ("the major axis does not turn steadily enough to follow with snapshots "
            f"{np.diff(times).max() / T_ORBIT:.3g} t_K apart")


def summarize(path, t_min_orbits: float | None = None, *,
              t_min_floor_orbits: float | None = None, max_snapshots: int = MAX_SNAPSHOTS,
              progress: Progress | None = None) -> dict:
    """Summary of the run file at ``path`` in the paper's quantities (see ``QUANTITIES`` for the
    keys, units and meanings, and the module docstring for how each is measured).

    ``t_min_orbits`` fixes the start of the equilibrium averages (default: the relaxation time
    of vx_rms, not before ``t_min_floor_orbits`` when given; when the run is too short for it,
    ``short_relaxation``, ``notes["t_min"]`` says so and an ``AnalysisWarning`` is emitted).
    ``progress(done, total)`` is called as the snapshots are analysed.
    """
    run = open_run(Path(path))
    sigma = sigma_of(run.config, run.particles)
    out: dict = dict.fromkeys(KEYS)
    out["notes"] = {}
    _merge(out, _parameters_block(run, sigma))
    t_min = equilibrium_start(run, t_min_orbits, t_min_floor_orbits)
    out["t_min"] = _orbits(t_min)
    why = None if t_min_orbits is not None else short_relaxation(run, t_min)
    if why is not None:
        out["notes"]["t_min"] = why
        warnings.warn(why, AnalysisWarning, stacklevel=2)
    if _has_samples_after(run, t_min):
        _merge(out, _equilibrium_block(run, t_min, sigma))
        _merge(out, _viscosity_block(run, t_min, sigma))
        _merge(out, _spectrum_block(run, t_min))
    else:
        out["notes"]["vx_rms"] = "the run has no timeseries after t_min"
    if run.n_snapshots == 0:
        out["notes"]["ks_probability"] = "the run has no snapshots"
        return out
    _merge(out, _gaussianity_block(run.snapshot(-1)))
    stats, stride = _sampled_snapshot_stats(run, t_min, max_snapshots, progress)
    _merge(out, _dispersion_block(stats, sigma))
    _merge(out, _height_block(stats))
    _merge(out, _wake_block(stats))
    _merge(out, _occultation_block(run, t_min))
    out.update(n_snapshots_used=len(stats), snapshot_stride=stride)
    _merge(out, _ellipse_block(run, t_min, stats))
    return out
