"""Epicyclic orbital elements and continuous radial tracks (Eq. 11, Figs. 8d, 8e).

Without gravity, Hill's equations (Eq. 2, Omega = 1) are ax = 2 vy + 3 x, ay = -2 vx. The
second integrates to vy + 2 x = const =: b / 2, and then ax = 2 (b/2 - 2 x) + 3 x = b - x, a
harmonic oscillator about b. In the paper's form (Eq. 11, Nakazawa & Ida 1988, with a0 = 1:
lengths here are in r_h, so ``e`` and ``b`` are the paper's a0 e_i and a0 b_i in r_h)

    x   = b - e cos(t - varpi),          vx  = e sin(t - varpi),
    vy  = -1.5 b + 2 e cos(t - varpi),   u_y = vy + 1.5 x = (e / 2) cos(t - varpi),
    y   = y_c - 1.5 b t + 2 e sin(t - varpi).

Check: ax = e cos(t - varpi) and 2 vy + 3 x = -3 b + 4 e cos + 3 b - 3 e cos = e cos; ay =
-2 e sin(t - varpi) = -2 vx. So x = b - e is the perihelion (closest to the planet: x points
outward) and it is passed when t = varpi (mod 2 pi): varpi, the paper's delta_i, is the
longitude (orbital phase Omega t) of perihelion. Inverting,

    b = 4 x + 2 vy = x + 2 u_y,   e cos(t - varpi) = 2 u_y = b - x,   e sin(t - varpi) = vx,

so e = sqrt(vx^2 + 4 u_y^2) and varpi = t - atan2(vx, 2 u_y) (mod 2 pi). Across the radial
boundary (x -> x - lx, vy -> vy + 1.5 lx) e and varpi are unchanged and b -> b - lx.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..core.units import SHEAR, T_ORBIT


class OrbitalElements(NamedTuple):
    e: np.ndarray  # epicycle amplitude (a0 e_i of Eq. 11), in r_h
    varpi: np.ndarray  # longitude of perihelion (delta_i of Eq. 11), radians in [0, 2 pi)
    b: np.ndarray  # guiding centre (a0 b_i of Eq. 11), in r_h


def orbital_elements(pos, vel, t, *, peculiar: bool = False) -> OrbitalElements:
    """Epicyclic elements (e, varpi, b) of Eq. 11 from positions and velocities at time t.

    ``pos`` and ``vel`` are (..., 2) or (..., 3) arrays (only x, vx, vy are used), vectorized
    over the leading axes; ``vel`` holds full rotating-frame velocities (shear included, as
    run files store them) unless ``peculiar=True``. ``t`` (1/Omega) is a scalar or broadcasts
    against the leading axes. Returns ``OrbitalElements(e, varpi, b)``: e >= 0, varpi in
    [0, 2 pi) (for e = 0 it is undefined and returned as t mod 2 pi), b the guiding centre in
    the box frame (b - x, not b, is kept across the radial boundary). For interacting particles
    these are the osculating elements of the free epicycle through the current state.
    """
    pos = np.asarray(pos, dtype=float)
    vel = np.asarray(vel, dtype=float)
    if pos.shape != vel.shape or pos.shape[-1] < 2:
        raise ValueError("pos and vel must be arrays of the same shape (..., 2 or 3)")
    x = pos[..., 0]
    vx = vel[..., 0]
    u_y = vel[..., 1] if peculiar else vel[..., 1] + SHEAR * x
    b = x + 2.0 * u_y
    e = np.hypot(vx, 2.0 * u_y)
    varpi = np.mod(np.asarray(t, dtype=float) - np.arctan2(vx, 2.0 * u_y), T_ORBIT)
    return OrbitalElements(e, varpi, b)


def unwrap_tracks(times, x_series, vx_series, lx: float, *, return_crossings: bool = False):
    """Radial tracks x(t) made continuous across the radial boundary (Fig. 8d).

    ``x_series`` and ``vx_series`` are (T,) or (T, N) arrays of a particle's (or N particles')
    in-box x and vx at the T ``times``. A crossing moves x by about -+lx between snapshots while
    vx (a peculiar velocity) is continuous, so the jump is told from motion by comparing the
    step in x with the trapezoidal prediction 0.5 (vx_k + vx_k+1) (t_k+1 - t_k): the number of
    crossings in a step is k = rint((x_k+1 - x_k - prediction) / lx), and lx times the running
    sum of k is taken off. This holds while the prediction error stays below lx / 2 (any
    sensible snapshot cadence). Returns x(t) unwrapped; with ``return_crossings=True`` also the
    cumulative crossing count per snapshot (+1 for each outward crossing through +lx/2), so
    that b + count lx (``orbital_elements``) is continuous too.
    """
    times = np.asarray(times, dtype=float)
    x = np.asarray(x_series, dtype=float)
    vx = np.asarray(vx_series, dtype=float)
    if x.shape != vx.shape or x.shape[0] != times.shape[0] or times.ndim != 1:
        raise ValueError("x_series and vx_series must be (T,) or (T, N) arrays with T = "
                         "len(times)")
    dt = np.diff(times).reshape((-1,) + (1,) * (x.ndim - 1))
    predicted = 0.5 * (vx[1:] + vx[:-1]) * dt
    jumps = np.rint((np.diff(x, axis=0) - predicted) / lx)
    count = np.concatenate([np.zeros_like(x[:1]), -np.cumsum(jumps, axis=0)])
    unwrapped = x + lx * count
    if return_crossings:
        return unwrapped, count.astype(int)
    return unwrapped
