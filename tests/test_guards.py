"""Regression guards for four properties that a refactor could break silently.

1. The Barnes-Hut tree at theta 0 is the direct nearest-image sum and counts every particle
   exactly once, at shear offsets spanning [0, ly) (the azimuthal image shifts -2..2 of the
   group walk are all needed once the offset passes ly / 2).
2. The tree's opening rule (d > s / theta + delta) at the default theta: the median force error
   against the direct sum stays in a band around the value measured (and documented in
   docs/performance/tree_accuracy.md), so an opening rule that opens too much or too little
   is caught.
3. After a Hermite step with collisions, the carried gravity and jerk (``Simulation.g``,
   ``Simulation.jg``) are those of the new state at the new time, with the colliding pair
   across the sheared radial face.
4. The bulk velocity of Eq. (12) is the mean peculiar velocity over exactly the 10 nearest
   neighbours in the shearing box.

Each test's docstring names the mutant of the source it was shown to catch.
"""

import inspect

import numpy as np
import pytest

from ringbox import RingConfig, Simulation
from ringbox.analysis.neighbours import K_NEAREST, bulk_velocity, nearest_neighbours
from ringbox.core import units
from ringbox.core.box import ShearingBox
from ringbox.core.gravity.base import DELTA_MAX_FRACTION
from ringbox.core.kernels.gravity import gravity_direct
from ringbox.core.kernels.tree import TREE_THETA, gravity_tree, tree_stats

SHEAR = 1.5
GM = units.G * units.MASS


def _errors(a, b):
    """Per-particle |a_i - b_i| / |b_i|."""
    return np.linalg.norm(a - b, axis=1) / np.linalg.norm(b, axis=1)


def _field(kernel, pos, vel, lx, ly, offset, *extra):
    acc, jerk = np.full_like(pos, np.nan), np.full_like(pos, np.nan)
    kernel(pos, vel, lx, ly, offset, GM, acc, jerk, *extra)
    return acc, jerk


def _full_velocity(pos, u):
    vel = np.array(u, dtype=float)
    vel[:, 1] -= SHEAR * pos[:, 0]
    return np.ascontiguousarray(vel)


# --- 1. the tree at theta 0 at offsets spanning [0, ly) -----------------------------------------

FACE_LX, FACE_LY = 61.0, 47.0


def face_state(n, seed, lx=FACE_LX, ly=FACE_LY):
    """Uniform in the box, with a sixth of the particles within 1 of each of the four faces
    (two thirds in all) and one in each corner."""
    rng = np.random.default_rng(seed)
    pos = np.column_stack([rng.uniform(-lx / 2, lx / 2, n), rng.uniform(-ly / 2, ly / 2, n),
                           rng.normal(0.0, 0.7, n)])
    face = rng.integers(0, 6, n)  # 0..3: near one of the four faces; 4, 5: anywhere
    depth = rng.uniform(0.0, 1.0, n)
    pos[face == 0, 0] = lx / 2 - depth[face == 0]
    pos[face == 1, 0] = -lx / 2 + depth[face == 1]
    pos[face == 2, 1] = ly / 2 - depth[face == 2]
    pos[face == 3, 1] = -ly / 2 + depth[face == 3]
    pos[:4, :2] = [[-lx / 2, -ly / 2], [np.nextafter(lx / 2, 0), -ly / 2],
                   [-lx / 2, np.nextafter(ly / 2, 0)], [lx / 2 - 0.3, ly / 2 - 0.2]]
    u = rng.normal(0.0, 0.5, pos.shape)
    return np.ascontiguousarray(pos), _full_velocity(pos, u)


