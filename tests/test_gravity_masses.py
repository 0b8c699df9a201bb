"""Self-gravity with per-particle masses: every kernel and solver against references built here.

Masses: lognormal about units.MASS, spread over a factor 100 (clipped to [MASS/10, 10 MASS]).
The kernels take them as their last argument and then sum gm * sum_j m_j (pair term), gm = G.

References:
- ``double_loop``: for each i and each j != i, all 25 images (k, m), k, m in -2..2, of j are
  built (at x_j + k lx, y_j - k offset + m ly, moving with vy_j - 1.5 k lx, offset the box's
  at a nonzero t) and the one in the box-sized window centred on i is kept (docs/design.md,
  "nearest image"); acc_i = G sum m_j r / r^3 and jerk_i = G sum m_j [v / r^3 - 3 (r.v) r / r^5],
  in plain Python floats;
- the jerk also against a fourth-order finite difference of acc along straight-line motion;
- the tree at theta 0 against the direct kernel with masses (itself the double loop's), the
  tree's moments against numpy means weighted by mass, its walk's own tally of the mass it
  took against the total mass (integer masses, so the tally is exact);
- Newton's third law, sum_i m_i a_i = 0: the nearest-image rule (np.rint, ties to even) is odd
  in the separation, so j's image seen from i is exactly minus i's seen from j, for every
  pair, ties at the window edges included (a half-open window would break it there: checked);
  it holds to rounding for every exact kernel and for the tree at theta 0, not for the tree's
  monopoles at theta > 0;
- equal masses as an array against the uniform path: to rounding in the kernels, exactly in the
  solvers (which take the uniform path for an array of equal entries).
"""

import math

import numpy as np
import pytest
from conftest import buildable, on_one_and_two_threads
from test_gravity import brute_force, particles, straddling_clusters
from test_subregion import brute_force_subregion
from test_tree import (
    ACC_MEDIAN,
    ACC_P99,
    JERK_MEDIAN,
    JERK_P99,
    clumped_state,
    lattice_state,
    random_state,
)

from ringbox import RingConfig
from ringbox.core import units
from ringbox.core.box import ShearingBox
from ringbox.core.gravity import GRAVITY_SOLVERS, make_gravity
from ringbox.core.gravity.base import bind_masses
from ringbox.core.kernels.gravity import (
    ACC32_PARTICLES_PER_RANGE,
    gravity_delta,
    gravity_direct,
    gravity_direct_acc,
    gravity_direct_acc32,
)
from ringbox.core.kernels.tree import build_tree, gravity_tree, tree_stats
from ringbox.core.kernels.tree_build import _CNT, _CX, _PRE, _PRE_POS, _VX, _X0, _X1

SHEAR = 1.5
G = units.G
LX, LY = 31.0, 27.0
T = 5.3  # 1.5 LX T = 246.45 = 3.45 (mod 27): a nonzero shear offset
SPREAD = 100.0  # largest / smallest mass

# float32 direct sum, per-particle error against float64: the largest values that
# docs/validation/accuracy.md states for the uniform case (median, 99th percentile, largest)
F32_MEDIAN, F32_P99, F32_MAX = 7.8e-7, 1.1e-5, 8.1e-4


def lognormal_masses(n, seed):
    """Lognormal about units.MASS, sigma ln(SPREAD) / 4, clipped to a factor SPREAD."""
    rng = np.random.default_rng(seed)
    m = units.MASS * np.exp(rng.normal(0.0, math.log(SPREAD) / 4, n))
    return np.clip(m, units.MASS / math.sqrt(SPREAD), units.MASS * math.sqrt(SPREAD))


def double_loop(pos, vel, m, lx, ly, t):
    """acc, jerk and the image index k[i, j] by the explicit image enumeration above."""
    off = ShearingBox(lx, ly).offset(t)
    n = len(pos)
    acc, jerk = np.zeros((n, 3)), np.zeros((n, 3))
    kk = np.zeros((n, n), dtype=np.int64)
    p, v = pos.tolist(), vel.tolist()
    for i in range(n):
        xi, yi, zi = p[i]
        for j in range(n):
            if j == i:
                continue
            found = []
            for k in range(-2, 3):
                for mm in range(-2, 3):
                    rx = p[j][0] + k * lx - xi
                    ry = p[j][1] - k * off + mm * ly - yi
                    if -lx / 2 <= rx < lx / 2 and -ly / 2 <= ry < ly / 2:
                        found.append((k, rx, ry))
            assert len(found) == 1  # exactly one image of j in i's window
            k, rx, ry = found[0]
            rz = p[j][2] - zi
            ux, uy, uz = v[j][0] - v[i][0], v[j][1] - SHEAR * k * lx - v[i][1], v[j][2] - v[i][2]
            r2 = rx * rx + ry * ry + rz * rz
            r3 = r2 * math.sqrt(r2)
            rv = 3.0 * (rx * ux + ry * uy + rz * uz) / r2
            gm = G * m[j]
            acc[i] += gm / r3 * np.array([rx, ry, rz])
            jerk[i] += gm / r3 * np.array([ux - rv * rx, uy - rv * ry, uz - rv * rz])
            kk[i, j] = k
    return acc, jerk, kk


