"""Autocorrelation map (Eqs. 14-19, Fig. 13) and wake wavelength and pitch (Fig. 14)."""

import time

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ringbox.analysis.correlation import (
    MIN_WAKE_CONTRAST,
    autocorrelation_map,
    lag_edges,
    wake_wavelength,
)

SHEAR = 1.5


def box_positions(n, lx, ly, rng):
    x = np.clip(rng.uniform(-lx / 2, lx / 2, n), -lx / 2, np.nextafter(lx / 2, 0))
    return np.column_stack([x, rng.uniform(-ly / 2, ly / 2, n), rng.normal(0, 0.3, n)])


def cell_lag_counts(pos, lx, ly, t, nx, ny):
    """Ordered pairs (i != j) by the difference of their grid cells, j through whichever of its
    images at -lx, 0, +lx (shifted in y by +offset, 0, -offset) lies in the row window."""
    offset = (SHEAR * lx * t) % ly
    x, y = pos[:, 0], pos[:, 1]
    cx = np.floor((x + lx / 2) / (lx / nx)).astype(int)

    def cy(yy):
        return np.floor(((yy + ly / 2) % ly) / (ly / ny)).astype(int) % ny

    p0, q0 = -(nx // 2), -(ny // 2)
    counts = np.zeros((nx, ny), dtype=int)
    off_diag = ~np.eye(len(x), dtype=bool)
    for m in (-1, 0, 1):
        p = cx[None, :] + m * nx - cx[:, None]
        q = cy(y - m * offset)[None, :] - cy(y)[:, None]
        ok = (p >= p0) & (p < p0 + nx) & off_diag
        np.add.at(counts, (p[ok] - p0, (q[ok] - q0) % ny), 1)
    return counts


def separation_counts(pos, lx, ly, t, nx, ny):
    """Eq. 19 to the letter: ordered pairs by continuous separation, explicit images."""
    offset = (SHEAR * lx * t) % ly
    dr, ds = lx / nx, ly / ny
    p0, q0 = -(nx // 2), -(ny // 2)
    lo = (p0 - 0.5) * dr
    counts = np.zeros((nx, ny), dtype=int)
    off_diag = ~np.eye(len(pos), dtype=bool)
    for m in (-2, -1, 0, 1, 2):
        dx = pos[None, :, 0] + m * lx - pos[:, None, 0]
        dy = pos[None, :, 1] - m * offset - pos[:, None, 1]
        ok = (dx >= lo) & (dx < lo + lx) & off_diag
        a = np.floor((dx[ok] - lo) / dr).astype(int)
        b = np.floor((dy[ok] - (q0 - 0.5) * ds) / ds).astype(int) % ny
        np.add.at(counts, (a, b), 1)
    return counts


@settings(max_examples=30, deadline=None)
@given(n=st.integers(2, 60), nx=st.integers(1, 9), ny=st.integers(1, 9),
       t=st.floats(0.0, 50.0), seed=st.integers(0, 2**31))
def test_fft_equals_brute_force_cell_pair_count(n, nx, ny, t, seed):
    lx, ly = 17.0, 23.0
    pos = box_positions(n, lx, ly, np.random.default_rng(seed))
    _, _, corr = autocorrelation_map(pos, lx, ly, t, (nx, ny))
    counts = corr * n * n / (nx * ny)
    assert np.allclose(counts, cell_lag_counts(pos, lx, ly, t, nx, ny), atol=1e-6)


@pytest.mark.parametrize("t, nbins", [(0.0, (8, 10)), (2.345, (8, 10)), (7.77, (9, 11))])
def test_fft_equals_brute_force_at_nonzero_shear(t, nbins):
    # many particles near both radial faces, offset a fractional number of bins
    rng = np.random.default_rng(1)
    lx, ly = 20.0, 30.0
    pos = box_positions(300, lx, ly, rng)
    pos[:100, 0] = np.sign(pos[:100, 0]) * (lx / 2 - rng.uniform(0, 1.5, 100))
    pos[:100, 0] = np.clip(pos[:100, 0], -lx / 2, np.nextafter(lx / 2, 0))
    _, _, corr = autocorrelation_map(pos, lx, ly, t, nbins)
    expected = cell_lag_counts(pos, lx, ly, t, *nbins)
    assert np.array_equal(np.rint(corr * 300**2 / np.prod(nbins)).astype(int), expected)
    if t > 0:  # the shear matters
        assert not np.array_equal(expected, cell_lag_counts(pos, lx, ly, 0.0, *nbins))


@pytest.mark.parametrize("t, nbins", [(2.345, (8, 10)), (7.77, (9, 11))])
def test_pairs_method_is_eq19_binning(t, nbins):
    rng = np.random.default_rng(2)
    lx, ly = 20.0, 30.0
    pos = box_positions(250, lx, ly, rng)
    r_edges, s_edges, corr = autocorrelation_map(pos, lx, ly, t, nbins, method="pairs")
    counts = np.rint(corr * 250**2 / np.prod(nbins)).astype(int)
    assert np.array_equal(counts, separation_counts(pos, lx, ly, t, *nbins))
    assert np.allclose((r_edges[1:] + r_edges[:-1])[nbins[0] // 2], 0.0)
    assert np.allclose((s_edges[1:] + s_edges[:-1])[nbins[1] // 2], 0.0)


def test_normalisation_and_self_pairs():
    rng = np.random.default_rng(3)
    lx, ly, n = 40.0, 50.0, 2000
    pos = box_positions(n, lx, ly, rng)
    _, _, corr = autocorrelation_map(pos, lx, ly, 1.0, (40, 50))
    assert corr.mean() == pytest.approx((n - 1) / n, rel=1e-12)
    assert corr.std() < 0.1  # ~ sqrt(2 Nx Ny) / N for a uniform ring
    _, _, with_self = autocorrelation_map(pos, lx, ly, 1.0, (40, 50), include_self=True)
    diff = with_self - corr
    assert diff[20, 25] == pytest.approx(40 * 50 / n) and np.count_nonzero(diff) == 1
    r_edges, s_edges = lag_edges(lx, ly, (40, 50))
    assert r_edges[0] == pytest.approx(-20.5) and s_edges[-1] == pytest.approx(24.5)


def sinusoidal_ring(n, lx, ly, m, q, rng, amp=0.8):
    """Positions drawn from 1 + amp cos(2 pi (m x / lx + q y / ly)): a plane wave that fits the
    box (at t = 0), wave vector at a = atan((q / ly) / (m / lx)) from the x axis."""
    out, have = [], 0
    while have < n:
        x = rng.uniform(-lx / 2, lx / 2, 4 * n)
        y = rng.uniform(-ly / 2, ly / 2, 4 * n)
        keep = rng.uniform(0, 1 + amp, 4 * n) < 1 + amp * np.cos(2 * np.pi * (m * x / lx
                                                                               + q * y / ly))
        out.append(np.column_stack([x[keep], y[keep], np.zeros(keep.sum())]))
        have += keep.sum()
    return np.concatenate(out)[:n]


@pytest.mark.parametrize("m, q", [(3, 2), (4, -3), (3, 0)])
def test_sinusoidal_density_gives_its_wavelength_and_pitch(m, q):
    # crests x cos a + y sin a = k lambda: at constant y they are lambda / cos a = lx / m apart,
    # and they run at a from the y axis
    lx, ly = 60.0, 80.0
    rng = np.random.default_rng(10 * m + q)
    pos = sinusoidal_ring(5000, lx, ly, m, q, rng)
    lam = 1.0 / np.hypot(m / lx, q / ly)
    a = np.degrees(np.arctan2(abs(q) / ly, m / lx))
    lam_ob, pitch = wake_wavelength(*autocorrelation_map(pos, lx, ly, 0.0))
    assert lam_ob == pytest.approx(lam / np.cos(np.radians(a)), rel=0.02)
    assert lam_ob == pytest.approx(lx / m, rel=0.02)
    assert pitch == pytest.approx(a, abs=max(0.03 * a, 0.5))
    # the exact pair binning agrees (the FFT's one-bin smoothing is below the resolution)
    r_e, s_e, direct = autocorrelation_map(pos[:2500], lx, ly, 0.0, method="pairs")
    _, _, fft = autocorrelation_map(pos[:2500], lx, ly, 0.0)
    assert np.corrcoef(direct.ravel(), fft.ravel())[0, 1] > 0.9
    lam_d, pitch_d = wake_wavelength(r_e, s_e, direct)
    assert lam_d == pytest.approx(lam_ob, abs=1.0) and pitch_d == pytest.approx(pitch, abs=2.0)


def test_faint_wave_is_not_a_wake_but_is_measurable():
    # density 1 + A cos(k.x) gives Corr = 1 + (A^2 / 2) cos(k.r): A = 0.3 makes crests 0.09
    # above the troughs, below MIN_WAKE_CONTRAST, yet far above the noise of 20,000 particles
    lx, ly, m, q = 60.0, 80.0, 3, 2
    rng = np.random.default_rng(13)
    pos = sinusoidal_ring(20000, lx, ly, m, q, rng, amp=0.3)
    maps = autocorrelation_map(pos, lx, ly, 0.0)
    assert 2 * 0.3**2 / 2 < MIN_WAKE_CONTRAST
    assert wake_wavelength(*maps) == (None, None)
    lam_ob, _ = wake_wavelength(*maps, min_contrast=0.0)
    assert lam_ob == pytest.approx(lx / m, rel=0.03)


def test_pitch_survives_an_excluded_volume_hole_at_the_origin():
    # hard spheres leave the origin bin nearly empty; the ridge is grown from its highest pixel
    lx, ly, m, q = 60.0, 80.0, 4, -3
    rng = np.random.default_rng(14)
    r_e, s_e, corr = autocorrelation_map(sinusoidal_ring(5000, lx, ly, m, q, rng), lx, ly, 0.0)
    a = np.degrees(np.arctan2(abs(q) / ly, m / lx))
    i0, j0 = corr.shape[0] // 2, corr.shape[1] // 2
    corr[i0 - 1:i0 + 2, j0 - 1:j0 + 2] = 0.5
    lam_ob, pitch = wake_wavelength(r_e, s_e, corr)
    assert lam_ob == pytest.approx(lx / m, rel=0.03)
    assert pitch == pytest.approx(a, abs=1.5)


def test_uniform_ring_has_no_wavelength():
    rng = np.random.default_rng(11)
    for n, t in ((500, 0.0), (5000, 3.3), (20000, 8.1)):
        pos = box_positions(n, 60.0, 80.0, rng)
        assert wake_wavelength(*autocorrelation_map(pos, 60.0, 80.0, t)) == (None, None)


def test_paper_sized_map_takes_seconds():
    # Table 4's tau = 1.2 run: N = 42,780 in 240 x 260 r_h
    rng = np.random.default_rng(12)
    pos = box_positions(42780, 240.0, 260.0, rng)
    start = time.perf_counter()
    r_edges, s_edges, corr = autocorrelation_map(pos, 240.0, 260.0, 57.3)
    elapsed = time.perf_counter() - start
    assert corr.shape == (240, 260) and len(r_edges) == 241 and len(s_edges) == 261
    assert corr.mean() == pytest.approx(1.0, abs=1e-4)
    assert elapsed < 3.0
