"""The numbers behind ``ringbox observe``: a run's snapshots seen as Cassini's occultations see
the ring (analysis/occultation.py does the ray casting; this module chooses the snapshots and
the directions and averages).

For each snapshot after t_min (at most ``MAX_SNAPSHOTS``, an even stride): the transmission
T(B, phi) over a fan of elevations and azimuths, the face-on transmission, the gaps and wakes
of a face-on map of local optical depth, and the wakes' pitch angle from the autocorrelation
(the analysis of ``ringbox analyze``). Means are over the snapshots with their error of the
mean (``summary.error_of_mean``: the spread over the snapshots, correlated ones counting as
fewer). T is averaged over the snapshots before tau_obs = -sin B ln T is taken, as an
occultation averages the light over its footprint, and the asymmetry and the wake model are
read from that mean fan; their errors are the spread of the same quantities over the
snapshots. With a single snapshot T's error is the rays' sampling error and the derived
quantities have none (None).

Angles are in degrees, lengths in r_h; ``phi`` as in analysis/occultation.py (from the radial
direction toward the orbital motion; period 180 degrees in the mean).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

import numpy as np

from .. import analysis
from ..analysis import occultation as oc
from ..core.box import ShearingBox
from ..core.runfile import Run, Snapshot, open_run
from ..core.units import T_ORBIT, particle_radius
from . import summary

#: Elevations of the fan: 3.45 degrees is the VIMS occultation of Mira (Hedman et al. 2007);
#: 10 to 60 degrees span the UVIS stellar occultations of Colwell et al. (2006, 2007); 90 is the
#: face-on view.
DEFAULT_ELEVATIONS = (3.45, 10.0, 20.0, 30.0, 45.0, 60.0, 90.0)
#: Azimuths of the fan: the whole circle in steps of 10 (phi and phi + 180 see the ring and its
#: mirror image in the mid-plane: both, for the mean over the two).
DEFAULT_AZIMUTHS = tuple(float(a) for a in range(0, 360, 10))
MAX_SNAPSHOTS = 8
#: The face-on map's pixel in largest particle diameters. The map's gap tau grows with the
#: pixel (the gaps blend with the wakes' edges); at two diameters it equals the opaque-wake
#: model's tau_gap, which needs no pixel (docs/validation/occultation.md, the pixel study).
PIXEL_DIAMETERS = 2.0

Progress = Callable[[int, int], None]


def snapshot_radius(run: Run, snap: Snapshot):
    """The snapshot's radii: its own with a size distribution, else the run's r_p."""
    if snap.radius is not None:
        return snap.radius
    return float(particle_radius(run.config["rh_ratio"]))


def _circular_err_180(angles, mean: float) -> float | None:
    """Error of the mean of angles with period 180 degrees, from their offsets to ``mean``."""
    offsets = (np.asarray(angles, dtype=float) - mean + 90.0) % 180.0 - 90.0
    return summary.error_of_mean(offsets)


def _mean_err(values, sampling_err: float | None = None) -> tuple[float | None, float | None]:
    values = [v for v in values if v is not None and math.isfinite(v)]
    if not values:
        return None, None
    err = summary.error_of_mean(values)
    return float(np.mean(values)), (sampling_err if err is None else err)


def observe_snapshot(pos, radius, box: ShearingBox, t: float, *, elevations, azimuths,
                     n_rays: int, pixel: float, seed=0) -> dict:
    """One snapshot's T fan, face-on T, gaps and wakes, and per-elevation asymmetry."""
    T = oc.transmission_map(pos, radius, box, t, elevations, azimuths, n_rays=n_rays,
                            seed=seed)
    if 90.0 in elevations:  # the fan's face-on row: the same feet, the same cast
        T_face = float(T[list(elevations).index(90.0), 0])
    else:
        T_face, _ = oc.transmission(pos, radius, box, t, 90.0, 0.0, n_rays=n_rays, seed=seed)
    tau_map = oc.normal_optical_depth_map(pos, radius, box, t, pixel=pixel, seed=seed)
    try:
        gw = oc.gaps_and_wakes(tau_map)
    except ValueError:
        gw = None
    asym = [oc.asymmetry(azimuths, row, b) if b < 90.0 and row.max() > 0 else None
            for b, row in zip(elevations, T, strict=True)]
    return {"t": t, "T": T, "T_face": T_face, "gaps_wakes": gw, "asymmetry": asym}