_REFERENCE = {}


def reference(n=120, seed=1):
    """(pos, vel, m, acc, jerk, k) at T, computed once per module (the loop takes ~1 s)."""
    if (n, seed) not in _REFERENCE:
        pos, vel = particles(n, seed=seed)
        m = lognormal_masses(n, seed)
        _REFERENCE[n, seed] = (pos, vel, m, *double_loop(pos, vel, m, LX, LY, T))
    return _REFERENCE[n, seed]


def rel_err(a, b):
    """Largest per-particle error |a_i - b_i| / |b_i|."""
    return float(np.max(errors(a, b)))


def errors(a, b):
    return np.linalg.norm(a - b, axis=1) / np.linalg.norm(b, axis=1)


def direct(pos, vel, m, t=T, lx=LX, ly=LY):
    acc, jerk = np.full_like(pos, np.nan), np.full_like(pos, np.nan)
    gravity_direct(pos, vel, lx, ly, ShearingBox(lx, ly).offset(t), G, acc, jerk, m)
    return acc, jerk


def tree(pos, vel, m, theta, leaf_size=32, offset=None, lx=LX, ly=LY):
    offset = ShearingBox(lx, ly).offset(T) if offset is None else offset
    acc, jerk = np.full_like(pos, np.nan), np.full_like(pos, np.nan)
    gravity_tree(pos, vel, lx, ly, offset, G, acc, jerk, theta, leaf_size, masses=m)
    return acc, jerk


def acc_only(kernel, pos, m, t=T, lx=LX, ly=LY):
    acc = np.full_like(pos, np.nan)
    kernel(pos, lx, ly, ShearingBox(lx, ly).offset(t), G, acc, m)
    return acc


# --- the references -------------------------------------------------------------------------


def test_reference_has_teeth():
    """The masses spread as stated, pairs meet across the sheared faces, and the double loop
    tells the masses apart: equal masses of the same total, or the wrong offset, are far off."""
    pos, vel, m, acc, jerk, k = reference()
    assert m.max() / m.min() > 0.5 * SPREAD
    assert (k == 1).sum() > 300 and (k == -1).sum() > 300
    acc_eq, jerk_eq = brute_force(pos, vel, LX, LY, T, gm=G * m.mean())
    assert rel_err(acc_eq, acc) > 0.1 and rel_err(jerk_eq, jerk) > 0.1
    # the vectorised reference of test_gravity.py, given one mass: the same loop, to rounding
    acc1, jerk1, _ = double_loop(pos[:40], vel[:40], np.full(40, 1.5), LX, LY, T)
    acc2, jerk2 = brute_force(pos[:40], vel[:40], LX, LY, T, gm=1.5)
    assert rel_err(acc1, acc2) < 1e-12 and rel_err(jerk1, jerk2) < 1e-12


# --- the direct kernels ---------------------------------------------------------------------


def test_direct_with_masses_equals_the_double_loop():
    pos, vel, m, acc_bf, jerk_bf, _ = reference()
    acc, jerk = direct(pos, vel, m)
    assert rel_err(acc, acc_bf) < 1e-12
    assert rel_err(jerk, jerk_bf) < 1e-12


def test_acceleration_only_with_masses_equals_the_double_loop():
    pos, _vel, m, acc_bf, _, _ = reference()
    one, two = on_one_and_two_threads(lambda: acc_only(gravity_direct_acc, pos, m))
    assert rel_err(one, acc_bf) < 1e-12
    assert np.array_equal(one, two)


