"""Initial conditions (Sec. 2.1): non-overlapping random positions in a slab, random velocities;
with a size distribution (sizes.py) the radii are drawn first, and placed largest first.

The placement's pair test is written once for both cases, through kernels.collisions.contact:
given the diameter (a float) it is the equal-sphere test, bit for bit; given the (N,) radii in
placement order, the contact distance of the candidate and each placed sphere.
"""

from __future__ import annotations

import numba
import numpy as np

from . import units
from .config import ConfigError, RingConfig
from .kernels.collisions import contact
from .kernels.images import nearest_image_xy
from .memory import check_memory

MAX_TRIES = 100_000  # consecutive rejected candidates before one particle is given up on
# The 3-D cell grid of the placement holds at most this many cells (or 8 a particle, if more):
# a tall slab (slab_thickness 1e6) or a fine box would otherwise ask for gigabytes of cells.
# Coarser cells change only which cells are searched, never the positions drawn
# (docs/validation/input_bounds.md).
INITIAL_MAX_CELLS = 2**20
INITIAL_CELLS_PER_PARTICLE = 8


@numba.njit(cache=True)
def _overlaps(x, y, z, k, pos, head, nxt, ix, iy, iz, ncx, ncy, ncz, lx, ly, size):
    # Cells are at least the largest contact distance wide, so any overlapping sphere is in the
    # 27 around; k is the candidate's index (its radius, with sizes).
    for dx in range(-1, 2):
        jx = (ix + dx + ncx) % ncx
        for dy in range(-1, 2):
            jy = (iy + dy + ncy) % ncy
            for dz in range(-1, 2):
                jz = iz + dz
                if jz < 0 or jz >= ncz:
                    continue  # z is not periodic
                j = head[(jx * ncy + jy) * ncz + jz]
                while j >= 0:
                    # at t = 0 the shearing images are unshifted: the box's rule, offset 0
                    rx, ry, _k = nearest_image_xy(x - pos[j, 0], y - pos[j, 1], lx, ly,
                                                  1.0 / lx, 1.0 / ly, 0.0)
                    rz = z - pos[j, 2]
                    c = contact(size, k, j)
                    if rx * rx + ry * ry + rz * rz <= c * c:
                        return True
                    j = nxt[j]
    return False


def initial_grid(cfg: RingConfig) -> tuple[int, int, int]:
    """(ncx, ncy, ncz): the placement's cells, at least a diameter wide in x and y (the box
    has at least 3 a side) and in z; ncz is capped to keep the grid within INITIAL_MAX_CELLS
    (or INITIAL_CELLS_PER_PARTICLE a particle), which makes the cells of a tall slab taller."""
    diameter = 2.0 * cfg.r_p
    h = cfg.slab_thickness * cfg.r_p
    ncx, ncy = _floor_count(cfg.lx, diameter), _floor_count(cfg.ly, diameter)
    cap = max(INITIAL_MAX_CELLS, INITIAL_CELLS_PER_PARTICLE * cfg.n) // (ncx * ncy)
    return ncx, ncy, max(1, min(_floor_count(h, diameter), cap))


def _floor_count(length: float, width: float) -> int:
    """int(length // width), the number of whole cells; huge (not an error) past float range."""
    ratio = length // width
    return int(ratio) if ratio < 2.0**62 else 2**62


@numba.njit(cache=True)
def _add_spheres(cand, pos, placed, fails, max_tries, head, nxt, lx, ly, h, size, ncx, ncy,
                 ncz):
    """Random sequential addition of spheres from candidates ``cand`` (k, 3) uniform in [0, 1),
    into the cell grid (ncx, ncy, ncz) of ``initial_grid`` (``head``, ``nxt``: its lists).

    ``size``: the diameter, or the (N,) radii in row order. Fills ``pos`` from row ``placed``
    on; returns the new count and the current run of rejected
    candidates, which stops the fill when it reaches ``max_tries``.
    """
    n = pos.shape[0]
    cx = lx / ncx
    cy = ly / ncy
    cz = h / ncz
    k = 0
    while placed < n and k < cand.shape[0] and fails < max_tries:
        x = (cand[k, 0] - 0.5) * lx
        y = (cand[k, 1] - 0.5) * ly
        z = (cand[k, 2] - 0.5) * h
        k += 1
        # Rounding can land a coordinate on the upper edge; the box is half open.
        if x >= 0.5 * lx:
            x -= lx
        if y >= 0.5 * ly:
            y -= ly
        if abs(z) >= 0.5 * h:
            fails += 1
            continue
        ix = min(int((x + 0.5 * lx) / cx), ncx - 1)
        iy = min(int((y + 0.5 * ly) / cy), ncy - 1)
        iz = min(int((z + 0.5 * h) / cz), ncz - 1)
        if _overlaps(x, y, z, placed, pos, head, nxt, ix, iy, iz, ncx, ncy, ncz, lx, ly, size):
            fails += 1
            continue
        pos[placed, 0] = x
        pos[placed, 1] = y
        pos[placed, 2] = z
        c = (ix * ncy + iy) * ncz + iz
        nxt[placed] = head[c]
        head[c] = placed
        placed += 1
        fails = 0
    return placed, fails