@pytest.mark.parametrize("frac", [0.0, 0.3, 0.55, 0.8, 0.97])
def test_tree_theta_zero_is_direct_and_counts_once_at_every_offset(frac):
    """At theta 0 the tree must be the direct sum (acc and jerk to 1e-10 per particle) and the
    walk must count every particle exactly once (tree_stats column 4 == N), for shear offsets
    frac * ly across [0, ly), 1500 particles with some near every face.

    Measured: largest error 1.4e-13, every count N. Caught: ``_walk_group`` looping the
    azimuthal image shifts over ``range(-1, 2)`` instead of ``range(-2, 3)``: at offsets 0.55,
    0.8, 0.97 ly, 311, 566, 747 rows count as few as 1342, 1219, 1128 particles, and the
    largest acc errors are 0.06, 0.42, 1.0 (offsets 0 and 0.3 ly still pass)."""
    pos, vel = face_state(1500, seed=11)
    offset = frac * FACE_LY
    acc, jerk = _field(gravity_direct, pos, vel, FACE_LX, FACE_LY, offset)
    for leaf_size in (4, 32):
        acc_t, jerk_t = _field(gravity_tree, pos, vel, FACE_LX, FACE_LY, offset, 0.0, leaf_size)
        assert np.max(_errors(acc_t, acc)) < 1e-10, leaf_size
        assert np.max(_errors(jerk_t, jerk)) < 1e-10, leaf_size
        for theta in (0.0, TREE_THETA):
            stats = tree_stats(pos, vel, FACE_LX, FACE_LY, offset, theta, leaf_size)
            assert np.all(stats[:, 4] == len(pos)), (leaf_size, theta)


# --- 2. the opening rule at the default theta ---------------------------------------------------

# median per-particle acceleration and jerk errors of gravity_tree at TREE_THETA (leaf 32)
# against the direct sum on uniform_state(1600, seed=21) in 68.3 x 68.3 at offset 0.37 ly, as
# measured: 1.71e-3 and 1.02e-3 (seeds 22, 23 and offset 0: 1.66e-3-2.01e-3 and 0.99e-3-1.16e-3;
# docs/performance/tree_accuracy.md: acc 1.6e-3 on the paper's random N 1600 state). With the
# opening radius s / theta^2 + delta they fall to 2.0e-4 and 1.8e-4.
MEDIAN_ACC_MEASURED = 1.7e-3
MEDIAN_JERK_MEASURED = 1.0e-3


def uniform_state(n, seed, lx=68.3, ly=68.3):
    rng = np.random.default_rng(seed)
    pos = np.column_stack([rng.uniform(-lx / 2, lx / 2, n), rng.uniform(-ly / 2, ly / 2, n),
                           rng.normal(0.0, 0.6, n)])
    u = rng.normal(0.0, 2.0, pos.shape)
    return np.ascontiguousarray(pos), _full_velocity(pos, u)


def test_tree_default_theta_error_in_the_measured_band():
    """The median relative force error at TREE_THETA (0.5) against the direct sum lies within
    [0.5x, 2x] of the measured value (and well below 1e-2), acc and jerk: an opening radius
    s / theta + delta that grows or shrinks moves the median out of the band.

    Caught: ``_finish`` with ``rc = size / theta**2 + delta`` (opens far more nodes: the
    medians fall to 2.0e-4 and 1.8e-4, below half the measured ones)."""
    lx = ly = 68.3
    pos, vel = uniform_state(1600, seed=21, lx=lx, ly=ly)
    offset = 0.37 * ly
    acc, jerk = _field(gravity_direct, pos, vel, lx, ly, offset)
    acc_t, jerk_t = _field(gravity_tree, pos, vel, lx, ly, offset, TREE_THETA, 32)
    med_a = float(np.median(_errors(acc_t, acc)))
    med_j = float(np.median(_errors(jerk_t, jerk)))
    assert med_a < 1e-2 and med_j < 1e-2
    assert 0.5 * MEDIAN_ACC_MEASURED < med_a < 2.0 * MEDIAN_ACC_MEASURED, med_a
    assert 0.5 * MEDIAN_JERK_MEASURED < med_j < 2.0 * MEDIAN_JERK_MEASURED, med_j


# --- 3. carried gravity after a step with collisions --------------------------------------------

COLL_LX, COLL_LY = 20.0, 20.0
COLL_CFG = dict(lx=COLL_LX, ly=COLL_LY, rh_ratio=0.82, epsilon=0.5, gravity="direct",
                collisions=True, integrator="hermite")


