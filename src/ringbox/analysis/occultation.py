"""Synthetic occultations: what a star's light does on its way through a snapshot of the patch.

Geometry (docs/design.md, "Synthetic occultations"). The line of sight has elevation B above the
ring plane and azimuth phi, the angle in the plane from the radial direction (+x, outward) to
the line of sight's projection, counted toward the orbital motion (+y). The line rising toward
phi + 180 is the mirror image in the mid-plane of the one rising toward phi, so a ring
symmetric about z = 0 has T periodic in phi with period 180 degrees in the mean (not snapshot
by snapshot); a trailing wake of pitch angle theta (from the azimuthal direction) lies along
phi = 90 + theta.

A ray is labelled by its foot, where it crosses z = 0; a sphere blocks it when the foot lies in
the sphere's shadow on z = 0 cast along the ray (kernels/raycast.py). The images of the
particles through the shearing-periodic boundary are on a lattice at the snapshot's time, and so
are their shadows: a bundle of rays whose feet cover the box once covers every image that any
of its rays meets, at any B. The transmission T of the bundle is the share of its rays that no
particle blocks, and the observed normal optical depth is tau_obs = -sin B ln T (Colwell et
al. 2006; Hedman et al. 2007). 1 - T is also the share of the ring's sky-projected area that
the particles cover, seen from that direction.

The feet are a jittered grid (one uniform point in each of n_rays cells of the box): its
variance is at most the binomial T (1 - T) / n_rays, which ``transmission`` returns as the
sampling error.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..core.box import ShearingBox

#: Rays of a bundle through the box by default: the sampling error of T is at most
#: sqrt(T (1 - T) / n) = 0.001 at T 0.3 (docs/validation/occultation.md, the ray count study).
DEFAULT_RAYS = 200_000
#: Cell side of the shadow table in largest particle diameters, at least; wider where the
#: shadows are long in both x and y (a low elevation at an oblique azimuth), so that the table
#: stays a few entries per shadow instead of hundreds (kernels/raycast.py).
MIN_CELL_DIAMETERS = 1.0


def _radii(radius, n: int) -> np.ndarray:
    r = np.broadcast_to(np.asarray(radius, dtype=np.float64), (n,))
    if n and (not np.all(np.isfinite(r)) or r.min() <= 0):
        raise ValueError("particle radii must be positive and finite")
    return np.ascontiguousarray(r)


def _check_view(elevation: float, azimuth: float) -> None:
    if not (0.0 < elevation <= 90.0):
        raise ValueError(f"the elevation B must be in (0, 90] degrees, not {elevation!r}")
    if not math.isfinite(azimuth):
        raise ValueError(f"the azimuth phi must be finite, not {azimuth!r}")


@dataclass(frozen=True)
class Shadows:
    """The particles' shadows on z = 0 seen along one direction, as a table of cells."""

    start: np.ndarray
    x: np.ndarray
    y: np.ndarray
    r: np.ndarray
    lx: float
    ly: float
    nx: int
    ny: int
    cos_phi: float
    sin_phi: float
    sin_b: float

    def blocked(self, fx, fy) -> np.ndarray:
        """Whether each ray with its foot at (fx, fy) (in the box) is blocked."""
        from ..core.kernels.raycast import blocked

        fx = np.ascontiguousarray(fx, dtype=np.float64)
        fy = np.ascontiguousarray(fy, dtype=np.float64)
        return blocked(fx, fy, self.start, self.x, self.y, self.r, self.lx, self.ly,
                       self.nx, self.ny, self.cos_phi, self.sin_phi, self.sin_b)


def shadows(pos, radius, box: ShearingBox, t: float, elevation: float,
            azimuth: float) -> Shadows:
    """The shadows of particles at ``pos`` (N, 3) with ``radius`` (scalar or (N,)) in ``box`` at
    time ``t``, along the direction of elevation B and azimuth phi (degrees)."""
    from ..core.kernels.raycast import shadow_cells, shadow_centres

    _check_view(elevation, azimuth)
    pos = np.ascontiguousarray(pos, dtype=np.float64)
    r = _radii(radius, len(pos))
    b, phi = math.radians(elevation), math.radians(azimuth)
    sin_b = math.sin(b)
    cot_b = math.cos(b) / sin_b
    cos_phi, sin_phi = math.cos(phi), math.sin(phi)
    lx, ly, offset = box.kernel_args(t)
    cx, cy = shadow_centres(pos, lx, ly, offset, -cot_b * cos_phi, -cot_b * sin_phi)
    along = r / sin_b  # the semi-axis along phi
    wx = np.sqrt((along * cos_phi)**2 + (r * sin_phi)**2)
    wy = np.sqrt((along * sin_phi)**2 + (r * cos_phi)**2)
    r_max = float(r.max()) if len(r) else 1.0
    h = max(2 * MIN_CELL_DIAMETERS * r_max, min(float(wx.max(initial=0.0)),
                                               float(wy.max(initial=0.0))))
    nx, ny = max(1, int(lx / h)), max(1, int(ly / h))
    start, ex, ey, er = shadow_cells(cx, cy, r, wx, wy, lx, ly, offset, nx, ny)
    return Shadows(start, ex, ey, er, lx, ly, nx, ny, cos_phi, sin_phi, sin_b)