def test_jerk_with_masses_is_the_time_derivative_of_acc():
    """jerk = d acc / dt along x(t) = x0 + v (t - t0), the offset also at t (fourth-order
    central difference, step 1e-3), in test_gravity's configuration where no pair changes
    image within the stencil (checked); the masses spread as everywhere here."""
    lx, ly = 31.0, 60.0
    t0 = (ly / 4 + 3 * ly) / (SHEAR * lx)  # offset ly / 4
    dt = 1e-3
    pos, vel = straddling_clusters(200, seed=2, lx=lx, ly=ly)
    m = lognormal_masses(len(pos), 2)
    _, jerk = direct(pos, vel, m, t0, lx, ly)
    k0 = brute_force(pos, vel, lx, ly, t0, return_k=True)[2]
    assert (k0 != 0).sum() > 10000
    samples = {}
    for s in (-2, -1, 1, 2):
        p = pos + s * dt * vel
        assert np.array_equal(brute_force(p, vel, lx, ly, t0 + s * dt, return_k=True)[2], k0)
        samples[s] = direct(p, vel, m, t0 + s * dt, lx, ly)[0]
    fd = (8 * (samples[1] - samples[-1]) - (samples[2] - samples[-2])) / (12 * dt)
    assert rel_err(fd, jerk) < 1e-7
    # the masses matter to the derivative: equal masses of the same mean are far off
    _, jerk_eq = direct(pos, vel, np.full(len(pos), m.mean()), t0, lx, ly)
    assert rel_err(fd, jerk_eq) > 1e-2


def test_delta_with_masses_equals_a_fresh_sum():
    """gravity_delta after six particles moved (one to the very edge): a fresh sum and the
    double loop, each mass weighting its own terms."""
    pos, vel, m, _, _, _ = reference()
    pos, vel = pos.copy(), vel.copy()
    acc, jerk = direct(pos, vel, m)
    rng = np.random.default_rng(4)
    changed = np.array([17, 3, 110, 4, 119, 0], dtype=np.int64)
    old_pos, old_vel = pos[changed].copy(), vel[changed].copy()
    pos[changed] += rng.normal(0, 0.1, (len(changed), 3))
    vel[changed] += rng.normal(0, 0.3, (len(changed), 3))
    pos[119, 0] = LX / 2 - 1e-3
    acc_fresh, jerk_fresh = direct(pos, vel, m)
    assert rel_err(acc_fresh, acc) > 1e-4

    def update():
        a, j = acc.copy(), jerk.copy()
        gravity_delta(pos, vel, old_pos, old_vel, changed, LX, LY,
                      ShearingBox(LX, LY).offset(T), G, a, j, m)
        return a, j

    (a1, j1), (a2, j2) = on_one_and_two_threads(update)
    assert np.array_equal(a1, a2) and np.array_equal(j1, j2)
    assert rel_err(a1, acc_fresh) < 1e-12 and rel_err(j1, jerk_fresh) < 1e-12
    acc_bf, jerk_bf, _ = double_loop(pos, vel, m, LX, LY, T)
    assert rel_err(a1, acc_bf) < 1e-12 and rel_err(j1, jerk_bf) < 1e-12


@pytest.mark.parametrize("n", [120, 4 * ACC32_PARTICLES_PER_RANGE + 77])
def test_float32_with_masses_within_the_stated_error(n):
    """gravity_direct_acc32 with masses (each pair once: m_j times the term added to i, m_i
    times it subtracted from j), against the double loop (n 120, one range) and against the
    float64 kernel with masses (n 1101, five ranges with their own buffers): within what
    docs/validation/accuracy.md states for the uniform case (median, 99th percentile and
    largest per-particle error), yet not float64-sized; no bit changed by the thread count."""
    if n == 120:
        pos, _vel, m, ref, _, _ = reference()
        lx, ly = LX, LY
    else:
        lx, ly = 62.0, 55.0
        pos, _ = particles(n, seed=5, lx=lx, ly=ly, min_sep=0.8)
        m = lognormal_masses(n, 5)
        ref = acc_only(gravity_direct_acc, pos, m, lx=lx, ly=ly)
    one, two = on_one_and_two_threads(lambda: acc_only(gravity_direct_acc32, pos, m, lx=lx,
                                                       ly=ly))
    err = errors(one, ref)
    assert np.median(err) < F32_MEDIAN and np.percentile(err, 99) < F32_P99
    assert err.max() < F32_MAX and np.median(err) > 1e-9
    assert np.array_equal(one, two)
    # teeth: float32 without the masses (their mean) is far outside
    eq = np.full_like(m, m.mean())
    assert np.median(errors(acc_only(gravity_direct_acc32, pos, eq, lx=lx, ly=ly), ref)) > 0.1


# --- the tree --------------------------------------------------------------------------------