def _face_pair(r_p, y, z, rng):
    """Two spheres overlapping by 2% of a diameter across the radial face at time 0 (offset 0):
    one at x = lx/2 - 0.3, its partner's image at +lx a diameter away, approaching at 0.6."""
    d = 2.0 * r_p * 0.98
    direction = np.array([0.8, 0.5, 0.1])
    direction /= np.linalg.norm(direction)
    a = np.array([COLL_LX / 2 - 0.3, y, z])
    b_image = a + d * direction  # x beyond lx/2: the partner sits at x - lx
    b = b_image - np.array([COLL_LX, 0.0, 0.0])
    u = rng.normal(0.0, 0.3, 3)
    ua, ub = u + 0.3 * direction, u - 0.3 * direction
    return np.array([a, b]), np.array([ua, ub])


def _periodic_distance(a, b):
    """|a - b| with y periodic (x is not needed: the random particles stay 1.5 from the
    radial faces)."""
    d = a - b
    d[1] -= COLL_LY * np.round(d[1] / COLL_LY)
    return float(np.linalg.norm(d))


def collision_state(n_random, n_pairs, seed):
    """n_pairs colliding pairs across the radial face (x near +lx/2, the partner near -lx/2),
    and n_random particles placed at random at least 1.3 diameters from all others; peculiar
    velocities of 0.3, returned as full velocities (shear included)."""
    rng = np.random.default_rng(seed)
    r_p = RingConfig(**COLL_CFG, n=n_random + 2 * n_pairs).r_p
    pos, u = [], []
    for p in range(n_pairs):
        y = -COLL_LY / 2 + (p + 0.5) * COLL_LY / n_pairs
        pp, uu = _face_pair(r_p, y, 0.1 * (p - 1), rng)
        pos.extend(pp)
        u.extend(uu)
    while len(pos) < 2 * n_pairs + n_random:
        c = np.array([rng.uniform(-COLL_LX / 2 + 1.5, COLL_LX / 2 - 1.5),
                      rng.uniform(-COLL_LY / 2, COLL_LY / 2), rng.normal(0.0, 0.3)])
        if all(_periodic_distance(c, q) > 2.6 * r_p for q in pos):
            pos.append(c)
            u.append(rng.normal(0.0, 0.3, 3))
    pos = np.array(pos)
    return pos, _full_velocity(pos, np.array(u))


def _rel_err(a, b):
    """max_i |a_i - b_i| / max_i |b_i| (rows as 3-vectors)."""
    return float(np.max(np.linalg.norm(a - b, axis=1)) / np.max(np.linalg.norm(b, axis=1)))


def _fresh(sim):
    """The direct sum at the simulation's state and time."""
    pos, vel = np.ascontiguousarray(sim.pos), np.ascontiguousarray(sim.vel)
    return _field(gravity_direct, pos, vel, COLL_LX, COLL_LY,
                  ShearingBox(COLL_LX, COLL_LY).offset(sim.t))


# carried against fresh, max_i |diff_i| / max_i |fresh_i|: measured 2.0e-8 (acc) and 7.3e-6
# (jerk) on the "update" state (h = 0.0038, the O(h^4) of the predicted state), exactly 0 on
# "fresh"; the mutants of the docstring below give 0.05-0.13 (acc) and 0.18-2.3 (jerk)
CARRIED_ACC_TOL = 1e-5
CARRIED_JERK_TOL = 1e-3


@pytest.mark.parametrize("path, n_random, n_pairs", [("update", 40, 1), ("fresh", 0, 4)])
def test_carried_gravity_after_collisions_is_fresh(path, n_random, n_pairs):
    """After one Hermite step in which pairs across the sheared radial face collide, sim.g and
    sim.jg equal a fresh direct sum at (sim.pos, sim.vel, offset(sim.t)). "update": one pair
    among 40 others, 2 of 42 changed, so ``gravity_delta`` is the path taken; "fresh": 4 pairs
    alone, all 8 changed (> DELTA_MAX_FRACTION), the fresh evaluation.

    Caught: (a) the post-collision update removed from ``Simulation.step`` (both paths; acc
    0.065 and 0.052, jerk 1.8 and 2.3); (b) ``gravity_delta`` given ``self.box.offset(self.t)``
    instead of ``offset(t1)`` (update: acc 0.13, jerk 0.18)."""
    pos, vel = collision_state(n_random, n_pairs, seed=31)
    cfg = RingConfig(**COLL_CFG, n=len(pos))
    sim = Simulation(cfg, pos=pos, vel=vel)
    n_coll, _ = sim.step(sim.timestep())
    assert n_coll >= n_pairs
    if path == "update":
        assert 2 * n_coll <= DELTA_MAX_FRACTION * len(pos)
    else:
        assert 2 * n_pairs > DELTA_MAX_FRACTION * len(pos)
    acc, jerk = _fresh(sim)
    assert _rel_err(sim.g, acc) < CARRIED_ACC_TOL
    assert _rel_err(sim.jg, jerk) < CARRIED_JERK_TOL