def _wake_pitch(snap: Snapshot, lx: float, ly: float) -> float | None:
    r_edges, s_edges, corr = analysis.autocorrelation_map(snap.pos, lx, ly, snap.t)
    _, pitch = analysis.wake_wavelength(r_edges, s_edges, corr)
    return pitch


def observe_run(path, *, elevations=DEFAULT_ELEVATIONS, azimuths=DEFAULT_AZIMUTHS,
                n_rays: int = oc.DEFAULT_RAYS, t_min_orbits: float | None = None,
                max_snapshots: int = MAX_SNAPSHOTS, pixel: float | None = None,
                wake_pitch: bool = True, progress: Progress | None = None) -> dict:
    """The synthetic observations of the run file at ``path`` (see the module docstring); a
    dict of plain values, ready for ``json.dumps``."""
    run = open_run(Path(path))
    elevations = [float(b) for b in elevations]
    azimuths = [float(a) for a in azimuths]
    if not elevations or len(azimuths) < 3:
        raise summary.AnalysisError("observe needs at least one elevation and three azimuths")
    if n_rays < 1:
        raise summary.AnalysisError(f"observe needs at least one ray, not {n_rays}")
    for b in elevations:
        if not (0.0 < b <= 90.0):
            raise summary.AnalysisError(f"an elevation must be in (0, 90] degrees, not {b:g}")
    if run.n_snapshots == 0:
        raise summary.AnalysisError(f"'{path}' has no snapshots to observe")
    lx, ly = float(run.config["lx"]), float(run.config["ly"])
    box = ShearingBox(lx, ly)
    t_min = summary.equilibrium_start(run, t_min_orbits)
    idx, stride = summary.snapshots_after(run, t_min, max_snapshots)
    if len(idx) == 0:
        idx, stride = np.array([run.n_snapshots - 1]), 1
    _, r_max = summary.radii_of(run)
    pixel = PIXEL_DIAMETERS * 2 * r_max if pixel is None else float(pixel)
    per, pitches = [], []
    for j, i in enumerate(idx):
        snap = run.snapshot(int(i))
        radius = snapshot_radius(run, snap)
        per.append(observe_snapshot(snap.pos, radius, box, snap.t, elevations=elevations,
                                    azimuths=azimuths, n_rays=n_rays, pixel=pixel, seed=j))
        if wake_pitch:
            pitches.append(_wake_pitch(snap, lx, ly))
        if progress is not None:
            progress(j + 1, len(idx))
    return _aggregate(run, per, pitches, elevations, azimuths, n_rays, t_min, stride, pixel)


def _aggregate(run, per, pitches, elevations, azimuths, n_rays, t_min, stride, pixel) -> dict:
    f = summary._f
    B = np.asarray(elevations)[:, None]
    Ts = np.array([p["T"] for p in per])  # (snapshots, elevations, azimuths)
    T = Ts.mean(axis=0)
    sampling = np.sqrt(T * (1 - T) / n_rays)
    if len(per) > 1:
        T_err = np.array([[summary.error_of_mean(Ts[:, a, b]) for b in range(T.shape[1])]
                          for a in range(T.shape[0])], dtype=float)
        T_err = np.maximum(T_err, sampling)
    else:
        T_err = sampling
    tau = oc.optical_depth(T, B)
    with np.errstate(divide="ignore", invalid="ignore"):
        tau_err = np.sin(np.radians(B)) * T_err / T
    face = [p["T_face"] for p in per]
    T_face, T_face_err = _mean_err(face, math.sqrt(face[0] * (1 - face[0]) / n_rays))
    out = {
        "run": str(run.path), "n": int(run.config["n"]),
        "t_min": None if t_min is None else f(t_min / T_ORBIT),
        "snapshot_times": [f(p["t"] / T_ORBIT) for p in per], "snapshot_stride": stride,
        "elevations": elevations, "azimuths": azimuths, "n_rays": int(n_rays),
        "tau_dynamic": f(_dynamic_tau(run)),
        "tau_normal": f(-math.log(T_face)) if T_face > 0 else None,
        "tau_normal_err": f(T_face_err / T_face) if T_face > 0 and T_face_err else None,
        "fan": {"T": _rows(T), "T_err": _rows(T_err), "tau_obs": _rows(tau),
                "tau_obs_err": _rows(tau_err), "covered_fraction": _rows(1 - T)},
        "asymmetry": [_asymmetry_row(b, azimuths, T[k], [p["asymmetry"][k] for p in per])
                      for k, b in enumerate(elevations)],
        "pixel": f(pixel),
    }
    out.update(_gaps_wakes(per))
    pitch_values = [p for p in pitches if p is not None]
    out["pitch_angle_deg"], out["pitch_angle_err"] = _mean_err(pitch_values)
    out["phi_wake_from_pitch"] = (None if out["pitch_angle_deg"] is None
                                  else f(90.0 + out["pitch_angle_deg"]))
    out["phi_wake_from_pitch_err"] = out["pitch_angle_err"]
    out["wake_model"] = _wake_model(elevations, azimuths, Ts, T)
    return out