TREE_STATES = {"random": random_state, "clumped": clumped_state}
TREE_OFFSET = ShearingBox(61.0, 47.0).offset(T)  # test_tree's box


def tree_box(state):
    pos, vel = state
    return pos, vel, 61.0, 47.0, TREE_OFFSET


@pytest.mark.parametrize("leaf_size", [1, 4, 32])
@pytest.mark.parametrize("kind", TREE_STATES)
def test_tree_theta_zero_with_masses_is_the_direct_sum(kind, leaf_size):
    pos, vel, lx, ly, off = tree_box(TREE_STATES[kind](600, seed=1))
    m = lognormal_masses(len(pos), 1)
    acc = np.empty_like(pos)
    jerk = np.empty_like(pos)
    gravity_direct(pos, vel, lx, ly, off, G, acc, jerk, m)
    acc_t, jerk_t = tree(pos, vel, m, 0.0, leaf_size, off, lx, ly)
    assert rel_err(acc_t, acc) < 1e-12 and rel_err(jerk_t, jerk) < 1e-12


def test_tree_theta_zero_equals_the_double_loop():
    pos, vel, m, acc_bf, jerk_bf, _ = reference()
    acc_t, jerk_t = tree(pos, vel, m, 0.0, 4)
    assert rel_err(acc_t, acc_bf) < 1e-12 and rel_err(jerk_t, jerk_bf) < 1e-12


@pytest.mark.parametrize("theta", [0.2, 0.5, 1.0])
@pytest.mark.parametrize("leaf_size", [1, 4, 32])
@pytest.mark.parametrize("kind", TREE_STATES)
def test_tree_counts_every_mass_exactly_once(kind, leaf_size, theta):
    """The walk's tally of the mass it took (whole nodes, cut nodes from the running sums,
    particles one by one, masked ones) is the total mass for every particle; integer masses
    1..100 make the tally exact, so a node's mass that missed or doubled one particle fails."""
    pos, vel, lx, ly, off = tree_box(TREE_STATES[kind](1500, seed=2))
    m = np.random.default_rng(3).integers(1, 101, len(pos)).astype(float)
    stats = tree_stats(pos, vel, lx, ly, off, theta, leaf_size, masses=m)
    assert np.all(stats[:, 4] == m.sum())
    if theta >= 0.5 and leaf_size <= 4:
        assert stats[:, 1].sum() > 0  # the edge cuts were exercised
    assert stats[:, 0].sum() > 0  # and the monopoles


@pytest.mark.parametrize("offset", [0.0, TREE_OFFSET])
@pytest.mark.parametrize("leaf_size", [4, 32])
def test_tree_with_masses_at_ties_on_the_window_edges(leaf_size, offset):
    """test_tree's lattice: particles on each other's window edges, where each member takes
    the particles within EDGE_MARGIN of its own edge one by one. Integer masses are counted
    once at every theta, unequal ones give the direct sum at theta 0, and equal ones (3.0, as
    an array) give 3 times the uniform tree at theta 0.5, every path weighted alike (to
    rounding: measured 1e-15)."""
    pos, vel = lattice_state(40, 30, seed=7)
    lx, ly = 61.0, 47.0
    n = len(pos)
    m = np.random.default_rng(8).integers(1, 101, n).astype(float)
    for theta in (0.3, 0.5, 1.0):
        stats = tree_stats(pos, vel, lx, ly, offset, theta, leaf_size, masses=m)
        assert np.all(stats[:, 4] == m.sum()), theta
    m = lognormal_masses(n, 8)
    acc, jerk = np.empty_like(pos), np.empty_like(pos)
    gravity_direct(pos, vel, lx, ly, offset, G, acc, jerk, m)
    acc_t, jerk_t = tree(pos, vel, m, 0.0, leaf_size, offset, lx, ly)
    assert rel_err(acc_t, acc) < 1e-12 and rel_err(jerk_t, jerk) < 1e-12
    gravity_tree(pos, vel, lx, ly, offset, 3.0 * G, acc, jerk, 0.5, leaf_size)
    acc_t, jerk_t = tree(pos, vel, np.full(n, 3.0), 0.5, leaf_size, offset, lx, ly)
    assert rel_err(acc_t, acc) < 1e-13 and rel_err(jerk_t, jerk) < 1e-13


