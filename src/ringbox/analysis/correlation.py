"""Autocorrelation of particle positions and the wavelength and pitch of the wakes
(Eqs. 14-19, Figs. 13, 14, Table 4).

Eq. 19: Corr(r, s) = n_p(r, s) / (N^2 / (Nx Ny)), n_p the number of ordered pairs (i, j) whose
separation (x_j - x_i, y_j - y_i) falls in the bin (r, s) of an Nx x Ny division of the box-sized
window centred on particle i ("the superposition of the particle distribution viewed from each
particle"). In the shearing box j is seen through its image in that window (docs/design.md
section 2: the image at radial offset k lx is shifted in y by -k offset). A uniform
distribution gives Corr ~ 1.

Choices where the paper is silent:

- Bins are centred on the lags: bin (p, q) is centred at (p dr, q ds), dr = lx / Nx,
  ds = ly / Ny, with p = -(Nx // 2) ... Nx - 1 - Nx // 2 (so r = 0 is a bin centre, not an
  edge), and the window is [-lx/2 - dr/2, lx/2 - dr/2) for even Nx ([-lx/2, lx/2) for odd),
  likewise in s; ``r_edges``, ``s_edges`` say so exactly.
- Self-pairs (i = j, a spike of N at the origin: N_x N_y / N in Corr) are left out unless
  ``include_self``; the normalisation stays the paper's N^2, so a uniform ring gives
  (N - 1) / N.
- Two estimators. ``method="pairs"`` is Eq. 19 to the letter: each pair's continuous
  separation is binned (O(N^2), in chunks; for N up to ~5000). ``method="fft"`` (the
  default; N = 42,780 takes well under a second) bins the particles on the Nx x Ny grid first
  and counts pairs by the difference of their cell indices, i.e. n_p(p, q) = sum_i sum_m
  H[i, m] H_img[i + p, m + q]: a pair then lands in lag p when its separation lies within
  one bin of p dr (with triangular weight on average), so the map is Eq. 19's convolved with a
  one-bin triangle, below the map's resolution. The shear is exact: the image rows i + p >= Nx
  (or < 0) are the histogram of the particles' images at +lx (or -lx), re-binned at
  y -+ offset (``ShearingBox.image``; not a shifted copy of the grid, so a fractional-bin
  offset costs nothing), the y sums are FFTs (y is periodic at fixed x) and the x sums an FFT
  cross-correlation of the rows with the three-box strip of images. (This is equivalent to
  working in the sheared coordinate y' = y + offset x / lx, in which the shearing box is
  doubly periodic, without re-gridding the lag map back to y.)
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage, signal

from ..core.box import ShearingBox


def _nbins(nbins, lx, ly) -> tuple[int, int]:
    if nbins is None:
        return max(1, int(round(lx))), max(1, int(round(ly)))
    if np.ndim(nbins) == 0:
        return int(nbins), int(nbins)
    nx, ny = (int(v) for v in nbins)
    return nx, ny


def lag_edges(lx: float, ly: float, nbins) -> tuple[np.ndarray, np.ndarray]:
    """Bin edges (r_edges, s_edges) of ``autocorrelation_map``: bins centred on p lx / Nx."""
    nx, ny = _nbins(nbins, lx, ly)
    r_edges = (np.arange(nx + 1) - nx // 2 - 0.5) * (lx / nx)
    s_edges = (np.arange(ny + 1) - ny // 2 - 0.5) * (ly / ny)
    return r_edges, s_edges


def _cells(y, ly, ny):
    ds = ly / ny
    return np.floor(np.mod(y + 0.5 * ly, ly) / ds).astype(np.int64) % ny


def _pair_counts_fft(pos, box: ShearingBox, t, nx, ny):
    n = len(pos)
    lx, ly = box.lx, box.ly
    x, y = pos[:, 0], pos[:, 1]
    cx = np.clip(np.floor((x + 0.5 * lx) / (lx / nx)).astype(np.int64), 0, nx - 1)
    size = nx * ny

    def hist(cy):
        return np.bincount(cx * ny + cy, minlength=size).reshape(nx, ny).astype(float)

    h = hist(_cells(y, ly, ny))
    # only the images' y is re-binned: their x row is the particle's own (cx) moved by a whole
    # box, which the block's place in the strip encodes (rows -nx..-1: the image at -lx,
    # nx..2nx-1: the image at +lx), so x + k lx is never rounded into a cell
    below, above = (hist(_cells(box.image(pos, k, t)[:, 1], ly, ny)) for k in (-1, 1))
    strip = np.concatenate([below, h, above])
    length = 3 * nx  # i + d < 3 nx for every lag used: no circular wrap in x
    a = np.fft.rfft2(h, s=(length, ny))
    b = np.fft.rfft2(strip, s=(length, ny))
    full = np.fft.irfft2(np.conj(a) * b, s=(length, ny))
    p0, q0 = -(nx // 2), -(ny // 2)
    counts = full[nx + p0:2 * nx + p0]  # row d = nx + p holds lag p
    counts = np.roll(counts, -q0, axis=1)  # column (q0 + b) mod ny holds lag q0 + b
    counts = np.rint(counts)
    assert abs(counts.sum() - n * n) < 0.5  # every ordered pair once, self-pairs included
    return counts


def _pair_counts_direct(pos, lx, ly, t, nx, ny, chunk_pairs=2_000_000):
    n = len(pos)
    box = ShearingBox(lx, ly)
    dr, ds = lx / nx, ly / ny
    p0, q0 = -(nx // 2), -(ny // 2)
    # shift the window so that displacement's |dx| <= lx/2 selects dx in the bins' x range
    cx = (p0 - 0.5) * dr + 0.5 * lx
    p2 = np.zeros((n, 3))
    p2[:, :2] = pos[:, :2]
    shifted = p2.copy()
    shifted[:, 0] += cx
    zeros_j = np.zeros((1, n, 3))
    counts = np.zeros(nx * ny, dtype=np.int64)
    step = max(1, chunk_pairs // n)
    for start in range(0, n, step):
        ri = shifted[start:start + step, None, :]
        zeros_i = np.zeros_like(ri)
        d, _, _ = box.displacement(ri, p2[None, :, :], zeros_i, zeros_j, t)
        dx = d[..., 0] + cx
        a = np.clip(np.floor((dx - (p0 - 0.5) * dr) / dr).astype(np.int64), 0, nx - 1)
        b = np.floor((d[..., 1] - (q0 - 0.5) * ds) / ds).astype(np.int64) % ny
        counts += np.bincount((a * ny + b).ravel(), minlength=nx * ny)
    return counts.reshape(nx, ny).astype(float)


def autocorrelation_map(pos, lx: float, ly: float, t: float, nbins=None, *,
                        method: str = "fft", include_self: bool = False):
    """Autocorrelation Corr(r, s) of the particle positions (Eq. 19, Fig. 13).

    ``pos`` is (N, 2) or (N, 3) (z is ignored) in the box at time t; ``nbins`` is Nx = Ny, or
    (Nx, Ny), default about one bin per r_h. Returns ``(r_edges, s_edges, corr)`` with corr of
    shape (Nx, Ny), corr[a, b] for the bin centred at lag (r, s) = ((a - Nx // 2) dr,
    (b - Ny // 2) ds), r radial and s azimuthal, normalised by N^2 / (Nx Ny) (see the module
    docstring for the bins, the self-pairs and the two ``method``\\ s, "fft" and "pairs").
    """
    pos = np.asarray(pos, dtype=float)
    if pos.ndim != 2 or pos.shape[1] not in (2, 3) or len(pos) < 2:
        raise ValueError("pos must be an (N, 2) or (N, 3) array with N >= 2")
    nx, ny = _nbins(nbins, lx, ly)
    n = len(pos)
    if method == "fft":
        counts = _pair_counts_fft(pos, ShearingBox(lx, ly), t, nx, ny)
    elif method == "pairs":
        counts = _pair_counts_direct(pos, lx, ly, t, nx, ny)
    else:
        raise ValueError(f"method must be 'fft' or 'pairs', not {method!r}")
    if not include_self:
        counts[nx // 2, ny // 2] -= n
    r_edges, s_edges = lag_edges(lx, ly, (nx, ny))
    return r_edges, s_edges, counts / (n * n / (nx * ny))


def _parabolic_peak(x, y, i):
    if 0 < i < len(y) - 1:
        denom = y[i - 1] - 2.0 * y[i] + y[i + 1]
        if denom < 0:
            return x[i] + 0.5 * (x[1] - x[0]) * (y[i - 1] - y[i + 1]) / denom
    return x[i]


#: Least height of a wake crest above the trough between it and the central ridge, in Corr
#: (whose mean is 1), for the crest to count as a wake: "clear waves" (Sec. 3.4), not the
#: faint, shifting structure of the non-structured case. Calibrated on the case the paper calls
#: non-structured (validation/wake_contrast.py, every snapshot after 3 orbits, crests that pass
#: the noise test): Fig. 4's tau 0.3 at N 2460 has median 0.108, 90th percentile 0.136 (3% of
#: its snapshots reach 0.15), against medians 0.22, 0.40 and 0.34 for Table 1's tau 0.3 and 0.4
#: and Fig. 4's tau 1.2. The margin is thin for one snapshot; ``summary`` asks in addition for a
#: crest in at least half the snapshots.
MIN_WAKE_CONTRAST = 0.15

#: Radius, in bins, around the origin in which the central ridge is seeded at its highest
#: pixel: the origin bin itself is depleted by the particles' excluded volume (2 r_p ~ 1.5 r_h
#: for r_h/2r_p = 0.675, against bins of ~1 r_h).
RIDGE_SEED_BINS = 3


def _centres(edges):
    return 0.5 * (edges[1:] + edges[:-1])


def _origin(centres) -> int:
    """Index of the bin whose centre is nearest lag 0."""
    return int(np.argmin(np.abs(centres)))


def radial_profile(r_edges, s_edges, corr, *, s_halfwidth: float | None = None,
                   smooth: float = 1.0):
    """The cross section of Corr that ``wake_wavelength`` reads (Fig. 14): Corr averaged over
    |s| <= ``s_halfwidth`` (default two bins) and over +-r, smoothed by a Gaussian of
    ``smooth`` bins. Returns (r >= 0, profile, number of s columns averaged)."""
    rc, sc = _centres(r_edges), _centres(s_edges)
    ds = sc[1] - sc[0]
    i0, j0 = _origin(rc), _origin(sc)
    hw = 2.0 * ds if s_halfwidth is None else float(s_halfwidth)
    cols = np.abs(sc - sc[j0]) <= hw + 1e-9 * ds
    profile = np.asarray(corr, dtype=float)[:, cols].mean(axis=1)
    m = min(i0, len(rc) - 1 - i0)  # lags available on both sides
    folded = 0.5 * (profile[i0:i0 + m + 1] + profile[i0 - m:i0 + 1][::-1])
    if smooth > 0:
        folded = ndimage.gaussian_filter1d(folded, smooth, mode="mirror")
    return rc[i0:i0 + m + 1] - rc[i0], folded, int(cols.sum())


def crest_contrast(profile, k: int) -> float:
    """Height of ``radial_profile``'s point k above the trough between it and the central
    crest (the highest point within RIDGE_SEED_BINS of the origin, which may be depleted by
    the particles' excluded volume)."""
    kc = int(np.argmax(profile[:RIDGE_SEED_BINS + 1]))
    return float(profile[k] - profile[kc:k].min()) if k > kc else 0.0


def wake_wavelength(r_edges, s_edges, corr, *, s_halfwidth: float | None = None,
                    smooth: float = 1.0, level: float | None = None,
                    min_prominence: float = 7.0, min_contrast: float = MIN_WAKE_CONTRAST):
    """Radial wavelength lambda_ob of the wakes and their pitch angle, from Corr (Fig. 14).

    lambda_ob (Table 4) is the radial spacing of the crests at constant y: the cross section of
    Corr through s = 0, averaged over |s| <= ``s_halfwidth`` (default two bins) and over +-r
    (Corr(r, s) = Corr(-r, -s)), smoothed by a Gaussian of ``smooth`` bins; its first maximum
    at r > 0 whose prominence (height above the deeper of the troughs on either side,
    ``scipy.signal.find_peaks``) exceeds ``min_prominence`` times the profile's noise, refined
    by a parabola, is the next crest, and its distance from the central one is lambda_ob; it
    must also stand ``min_contrast`` above the trough between it and the central crest (the
    highest point within ``RIDGE_SEED_BINS`` of the origin)
    (``MIN_WAKE_CONTRAST``: faint structure is not a wake). The
    noise is the robust (MAD) pixel scatter of Corr about a 2-bin Gaussian smoothing of it,
    divided by the square root of the number of pixels the averaging and smoothing combine.
    With ~100 lags searched, noise crests of uniform rings reach 4.4-6.0 of that (40 random
    rings each at N = 2460, 5052, 42780): 7 (the default) rejected all of them. Crests beyond
    the window (r beyond ~lx/2) are not seen: the box must hold at least two wavelengths
    radially.

    For a plane wave of wavelength lambda whose wave vector makes an angle a with the x axis,
    the crests are the lines x cos a + y sin a = n lambda, so at constant y they are
    lambda_ob = lambda / cos a apart, they run at the angle a from the y axis (the pitch), and
    lambda = lambda_ob cos(pitch).

    The pitch angle is the unsigned angle (degrees, 0 = azimuthal, along y) of the central ridge
    of Corr from the y axis: the ridge is the connected region about the origin where the
    smoothed Corr exceeds ``level`` (default: halfway from the median of Corr to the height of
    the first off-centre crest, which is not biased by the pair-binding spike at the origin),
    grown from the highest pixel within ``RIDGE_SEED_BINS`` of the origin, cut to a disc of
    radius lambda_ob so it is symmetric about its own axis; its direction is
    the major axis of the region's second moments about the origin (in r_h, each pixel of the
    region counting once, so the height of a spike does not pull the axis).

    Returns ``(lambda_ob, pitch_angle_deg)``, both None when the cross section has no secondary
    maximum inside the window (no wake, as for tau = 0.3 in Table 4); the pitch alone is None
    when the ridge's seed is below ``level``.
    """
    r_edges = np.asarray(r_edges, dtype=float)
    s_edges = np.asarray(s_edges, dtype=float)
    corr = np.asarray(corr, dtype=float)
    rc, sc = _centres(r_edges), _centres(s_edges)
    if corr.shape != (len(rc), len(sc)):
        raise ValueError("corr must have shape (len(r_edges) - 1, len(s_edges) - 1)")
    r, folded, n_cols = radial_profile(r_edges, s_edges, corr, s_halfwidth=s_halfwidth,
                                       smooth=smooth)
    k = _first_wake_crest(folded, _crest_prominence(corr, n_cols, smooth, min_prominence),
                          min_contrast)
    if k is None:
        return None, None
    lambda_ob = float(_parabolic_peak(r, folded, k))
    if level is None:
        level = _ridge_level(corr, folded[k])
    return lambda_ob, _ridge_pitch(rc, sc, corr, smooth, level, lambda_ob)


def _crest_prominence(corr, n_cols: int, smooth: float, min_prominence: float) -> float:
    """Least prominence of a crest of ``radial_profile`` (averaging ``n_cols`` columns, smoothed
    by ``smooth`` bins) to rise above the noise: ``min_prominence`` times Corr's robust pixel
    noise, reduced by the averaging and the smoothing."""
    # pixel noise from the map's small-scale residual, which the wakes (wider than 2 bins)
    # leave out; the MAD keeps the pair-binding spike at the origin from inflating it
    resid = corr - ndimage.gaussian_filter(corr, 2.0, mode="wrap")
    sigma_pix = 1.4826 * float(np.median(np.abs(resid - np.median(resid))))
    reduce = np.sqrt(n_cols * (2.0 * np.sqrt(np.pi) * smooth if smooth > 0 else 1.0))
    return min_prominence * sigma_pix / reduce


def _first_wake_crest(folded, prominence: float, min_contrast: float) -> int | None:
    """Index of the first maximum of the profile ``folded`` beyond the central crest with at
    least ``prominence`` and ``min_contrast`` (``crest_contrast``); None when there is none."""
    # a floor at the window's edge lets a crest near the edge be measured against the trough
    # inside it rather than against the edge sample
    padded = np.append(folded, folded.min())
    peaks, _ = signal.find_peaks(padded, prominence=prominence)
    # the central crest: the highest point near the origin (the origin bin itself can be
    # depleted by the particles' excluded volume)
    kc = int(np.argmax(folded[:RIDGE_SEED_BINS + 1]))
    peaks = peaks[(peaks > kc) & (peaks < len(folded) - 1)]
    peaks = [k for k in peaks if crest_contrast(folded, k) >= min_contrast]
    return int(peaks[0]) if peaks else None


def _ridge_level(corr, crest_height: float) -> float:
    """``wake_wavelength``'s default ridge level: halfway from Corr's median (which the spike at
    the origin does not move) to the height of the first off-centre crest."""
    base = float(np.median(corr))
    return base + 0.5 * (crest_height - base)


def _ridge_pitch(rc, sc, corr, smooth: float, level: float, radius: float) -> float | None:
    """Pitch angle (degrees from the y axis) of the central ridge of Corr smoothed by ``smooth``
    bins: the connected region above ``level`` within ``radius`` of the origin, grown from its
    highest pixel within ``RIDGE_SEED_BINS``; None when that pixel is below ``level``. ``rc``,
    ``sc`` are the bins' centres."""
    smoothed = ndimage.gaussian_filter(corr, smooth, mode="wrap") if smooth > 0 else corr
    rr, ss = np.meshgrid(rc - rc[_origin(rc)], sc - sc[_origin(sc)], indexing="ij")
    d2 = rr * rr + ss * ss
    labels, _ = ndimage.label((smoothed > level) & (d2 <= radius**2))
    near = d2 <= (RIDGE_SEED_BINS * max(rc[1] - rc[0], sc[1] - sc[0]))**2
    seed = np.unravel_index(np.argmax(np.where(near, smoothed, -np.inf)), smoothed.shape)
    if labels[seed] == 0:
        return None
    region = labels == labels[seed]
    return _major_axis_pitch(rr[region], ss[region])


def _major_axis_pitch(x, y) -> float:
    """Unsigned angle (degrees) from the y axis of the major axis of the points (x, y)'s second
    moments about the origin, each point counting once."""
    moments = np.array([[np.mean(x * x), np.mean(x * y)], [np.mean(x * y), np.mean(y * y)]])
    _, vecs = np.linalg.eigh(moments)
    vr, vs = vecs[:, 1]
    return float(np.degrees(np.arctan2(abs(vr), abs(vs))))