def _dynamic_tau(run: Run) -> float:
    area = float(run.config["lx"]) * float(run.config["ly"])
    if run.particles is not None:
        return float(np.sum(math.pi * run.particles["radius"] ** 2) / area)
    return int(run.config["n"]) * math.pi * particle_radius(run.config["rh_ratio"]) ** 2 / area


def _rows(a) -> list[list[float | None]]:
    return [[summary._f(x) for x in row] for row in np.asarray(a, dtype=float)]


def _asymmetry_row(elevation: float, azimuths, T_mean, rows: list[dict | None]) -> dict:
    """The asymmetry of the mean fan's row at ``elevation``, each quantity with the error of
    the mean of the snapshots' own (None where a snapshot has none: opaque at some azimuth)."""
    out = {"elevation": elevation}
    if elevation >= 90.0:
        return out | {"note": "face-on: the azimuth does not matter"}
    if not np.max(T_mean) > 0:
        return out | {"note": "no ray gets through at any azimuth"}
    out.update(oc.asymmetry(azimuths, T_mean, elevation))
    if any(r is None for r in rows):
        rows = []
    phis = [r["phi_min"] for r in rows]
    out["phi_min_err"] = _circular_err_180(phis, out["phi_min"]) if rows else None
    for key in ("amplitude", "m2", "m2_cos", "m2_sin", "tau_min", "tau_max", "tau_mean"):
        values = [r[key] for r in rows]
        out[f"{key}_err"] = (summary.error_of_mean(values)
                             if values and None not in values else None)
    # |<m2>| over its noise: about Rayleigh-distributed without wakes (above 3 by chance 1%)
    noise = (None if out["m2_cos_err"] is None or out["m2_sin_err"] is None
             else math.sqrt(0.5 * (out["m2_cos_err"] ** 2 + out["m2_sin_err"] ** 2)))
    out["m2_significance"] = (summary._f(math.hypot(out["m2_cos"], out["m2_sin"]) / noise)
                              if noise else None)
    return out


def _gaps_wakes(per) -> dict:
    rows = [p["gaps_wakes"] for p in per if p["gaps_wakes"] is not None]
    out = {}
    for key in ("tau_gap", "tau_wake", "gap_fraction"):
        out[f"map_{key}"], out[f"map_{key}_err"] = _mean_err([r[key] for r in rows])
    return out


def _wake_model(elevations, azimuths, Ts, T) -> dict | None:
    """The opaque-wake model fitted to the mean fan, with the spread of the fits to each
    snapshot's fan as the errors; None without low elevations to constrain it."""
    if len(elevations) < 3 or len(azimuths) < 3:
        return None
    fit = oc.fit_wake_model(elevations, azimuths, T)
    if len(Ts) > 1:
        each = [oc.fit_wake_model(elevations, azimuths, Tk) for Tk in Ts]
        for key in ("gap_fraction", "h_over_lambda", "tau_gap"):
            fit[f"{key}_err"] = summary.error_of_mean([e[key] for e in each])
        fit["phi_wake_err"] = _circular_err_180([e["phi_wake"] for e in each], fit["phi_wake"])
    return {k: summary._f(v) for k, v in fit.items()}