def test_tree_moments_are_mass_weighted():
    """Each node's mass, centre of mass and mean velocity, and the running sums of the split
    data, against numpy over the node's particles (tree order)."""
    pos, vel, lx, ly, _ = tree_box(clumped_state(2000, seed=4))
    m = lognormal_masses(len(pos), 4)
    order, s, node_i, node_f, (perm, coord, pre), ws = build_tree(pos, vel, lx, ly, 0.5, 4, m)
    assert np.array_equal(ws, m[order])
    for nd in range(len(node_i)):
        a, b = node_i[nd, 0], node_i[nd, 1]
        w = ws[a:b]
        assert node_f[nd, _CNT] == pytest.approx(w.sum(), rel=1e-13)
        centre = (s[:3, a:b] * w).sum(axis=1) / w.sum()
        np.testing.assert_allclose(node_f[nd, _CX:_CX + 3], centre, rtol=0, atol=1e-12)
        np.testing.assert_allclose(node_f[nd, _VX:_VX + 3], (s[3:, a:b] * w).sum(axis=1)
                                   / w.sum(), rtol=0, atol=1e-12)
        # inside the tight box (clamped there: one particle's centre is the particle)
        assert np.all(node_f[nd, _CX:_CX + 3] >= node_f[nd, [_X0, _X0 + 2, _X0 + 4]])
        assert np.all(node_f[nd, _CX:_CX + 3] <= node_f[nd, [_X1, _X1 + 2, _X1 + 4]])
        if b - a == 1:
            assert np.array_equal(node_f[nd, _CX:_CX + 3], s[:3, a])
    assert pre.shape[3] == _PRE + 1  # the sums of m x, ..., m vz, then of m
    check_split_sums(s, node_i, ws, perm, coord, pre)
    # without the velocities (the walks without the jerk): m x, m y, m z, then m
    _, _, _, _, (perm, coord, pre), _ = build_tree(pos, vel, lx, ly, 0.5, 4, m,
                                                   velocities=False)
    assert pre.shape[3] == _PRE_POS + 1
    check_split_sums(s, node_i, ws, perm, coord, pre)


def check_split_sums(s, node_i, ws, perm, coord, pre):
    """The split data against numpy: each node's orders sorted, its running sums those of
    its particles' weighted values (as many as pre has columns before the last) and of the
    weights (the last)."""
    nv = pre.shape[3] - 1
    for axis in range(2):
        for lev in range(perm.shape[1]):
            for nd in np.nonzero(node_i[:, 4] == lev + 1)[0]:
                a, b = node_i[nd, 0], node_i[nd, 1]
                p = perm[axis, lev, a:b]
                assert np.all(np.diff(coord[axis, lev, a:b]) >= 0)
                np.testing.assert_allclose(pre[axis, lev, a:b, -1], np.cumsum(ws[p]),
                                           rtol=1e-13)
                np.testing.assert_allclose(pre[axis, lev, a:b, :nv],
                                           np.cumsum(s[:nv, p] * ws[p], axis=1).T,
                                           rtol=1e-12, atol=1e-9)


@pytest.mark.parametrize("kind", TREE_STATES)
def test_tree_default_theta_with_masses_within_the_stated_error(kind):
    """At theta 0.5 the mass-weighted monopoles keep the error within test_tree's stated
    bounds (measured: as with equal masses). Leaf size 1 at theta 0.5 too, whose one-particle
    nodes would, without the centre clamped into the node's box, be a monopole 1e-16 from
    their own particle (measured: errors of 1e31). Teeth: the same tree without the masses."""
    pos, vel, lx, ly, off = tree_box(TREE_STATES[kind](3000, seed=3))
    m = lognormal_masses(len(pos), 3)
    acc = np.empty_like(pos)
    jerk = np.empty_like(pos)
    gravity_direct(pos, vel, lx, ly, off, G, acc, jerk, m)
    for leaf_size in (32, 1):
        acc_t, jerk_t = tree(pos, vel, m, 0.5, leaf_size, off, lx, ly)
        ea, ej = errors(acc_t, acc), errors(jerk_t, jerk)
        assert np.median(ea) < ACC_MEDIAN and np.percentile(ea, 99) < ACC_P99
        assert np.median(ej) < JERK_MEDIAN and np.percentile(ej, 99) < JERK_P99
        assert ea.max() < 1.0 and ej.max() < 10.0
    eq = tree(pos, vel, np.full_like(m, m.mean()), 0.5, 32, off, lx, ly)[0]
    assert np.percentile(errors(eq, acc), 99) > 3 * ACC_P99