def blocked_reference(pos, radius, box: ShearingBox, t: float, elevation: float,
                      azimuth: float, fx, fy) -> np.ndarray:
    """What ``shadows(...).blocked(fx, fy)`` computes, by brute force in three dimensions: the
    distance of every image of every particle (radial images k up to the ray's excursion, each
    wrapped in y to the ray) from every ray's line. For tests, at small N and few rays."""
    _check_view(elevation, azimuth)
    pos = np.asarray(pos, dtype=np.float64)
    r = _radii(radius, len(pos))
    b, phi = math.radians(elevation), math.radians(azimuth)
    d = np.array([math.cos(b) * math.cos(phi), math.cos(b) * math.sin(phi), math.sin(b)])
    fx, fy = np.atleast_1d(fx).astype(float), np.atleast_1d(fy).astype(float)
    reach = (np.abs(pos[:, 2]).max(initial=0.0) + r.max(initial=0.0)) / math.tan(b) \
        + r.max(initial=0.0) / math.sin(b)
    k_max = int(math.ceil(reach / box.lx)) + 1
    out = np.zeros(len(fx), dtype=bool)
    for k in range(-k_max, k_max + 1):
        img = box.image(pos, k, t)
        for n in range(len(fx)):
            w = img - np.array([fx[n], fy[n], 0.0])
            # the image's y copy nearest the ray at the image's height
            along_y = fy[n] + img[:, 2] * d[1] / d[2]
            w[:, 1] = box.wrap_y(img[:, 1] - along_y) + along_y - fy[n]
            s = w @ d
            dist2 = (w * w).sum(axis=1) - s * s
            out[n] |= bool(np.any(dist2 < r * r))
    return out


def ray_feet(lx: float, ly: float, n_rays: int, rng: np.random.Generator):
    """Feet of about ``n_rays`` rays over the box: one uniform point in each cell of a grid as
    square as the box allows (a jittered grid). Returns (fx, fy)."""
    if n_rays < 1:
        raise ValueError(f"n_rays must be at least 1, not {n_rays}")
    nx = max(1, round(math.sqrt(n_rays * lx / ly)))
    ny = max(1, round(n_rays / nx))
    ix, iy = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
    fx = (ix.ravel() + rng.random(nx * ny)) * (lx / nx) - lx / 2
    fy = (iy.ravel() + rng.random(nx * ny)) * (ly / ny) - ly / 2
    return np.minimum(fx, np.nextafter(lx / 2, 0)), np.minimum(fy, np.nextafter(ly / 2, 0))


def transmission(pos, radius, box: ShearingBox, t: float, elevation: float, azimuth: float,
                 *, n_rays: int = DEFAULT_RAYS, seed=0) -> tuple[float, float]:
    """(T, its sampling error): the share of a bundle of ``n_rays`` parallel rays through the
    box, along (B, phi) in degrees, that no particle or image blocks."""
    fx, fy = ray_feet(box.lx, box.ly, n_rays, np.random.default_rng(seed))
    hit = shadows(pos, radius, box, t, elevation, azimuth).blocked(fx, fy)
    T = 1.0 - hit.mean()
    return float(T), float(math.sqrt(T * (1.0 - T) / len(fx)))


def optical_depth(T, elevation):
    """tau_obs = -sin B ln T, the normal optical depth an observer infers from T at B (degrees);
    inf where T is 0."""
    T = np.asarray(T, dtype=float)
    with np.errstate(divide="ignore"):
        return -np.sin(np.radians(elevation)) * np.log(T)


