"""Epicyclic elements (Eq. 11) and continuous radial tracks (Fig. 8d)."""

import numpy as np
import pytest

from ringbox.analysis.orbits import orbital_elements, unwrap_tracks
from ringbox.core.box import ShearingBox

SHEAR = 1.5


def epicycle(e, varpi, b, yc, t):
    """Eq. 11 (a0 = 1, Omega = 1) with y: full position and velocity, (..., 3)."""
    c, s = np.cos(t - varpi), np.sin(t - varpi)
    x = b - e * c
    y = yc - SHEAR * b * t + 2 * e * s
    vx = e * s
    vy = -SHEAR * b + 2 * e * c
    zero = np.zeros_like(x)
    return np.stack([x, y, zero], axis=-1), np.stack([vx, vy, zero], axis=-1)


def test_eq11_solves_hill_equations_without_gravity():
    # ax = 2 vy + 3 x, ay = -2 vx, by central differences of the closed form
    rng = np.random.default_rng(0)
    e, varpi, b, yc = rng.uniform(0.1, 3, 20), rng.uniform(0, 7, 20), rng.normal(0, 5, 20), 1.0
    t, h = rng.uniform(0, 30, 20), 1e-4
    pos, vel = epicycle(e, varpi, b, yc, t)
    p_plus, v_plus = epicycle(e, varpi, b, yc, t + h)
    p_minus, v_minus = epicycle(e, varpi, b, yc, t - h)
    assert np.allclose((p_plus - p_minus) / (2 * h), vel, atol=1e-6)
    acc = (v_plus - v_minus) / (2 * h)
    assert np.allclose(acc[:, 0], 2 * vel[:, 1] + 3 * pos[:, 0], atol=1e-6)
    assert np.allclose(acc[:, 1], -2 * vel[:, 0], atol=1e-6)
    # the peculiar vy is e/2 cos(t - varpi) (Eq. 11's v_y,r), perihelion x = b - e at t = varpi
    assert np.allclose(vel[:, 1] + SHEAR * pos[:, 0], 0.5 * e * np.cos(t - varpi))
    p0, _ = epicycle(e, varpi, b, yc, varpi)
    assert np.allclose(p0[:, 0], b - e)


def test_elements_recovered_vectorised_over_particles_and_times():
    rng = np.random.default_rng(1)
    n = 200
    e = rng.uniform(0.0, 4.0, n)
    varpi = rng.uniform(0, 2 * np.pi, n)
    b = rng.uniform(-10, 10, n)
    t = rng.uniform(0, 50, n)
    pos, vel = epicycle(e, varpi, b, rng.normal(size=n), t)
    el = orbital_elements(pos, vel, t)
    assert np.allclose(el.e, e)
    assert np.allclose(el.b, b)
    assert np.all((el.varpi >= 0) & (el.varpi < 2 * np.pi))
    dv = np.mod(el.varpi - varpi + np.pi, 2 * np.pi) - np.pi
    assert np.allclose(dv[e > 1e-6], 0.0, atol=1e-9)
    # the same from peculiar velocities, and at one scalar time for a (T, N, 3) stack
    u = vel.copy()
    u[:, 1] += SHEAR * pos[:, 0]
    assert np.allclose(orbital_elements(pos, u, t, peculiar=True).b, b)
    times = np.linspace(0, 9, 5)
    pos2, vel2 = epicycle(e, varpi, b, 0.0, times[:, None])
    el2 = orbital_elements(pos2, vel2, times[:, None])
    assert el2.e.shape == (5, n) and np.allclose(el2.e, e) and np.allclose(el2.b, b)


def test_elements_across_the_radial_boundary():
    # wrapping into the box keeps e and varpi and moves b by -k lx
    rng = np.random.default_rng(2)
    lx, ly, t = 20.0, 30.0, 7.3
    n = 100
    e, varpi, b = rng.uniform(0, 3, n), rng.uniform(0, 6, n), rng.uniform(-25, 25, n)
    pos, vel = epicycle(e, varpi, b, rng.uniform(-15, 15, n), t)
    k = np.floor((pos[:, 0] + lx / 2) / lx)
    assert np.any(k != 0)
    ShearingBox(lx, ly).wrap(pos, vel, t)
    el = orbital_elements(pos, vel, t)
    assert np.allclose(el.e, e)
    assert np.allclose(np.mod(el.varpi - varpi + np.pi, 2 * np.pi) - np.pi, 0, atol=1e-9)
    assert np.allclose(el.b, b - k * lx)


def test_unwrap_tracks_across_both_faces():
    lx, ly = 20.0, 30.0
    box = ShearingBox(lx, ly)
    n = 6
    e = np.array([6.0, 6.0, 2.0, 9.0, 0.5, 4.0])
    b = np.array([8.0, -8.0, 0.0, 3.0, 9.6, -2.0])
    varpi = np.linspace(0, 5, n)
    times = np.arange(0, 30, 0.1)
    x_raw, vx_raw, x_box = [], [], []
    for t in times:
        pos, vel = epicycle(e, varpi, b, 0.0, t)
        x_raw.append(pos[:, 0].copy())
        vx_raw.append(vel[:, 0].copy())
        box.wrap(pos, vel, t)
        x_box.append(pos[:, 0])
    x_raw, vx_raw, x_box = map(np.array, (x_raw, vx_raw, x_box))
    assert np.any(np.abs(np.diff(x_box, axis=0)) > lx / 2)  # the box tracks do jump
    start = np.floor((x_raw[0] + lx / 2) / lx) * lx  # the raw tracks start that far outside
    x, count = unwrap_tracks(times, x_box, vx_raw, lx, return_crossings=True)
    assert np.allclose(x + start, x_raw)
    assert np.all(np.abs(np.diff(x, axis=0)) < 1.0)
    assert np.array_equal(count[-1] - count[0], np.rint((x_raw[-1] - x_box[-1]) / lx - start / lx))
    # one particle as a (T,) series
    assert np.allclose(unwrap_tracks(times, x_box[:, 0], vx_raw[:, 0], lx) + start[0],
                       x_raw[:, 0])


def test_unwrap_rejects_mismatched_shapes():
    with pytest.raises(ValueError):
        unwrap_tracks(np.arange(5.0), np.zeros((5, 2)), np.zeros((4, 2)), 10.0)