def random_positions(cfg: RingConfig, rng: np.random.Generator, radius=None) -> np.ndarray:
    """Positions uniform in the box and the slab |z| < slab_thickness r_p / 2, no two spheres
    closer than 2 r_p, or r_i + r_j for ``radius`` (N,) (nearest image in x and y: the box is
    plain periodic at t = 0)."""
    size = 2.0 * cfg.r_p if radius is None else np.ascontiguousarray(radius, dtype=np.float64)
    h = cfg.slab_thickness * cfg.r_p
    ncx, ncy, ncz = initial_grid(cfg)
    head = np.full(ncx * ncy * ncz, -1, dtype=np.int64)
    nxt = np.full(cfg.n, -1, dtype=np.int64)
    pos = np.zeros((cfg.n, 3))
    placed = fails = 0
    while placed < cfg.n:
        cand = rng.random((max(4096, 2 * (cfg.n - placed)), 3))
        placed, fails = _add_spheres(
            cand, pos, placed, fails, MAX_TRIES, head, nxt, cfg.lx, cfg.ly, h, size, ncx,
            ncy, ncz
        )
        if fails >= MAX_TRIES:
            raise ConfigError(
                f"Could not place particle {placed + 1} of n = {cfg.n} without overlap after "
                f"{MAX_TRIES} tries (filling factor {cfg.filling_factor:.3g}, slab_thickness = "
                f"{cfg.slab_thickness:.4g}{_sizes_text(cfg)}); raise slab_thickness or lower tau."
            )
    return pos


def _sizes_text(cfg: RingConfig) -> str:
    if cfg.sizes.uniform:
        return ""
    return (f", radii {cfg.r_min:.3g}-{cfg.r_p:.3g} r_h with size_index = "
            f"{cfg.size_index:.3g}")


def initial_radii(cfg: RingConfig, rng: np.random.Generator):
    """The particles' radii (r_h), largest first, drawn from the config's size distribution;
    None for equal sizes (which draw nothing, so their runs keep their bits)."""
    if cfg.sizes.uniform:
        return None
    return cfg.r_p * cfg.sizes.fractions(cfg.n, rng)


def random_velocities(cfg: RingConfig, rng: np.random.Generator) -> np.ndarray:
    """Peculiar velocities, components uniform in [-v_init, v_init], all scaled up together
    if needed so that Toomre's Q (from the rms of vx about zero) is at least q_init_min."""
    v = rng.uniform(-cfg.v_init, cfg.v_init, size=(cfg.n, 3))
    q = units.toomre_q(np.sqrt(np.mean(v[:, 0] ** 2)), cfg.sigma)
    if q < cfg.q_init_min:
        v *= cfg.q_init_min / q  # q > 0 here: the config rejects v_init = 0 with q_init_min > 0
    # the run measures rms velocities: their squares, summed, must stay finite too
    if not np.isfinite(np.sum(v * v)):
        raise ConfigError(
            f"The initial velocities are too large for float64 (v_init = {cfg.v_init:.4g}, "
            f"raised to Q = {cfg.q_init_min:.4g} at surface density {cfg.sigma:.4g}); lower "
            "v_init or q_init_min."
        )
    return v


def initial_conditions(cfg: RingConfig):
    """Initial particles for ``cfg``: ``(pos, vel, radius, rng)``.

    ``pos`` and ``vel`` are C-contiguous float64 (n, 3) arrays; ``vel`` is the full
    rotating-frame velocity (peculiar plus shear, vy = vy_pec - 1.5 x). ``radius`` is the (n,)
    radii in r_h (``initial_radii``: largest first), None for equal sizes. ``rng`` is the
    generator (PCG64 seeded with ``cfg.seed``) after use, so its state can be stored. The same
    seed gives the same arrays bit for bit.
    """
    check_memory(cfg)  # before anything is allocated
    rng = np.random.Generator(np.random.PCG64(cfg.seed))
    radius = initial_radii(cfg, rng)
    pos = random_positions(cfg, rng, radius)
    vel = random_velocities(cfg, rng)
    vel[:, 1] -= units.SHEAR * units.OMEGA * pos[:, 0]
    return np.ascontiguousarray(pos), np.ascontiguousarray(vel), radius, rng