def transmission_map(pos, radius, box: ShearingBox, t: float, elevations, azimuths, *,
                     n_rays: int = DEFAULT_RAYS, seed=0) -> np.ndarray:
    """T for every (B, phi) of the fan, shape (len(elevations), len(azimuths)); the same feet
    for every direction, so that the differences between directions carry less noise."""
    fx, fy = ray_feet(box.lx, box.ly, n_rays, np.random.default_rng(seed))
    out = np.empty((len(elevations), len(azimuths)))
    for i, b in enumerate(elevations):
        if b == 90.0:  # face-on the shadows are circles: one cast serves every azimuth
            out[i] = 1.0 - shadows(pos, radius, box, t, b, 0.0).blocked(fx, fy).mean()
            continue
        for j, phi in enumerate(azimuths):
            out[i, j] = 1.0 - shadows(pos, radius, box, t, b, phi).blocked(fx, fy).mean()
    return out


def occultation_profile(pos, radius, box: ShearingBox, t: float, elevation: float,
                        azimuth: float, *, resolution: float, width: float | None = None,
                        y0: float = 0.0, rays_per_bin: int = 400, seed=0):
    """A radial scan as an occultation gives it: T in radial bins of ``resolution`` (r_h)
    across the box, each the mean of ``rays_per_bin`` rays with feet uniform in the bin and
    within ``width`` (default ``resolution``: a square footprint) of y = y0. Returns
    (x centres, T, T's sampling error)."""
    if not (resolution > 0):
        raise ValueError(f"the resolution must be positive, not {resolution!r}")
    width = resolution if width is None else width
    if not (0 < width <= box.ly):
        raise ValueError(f"the footprint's width must be in (0, ly = {box.ly:.4g}], not "
                         f"{width!r}")
    n_bins = max(1, int(box.lx / resolution))
    edges = np.linspace(-box.lx / 2, box.lx / 2, n_bins + 1)
    rng = np.random.default_rng(seed)
    fx = np.repeat(edges[:-1], rays_per_bin) + rng.random(n_bins * rays_per_bin) \
        * (edges[1] - edges[0])
    fx = np.minimum(fx, np.nextafter(box.lx / 2, 0))
    fy = box.wrap_y(y0 + (rng.random(len(fx)) - 0.5) * width)
    hit = shadows(pos, radius, box, t, elevation, azimuth).blocked(fx, fy)
    T = 1.0 - hit.reshape(n_bins, rays_per_bin).mean(axis=1)
    return 0.5 * (edges[1:] + edges[:-1]), T, np.sqrt(T * (1 - T) / rays_per_bin)


def asymmetry(azimuths, T, elevation: float) -> dict:
    """The azimuthal asymmetry of one elevation's transmissions T(phi): the phase of their
    180-degree-periodic (m = 2) Fourier term gives the azimuth of the greatest transmission,
    the least tau_obs (``phi_min``, in [0, 180) degrees); ``m2`` is that term's amplitude over
    the mean T (``m2_cos``, ``m2_sin`` its components, which average to zero without oriented
    structure); ``tau_min``, ``tau_max`` and ``tau_mean`` are tau_obs of the greatest, the
    least and the mean T, and ``amplitude`` (tau_max - tau_min) / (tau_max + tau_min) (1 when no ray
    gets through at some azimuth, tau_max then None). The azimuths should cover 180 or 360
    degrees evenly (360: both halves, which mirror each other in the mean)."""
    phi = np.radians(np.asarray(azimuths, dtype=float))
    T = np.asarray(T, dtype=float)
    if len(phi) < 3 or len(phi) != len(T) or not np.all((T >= 0) & (T <= 1)):
        raise ValueError("the asymmetry needs at least 3 azimuths, each with a T in [0, 1]")
    mean = float(T.mean())
    if mean == 0:
        raise ValueError("no ray gets through at any azimuth")
    c = 2 * float(np.mean(T * np.cos(2 * phi)))
    s = 2 * float(np.mean(T * np.sin(2 * phi)))
    tau_min, tau_max = (float(optical_depth(x, elevation)) for x in (T.max(), T.min()))
    return {"phi_min": 0.5 * math.degrees(math.atan2(s, c)) % 180.0,
            "m2": math.hypot(c, s) / mean, "m2_cos": c / mean, "m2_sin": s / mean,
            "amplitude": (tau_max - tau_min) / (tau_max + tau_min) if math.isfinite(tau_max)
            else 1.0,
            "tau_min": tau_min, "tau_max": tau_max if math.isfinite(tau_max) else None,
            "tau_mean": float(optical_depth(mean, elevation))}