# --- 4. bulk velocity of Eq. (12) ---------------------------------------------------------------


def brute_bulk(pos, vel, lx, ly, t, k, include_self=False):
    """Mean peculiar velocity of the k nearest others, by explicit images: j at radial offset
    m lx (m = -1, 0, 1) is at (x_j + m lx, y_j - m offset), y periodic; itself excluded, or,
    with include_self, itself and its k - 1 nearest others (Eq. 12's reading)."""
    offset = ShearingBox(lx, ly).offset(t)
    d2 = np.full((len(pos), len(pos)), np.inf)
    for m in (-1, 0, 1):
        d = pos[None, :, :] - pos[:, None, :]
        d[..., 0] += m * lx
        d[..., 1] -= m * offset
        d[..., 1] -= ly * np.round(d[..., 1] / ly)
        d2 = np.minimum(d2, np.sum(d * d, axis=-1))
    np.fill_diagonal(d2, -1.0 if include_self else np.inf)
    idx = np.argsort(d2, axis=1, kind="stable")[:, :k]
    u = np.array(vel, dtype=float)
    u[:, 1] += SHEAR * pos[:, 0]
    return u[idx].mean(axis=1), idx


def neighbour_state(n, lx, ly, seed):
    """Uniform in the box, half the particles within 2 of a radial face, thin in z."""
    rng = np.random.default_rng(seed)
    x = rng.uniform(-lx / 2, lx / 2, n)
    near = rng.random(n) < 0.5
    x[near] = np.sign(x[near]) * (lx / 2 - rng.uniform(0.0, 2.0, near.sum()))
    x = np.clip(x, -lx / 2, np.nextafter(lx / 2, 0))
    pos = np.column_stack([x, rng.uniform(-ly / 2, ly / 2, n), rng.normal(0.0, 0.5, n)])
    return pos, _full_velocity(pos, rng.normal(0.0, 1.0, (n, 3)))


@pytest.mark.parametrize("t, seed", [(3.7, 41), (11.15, 42)])
def test_bulk_velocity_is_mean_of_ten_nearest(t, seed):
    """bulk_velocity (default k) equals, to 1e-12, the mean peculiar velocity of the 10
    brute-force nearest particles in the shearing box, i among them (Eq. 12's reading, the
    default), or of the 10 nearest others (include_self=False), at a time with a nonzero shear
    offset; K_NEAREST is 10 and so is bulk_velocity's default k.

    Measured: equal bit for bit. Caught: the mean over 9 of the 10
    (``u[idx[:, :-1]].mean(axis=1)``: differences 0.34, 0.35); ``K_NEAREST = 9`` (the constant
    and the default k, and the default-k result is off by the same 0.34, 0.35)."""
    lx, ly = 20.0, 30.0
    assert ShearingBox(lx, ly).offset(t) > 1.0
    pos, vel = neighbour_state(400, lx, ly, seed)
    assert K_NEAREST == 10
    assert inspect.signature(bulk_velocity).parameters["k"].default == 10
    expected, idx = brute_bulk(pos, vel, lx, ly, t, 10)
    _, found = nearest_neighbours(pos, lx, ly, t, 10)
    assert np.array_equal(np.sort(found, axis=1), np.sort(idx, axis=1))
    got = bulk_velocity(pos, vel, lx, ly, t, include_self=False)
    assert got.shape == pos.shape
    assert np.max(np.abs(got - expected)) < 1e-12
    with_self, _ = brute_bulk(pos, vel, lx, ly, t, 10, include_self=True)
    assert np.max(np.abs(bulk_velocity(pos, vel, lx, ly, t) - with_self)) < 1e-12