def test_tree_with_masses_thread_count_independent():
    pos, vel, lx, ly, off = tree_box(clumped_state(4000, seed=5))
    m = lognormal_masses(len(pos), 5)
    one, two = on_one_and_two_threads(lambda: tree(pos, vel, m, 0.5, 32, off, lx, ly))
    assert np.array_equal(one[0], two[0]) and np.array_equal(one[1], two[1])


# --- Newton's third law and the pairing it rests on -------------------------------------------


def momentum_rate(m, a):
    """|sum_i m_i a_i| / sum_i m_i |a_i|: 0 when the forces pair off."""
    return float(np.linalg.norm((m[:, None] * a).sum(axis=0))
                 / np.sum(m * np.linalg.norm(a, axis=1)))


def test_the_nearest_image_pairing_is_symmetric():
    """j's image seen from i is at radial index k, i's seen from j at -k, for every pair of a
    state with many pairs across the sheared faces (the double loop's own choice)."""
    _, _, _, _, _, k = reference()
    assert np.array_equal(k, -k.T)


def test_newtons_third_law_for_every_exact_kernel():
    """sum_i m_i a_i = 0 and sum_i m_i j_i = 0 to rounding for the direct sum, the
    acceleration-only sum, the update after collisions, the tree at theta 0 (float64: 1e-14
    of sum m |a|, measured 1e-16) and the float32 sum (1e-6, measured 3e-8). The tree's
    monopoles at theta 0.5 do not pair off (measured 1.5e-3 here): no law there."""
    pos, vel, m, acc_bf, jerk_bf, _ = reference()
    assert momentum_rate(m, acc_bf) < 1e-14 and momentum_rate(m, jerk_bf) < 1e-14
    acc, jerk = direct(pos, vel, m)
    assert momentum_rate(m, acc) < 1e-14 and momentum_rate(m, jerk) < 1e-14
    assert momentum_rate(m, acc_only(gravity_direct_acc, pos, m)) < 1e-14
    assert momentum_rate(m, acc_only(gravity_direct_acc32, pos, m)) < 1e-6
    acc_t, jerk_t = tree(pos, vel, m, 0.0, 4)
    assert momentum_rate(m, acc_t) < 1e-14 and momentum_rate(m, jerk_t) < 1e-14
    changed = np.array([5, 60], dtype=np.int64)
    new_pos, new_vel = pos.copy(), vel.copy()
    new_pos[changed] += 0.07
    new_vel[changed] *= -0.5
    gravity_delta(new_pos, new_vel, pos[changed].copy(), vel[changed].copy(), changed, LX, LY,
                  ShearingBox(LX, LY).offset(T), G, acc, jerk, m)
    assert momentum_rate(m, acc) < 1e-14 and momentum_rate(m, jerk) < 1e-14


def test_newtons_third_law_at_ties_on_the_window_edges():
    """Two pairs exactly half a box apart, one radially (dx = lx / 2), one azimuthally after
    the shift (dy = ly / 2), at a nonzero offset. np.rint rounds both +-0.5 to 0, so each
    sees the other at the unshifted image and the forces are exact opposites (by hand). A
    half-open window [-l/2, l/2) would see the radial pair at +lx/2 from one side and at the
    image shifted by the offset from the other: no third law (checked below)."""
    lx, ly, t = 40.0, 30.0, 0.125  # offset 1.5 lx t = 7.5, exact
    off = ShearingBox(lx, ly).offset(t)
    assert off == 7.5
    pos = np.array([[-10.0, 3.0, 0.0], [10.0, -2.0, 0.5],  # dx = 20 = lx / 2
                    [0.5, -7.5, 0.2], [1.0, 7.5, -0.1]])  # dy = 15 = ly / 2
    vel = np.array([[0.1, 15.0, 0.0], [-0.2, -15.3, 0.1], [0.3, -0.75, 0.0],
                    [0.0, -1.5, 0.2]])
    m = np.array([0.2, 7.0, 3.0, 0.5])
    acc, jerk = np.empty_like(pos), np.empty_like(pos)
    # each pair alone, by hand: the unshifted separation, no image
    for a, b in ((0, 1), (2, 3)):
        sub = [a, b]
        gravity_direct(pos[sub], vel[sub], lx, ly, off, G, acc[:2], jerk[:2], m[sub])
        r, u = pos[b] - pos[a], vel[b] - vel[a]
        d = math.sqrt(r @ r)
        np.testing.assert_allclose(acc[0], G * m[b] * r / d**3, rtol=1e-13)
        np.testing.assert_allclose(acc[1], -G * m[a] * r / d**3, rtol=1e-13)
        np.testing.assert_allclose(jerk[0], G * m[b] * (u / d**3 - 3 * (r @ u) * r / d**5),
                                   rtol=1e-13)
        np.testing.assert_allclose(m[a] * jerk[0], -m[b] * jerk[1], rtol=1e-13)
    # all four together, every exact kernel
    acc, jerk = np.empty_like(pos), np.empty_like(pos)
    gravity_direct(pos, vel, lx, ly, off, G, acc, jerk, m)
    assert momentum_rate(m, acc) < 1e-14 and momentum_rate(m, jerk) < 1e-14
    a_t, j_t = tree(pos, vel, m, 0.0, 1, off, lx, ly)
    assert momentum_rate(m, a_t) < 1e-14 and momentum_rate(m, j_t) < 1e-14
    assert momentum_rate(m, acc_only(gravity_direct_acc32, pos, m, t, lx, ly)) < 1e-6
    # the half-open window's choice for the radial pair: j from i at the image k = -1
    r_ij = pos[1] - pos[0] + np.array([-lx, off, 0.0])  # dx = +lx/2 is outside [-l/2, l/2)
    r_ji = pos[0] - pos[1]  # dx = -lx/2 is inside
    f_ij = m[1] * r_ij / np.linalg.norm(r_ij) ** 3
    f_ji = m[0] * r_ji / np.linalg.norm(r_ji) ** 3
    assert np.linalg.norm(m[0] * f_ij + m[1] * f_ji) > 0.1 * np.linalg.norm(m[0] * f_ij)