def normal_optical_depth_map(pos, radius, box: ShearingBox, t: float, *, pixel: float,
                             rays_per_pixel: int = 64, seed=0) -> np.ndarray:
    """The normal optical depth -ln T of square pixels of side ``pixel`` (r_h) seen face-on,
    shape (nx, ny) with x first; inf where every ray of a pixel is blocked."""
    nx, ny = max(1, int(box.lx / pixel)), max(1, int(box.ly / pixel))
    fx, fy = ray_feet(box.lx, box.ly, nx * ny * rays_per_pixel, np.random.default_rng(seed))
    hit = shadows(pos, radius, box, t, 90.0, 0.0).blocked(fx, fy)
    ix = np.minimum(((fx + box.lx / 2) / (box.lx / nx)).astype(int), nx - 1)
    iy = np.minimum(((fy + box.ly / 2) / (box.ly / ny)).astype(int), ny - 1)
    rays = np.bincount(ix * ny + iy, minlength=nx * ny)
    free = np.bincount(ix * ny + iy, weights=~hit, minlength=nx * ny)
    with np.errstate(divide="ignore"):
        return -np.log(free / np.maximum(rays, 1)).reshape(nx, ny)


def gaps_and_wakes(tau_map) -> dict:
    """Split a map of local normal optical depth into gaps and wakes by Otsu's threshold on the
    pixels' transmission exp(-tau) (the split that maximises the variance between the two
    classes; no free parameter). Returns the normal optical depth -ln <T> of each class (None
    for a class no ray gets through), the gaps' share of the area, and the threshold as an
    optical depth."""
    T = np.exp(-np.asarray(tau_map, dtype=float).ravel())
    order = np.sort(T)
    n = len(order)
    if n < 2 or order[0] == order[-1]:
        raise ValueError("the map is uniform (or a single pixel): no gaps and wakes to tell "
                         "apart")
    csum = np.cumsum(order)
    k = np.arange(1, n)
    m0 = csum[:-1] / k
    m1 = (csum[-1] - csum[:-1]) / (n - k)
    between = (k / n) * (1 - k / n) * (m0 - m1) ** 2
    between[order[1:] == order[:-1]] = -1.0  # a split falls between distinct values
    cut = int(np.argmax(between))
    threshold = 0.5 * (order[cut] + order[cut + 1])
    gap = T > threshold

    def depth(sel) -> float | None:
        mean = float(T[sel].mean())
        return -math.log(mean) if mean > 0 else None

    return {"tau_gap": depth(gap), "tau_wake": depth(~gap), "gap_fraction": float(gap.mean()),
            "threshold": -math.log(threshold)}


def wake_model(elevation, azimuth, gap_fraction, h_over_lambda, tau_gap, phi_wake):
    """T of opaque, infinitely long wakes of height H and spacing lambda, gaps of fraction G and
    optical depth tau_G between them (Colwell et al. 2006; Hedman et al. 2007):
    T = max(0, G - (H / lambda) |sin(phi - phi_W)| cot B) exp(-tau_G / sin B)."""
    b = np.radians(elevation)
    open_ = gap_fraction - h_over_lambda * np.abs(np.sin(np.radians(azimuth - phi_wake))) \
        / np.tan(b)
    return np.maximum(open_, 0.0) * np.exp(-tau_gap / np.sin(b))


def fit_wake_model(elevations, azimuths, T) -> dict:
    """Least-squares fit of ``wake_model`` to T on the fan (T shape (len(elevations),
    len(azimuths))): gap_fraction, h_over_lambda, tau_gap, phi_wake (degrees in [0, 180)),
    and the rms residual in T."""
    from scipy.optimize import least_squares

    B, P = np.meshgrid(np.asarray(elevations, float), np.asarray(azimuths, float),
                       indexing="ij")
    T = np.asarray(T, dtype=float)
    # start the wake axis at the azimuth of greatest T at the lowest elevation
    low = int(np.argmin(np.asarray(elevations)))
    x0 = [min(0.99, float(T.max()) + 0.05), 0.1, 0.1,
          asymmetry(azimuths, T[low], elevations[low])["phi_min"]]

    def resid(p):
        return (wake_model(B, P, *p) - T).ravel()

    best = None
    for phi0 in (x0[3], (x0[3] + 90.0) % 180.0):
        fit = least_squares(resid, [*x0[:3], phi0], bounds=([0, 0, 0, -360], [1, 10, 20, 360]))
        if best is None or fit.cost < best.cost:
            best = fit
    g, h, tau_g, phi_w = best.x
    return {"gap_fraction": float(g), "h_over_lambda": float(h), "tau_gap": float(tau_g),
            "phi_wake": float(phi_w % 180.0),
            "rms_residual": float(np.sqrt(np.mean(best.fun ** 2)))}
