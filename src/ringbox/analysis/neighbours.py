"""Bulk and local (random) velocities from the k nearest neighbours (Eq. 12, Figs. 10-12).

Following Salo (1995), the paper splits each particle's velocity into a bulk part, the mean
velocity of its 10 nearest particles, and a local random part, the rest (Eq. 12); then
<v^2> ~ <v_b^2> + <v_l^2> (Eq. 13). In the structured case the bulk part dominates vx_rms and
oscillates; the local part is similar with and without wakes (Fig. 11). Velocities are peculiar
ones, (vx, vy + 1.5 x, vz): the shear is taken out before averaging, so a neighbour's place in
the shear flow does not count as bulk motion.

Whose mean is the bulk velocity (``include_self``): Eq. 12 reads v_b,i = (1/10) sum over "the
10 nearest particles around particle i". Counting i itself among them (i and its 9 nearest
others, the default) makes, for uncorrelated velocities of dispersion s, the bulk dispersion
s / sqrt(k) and the local one s sqrt(1 - 1/k), uncorrelated, so Eq. 13 closes; leaving i out (its
k nearest others) gives s sqrt(1 + 1/k) for the local one, above the total. Table 4's tau 0.3
row, the one whose state ringbox reproduces (vx_rms 1.71 against 1.72), favours counting i:
local 1.43 against the paper's 1.42, against 1.59 with i left out (docs/validation/eq12.md,
which also gives the rows that do not decide it).

Neighbours are found in the shearing box, by the nearest-image rule of docs/design.md: a particle
near a radial face sees the particles near the other face through the image at -+lx, shifted in
y by +-offset (``ShearingBox.offset``); such an image has the same peculiar velocity as its
original. The search is a ``scipy.spatial.cKDTree`` built on the particles plus ghost copies of
those in strips of width w along both radial faces, their images at -+lx (``ShearingBox.image``:
moved by -+lx in x and +-offset in y), with y periodic through the tree's ``boxsize`` (x and z
get boxsize 0, which cKDTree treats as non-periodic: the radial boundary is not a plain period,
and z is open).

Strip width: a point left out of the tree lies further than lx/2 + w - |x_i| from particle i in
x, so the k nearest found are the true k nearest whenever the k-th distance is below that.
The first w is twice the expected k-th neighbour distance of a uniform sheet; every particle is
checked, and w is doubled (up to lx, all of both neighbouring images) until all pass. The k
nearest must also lie within half a box (distance < min(lx, ly) / 2) so that no particle is
counted twice through two of its images; otherwise a ValueError is raised.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from ..core.box import ShearingBox
from ..core.box import peculiar as _peculiar

K_NEAREST = 10  # the paper's choice (Sec. 3.2)
# Eq. 12's "10 nearest particles around particle i" count i itself (i and its k - 1 nearest
# others): the reading Table 4's tau 0.3 local dispersion supports, docs/validation/eq12.md.
INCLUDE_SELF = True


def nearest_neighbours(pos, lx: float, ly: float, t: float, k: int = K_NEAREST, *,
                       planar: bool = False, include_self: bool = False):
    """The k nearest other particles of every particle in the shearing box at time t.

    ``pos`` is (N, 3) (or (N, 2)) in the box [-lx/2, lx/2) x [-ly/2, ly/2); distances are 3-D
    (z open) unless ``planar`` (x-y only). Returns ``(dist, idx)``, both (N, k), sorted by
    distance; ``idx`` are indices of the original particles (an image found across the radial
    face is reported as its original). The particle itself is not included, unless
    ``include_self``: then the k nearest particles counting itself, itself first (distance 0)
    and its k - 1 nearest others after (1 <= k <= N).
    """
    pos = np.asarray(pos, dtype=float)
    if pos.ndim != 2 or pos.shape[1] not in (2, 3):
        raise ValueError("pos must be an (N, 2) or (N, 3) array")
    n = len(pos)
    k = int(k)
    if include_self:
        if not 1 <= k <= n:
            raise ValueError(f"need 1 <= k <= N counting the particle itself, got k = {k} "
                             f"with N = {n}")
        me = np.arange(n)[:, None]
        if k == 1:
            return np.zeros((n, 1)), me
        dist, idx = nearest_neighbours(pos, lx, ly, t, k - 1, planar=planar)
        return np.hstack([np.zeros((n, 1)), dist]), np.hstack([me, idx])
    if not 1 <= k < n:
        raise ValueError(f"need 1 <= k < N, got k = {k} with N = {n}")
    dims = 2 if planar else pos.shape[1]
    p = pos[:, :dims].copy()
    hx = 0.5 * lx
    p[:, 0] = np.clip(p[:, 0], -hx, hx)
    p[:, 1] = np.mod(p[:, 1] + 0.5 * ly, ly)
    p[p[:, 1] >= ly, 1] = 0.0
    box = ShearingBox(lx, ly)
    boxsize = np.zeros(dims)
    boxsize[1] = ly
    x = p[:, 0]
    w = min(lx, 2.0 * np.sqrt(k * lx * ly / (np.pi * n)))
    while True:
        right = np.flatnonzero(x >= hx - w)  # seen from the left face in the image at -lx
        left = np.flatnonzero(x < -hx + w)  # seen from the right face in the image at +lx
        # the image's y shift does not depend on where y is measured from, so the tree's
        # y in [0, ly) may be shifted as it is and wrapped after
        ghosts = [box.image(p[right], -1, t), box.image(p[left], 1, t)]
        for g in ghosts:
            g[:, 1] = np.mod(g[:, 1], ly)
        data = np.concatenate([p, *ghosts])
        data[data[:, 1] >= ly, 1] = 0.0
        owner = np.concatenate([np.arange(n), right, left])
        tree = cKDTree(data, boxsize=boxsize)
        dist, j = tree.query(p, k + 1)
        j = owner[j]
        # drop the particle itself (normally the first entry; coincident particles may swap)
        keep = j != np.arange(n)[:, None]
        counts = keep.sum(axis=1)
        if np.any(counts < k):  # an image of the particle itself is among its k + 1 nearest
            raise ValueError(f"the {k} nearest neighbours reach beyond half the box; use a "
                             "smaller k or a bigger box")
        extra = counts > k  # rows where self was not among the k + 1
        keep[extra, k] = False
        dist = dist[keep].reshape(n, k)
        j = j[keep].reshape(n, k)
        if w >= lx or np.all(dist[:, -1] <= hx + w - np.abs(x)):
            break
        w = min(lx, 2.0 * w)
    if np.any(dist[:, -1] >= 0.5 * min(lx, ly)):
        raise ValueError(f"the {k} nearest neighbours reach beyond half the box; use a smaller "
                         "k or a bigger box")
    return dist, j


def bulk_velocity(pos, vel, lx: float, ly: float, t: float, k: int = K_NEAREST, *,
                  peculiar: bool = False, planar: bool = False,
                  include_self: bool = INCLUDE_SELF) -> np.ndarray:
    """Bulk velocity v_b,i of Eq. 12: the mean peculiar velocity of the k nearest particles
    around particle i in the shearing box at time t, i itself counted among them (i and its
    k - 1 nearest others) when ``include_self`` (the default, ``INCLUDE_SELF``), else its k
    nearest others.

    ``vel`` holds full rotating-frame velocities (as run files store them) unless
    ``peculiar=True``; the result is a peculiar velocity, (N, 3) like ``vel``. Neighbours are
    found by ``nearest_neighbours`` (3-D distance unless ``planar``).
    """
    pos = np.asarray(pos, dtype=float)
    vel = np.asarray(vel, dtype=float)
    u = vel if peculiar else _peculiar(pos, vel)
    _, idx = nearest_neighbours(pos, lx, ly, t, k, planar=planar, include_self=include_self)
    return u[idx].mean(axis=1)


def local_velocity(pos, vel, lx: float, ly: float, t: float, k: int = K_NEAREST, *,
                   peculiar: bool = False, planar: bool = False,
                   include_self: bool = INCLUDE_SELF) -> np.ndarray:
    """Local random velocity v_l,i = v_i - v_b,i of Eq. 12 (peculiar v_i), (N, 3);
    ``include_self`` as in ``bulk_velocity``."""
    vel = np.asarray(vel, dtype=float)
    u = vel if peculiar else _peculiar(np.asarray(pos, dtype=float), vel)
    return u - bulk_velocity(pos, u, lx, ly, t, k, peculiar=True, planar=planar,
                             include_self=include_self)


def bulk_local_dispersions(pos, vel, lx: float, ly: float, t: float, k: int = K_NEAREST, *,
                           peculiar: bool = False, planar: bool = False,
                           include_self: bool = INCLUDE_SELF) -> dict[str, float]:
    """Rms (about zero) of the peculiar, bulk and local velocity components (Eq. 13, Fig. 11).

    Returns ``{"vx_rms", "vy_rms", "vz_rms", "vx_bulk_rms", ..., "vx_local_rms", ...}``; the
    first three are <v_alpha^2>^(1/2) as in the timeseries, and Eq. 13 says vx_rms^2 ~
    vx_bulk_rms^2 + vx_local_rms^2 (exactly so only when bulk and local parts are uncorrelated).
    ``include_self`` as in ``bulk_velocity``.
    """
    pos = np.asarray(pos, dtype=float)
    vel = np.asarray(vel, dtype=float)
    u = vel if peculiar else _peculiar(pos, vel)
    bulk = bulk_velocity(pos, u, lx, ly, t, k, peculiar=True, planar=planar,
                         include_self=include_self)
    local = u - bulk
    out = {}
    for name, v in (("", u), ("_bulk", bulk), ("_local", local)):
        rms = np.sqrt(np.mean(v * v, axis=0))
        for axis, value in zip("xyz", rms, strict=False):
            out[f"v{axis}{name}_rms"] = float(value)
    return out