# --- equal masses as an array, and the solvers ------------------------------------------------


def test_equal_masses_array_in_the_kernels_is_the_uniform_sum_to_rounding():
    """masses = MASS everywhere, gm = G, against no masses, gm = G MASS: the sums differ only
    in where the one factor rounds. Measured largest per-particle relative differences: about
    1e-15 (float64 kernels), 5e-7 (float32), 6e-15 (tree at theta 0.5, which takes the same
    nodes); bounds 1e-13, 1e-6, 1e-13."""
    pos, vel, _, _, _, _ = reference()
    n = len(pos)
    eq = np.full(n, units.MASS)
    gm = G * units.MASS
    off = ShearingBox(LX, LY).offset(T)
    a0, j0, a1, j1 = (np.empty_like(pos) for _ in range(4))
    gravity_direct(pos, vel, LX, LY, off, gm, a0, j0)
    gravity_direct(pos, vel, LX, LY, off, G, a1, j1, eq)
    assert rel_err(a1, a0) < 1e-13 and rel_err(j1, j0) < 1e-13
    gravity_direct_acc(pos, LX, LY, off, gm, a0)
    assert rel_err(acc_only(gravity_direct_acc, pos, eq), a0) < 1e-13
    gravity_direct_acc32(pos, LX, LY, off, gm, a0)
    assert rel_err(acc_only(gravity_direct_acc32, pos, eq), a0) < 1e-6
    gravity_tree(pos, vel, LX, LY, off, gm, a0, j0, 0.5, 4)
    a1, j1 = tree(pos, vel, eq, 0.5, 4)
    assert rel_err(a1, a0) < 1e-13 and rel_err(j1, j0) < 1e-13
    changed = np.array([2, 9], dtype=np.int64)
    p2 = pos.copy()
    p2[changed] += 0.03
    for w, g in (((), gm), ((eq,), G)):
        a, j = np.zeros_like(pos), np.zeros_like(pos)
        gravity_delta(p2, vel, pos[changed].copy(), vel[changed].copy(), changed, LX, LY, off,
                      g, a, j, *w)
        if not w:
            a_ref, j_ref = a, j
    assert rel_err(a, a_ref) < 1e-13 and rel_err(j, j_ref) < 1e-13


def solver_config(cls, n, lx=LX, ly=LY, **kw):
    return RingConfig(n=n, lx=lx, ly=ly, gravity=cls.gravity, gravity_precision=cls.precision,
                      integrator="hermite" if cls.jerk_in_precision else "sei", **kw)


@pytest.mark.parametrize("name", sorted(GRAVITY_SOLVERS))
def test_solvers_with_equal_masses_are_the_uniform_path_bit_for_bit(name):
    """An array of equal masses takes the uniform path with its own mass: MASS everywhere is
    None bit for bit; 2 MASS everywhere is twice None's field, exactly (a power of 2)."""
    cls = buildable(GRAVITY_SOLVERS[name])
    pos, vel, _, _, _, _ = reference()
    n = len(pos)
    cfg = solver_config(cls, n)
    box = ShearingBox(LX, LY)
    none = cls(cfg, box)
    same = make_gravity(cfg, box, np.full(n, units.MASS))
    double = cls(cfg, box, np.full(n, 2 * units.MASS))
    assert none.masses is None and same.masses is None and double.masses is None

    def fields(solver):  # acc, jerk, and acc alone where there is gravity
        acc = solver.acc(pos, vel, T)
        return [*solver.acc_jerk(pos, vel, T), *([] if acc is None else [acc])]

    ref, got, twice = fields(none), fields(same), fields(double)
    assert len(ref) == (3 if cls.active else 2)
    for r, g, w in zip(ref, got, twice, strict=True):
        assert np.array_equal(g, r) and np.array_equal(w, 2 * r)


@pytest.mark.parametrize("name", sorted(GRAVITY_SOLVERS))
def test_solvers_with_masses(name):
    """Each solver bound to unequal masses: acc_jerk and acc are its kernels' fields with
    those masses (the direct ones the double loop's; the tree's at theta 0 too), and update
    after collisions equals a fresh evaluation."""
    cls = buildable(GRAVITY_SOLVERS[name])
    pos, vel, m, acc_bf, jerk_bf, _ = reference()
    n = len(pos)
    cfg = solver_config(cls, n, tree_theta=0.0)
    solver = make_gravity(cfg, ShearingBox(LX, LY), m)
    assert type(solver) is cls
    g, jg = solver.acc_jerk(pos, vel, T)
    acc = solver.acc(pos, vel, T)
    if not cls.active:
        assert acc is None and not np.any(g) and not np.any(jg)
        return
    assert np.array_equal(solver.masses, m) and solver.gm == G
    if cls.gravity == "subregion":  # the paper's window, another rule: its own double loop
        acc_bf, jerk_bf = brute_force_subregion(pos, vel, LX, LY, T, m, G)
    tol = 1e-12 if cls.precision == "float64" else F32_MAX
    assert rel_err(g, acc_bf) < 1e-12 and rel_err(jg, jerk_bf) < 1e-12
    assert rel_err(acc, acc_bf) < tol
    changed = np.array([3, 17, 100], dtype=np.int64)
    old_pos, old_vel = pos[changed].copy(), vel[changed].copy()
    p2, v2 = pos.copy(), vel.copy()
    p2[changed] += 0.05
    v2[changed] *= -0.5
    g1, jg1 = solver.update(p2, v2, old_pos, old_vel, changed, T, g.copy(), jg.copy())
    fresh_g, fresh_jg = solver.acc_jerk(p2, v2, T)
    assert rel_err(g1, fresh_g) < 1e-12 and rel_err(jg1, fresh_jg) < 1e-12


def test_masses_are_checked():
    assert bind_masses(None, 3) == (G * units.MASS, ())
    gm, args = bind_masses([1.0, 2.0, 3.0], 3)
    assert gm == G and np.array_equal(args[0], [1.0, 2.0, 3.0])
    assert not args[0].flags.writeable  # a copy the caller cannot change under the solver
    for bad in ([1.0, 2.0], [[1.0, 2.0, 3.0]], [1.0, -2.0, 3.0], [1.0, 0.0, 3.0],
                [1.0, np.nan, 3.0], [1.0, np.inf, 3.0]):
        with pytest.raises(ValueError, match="masses"):
            bind_masses(bad, 3)


def test_memory_with_masses():
    """The preflight's numbers: unchanged without masses; with them, each solver's copy of the
    masses and, for the tree, the running mass of the split data and the sorted masses."""
    from ringbox.core.gravity.base import MASS_BYTES
    from ringbox.core.gravity.tree import TREE_MASS_BYTES, TREE_MASS_LEVEL_BYTES
    from ringbox.core.kernels.tree_build import split_levels

    cfg = RingConfig(n=2000, lx=60.0, ly=60.0, gravity="tree")
    n, levels = cfg.n, split_levels(cfg.tree_theta)
    for cls in GRAVITY_SOLVERS.values():
        extra = cls.memory_bytes(cfg, masses=True) - cls.memory_bytes(cfg)
        want = n * MASS_BYTES + (n * (TREE_MASS_BYTES + TREE_MASS_LEVEL_BYTES * levels)
                                 if cls.gravity == "tree" else 0)
        want += n * 4 if cls.name == "direct32" else 0
        assert extra == want, cls.name
